//! `executive replay RUN_DIR`: the recorded joint states and camera frames of a run drive an
//! observer and a controller in lockstep (a replayer in the plant's place), and their estimates
//! and torques are compared with the recorded ones, tick by tick.
//!
//! The replayer takes the plant's place in a run of its own: it publishes each recorded
//! joint state (and, before it, the camera frames the plant published at that tick: captured
//! `latency` ticks earlier), waits for the torque of the tick, and compares the estimate and
//! the torque with the recorded ones to the bit. The log is read from memory maps in order,
//! with a bounded window (the recorder may write a frame up to a drain cycle after its state,
//! and a lockstep plant runs at most `RECORDER_SLACK` ticks ahead of it), so an hour's log
//! costs no hour of memory. A recording made in lockstep replays identically with the same
//! build and scenario; a realtime one does not (its observer and controller took the newest
//! state, not every state, and their timing shaped what they saw).

use crate::runlog::{CDR_HEADER, Logged};
use crate::supervisor::error::SupervisorError;
use crate::supervisor::launch::Launch;
use crate::supervisor::locks::RunLocks;
use crate::supervisor::policy::Role;
use crate::supervisor::process_loop::{ProcessLoop, Rules, StopBy, Wire};
use crate::supervisor::table::{Ending, Member, Place, Processes, Table};
use runtime::clock::{self, Strategy};
use runtime::contract::{
    CameraFrame, Command, JointState, NodeState, NodeStatus, PoseEstimate, RunControl,
    TorqueCommand, flags, services,
};
use runtime::driver::Mode;
use runtime::ipc::{IpcError, Publisher, RunId, Subscriber};
use runtime::placement::sibling;
use runtime::scenario::Scenario;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One `executive replay`.
#[derive(Clone, Debug)]
pub struct ReplayPlan {
    /// The output folder of a recorded run (its run.mcap and scenario.toml).
    pub run_dir: PathBuf,
    /// The observer and controller binaries to replay into; None: the ones next to the
    /// executive.
    pub observer: Option<PathBuf>,
    pub controller: Option<PathBuf>,
    /// The scenario the observer and controller load; None: the run's own.
    pub scenario: Option<PathBuf>,
    /// Where the replay's report and the processes' summaries go; None: RUN_DIR/replay.
    pub out: Option<PathBuf>,
}

/// What a replay found.
pub struct Outcome {
    /// The run id the replay ran under (its iceoryx2 files are removed at the end).
    pub run_id: String,
    /// Where its report went.
    pub out: PathBuf,
    pub comparison: Comparison,
    /// Ticks whose recorded estimate or torque was not in the log (not compared).
    pub unrecorded: u64,
}

/// The replay's account as `executive replay` prints it: the ticks compared, and the first
/// divergence with the largest difference of each field, or that all came out bit for bit.
pub fn describe(run_dir: &Path, outcome: &Outcome) -> String {
    let c = &outcome.comparison;
    let mut t = format!(
        "replay of {}: {} ticks compared, {} without a recorded answer\n",
        run_dir.display(),
        c.ticks,
        outcome.unrecorded
    );
    match &c.first {
        None => t += "identical: every estimate and torque, bit for bit\n",
        Some(d) => {
            t += &format!(
                "first divergence at tick {}: {} recorded {} replayed {}\n",
                d.tick, d.field, d.recorded, d.replayed
            );
            for (f, x) in &c.largest {
                t += &format!("  largest difference of {f}: {x:e}\n");
            }
        }
    }
    t
}

/// One tick of the recording: its state, and the estimate and torque that answered it.
#[derive(Default)]
struct Slot {
    joint_state: Option<JointState>,
    pe: Option<PoseEstimate>,
    tc: Option<TorqueCommand>,
}

/// The replayer's ports: it publishes as the plant did and reads what the others answer.
struct Ports {
    joint_state: Publisher<JointState>,
    cf: Publisher<CameraFrame>,
    control: Publisher<RunControl>,
    pe: Subscriber<PoseEstimate>,
    tc: Subscriber<TorqueCommand>,
    status: Subscriber<NodeStatus>,
}

