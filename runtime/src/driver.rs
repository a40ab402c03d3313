//! What the plant, observer and controller binaries share: their command line, the run's
//! control and status topics, signal handling, and writing their histograms when they stop.

use crate::clock::{self, RtReport, RtRequest, Strategy};
use crate::contract::{self, Command, JointState, NodeState, NodeStatus, Role, RunControl};
use crate::ipc::{self, IpcError, Publisher, RunId, Subscriber, Wait};
use crate::monitor::Path;
use crate::scenario::Scenario;
use crate::summary::{Figures, NodeSummary, PathSummary, RealtimeFigures, RoleFigures};
use clap::{Args, CommandFactory, FromArgMatches, Parser, ValueEnum};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// How long lockstep waits by default for a tick's input (a torque, an estimate) before it
/// decides the process that sends it is gone (`--lockstep-wait-s`; README, lockstep).
pub const DEFAULT_LOCKSTEP_WAIT_S: f64 = 10.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Absolute 1 kHz deadlines; the plant never waits for the controller.
    Realtime,
    /// Tick-driven and deterministic: every process waits for its tick's inputs.
    Lockstep,
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        })
    }
}

/// The range `--lockstep-wait-s` takes (s).
pub const LOCKSTEP_WAIT_MIN_S: f64 = 0.001;
pub const LOCKSTEP_WAIT_MAX_S: f64 = 86_400.0;

fn lockstep_wait(text: &str) -> Result<f64, BadWait> {
    let s: f64 = text
        .parse()
        .map_err(|_| BadWait::NotANumber(text.chars().take(80).collect()))?;
    if (LOCKSTEP_WAIT_MIN_S..=LOCKSTEP_WAIT_MAX_S).contains(&s) {
        Ok(s)
    } else {
        Err(BadWait::OutOfRange(s))
    }
}

/// A `--lockstep-wait-s` that is not a number of seconds from 0.001 to 86400.
#[derive(Clone, Debug, PartialEq)]
pub enum BadWait {
    NotANumber(String),
    OutOfRange(f64),
}

impl std::fmt::Display for BadWait {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BadWait::NotANumber(t) => write!(f, "`{t}` is not a number of seconds"),
            BadWait::OutOfRange(s) => write!(f, "{s} s is outside 0.001 to 86400"),
        }
    }
}

impl std::error::Error for BadWait {}

/// Why a process could not take its command line's scenario or run id.
#[derive(Debug)]
pub enum ArgsError {
    /// `--scenario` could not be loaded.
    Scenario {
        path: PathBuf,
        source: crate::scenario::ScenarioError,
    },
    /// `--duration` is refused for this scenario.
    Duration {
        seconds: f64,
        source: crate::scenario::ScenarioError,
    },
    RunId(crate::ipc::BadRunId),
}

impl std::fmt::Display for ArgsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ArgsError::Scenario { path, source } => {
                write!(f, "--scenario {}: {source}", path.display())
            }
            ArgsError::Duration { seconds, source } => write!(f, "--duration {seconds}: {source}"),
            ArgsError::RunId(e) => write!(f, "--run-id: {e}"),
        }
    }
}

impl std::error::Error for ArgsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ArgsError::Scenario { source, .. } | ArgsError::Duration { source, .. } => Some(source),
            ArgsError::RunId(e) => Some(e),
        }
    }
}

