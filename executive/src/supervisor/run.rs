//! `executive run`: set up the run's identity, recorder and processes, supervise them until
//! the end, and hand what was recorded to the report.

use super::children::{Children, Slot};
use super::disk::{DiskUse, REPORT_BYTES, mb};
use super::error::SupervisorError;
use super::launch::Launch;
use super::live::LiveServer;
use super::locks::{RunLocks, take_clean};
use super::metrics::MetricsServer;
use super::policy::Role;
use super::recorder::Recorder;
use super::summary::finish;
use super::supervise::supervise;
use crate::report::{self};
use crate::runlog::{Channel, Logged, RunLog};
use crate::viewer::ViewerChannels;
use clap::Args;
use runtime::clock::{self, Strategy};
use runtime::contract::{
    CameraFrame, Command, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, flags, services,
};
use runtime::driver::Mode;
use runtime::ipc::{IpcError, Publisher, RunId, Subscriber};
use runtime::placement::sibling;
use runtime::scenario::{OnFailure, Scenario};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct RunOpts {
    pub scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output folder (default: runs/<scenario>-<mode>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// How the processes wait for inputs: event, spin or hybrid.
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    pub strategy: Strategy,
    /// SCHED_FIFO priority of the plant (observer and controller get one and two less);
    /// 0 keeps SCHED_OTHER. Realtime mode only.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    pub priority: u8,
    /// CPUs for plant,observer,controller, e.g. `1,0,0`; `auto` (the default): in realtime
    /// the plant alone on the last CPU, the others on CPU 0; in lockstep all three on the
    /// last CPU and the executive off it; `none`: no pinning.
    #[arg(long, default_value = "auto")]
    pub cpus: String,
    /// The run's iceoryx2 identity (default: a fresh one).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Do not print the progress line.
    #[arg(long)]
    pub quiet: bool,
    /// Inject a fault, KIND@SECONDS[:ARG]: kill@2:controller, stall@2:observer:0.5,
    /// drop-frames@1:0.3, nan-frame@1, outliers@1:0.2, late-torque@2:30, nan-torque@3, move-target@3:0.05:30.
    /// Repeatable; added to the scenario's [[faults]].
    #[arg(long = "fault", value_parser = runtime::scenario::FaultSpec::parse)]
    pub faults: Vec<runtime::scenario::FaultSpec>,
    /// Override the scenario's supervision.on_failure: `stop` (orderly stop of the rest,
    /// the robot in its safe stop) or `restart` (start a dead observer or controller again,
    /// at most supervision.max_restarts times).
    #[arg(long, value_parser = parse_on_failure)]
    pub on_failure: Option<OnFailure>,
    /// Serve the run's figures in Prometheus' text format at http://ADDR/metrics while it
    /// runs (ADDR is HOST:PORT; port 0 takes a free one, printed at the start)
    #[arg(long, value_name = "ADDR")]
    pub metrics: Option<String>,
    /// Serve the run log's standard channels live over the Foxglove WebSocket protocol:
    /// `--live` at ws://127.0.0.1:8765, `--live=HOST:PORT` elsewhere (port 0 takes a free
    /// one); per-tick channels at 50 Hz, the camera's at its rate
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "127.0.0.1:8765"
    )]
    pub live: Option<String>,
    /// Run this process on another host, reached through a Zenoh link: `observer` (the
    /// plant and the controller always share this host: the torque loop never crosses). The
    /// other host runs `executive agent --role observer` with the same scenario.
    #[arg(long, value_parser = runtime::placement::parse_remote)]
    pub remote: Option<Role>,
    /// With --remote: a Zenoh endpoint this host's link listens on, e.g. tcp/0.0.0.0:7447
    /// (repeatable)
    #[arg(long)]
    pub link_listen: Vec<String>,
    /// With --remote: the other host's link, e.g. tcp/10.0.0.2:7447 (repeatable)
    #[arg(long)]
    pub link_connect: Vec<String>,
    /// A Zenoh endpoint where monitoring hosts (`executive watch` there) connect for
    /// read-only copies of every topic, e.g. tcp/0.0.0.0:7448 (repeatable): nothing they
    /// publish comes in
    #[arg(long)]
    pub monitor_listen: Vec<String>,
}