/// How long the replayer waits for a process's answer before it gives the process up.
const ANSWER_TIMEOUT_NS: u64 = 10_000_000_000;
/// How far behind the log's newest state the replay drives (see [`drive`]).
const WINDOW: u64 = 2 * runtime::contract::RECORDER_SLACK;

/// Replays the run in `plan.run_dir`; see the module's documentation.
pub fn replay(plan: &ReplayPlan) -> Result<Outcome, ReplayError> {
    let scenario_path = plan
        .scenario
        .clone()
        .unwrap_or_else(|| plan.run_dir.join("scenario.toml"));
    let s = Scenario::load(&scenario_path).map_err(SupervisorError::scenario(&scenario_path))?;
    let files = log_files(&plan.run_dir);
    if files.is_empty() {
        return Err(ReplayError::NoRunLog(plan.run_dir.clone()));
    }
    let out = plan
        .out
        .clone()
        .unwrap_or_else(|| plan.run_dir.join("replay"));
    runtime::owned::output_dir(&out).map_err(SupervisorError::out(&out))?;
    let copy = out.join("scenario.toml");
    runtime::owned::write_own_file(&copy, s.to_toml().as_bytes())
        .map_err(SupervisorError::out(&out))?;
    let run = RunId::fresh();
    let mut locks = RunLocks::take(&run).map_err(SupervisorError::from)?;
    let node = runtime::ipc::node(&run, "executive").map_err(SupervisorError::from)?;
    let mut p = Ports::create(&node).map_err(SupervisorError::from)?;
    locks.admit_nodes();
    let bin = |given: &Option<PathBuf>, name: &str| match given {
        Some(b) => Ok(b.clone()),
        None => sibling(name),
    };
    let launch = Launch {
        binaries: vec![
            PathBuf::new(),
            bin(&plan.observer, "observer").map_err(SupervisorError::from)?,
            bin(&plan.controller, "controller").map_err(SupervisorError::from)?,
        ],
        scenario: copy,
        run_id: run.as_str().to_string(),
        out: out.clone(),
        mode: Mode::Lockstep,
        strategy: Strategy::Event,
        priority: 0,
        cpus: runtime::cpus::auto(Mode::Lockstep),
    };
    let mut table = Processes::default();
    let mut result = start_both(&launch, &mut table).and_then(|()| drive(&mut p, &s, &files));
    // The replay's end: STOP, the supervision loop until both exited, and whatever still
    // runs then is stopped.
    let mut process_loop = ProcessLoop::new(
        &s.spec.supervision,
        Rules {
            heartbeats: None,
            stop_by: StopBy::Command,
            stop_grace: STOP_GRACE,
            final_grace: STOP_GRACE,
        },
        table.len(),
        clock::now_ns(),
    );
    let ended = process_loop.finish(&mut table, &mut ReplayWire { ports: &mut p }, clock::now_ns);
    table.end(Ending::Told, STOP_GRACE);
    if let (Ok(_), Err(e)) = (&result, ended) {
        result = Err(e.into());
    }
    drop(p);
    let _ = node.try_cleanup_dead_nodes();
    drop(node);
    run.remove_files();
    locks.release();
    let mut o2 = result?;
    o2.run_id = run.as_str().to_string();
    o2.out = out.clone();
    let mut j = o2.comparison.to_json();
    j["run_id"] = run.as_str().into();
    j["unrecorded_ticks"] = o2.unrecorded.into();
    j["recording"] = plan.run_dir.display().to_string().into();
    j["scenario"] = scenario_path.display().to_string().into();
    let write = |name: &str, text: String| {
        let f = out.join(name);
        std::fs::write(&f, text).map_err(|source| ReplayError::Write { path: f, source })
    };
    write(
        "replay.json",
        serde_json::to_string_pretty(&j).unwrap_or_default(),
    )?;
    write("replay.svg", o2.comparison.svg())?;
    Ok(o2)
}