/// The command line every process takes (the executive passes the same to all three).
#[derive(Args, Clone, Debug)]
pub struct NodeArgs {
    /// The scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    /// The run's identity: its own iceoryx2 prefix and root path. Every process of a run must
    /// be given the same one.
    #[arg(long)]
    pub run_id: String,
    /// Where to write this process's histograms and summary.
    #[arg(long, default_value = ".")]
    pub run_dir: PathBuf,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// How to wait for inputs: event (block on the listener), spin, or hybrid.
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    pub strategy: Strategy,
    /// SCHED_FIFO priority (realtime mode); omit for SCHED_OTHER.
    #[arg(long)]
    pub priority: Option<u8>,
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Plant only: start on its own, without an executive's START, 200 ms after a torque
    /// publisher appears (for `scripts/launch.sh`, hand-started sets and HIL clients).
    #[arg(long)]
    pub autostart: bool,
    /// Do not call mlockall.
    #[arg(long)]
    pub no_mlock: bool,
    /// Lockstep: how long to wait for a tick's input (the plant: a torque; the controller:
    /// an estimate) before the process that sends it is taken for gone (s, 0.001 to 86400).
    /// A HIL client that may pause longer (a debugger, a slow first step) needs more.
    #[arg(long, default_value_t = DEFAULT_LOCKSTEP_WAIT_S, value_parser = lockstep_wait)]
    pub lockstep_wait_s: f64,
    /// Join a run that is already under way (the executive restarts a dead observer or
    /// controller with it): start from the newest joint state instead of tick 0.
    #[arg(long)]
    pub rejoin: bool,
}

impl NodeArgs {
    /// The scenario, with the duration override applied.
    pub fn load_scenario(&self) -> Result<Scenario, ArgsError> {
        let s = Scenario::load(&self.scenario).map_err(|source| ArgsError::Scenario {
            path: self.scenario.clone(),
            source,
        })?;
        match self.duration {
            None => Ok(s),
            Some(seconds) => s
                .with_duration(seconds)
                .map_err(|source| ArgsError::Duration { seconds, source }),
        }
    }

    /// `--lockstep-wait-s` in ns.
    pub fn lockstep_wait_ns(&self) -> u64 {
        (self.lockstep_wait_s * 1e9).round() as u64
    }

    pub fn run(&self) -> Result<RunId, ArgsError> {
        RunId::new(&self.run_id).map_err(ArgsError::RunId)
    }