impl RunOpts {
    pub fn endpoints(&self) -> runtime::placement::Endpoints {
        runtime::placement::Endpoints {
            listen: self.link_listen.clone(),
            connect: self.link_connect.clone(),
        }
    }
}

pub fn parse_on_failure(s: &str) -> Result<OnFailure, String> {
    match s {
        "stop" => Ok(OnFailure::Stop),
        "restart" => Ok(OnFailure::Restart),
        _ => Err(format!("`{s}`: must be stop or restart")),
    }
}

pub fn run(o: &RunOpts) -> Result<bool, RunError> {
    o.endpoints().check(o.remote)?;
    let mut s =
        Scenario::load(&o.scenario).map_err(|e| format!("{}: {e}", o.scenario.display()))?;
    if o.duration.is_some() || !o.faults.is_empty() || o.on_failure.is_some() {
        let mut spec = s.spec.clone();
        if let Some(d) = o.duration {
            spec.duration_s = d;
        }
        spec.faults.extend(o.faults.iter().cloned());
        if let Some(p) = o.on_failure {
            spec.supervision.on_failure = p;
        }
        let mut what = vec![];
        if o.duration.is_some() {
            what.push("--duration");
        }
        if !o.faults.is_empty() {
            what.push("--fault");
        }
        if o.on_failure.is_some() {
            what.push("--on-failure");
        }
        s = Scenario::validate(spec).map_err(|e| {
            format!(
                "{} with {} applied: {e}",
                o.scenario.display(),
                what.join(" and ")
            )
        })?;
    }
    let run = match &o.run_id {
        Some(id) => RunId::new(id).map_err(|e| format!("--run-id: {e}"))?,
        None => RunId::fresh(),
    };
    // One run per identity: a second one on the same topics would corrupt both.
    let mut locks = take_clean(&run, "executive", |why| {
        format!(
            "--run-id {}: that run is live: {why}; give another id, or none",
            run.as_str()
        )
    })?;
    let result = run_locked(o, s, &run, &mut locks);
    locks.release();
    result
}

/// Where `--cpus auto` puts plant, observer and controller, from the CPUs this process may
/// run on (empty: fewer than two, no pinning). Realtime: the plant alone on the last, the
/// others on the first. Lockstep: all three on the last (its processes take turns: on one
/// CPU each hop is a context switch, where a wake-up on another CPU costs several times that
/// on a virtual machine, see `bench lockstep`); the executive records on the others.
pub fn auto_cpus(mode: Mode) -> Vec<usize> {
    let allowed = runtime::clock::allowed_cpus();
    match (allowed.first(), allowed.last()) {
        (Some(&first), Some(&last)) if first != last => match mode {
            Mode::Lockstep => vec![last; 3],
            Mode::Realtime => vec![last, first, first],
        },
        _ => vec![],
    }
}

/// The CPUs of plant, observer and controller from `--cpus`.
fn cpus(o: &RunOpts) -> Result<Vec<usize>, String> {
    let cpus: Vec<usize> = match o.cpus.as_str() {
        "none" | "" => vec![],
        "auto" => auto_cpus(o.mode),
        list => list
            .split(',')
            .map(|c| {
                let n = c
                    .trim()
                    .parse::<usize>()
                    .map_err(|_| format!("--cpus: `{c}` is not a CPU number"))?;
                if runtime::clock::cpu_exists(n) {
                    Ok(n)
                } else {
                    Err(format!("--cpus: CPU {n} does not exist here"))
                }
            })
            .collect::<Result<_, _>>()?,
    };
    if !cpus.is_empty() && cpus.len() != 3 {
        return Err(format!(
            "--cpus: give three CPUs (plant,observer,controller), got {}",
            cpus.len()
        ));
    }
    Ok(cpus)
}