impl Ports {
    /// The replayer's ports: the plant's outputs, and the processes' answers.
    fn create(
        node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    ) -> Result<Self, IpcError> {
        let answers = runtime::ipc::RECORDER_BUFFER;
        Ok(Self {
            joint_state: Publisher::create(node, services::JOINT_STATE)?,
            cf: Publisher::create(node, services::CAMERA_FRAME)?,
            control: Publisher::create(node, services::RUN_CONTROL)?,
            pe: Subscriber::create(node, services::POSE_ESTIMATE, answers)?,
            tc: Subscriber::create(node, services::TORQUE_COMMAND, answers)?,
            status: Subscriber::create(node, services::NODE_STATUS, answers)?,
        })
    }
}

/// How long the replayed processes have to exit after the STOP.
const STOP_GRACE: std::time::Duration = std::time::Duration::from_secs(5);

/// Starts the observer and the controller (the replayer is the plant).
fn start_both(launch: &Launch, table: &mut Processes) -> Result<(), ReplayError> {
    for role in [Role::Observer, Role::Controller] {
        let member = Member {
            role,
            place: Place::Local,
            name: role.name(),
        };
        table
            .start(member, launch.start(role))
            .map_err(|source| SupervisorError::Start {
                what: launch.binaries[role.index()].display().to_string(),
                source,
            })?;
    }
    Ok(())
}

/// What the loop says at a replay's end: STOP on the replay's own control topic; what it
/// notes (a process that did not end cleanly) goes to stderr.
struct ReplayWire<'a> {
    ports: &'a mut Ports,
}

impl Wire for ReplayWire<'_> {
    fn statuses(&mut self) -> Result<Vec<NodeStatus>, SupervisorError> {
        Ok(vec![])
    }

    fn send(&mut self, command: Command) -> Result<(), SupervisorError> {
        Ok(send(self.ports, command, 0)?)
    }

    fn tick(&self) -> Option<u64> {
        None
    }

    fn final_seen(&mut self, _: bool) -> Result<bool, SupervisorError> {
        Ok(true)
    }

    fn note(&mut self, text: String) {
        eprintln!("executive replay: {text}");
    }

    fn injected(&mut self, _: u64, text: String) {
        eprintln!("executive replay: {text}");
    }

    fn stop_requested(&self) -> bool {
        runtime::driver::stop_requested()
    }
}

/// Publishes a run-control command.
fn send(ports: &mut Ports, command: Command, start_ns: u64) -> Result<(), IpcError> {
    ports.control.publish(&RunControl {
        seq: ports.control.sent + 1,
        publish_ns: clock::now_ns(),
        command: command.code(),
        _reserved: 0,
        start_ns,
    })
}