    /// The process's set-up for its mode ([`set_up`]), each warning printed.
    pub fn setup_realtime(&self, who: &str) -> RtReport {
        let rep = set_up(
            self.mode,
            &RtRequest {
                priority: self.priority,
                cpu: self.cpu,
                lock_memory: !self.no_mlock,
            },
        );
        for w in &rep.warnings {
            eprintln!("{who}: warning: {w}");
        }
        rep
    }
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// What a SIGBUS prints before the process ends, made once before the handler is installed.
static SIGBUS_SAYS: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();

extern "C" fn on_sigbus(_: libc::c_int) {
    // SAFETY: write(2) and _exit(2) are async-signal-safe; the message was made before the
    // handler was installed and is only read here.
    unsafe {
        if let Some(m) = SIGBUS_SAYS.get() {
            libc::write(2, m.as_ptr().cast(), m.len());
        }
        libc::_exit(i32::from(crate::exit::ERROR));
    }
}

/// SIGINT and SIGTERM request an orderly stop (checked with [`stop_requested`]). SIGBUS, a
/// page of a shared-memory segment that /dev/shm could not back (filled by someone while the
/// segment was being made), ends the process with a message and exit 2 instead of a death
/// without a word.
pub fn install_signal_handlers() {
    let name = std::env::args()
        .next()
        .and_then(|a| {
            std::path::Path::new(&a)
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "vfx".into());
    let _ = SIGBUS_SAYS.set(
        format!(
            "{name}: SIGBUS: a page of a shared-memory segment could not be backed: {} is full (someone filled it after the free-space check); stopping\n",
            crate::ipc::SHM_DIR
        )
        .into_bytes(),
    );
    for (sig, handler) in [
        (libc::SIGINT, on_signal as *const () as usize),
        (libc::SIGTERM, on_signal as *const () as usize),
        (libc::SIGBUS, on_sigbus as *const () as usize),
    ] {
        // SAFETY: the handlers only store to an atomic, or write and _exit: async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = handler;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// The run-control side of a process: START/STOP from the executive, status to it.
/// A process publishes its status at least this often (ns): its heartbeat.
pub const HEARTBEAT_EVERY_NS: u64 = 100_000_000;

pub struct Control {
    role: Role,
    control: Subscriber<RunControl>,
    status: Publisher<NodeStatus>,
    last_status_ns: u64,
    seq: u64,
    pub stop: bool,
    /// When the stop was asked for: the first STOP's `publish_ns` (CLOCK_MONOTONIC; the time
    /// it was seen when the sender left it 0), or the time a signal or the process itself
    /// asked. A lockstep plant compares it with the torques' `publish_ns` (contract: STOP).
    pub stop_ns: u64,
    /// A RESUME arrived (cleared by whoever acts on it).
    pub resume: bool,
}

impl Control {
    pub fn new(
        node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
        role: Role,
    ) -> Result<Self, IpcError> {
        Ok(Self {
            role,
            control: Subscriber::create(node, contract::services::RUN_CONTROL, 4)?,
            status: Publisher::create(node, contract::services::NODE_STATUS)?,
            last_status_ns: 0,
            seq: 0,
            stop: false,
            stop_ns: 0,
            resume: false,
        })
    }

    /// Publishes this process's status now.
    pub fn status(&mut self, status: NodeState, tick: u64, misses: u64) -> Result<(), IpcError> {
        self.seq += 1;
        self.last_status_ns = clock::now_ns();
        self.status.publish(&NodeStatus {
            seq: self.seq,
            publish_ns: self.last_status_ns,
            role: self.role.code(),
            state: status.code(),
            tick,
            misses,
            pid: std::process::id(),
            contract_version: contract::CONTRACT_VERSION,
        })
    }

    /// Publishes the status if the last one is older than [`HEARTBEAT_EVERY_NS`] (a
    /// heartbeat; not on every tick, so the hot path stays lean).
    pub fn heartbeat(&mut self, status: NodeState, tick: u64, misses: u64) -> Result<(), IpcError> {
        if clock::now_ns().saturating_sub(self.last_status_ns) > HEARTBEAT_EVERY_NS {
            self.status(status, tick, misses)?;
        }
        Ok(())
    }

    /// Reads the control topic: Some(start_ns) on START; sets `stop` on STOP or a signal.
    pub fn poll(&mut self) -> Result<Option<u64>, IpcError> {
        let mut start = None;
        while let Some(c) = self.control.receive()? {
            // An unknown command is not acted on.
            match Command::try_from(c.command) {
                Ok(Command::Start) => start = Some(c.start_ns),
                Ok(Command::Stop) => {
                    let at = if c.publish_ns == 0 {
                        clock::now_ns()
                    } else {
                        c.publish_ns
                    };
                    self.stop_at(at);
                }
                Ok(Command::Resume) => self.resume = true,
                Err(_) => {}
            }
        }
        if stop_requested() {
            self.stop_at(clock::now_ns());
        }
        Ok(start)
    }

    /// A stop asked for at `ns`; the first one counts.
    pub fn stop_at(&mut self, ns: u64) {
        if !self.stop {
            self.stop = true;
            self.stop_ns = ns;
        }
    }

    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.control.update_connections()?;
        self.status.update_connections()
    }

    /// Status samples published so far.
    pub fn status_sent(&self) -> u64 {
        self.status.sent
    }

    pub fn ready(&mut self) -> Result<(), IpcError> {
        self.heartbeat(NodeState::Ready, 0, 0)
    }
}

/// Why a process stopped with an error.
#[derive(Debug)]
pub enum ProcessError {
    /// A command-line value was refused (the error names the flag).
    Args(ArgsError),
    /// Creating this process's iceoryx2 node for the run failed.
    Node { run: String, source: IpcError },
    /// A port of the run failed.
    Ipc(IpcError),
    /// The summary or a histogram could not be written to the run folder.
    Summary {
        dir: PathBuf,
        source: std::io::Error,
    },
}

impl std::fmt::Display for ProcessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProcessError::Args(e) => e.fmt(f),
            ProcessError::Node { run, source } => write!(f, "run {run}: {source}"),
            ProcessError::Ipc(e) => e.fmt(f),
            ProcessError::Summary { dir, source } => {
                write!(f, "writing the summary to {}: {source}", dir.display())
            }
        }
    }
}