/// The output folder, made and checked: it can hold the run, it has the run's scenario, and
/// no summary of an earlier run.
fn prepare_out(o: &RunOpts, s: &Scenario) -> Result<PathBuf, String> {
    let out = o
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", s.spec.name, o.mode)));
    runtime::owned::output_dir(&out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let out = out
        .canonicalize()
        .map_err(|e| format!("--out {}: {e}", out.display()))?;
    // Refuse a run its output cannot hold, rather than stop it when the disk is full.
    let du = DiskUse::of(s);
    let free = runtime::owned::free_bytes(&out).map_err(|e| format!("--out: {e}"))?;
    if free < du.needed() {
        return Err(format!(
            "--out {}: its file system has {} free; this run writes about {} (run log {}, trajectory.csv {}, report {}): shorten the run, keep fewer log files (output.log_keep_files) or fewer trajectory rows (output.trajectory_max_rows)",
            out.display(),
            mb(free),
            mb(du.needed()),
            mb(du.log_kept),
            mb(du.csv),
            mb(REPORT_BYTES)
        ));
    }
    // The processes load the run's own copy: the file with the command line's overrides.
    let scenario_path = out.join("scenario.toml");
    runtime::owned::write_own_file(&scenario_path, s.to_toml().as_bytes())
        .map_err(|e| e.to_string())?;
    // A summary left by an earlier run in this folder must not pass for this run's.
    for name in Role::ALL.map(Role::name) {
        let _ = std::fs::remove_file(out.join(format!("{name}.json")));
    }
    Ok(out)
}

/// The run log with its channels, and trajectory.csv (unless it is off).
fn open_outputs(
    o: &RunOpts,
    s: &Scenario,
    run: &RunId,
    out: &std::path::Path,
) -> Result<(RunLog, Chans, ViewerChannels, Option<report::Trajectory>), String> {
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("scenario".to_string(), s.spec.name.clone());
    meta.insert("mode".to_string(), o.mode.to_string());
    meta.insert("strategy".to_string(), o.strategy.to_string());
    meta.insert("run_id".to_string(), run.as_str().to_string());
    meta.insert("ticks".to_string(), s.ticks.to_string());
    meta.insert("period_s".to_string(), s.period_s.to_string());
    let split = crate::runlog::Split {
        file_bytes: u64::from(s.spec.output.log_file_mb) << 20,
        keep_files: s.spec.output.log_keep_files,
    };
    let mut attachments = vec![(
        "scenario.toml".to_string(),
        "application/toml".to_string(),
        s.to_toml(),
    )];
    if let Some(a) = &s.arm {
        attachments.push((
            "robot.urdf".to_string(),
            "application/xml".to_string(),
            a.truth.urdf(&s.spec.name, &a.joint_names),
        ));
    }
    let mut log = RunLog::create(&out.join("run.mcap"), &meta, attachments, split)?;
    let csv_path = out.join("trajectory.csv");
    let _ = std::fs::remove_file(&csv_path);
    let csv = (report::trajectory_rows(s) > 0)
        .then(|| report::Trajectory::create(&csv_path, s))
        .transpose()
        .map_err(|e| format!("{}: {}", csv_path.display(), crate::runlog::describe_io(&e)))?;
    let chans = Chans {
        js: log.channel::<JointState>()?,
        cf: log.channel::<CameraFrame>()?,
        pe: log.channel::<PoseEstimate>()?,
        tc: log.channel::<TorqueCommand>()?,
        tel: log.channel::<ControllerTelemetry>()?,
        gt: log.channel::<GroundTruth>()?,
        control: log.channel::<RunControl>()?,
        status: log.channel::<NodeStatus>()?,
    };
    let viewer = ViewerChannels::create(&mut log, s)?;
    Ok((log, chans, viewer, csv))
}

/// The executive's own ports: a recorder subscriber per topic and the control publisher.
pub struct OwnPorts {
    pub js: Subscriber<JointState>,
    pub cf: Subscriber<CameraFrame>,
    pub pe: Subscriber<PoseEstimate>,
    pub tc: Subscriber<TorqueCommand>,
    pub tel: Subscriber<ControllerTelemetry>,
    pub gt: Subscriber<GroundTruth>,
    pub status: Subscriber<NodeStatus>,
    pub control: Publisher<RunControl>,
    /// The newest tick recorded, for a lockstep plant not to run ahead of the recording.
    pub recorded: Publisher<runtime::contract::Recorded>,
}

impl OwnPorts {
    fn create(
        node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    ) -> Result<Self, IpcError> {
        let buf = runtime::ipc::RECORDER_BUFFER;
        Ok(Self {
            js: Subscriber::create(node, services::JOINT_STATE, buf)?,
            cf: Subscriber::create(node, services::CAMERA_FRAME, buf)?,
            pe: Subscriber::create(node, services::POSE_ESTIMATE, buf)?,
            tc: Subscriber::create(node, services::TORQUE_COMMAND, buf)?,
            tel: Subscriber::create(node, services::CONTROLLER_TELEMETRY, buf)?,
            gt: Subscriber::create(node, services::GROUND_TRUTH, buf)?,
            status: Subscriber::create(node, services::NODE_STATUS, 64)?,
            control: Publisher::create(node, services::RUN_CONTROL)?,
            recorded: Publisher::create(node, services::RECORDED)?,
        })
    }

    fn ports<'a>(
        &'a mut self,
        log: &'a mut RunLog,
        ch: Chans,
        viewer: ViewerChannels,
        metrics: Option<&'a MetricsServer>,
    ) -> Ports<'a> {
        Ports {
            own: self,
            log,
            ch,
            viewer,
            metrics,
        }
    }
}