/// Waits until observer and controller are ready, starts them, and drives every tick.
fn drive(
    ports: &mut Ports,
    scenario: &Scenario,
    files: &[PathBuf],
) -> Result<Outcome, ReplayError> {
    let mut ready = [false; 2];
    let until = clock::now_ns() + 20_000_000_000;
    while !ready.iter().all(|r| *r) {
        if clock::now_ns() > until {
            return Err(ReplayError::NotReady { within_s: 20 });
        }
        for x in [
            ports.pe.update_connections(),
            ports.tc.update_connections(),
            ports.status.update_connections(),
            ports.control.update_connections(),
            ports.joint_state.update_connections(),
            ports.cf.update_connections(),
        ] {
            x?;
        }
        while let Some(st) = ports.status.receive()? {
            // Observer 2, controller 3 (the plant, 1, is the replayer's place).
            if st.state == NodeState::Ready.code() && (2..=3).contains(&st.role) {
                ready[st.role as usize - 2] = true;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(50));
    for x in [
        ports.joint_state.update_connections(),
        ports.cf.update_connections(),
        ports.pe.update_connections(),
        ports.tc.update_connections(),
    ] {
        x?;
    }
    send(ports, Command::Start, clock::now_ns())?;
    let latency = scenario.latency_ticks();
    let mut d = Driver {
        window: BTreeMap::new(),
        frames: BTreeMap::new(),
        next: 0,
        done: false,
        out: Outcome {
            run_id: String::new(),
            out: PathBuf::new(),
            comparison: Comparison::new(),
            unrecorded: 0,
        },
    };
    let mut newest = 0u64;
    // Tick k is driven once the log is WINDOW states past it (or at its end): the recorder
    // writes a frame up to a drain cycle after the state it came with, and a lockstep plant
    // runs at most RECORDER_SLACK ticks ahead of the recording.
    read_log(files, |r| -> Result<(), ReplayError> {
        match r {
            Recorded::State(j) => {
                newest = newest.max(j.seq);
                d.window.entry(j.seq).or_default().joint_state = Some(j);
            }
            Recorded::Estimate(x) => d.window.entry(x.seq).or_default().pe = Some(x),
            Recorded::Torque(x) => d.window.entry(x.seq).or_default().tc = Some(x),
            Recorded::Frame(f) => d
                .frames
                .entry(f.capture_tick + latency)
                .or_default()
                .push(f),
        }
        if newest >= d.next + WINDOW {
            d.drive_up_to(ports, newest - WINDOW)?;
        }
        Ok(())
    })?;
    d.drive_up_to(ports, newest)?;
    Ok(d.out)
}

/// The ticks read and not yet driven, and what the driven ones gave.
struct Driver {
    window: BTreeMap<u64, Slot>,
    /// Camera frames by the tick the plant published them at.
    frames: BTreeMap<u64, Vec<CameraFrame>>,
    next: u64,
    /// The final state was published.
    done: bool,
    out: Outcome,
}

impl Driver {
    /// Drives every tick up to `upto` not driven yet.
    fn drive_up_to(&mut self, ports: &mut Ports, upto: u64) -> Result<(), ReplayError> {
        while self.next <= upto && !self.done {
            let slot = self.window.remove(&self.next).unwrap_or_default();
            self.done = tick(ports, self.next, slot, &mut self.frames, &mut self.out)?;
            self.next += 1;
        }
        Ok(())
    }
}

/// Publishes tick k's frames and state and compares what answers it; true after the final
/// state.
fn tick(
    ports: &mut Ports,
    k: u64,
    slot: Slot,
    frames: &mut BTreeMap<u64, Vec<CameraFrame>>,
    out: &mut Outcome,
) -> Result<bool, ReplayError> {
    let Some(joint_state) = slot.joint_state else {
        return Err(ReplayError::NoState { tick: k });
    };
    let due: Vec<u64> = frames.range(..=k).map(|(t, _)| *t).collect();
    for t in due {
        for f in frames.remove(&t).unwrap_or_default() {
            ports.cf.publish(&f)?;
        }
    }
    let mut joint_state = joint_state;
    joint_state.publish_ns = clock::now_ns();
    ports.joint_state.publish(&joint_state)?;
    if joint_state.flags & flags::FINAL != 0 {
        return Ok(true);
    }
    let give_up = clock::now_ns() + ANSWER_TIMEOUT_NS;
    let (mut pe, mut tc) = (None, None);
    while tc.is_none() {
        if clock::now_ns() > give_up {
            return Err(ReplayError::NoTorque {
                tick: k,
                within_s: ANSWER_TIMEOUT_NS / 1_000_000_000,
            });
        }
        let _ = ports.tc.wait_until(
            Strategy::Event,
            (clock::now_ns() + 100_000_000).min(give_up),
        )?;
        while let Some(t) = ports.tc.receive()? {
            if t.seq == k {
                tc = Some(t);
            }
        }
    }
    while let Some(x) = ports.pe.receive()? {
        if x.seq == k {
            pe = Some(x);
        }
    }
    match (slot.pe, slot.tc, pe, tc) {
        (Some(a), Some(b), Some(c), Some(d)) => out.comparison.tick(k, (&a, &b), (&c, &d)),
        _ => out.unrecorded += 1,
    }
    Ok(false)
}

/// Why a replay failed.
#[derive(Debug)]
pub enum ReplayError {
    /// Setting it up, starting or stopping the processes, the replay's own ports.
    Setup(SupervisorError),
    /// The folder holds no run log.
    NoRunLog(PathBuf),
    /// The run log could not be read.
    Read(LogReadError),
    /// Observer and controller did not report READY in time.
    NotReady { within_s: u64 },
    /// The log has no joint state for a tick before its final one.
    NoState { tick: u64 },
    /// The controller did not answer a tick in time.
    NoTorque { tick: u64, within_s: u64 },
    /// replay.json or replay.svg could not be written.
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Setup(e) => e.fmt(f),
            Self::NoRunLog(dir) => write!(f, "{}: no run.mcap", dir.display()),
            Self::Read(e) => e.fmt(f),
            Self::NotReady { within_s } => {
                write!(f, "observer and controller not ready within {within_s} s")
            }
            Self::NoState { tick } => write!(f, "tick {tick}: no joint state recorded"),
            Self::NoTorque { tick, within_s } => {
                write!(f, "tick {tick}: no torque within {within_s} s")
            }
            Self::Write { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for ReplayError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Setup(e) => Some(e),
            Self::Read(e) => Some(e),
            Self::Write { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl From<SupervisorError> for ReplayError {
    fn from(e: SupervisorError) -> Self {
        Self::Setup(e)
    }
}

impl From<IpcError> for ReplayError {
    fn from(e: IpcError) -> Self {
        Self::Setup(SupervisorError::Ipc(e))
    }
}

impl From<LogReadError> for ReplayError {
    fn from(e: LogReadError) -> Self {
        Self::Read(e)
    }
}

/// Why a file of the run log could not be read.
#[derive(Debug)]
pub struct LogReadError {
    pub path: PathBuf,
    pub why: Unreadable,
}

/// What is wrong with a file of the run log.
#[derive(Debug)]
pub enum Unreadable {
    Io(std::io::Error),
    Empty,
    /// Not MCAP, or damaged.
    Mcap(mcap::McapError),
    /// A message of a sample's topic that is not one sample.
    Message {
        topic: String,
        bytes: usize,
    },
}

impl std::fmt::Display for LogReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let path = self.path.display();
        match &self.why {
            Unreadable::Io(e) => write!(f, "{path}: {e}"),
            Unreadable::Empty => write!(f, "{path}: empty"),
            Unreadable::Mcap(e) => write!(f, "{path}: {e}"),
            Unreadable::Message { topic, bytes } => {
                write!(f, "{path}: a {topic} message of {bytes} bytes")
            }
        }
    }
}

impl std::error::Error for LogReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.why {
            Unreadable::Io(e) => Some(e),
            Unreadable::Mcap(e) => Some(e),
            _ => None,
        }
    }
}

/// A read-only memory map of one file of the log (the OS pages it in as it is read: a
/// gigabyte file costs no gigabyte of memory).
struct Mapped {
    ptr: *mut libc::c_void,
    len: usize,
}

impl Mapped {
    fn open(path: &Path) -> Result<Self, LogReadError> {
        let failed = |why| LogReadError {
            path: path.to_path_buf(),
            why,
        };
        let f = std::fs::File::open(path).map_err(|e| failed(Unreadable::Io(e)))?;
        let len = f.metadata().map_err(|e| failed(Unreadable::Io(e)))?.len() as usize;
        if len == 0 {
            return Err(failed(Unreadable::Empty));
        }
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh read-only private mapping of an open file, checked for failure.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ,
                libc::MAP_PRIVATE,
                f.as_raw_fd(),
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(failed(Unreadable::Io(std::io::Error::last_os_error())));
        }
        Ok(Self { ptr, len })
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: the mapping is `len` bytes long and lives as long as `self`.
        unsafe { std::slice::from_raw_parts(self.ptr.cast::<u8>(), self.len) }
    }
}