impl std::error::Error for ProcessError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ProcessError::Args(e) => Some(e),
            ProcessError::Node { source, .. } | ProcessError::Ipc(source) => Some(source),
            ProcessError::Summary { source, .. } => Some(source),
        }
    }
}

impl From<IpcError> for ProcessError {
    fn from(e: IpcError) -> Self {
        ProcessError::Ipc(e)
    }
}

/// What a process is given to open its ports and build itself from the scenario.
pub struct Context<'a> {
    pub args: &'a NodeArgs,
    pub scenario: &'a Scenario,
    pub node: &'a iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
}

/// Whether the loop goes on after a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// The process's part of the run is over: it writes its summary and reports DONE.
    Done,
}

impl Flow {
    /// After answering joint state `joint_state`: done on the plant's final state.
    pub fn after(joint_state: &JointState) -> Flow {
        if joint_state.flags & contract::flags::FINAL != 0 {
            Flow::Done
        } else {
            Flow::Continue
        }
    }
}

/// What a process writes when it stops: its deadline paths' histograms, the samples it
/// published per topic, its own figures, and the tick, misses and exit code of its last
/// status.
pub struct Summary<'a> {
    pub paths: Vec<&'a Path>,
    pub published: Vec<(&'static str, u64)>,
    pub figures: RoleFigures,
    pub tick: u64,
    pub misses: u64,
    pub exit: std::process::ExitCode,
}

/// One process of the loop, as the driver ([`drive`]) runs it: it opens its ports, waits to
/// be started, runs tick by tick and summarises. The driver owns everything the three share:
/// the scenario and run from the command line, the iceoryx2 node, the control and status
/// topics, the real-time set-up, READY while waiting, the summary files and DONE.
pub trait DrivenProcess: Sized {
    const ROLE: Role;