/// Starts the three processes; on a failure, the ones started get SIGTERM.
fn spawn_all(launch: &Launch, children: &mut Children) -> Result<(), String> {
    for (i, name) in Role::ALL.map(Role::name).into_iter().enumerate() {
        match launch.spawn(i, false) {
            Ok(child) => children.procs.push(Slot {
                name,
                child,
                code: None,
                reported: false,
                history: vec![],
            }),
            Err(e) => {
                children.signal_all(libc::SIGTERM);
                return Err(format!("starting {name}: {e}"));
            }
        }
    }
    Ok(())
}

/// Where the robot ended, for the message of a run stopped by a write error.
fn robot_at_end(last: Option<JointState>, ticks: u64) -> String {
    match last {
        Some(j) if j.flags & flags::SAFE_STOP != 0 => {
            format!(
                "the robot ended in its safe stop at tick {} of {ticks}",
                j.seq
            )
        }
        Some(j) => format!(
            "the robot's last state was tick {} of {ticks}, not in its safe stop",
            j.seq
        ),
        None => "no state of the robot was recorded".into(),
    }
}

pub fn run_locked(
    o: &RunOpts,
    s: Scenario,
    run: &RunId,
    locks: &mut RunLocks,
) -> Result<bool, RunError> {
    runtime::ipc::check_shm_space().map_err(|e| format!("executive: {e}"))?;
    let cpus = cpus(o)?;
    // Lockstep: the executive records off the CPU the three share. (In realtime it is left
    // unpinned: kept off the plant's CPU it shares CPU 0 with the observer and controller,
    // which measured no better, see the README.)
    if o.mode == Mode::Lockstep
        && let Some(&c) = cpus.first()
        && cpus.iter().all(|&x| x == c)
        && let Err(e) = runtime::clock::keep_off(c)
    {
        eprintln!("executive: warning: {e}; the executive may share the plant's CPU");
    }
    // Before anything is made (a bad or taken address leaves nothing behind), and after
    // keep_off: their threads stay off the lockstep CPU too.
    let metrics = o.metrics.as_deref().map(MetricsServer::bind).transpose()?;
    if let Some(m) = &metrics {
        eprintln!("executive: metrics on http://{}/metrics", m.addr());
    }
    let live = o.live.as_deref().map(LiveServer::bind).transpose()?;
    if let Some(l) = &live {
        eprintln!(
            "executive: live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket)",
            l.addr()
        );
    }
    let out = prepare_out(o, &s)?;
    // Every binary is there, and the run log can be written, before anything is created.
    let binaries: Vec<PathBuf> = Role::ALL
        .iter()
        .map(|r| sibling(r.name()))
        .collect::<Result<_, _>>()?;
    let remote = match o.remote {
        Some(r) => {
            let (bin, args) =
                runtime::placement::link_command(&s, run.as_str(), true, &o.endpoints(), &out)?;
            Some((r.index(), bin, args))
        }
        None => None,
    };
    // Listening before the processes start: a monitoring host sees the run from its start.
    // Before the run log is opened: a read-only link that cannot listen refuses the run
    // with nothing written.
    let read_only = if o.monitor_listen.is_empty() {
        None
    } else {
        locks.admit_nodes();
        match super::watch::ReadOnlyLink::start(run, &o.monitor_listen, &out.join("monitor_link")) {
            Ok(l) => Some(l),
            Err(e) => {
                run.remove_files();
                return Err(e.into());
            }
        }
    };
    let (mut log, chans, mut viewer, csv) = open_outputs(o, &s, run, &out)?;
    if let Some(l) = live {
        viewer.attach_live(l, &s)?;
    }
    // Recorder and control ports exist before any child starts.
    let node = runtime::ipc::node(run, "executive")
        .map_err(|e| format!("executive: run {}: {e}", run.as_str()))?;
    let mut own = OwnPorts::create(&node)?;
    locks.admit_nodes();
    let launch = Launch {
        binaries,
        scenario: out.join("scenario.toml"),
        run_id: run.as_str().to_string(),
        out: out.clone(),
        mode: o.mode,
        strategy: o.strategy,
        priority: o.priority,
        cpus,
        remote,
    };
    let mut children = Children { procs: vec![] };
    let result = spawn_all(&launch, &mut children)
        .map_err(SupervisorError::Setup)
        .and_then(|()| {
            supervise(
                o,
                &s,
                &node,
                &launch,
                &mut children,
                own.ports(&mut log, chans, viewer, metrics.as_ref()),
                csv,
            )
        });
    children.reap(Duration::from_secs(5));
    let monitor = read_only.map(super::watch::ReadOnlyLink::finish);
    let control_sent = own.control.sent;
    let _ = node.try_cleanup_dead_nodes();
    drop(own);
    drop(node);
    run.remove_files();
    let leftovers = run.leftover_files();
    // The log is closed (summary and footer) whatever happened to the run.
    let end = log.finish();
    let mut rec = result?;
    if let Some(m) = &monitor
        && m["ended_during_run"] == true
    {
        rec.note(m["note"].as_str().unwrap_or_default().to_string());
    }
    rec.monitor = monitor;
    let csv_error = rec.r.finish(&s);
    if rec.write_error.is_none() {
        rec.write_error = end.error.clone().or_else(|| {
            csv_error.map(|e| format!("trajectory.csv: {}", crate::runlog::describe_io(&e)))
        });
    }
    let write_error = rec.write_error.clone();
    let last = rec.r.last_js;
    let reported = finish(o, &s, &out, rec, &children, &leftovers, &end, control_sent);
    if let Some(e) = write_error {
        let report = match &reported {
            Ok(_) => "report written".to_string(),
            Err(r) => format!("no report ({r})"),
        };
        return Err(RunError::Write(format!(
            "{e}; {}; {report}",
            robot_at_end(last, s.ticks)
        )));
    }
    // What fails here is writing the report: an output error like the log's.
    reported.map_err(RunError::Write)
}