impl Drop for Mapped {
    fn drop(&mut self) {
        // SAFETY: unmapping exactly what `open` mapped.
        unsafe { libc::munmap(self.ptr, self.len) };
    }
}

/// A recorded sample back from its CDR message: the header, then exactly the sample's bytes.
pub fn decode<T: Logged>(data: &[u8]) -> Option<T> {
    if data.len() != 4 + size_of::<T>() || data[..4] != CDR_HEADER {
        return None;
    }
    // SAFETY: the length is the sample's; every bit pattern is a valid sample (integers,
    // floats and byte arrays only, as `runlog::check_layout` proves field by field).
    Some(unsafe { std::ptr::read_unaligned(data[4..].as_ptr().cast::<T>()) })
}

/// One recorded message the replay uses.
pub enum Recorded {
    State(JointState),
    Frame(CameraFrame),
    Estimate(PoseEstimate),
    Torque(TorqueCommand),
}

/// The run log's files, oldest first: `run.mcap`, `run.1.mcap`, ...
pub fn log_files(run_dir: &Path) -> Vec<PathBuf> {
    let mut files = vec![];
    for i in 0.. {
        let p = crate::runlog::RunLog::file_name(&run_dir.join("run.mcap"), i);
        if !p.exists() {
            break;
        }
        files.push(p);
    }
    files
}