    /// Opens the process's ports and builds its state from the scenario.
    fn open(cx: &Context<'_>) -> Result<Self, ProcessError>;

    /// Refreshes its ports' connections (while waiting to start).
    fn connect(&self) -> Result<(), IpcError>;

    /// One round of waiting to start, after the control topic was read (`start`: a START's
    /// time of tick 0, if one came): `Some(start_ns)` begins the run. A round that returns
    /// `None` waits a little (a sleep, or for its input) so that the driver does not spin.
    fn wait(
        &mut self,
        control: &mut Control,
        start: Option<u64>,
    ) -> Result<Option<u64>, ProcessError>;

    /// The run begins, tick 0 at `start_ns` (the plant starts its clock; a process that runs on
    /// its inputs has nothing to do).
    fn begin(&mut self, _control: &mut Control, _start_ns: u64) -> Result<(), ProcessError> {
        Ok(())
    }

    /// One round of the loop: in the plant one tick; in the observer and controller one
    /// input waited for and answered.
    fn tick(&mut self, control: &mut Control) -> Result<Flow, ProcessError>;

    /// The summary (the driver adds what the real-time set-up achieved and the status
    /// samples sent).
    fn summary(&self) -> Summary<'_>;
}

/// Runs process `N` for the run on the command line, from its ports to its summary.
pub fn drive<N: DrivenProcess>(args: &NodeArgs) -> Result<std::process::ExitCode, ProcessError> {
    let s = args.load_scenario().map_err(ProcessError::Args)?;
    let run = args.run().map_err(ProcessError::Args)?;
    let who = N::ROLE.name();
    let node = ipc::node(&run, who).map_err(|source| ProcessError::Node {
        run: run.as_str().to_string(),
        source,
    })?;
    let mut control = Control::new(&node, N::ROLE)?;
    let cx = Context {
        args,
        scenario: &s,
        node: &node,
    };
    let mut n = N::open(&cx)?;
    let rt = args.setup_realtime(who);
    // Ready: the ports are made; wait to be started.
    let start_ns = loop {
        control.update_connections()?;
        n.connect()?;
        control.ready()?;
        let start = control.poll()?;
        if start.is_none() && control.stop {
            // Stopped before the run began: nothing to summarise.
            return Ok(std::process::ExitCode::SUCCESS);
        }
        if let Some(t) = n.wait(&mut control, start)? {
            break t;
        }
    };
    n.begin(&mut control, start_ns)?;
    while n.tick(&mut control)? == Flow::Continue {}
    let sum = n.summary();
    let mut published: BTreeMap<String, u64> = sum
        .published
        .iter()
        .map(|(topic, n)| (topic.to_string(), *n))
        .collect();
    // node_status counts the DONE status that follows the summary.
    published.insert("node_status".into(), control.status_sent() + 1);
    let file = NodeSummary {
        node: who.to_string(),
        paths: sum
            .paths
            .iter()
            .map(|p| (p.name.clone(), PathSummary::of(p)))
            .collect(),
        extra: Figures {
            pid: std::process::id(),
            realtime: RealtimeFigures {
                fifo: rt.fifo,
                pinned: rt.pinned,
                batch: rt.batch,
                memory_locked: rt.memory_locked,
                warnings: rt.warnings.clone(),
            },
            published,
            role: sum.figures,
        },
    };
    file.write(&args.run_dir, &sum.paths)
        .map_err(|source| ProcessError::Summary {
            dir: args.run_dir.clone(),
            source,
        })?;
    control.status(NodeState::Done, sum.tick, sum.misses)?;
    Ok(sum.exit)
}

/// How a process driven by the joint state takes a STOP.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnStop {
    /// At once: the controller stops answering first, and the plant holds.
    Now,
    /// Once no joint state is waiting: the observer handles the states still coming.
    WhenIdle,
}

/// What [`JointStateInput::next`] found.
pub enum Next {
    /// A joint state to answer.
    State(JointState),
    /// Nothing came within 100 ms (or a wake-up had nothing): go round again.
    Idle,
    /// Stopped: the process's part of the run is over.
    Stopped,
}

/// How a process (or the raw chain standing in for one) sets itself up: realtime gets
/// the whole real-time set-up; lockstep runs as fast as it can, unprivileged, under
/// SCHED_BATCH ([`clock::batch`]), and is only pinned where `cpu` says (the process set shares
/// one CPU there, see `executive run --cpus`).
pub fn set_up(mode: Mode, req: &RtRequest) -> RtReport {
    if mode == Mode::Realtime {
        return clock::setup_realtime(req);
    }
    let mut rep = RtReport::default();
    if let Some(cpu) = req.cpu {
        match clock::pin(cpu) {
            Ok(()) => rep.pinned = true,
            Err(e) => rep.warnings.push(format!("{e}; not pinned")),
        }
    }
    match clock::batch() {
        Ok(()) => rep.batch = true,
        Err(e) => rep
            .warnings
            .push(format!("{e}; lockstep runs under the default policy")),
    }
    rep
}

/// The joint-state input of the observer and the controller, which run on it: they start
/// on the first state (the plant is the one that waits for START), report RUNNING on it,
/// and beat their heart while they wait for the next.
pub struct JointStateInput {
    sub: Subscriber<JointState>,
    mode: Mode,
    strategy: Strategy,
    on_stop: OnStop,
    /// A state is waiting (the wait to start ended on it).
    pending: bool,
    /// The first state was taken.
    running: bool,
}