/// How `executive run` failed.
#[derive(Debug)]
pub enum RunError {
    /// The run could not be set up, or broke (exit 2).
    Failed(SupervisorError),
    /// An output file could not be written; the run was stopped for it (exit 74, EX_IOERR).
    Write(String),
}

impl From<String> for RunError {
    fn from(e: String) -> Self {
        Self::Failed(SupervisorError::Setup(e))
    }
}

impl From<SupervisorError> for RunError {
    fn from(e: SupervisorError) -> Self {
        Self::Failed(e)
    }
}

impl From<IpcError> for RunError {
    fn from(e: IpcError) -> Self {
        Self::Failed(SupervisorError::Ipc(e))
    }
}

/// The run log's channels.
#[derive(Clone, Copy)]
pub struct Chans {
    pub js: Channel,
    pub cf: Channel,
    pub pe: Channel,
    pub tc: Channel,
    pub tel: Channel,
    pub gt: Channel,
    pub control: Channel,
    pub status: Channel,
}

/// What the supervision loop works with: the executive's ports, the run log, its channels
/// (the recorded topics' and those derived for viewers), the metrics endpoint.
pub struct Ports<'a> {
    pub own: &'a mut OwnPorts,
    pub log: &'a mut RunLog,
    pub ch: Chans,
    pub viewer: ViewerChannels,
    pub metrics: Option<&'a MetricsServer>,
}