/// Calls `on` with every recorded state, frame, estimate and torque of the log's files in
/// the order they were written.
pub fn read_log<E: From<LogReadError>>(
    files: &[PathBuf],
    mut on: impl FnMut(Recorded) -> Result<(), E>,
) -> Result<u64, E> {
    let mut n = 0;
    for f in files {
        let m = Mapped::open(f)?;
        let failed = |why| LogReadError {
            path: f.clone(),
            why,
        };
        // Every chunk's CRC is checked: a damaged recording is refused, not compared.
        let stream = mcap::MessageStream::new_with_options(
            m.bytes(),
            mcap::read::Options::ValidateChunkCrcs.into(),
        )
        .map_err(|e| failed(Unreadable::Mcap(e)))?;
        for msg in stream {
            let msg = msg.map_err(|e| failed(Unreadable::Mcap(e)))?;
            let topic = msg.channel.topic.as_str();
            let bad = || {
                failed(Unreadable::Message {
                    topic: topic.to_string(),
                    bytes: msg.data.len(),
                })
            };
            let r = match topic.strip_prefix('/') {
                Some(JointState::SERVICE) => Recorded::State(decode(&msg.data).ok_or_else(bad)?),
                Some(CameraFrame::SERVICE) => Recorded::Frame(decode(&msg.data).ok_or_else(bad)?),
                Some(PoseEstimate::SERVICE) => {
                    Recorded::Estimate(decode(&msg.data).ok_or_else(bad)?)
                }
                Some(TorqueCommand::SERVICE) => {
                    Recorded::Torque(decode(&msg.data).ok_or_else(bad)?)
                }
                _ => continue,
            };
            n += 1;
            on(r)?;
        }
    }
    Ok(n)
}

/// Where a replayed value first differs from the recorded one.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    pub tick: u64,
    pub field: String,
    pub recorded: f64,
    pub replayed: f64,
}

/// Rows of the difference plot at most; past it every other row goes and the stride doubles.
const PLOT_ROWS: usize = 4096;

/// Compares two samples field by field (`name[i]` for array entries), to the bit; records
/// the first difference overall and per topic, the largest absolute one per field, and a
/// decimated series of each tick's largest differences for the plot.
pub struct Comparison {
    pub first: Option<Divergence>,
    pub first_by_topic: BTreeMap<String, Divergence>,
    pub largest: BTreeMap<String, f64>,
    pub ticks: u64,
    /// (tick, largest |Δτ|, largest |Δp|), every `stride`-th tick.
    pub plot: Vec<(u64, f64, f64)>,
    stride: u64,
    /// This tick's largest differences, by topic.
    now: (f64, f64),
}

impl Comparison {
    pub fn new() -> Self {
        Self {
            first: None,
            first_by_topic: BTreeMap::new(),
            largest: BTreeMap::new(),
            ticks: 0,
            plot: vec![],
            stride: 1,
            now: (0.0, 0.0),
        }
    }

    pub fn values(&mut self, tick: u64, field: &str, recorded: &[f64], replayed: &[f64]) {
        for (i, (a, b)) in recorded.iter().zip(replayed).enumerate() {
            if a.to_bits() == b.to_bits() {
                continue;
            }
            let d = (a - b).abs();
            let e = self.largest.entry(field.to_string()).or_insert(0.0);
            if d > *e || d.is_nan() {
                *e = d;
            }
            if field.starts_with("torque") {
                self.now.0 = self.now.0.max(d);
            } else if field == "pose_estimate.p" {
                self.now.1 = self.now.1.max(d);
            }
            let here = Divergence {
                tick,
                field: format!("{field}[{i}]"),
                recorded: *a,
                replayed: *b,
            };
            let topic = field.split('.').next().unwrap_or(field).to_string();
            self.first_by_topic
                .entry(topic)
                .or_insert_with(|| here.clone());
            if self.first.as_ref().is_none_or(|f| tick < f.tick) {
                self.first = Some(here);
            }
        }
    }