impl JointStateInput {
    pub fn create(cx: &Context<'_>, on_stop: OnStop) -> Result<Self, IpcError> {
        Ok(Self {
            sub: Subscriber::create(cx.node, contract::services::JOINT_STATE, 4)?,
            mode: cx.args.mode,
            strategy: cx.args.strategy,
            on_stop,
            pending: false,
            running: false,
        })
    }

    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.sub.update_connections()
    }

    /// A state is there to take now.
    pub fn has_state(&self) -> Result<bool, IpcError> {
        Ok(self.pending || self.sub.has_samples()?)
    }

    /// [`DrivenProcess::wait`] for a process that starts on the first joint state: waits up to
    /// 100 ms for one.
    pub fn wait_to_start(&mut self) -> Result<Option<u64>, IpcError> {
        let until = clock::now_ns() + 100_000_000;
        self.pending = self.sub.wait_until(self.strategy, until)? == Wait::Ready;
        Ok(self.pending.then(clock::now_ns))
    }

    /// The next joint state to answer: lockstep takes every state in order, realtime skips
    /// to the newest. `tick` and `misses` go into the heartbeat.
    pub fn next(
        &mut self,
        control: &mut Control,
        tick: u64,
        misses: u64,
    ) -> Result<Next, IpcError> {
        if !std::mem::take(&mut self.pending) {
            let st = if self.running {
                NodeState::Running
            } else {
                NodeState::Ready
            };
            control.heartbeat(st, tick, misses)?;
            control.poll()?;
            if control.stop && self.on_stop == OnStop::Now {
                return Ok(Next::Stopped);
            }
            let until = clock::now_ns() + 100_000_000;
            if self.sub.wait_until(self.strategy, until)? == Wait::TimedOut {
                return Ok(if control.stop {
                    Next::Stopped
                } else {
                    Next::Idle
                });
            }
        }
        let joint_state = match self.mode {
            Mode::Lockstep => self.sub.receive()?,
            Mode::Realtime => self.sub.latest()?,
        };
        let Some(joint_state) = joint_state else {
            return Ok(Next::Idle);
        };
        if !self.running {
            self.running = true;
            control.status(NodeState::Running, joint_state.seq, 0)?;
        }
        Ok(Next::State(joint_state))
    }
}

#[derive(Parser)]
struct NodeCli {
    #[command(flatten)]
    args: NodeArgs,
}

/// The `main` of process binary `N`: parses the shared command line (named after its role,
/// described by `about`), installs the signal handlers and [`drive`]s it; an error is
/// printed with the process's name and exits with 2.
pub fn main<N: DrivenProcess>(about: &'static str) -> std::process::ExitCode {
    let who = N::ROLE.name();
    let matches = NodeCli::command().name(who).about(about).get_matches();
    let cli = match NodeCli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    install_signal_handlers();
    // Everything this process creates (its summary, histograms, iceoryx2's files) is
    // owner-only from the start.
    crate::owned::owner_only_umask();
    // While this process lives, the run is live: `executive clean` and a second executive
    // with this id see the lock, whoever started the process.
    let live = match cli.args.run() {
        Ok(run) => run
            .node_lock()
            .map_err(|e| format!("run {}: {e}", run.as_str())),
        Err(e) => Err(e.to_string()),
    };
    let _live = match live {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{who}: {e}");
            return std::process::ExitCode::from(crate::exit::ERROR);
        }
    };
    let code = match drive::<N>(&cli.args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{who}: {e}");
            std::process::ExitCode::from(crate::exit::ERROR)
        }
    };
    // The last process of the run to leave takes its lock file with it: no other process holds
    // a share and no executive holds it (a refused start leaves nothing behind).
    drop(_live);
    if let Ok(run) = cli.args.run()
        && let Ok(Some(last)) = run.nodes_lock_exclusive()
    {
        last.remove();
    }
    code
}