impl Ports<'_> {
    /// Publishes a run-control command and logs it.
    pub fn send(&mut self, command: Command, start_ns: u64) -> Result<(), IpcError> {
        let c = RunControl {
            seq: self.own.control.sent + 1,
            publish_ns: clock::now_ns(),
            command: command.code(),
            _reserved: 0,
            start_ns,
        };
        self.own.control.publish(&c)?;
        self.log.write(self.ch.control, &c, c.publish_ns);
        Ok(())
    }

    /// The status samples waiting, logged.
    pub fn statuses(&mut self) -> Result<Vec<NodeStatus>, IpcError> {
        let mut v = vec![];
        while let Some(st) = self.own.status.receive()? {
            self.log.write(self.ch.status, &st, clock::now_ns());
            v.push(st);
        }
        Ok(v)
    }
}

/// What the supervision loop keeps: the recorder (bounded) and how the run ended.
pub struct Recording {
    pub r: Recorder,
    pub stopped_by_user: bool,
    /// The first output write that failed (the run was stopped for it).
    pub write_error: Option<String>,
    /// Wall-clock time from tick 0 to the final state (or the last state recorded).
    pub wall_s: f64,
    /// The read-only link to monitoring hosts (`--monitor-listen`), as the report shows it.
    pub monitor: Option<serde_json::Value>,
    /// The process on another host: how often its agent started it again (seen by the new
    /// pid in its status).
    pub remote_restarts: u64,
}

impl Recording {
    pub fn tick(&self) -> u64 {
        self.r.tick()
    }

    pub fn note(&mut self, text: String) {
        self.r.note(text);
    }

    pub fn injected(&mut self, tick: u64, text: String) {
        self.r.injected(tick, text);
    }
}

pub fn drain<T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Logged>(
    sub: &Subscriber<T>,
    log: &mut RunLog,
    ch: Channel,
    mut on: impl FnMut(&T, &mut RunLog, u64),
) -> Result<(), IpcError> {
    while let Some(x) = sub.receive()? {
        let recv = clock::now_ns();
        log.write(ch, &x, recv);
        on(&x, log, recv);
    }
    Ok(())
}

/// Everything waiting on the recorded topics, ground truth first (the plant publishes it
/// before the state of the same tick); then the ticks every topic has reached become rows.
pub fn drain_all(p: &mut Ports<'_>, rec: &mut Recording, s: &Scenario) -> Result<(), IpcError> {
    let c = p.ch;
    let r = &mut rec.r;
    let v = &mut p.viewer;
    drain(&p.own.gt, p.log, c.gt, |x, log, recv| {
        r.ground_truth(s, x);
        v.ground_truth(log, x, recv, r.last_pe.as_ref());
    })?;
    drain(&p.own.cf, p.log, c.cf, |x, log, recv| {
        r.camera_frame(x);
        v.camera_frame(log, x, recv, r.last_pe.as_ref());
    })?;
    drain(&p.own.js, p.log, c.js, |x, log, recv| {
        r.joint_state(s, x);
        v.joint_state(log, x, recv, r.last_pe.as_ref());
    })?;
    drain(&p.own.pe, p.log, c.pe, |x, _, _| r.pose_estimate(s, x))?;
    drain(&p.own.tel, p.log, c.tel, |x, _, _| r.telemetry(s, x))?;
    drain(&p.own.tc, p.log, c.tc, |x, _, _| r.torque(s, x))?;
    r.settle(s);
    Ok(())
}