    /// Ends tick `k`: its largest differences go to the plot's series.
    fn end_tick(&mut self, k: u64) {
        if k.is_multiple_of(self.stride) {
            if self.plot.len() == PLOT_ROWS {
                let kept: Vec<_> = self.plot.iter().copied().step_by(2).collect();
                self.plot = kept;
                self.stride *= 2;
            }
            if k.is_multiple_of(self.stride) {
                self.plot.push((k, self.now.0, self.now.1));
            }
        }
        self.now = (0.0, 0.0);
    }

    /// An estimate and a torque of the same tick against their recorded ones.
    pub fn tick(
        &mut self,
        k: u64,
        rec: (&PoseEstimate, &TorqueCommand),
        rep: (&PoseEstimate, &TorqueCommand),
    ) {
        self.ticks += 1;
        self.values(k, "pose_estimate.p", &rec.0.p, &rep.0.p);
        self.values(k, "pose_estimate.r", &rec.0.r, &rep.0.r);
        self.values(k, "pose_estimate.u_e", &rec.0.u_e, &rep.0.u_e);
        self.values(k, "torque_command.tau", &rec.1.tau, &rep.1.tau);
        self.end_tick(k);
    }

    /// The comparison as JSON (report.json of the replay).
    pub fn to_json(&self) -> serde_json::Value {
        let d = |x: &Divergence| serde_json::json!({"tick": x.tick, "field": x.field, "recorded": x.recorded, "replayed": x.replayed});
        serde_json::json!({
            "ticks_compared": self.ticks,
            "identical": self.first.is_none(),
            "first_divergence": self.first.as_ref().map(d),
            "first_divergence_by_topic": self.first_by_topic.iter().map(|(t, x)| (t.clone(), d(x))).collect::<serde_json::Map<_, _>>(),
            "largest_difference": self.largest,
        })
    }

    /// The largest differences per tick, as an SVG plot.
    pub fn svg(&self) -> String {
        let x: Vec<f64> = self.plot.iter().map(|r| r.0 as f64).collect();
        let tau: Vec<f64> = self.plot.iter().map(|r| r.1).collect();
        let p: Vec<f64> = self.plot.iter().map(|r| r.2).collect();
        crate::svg::Plot {
            title: "replayed minus recorded",
            x_label: "tick",
            y_label: "largest |difference|",
            log_y: false,
            invert_y: false,
            x_range: None,
            y_range: None,
            hlines: vec![],
        }
        .render(&[
            crate::svg::Series::line("torque (N m)", &x, &tau),
            crate::svg::Series::line("estimate p (m)", &x, &p),
        ])
    }
}

impl Default for Comparison {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_divergence_is_the_earliest_tick() {
        let mut c = Comparison::new();
        c.values(5, "x", &[1.0, 2.0], &[1.0, 2.5]);
        c.values(3, "y", &[0.0], &[-0.0]);
        c.values(7, "x", &[1.0, 2.0], &[1.0, 4.0]);
        let f = c.first.unwrap();
        assert_eq!((f.tick, f.field.as_str()), (3, "y[0]"));
        assert_eq!(c.largest["x"], 2.0);
    }

    #[test]
    fn a_sample_comes_back_from_its_message() {
        let joint_state = JointState {
            seq: 7,
            q: [0.5; 7],
            ..Default::default()
        };
        let mut m = CDR_HEADER.to_vec();
        // SAFETY: a sample's bytes (no padding, see runlog::check_layout).
        m.extend_from_slice(unsafe {
            std::slice::from_raw_parts(
                (&joint_state as *const JointState).cast::<u8>(),
                size_of::<JointState>(),
            )
        });
        assert_eq!(decode::<JointState>(&m), Some(joint_state));
        assert_eq!(decode::<JointState>(&m[1..]), None);
    }
}
