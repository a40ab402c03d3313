//! What the plant, observer and controller binaries share: their command line, the run's
//! control and status topics, signal handling, and writing their histograms when they stop.

use crate::clock::{self, RtReport, RtRequest, Strategy};
use crate::contract::{self, NodeStatus, RunControl, command, state};
use crate::ipc::{self, IpcError, Publisher, RunId, Subscriber};
use crate::monitor::Path;
use crate::scenario::Scenario;
use clap::{Args, CommandFactory, FromArgMatches, Parser, ValueEnum};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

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

/// The command line every node takes (the executive passes the same to all three).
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
    /// Join a run that is already under way (the executive restarts a dead observer or
    /// controller with it): start from the newest joint state instead of tick 0.
    #[arg(long)]
    pub rejoin: bool,
}

impl NodeArgs {
    /// The scenario, with the duration override applied.
    pub fn load_scenario(&self) -> Result<Scenario, String> {
        let s = Scenario::load(&self.scenario)
            .map_err(|e| format!("--scenario {}: {e}", self.scenario.display()))?;
        match self.duration {
            None => Ok(s),
            Some(d) => s
                .with_duration(d)
                .map_err(|e| format!("--duration {d}: {e}")),
        }
    }

    pub fn run(&self) -> Result<RunId, String> {
        RunId::new(&self.run_id).map_err(|e| format!("--run-id: {e}"))
    }

    /// Real-time set-up for realtime mode (lockstep runs as fast as it can, unprivileged).
    pub fn setup_realtime(&self, who: &str) -> RtReport {
        if self.mode != Mode::Realtime {
            return RtReport::default();
        }
        let rep = clock::setup_realtime(&RtRequest {
            priority: self.priority,
            cpu: self.cpu,
            lock_memory: !self.no_mlock,
        });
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

/// SIGINT and SIGTERM request an orderly stop (checked with [`stop_requested`]).
pub fn install_signal_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// The run-control side of a node: START/STOP from the executive, status to it.
pub struct Control {
    role: u32,
    control: Subscriber<RunControl>,
    status: Publisher<NodeStatus>,
    last_status_ns: u64,
    seq: u64,
    pub stop: bool,
    /// A RESUME arrived (cleared by whoever acts on it).
    pub resume: bool,
}

impl Control {
    pub fn new(
        node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
        role: u32,
    ) -> Result<Self, IpcError> {
        Ok(Self {
            role,
            control: Subscriber::create(node, contract::services::RUN_CONTROL, 4)?,
            status: Publisher::create(node, contract::services::NODE_STATUS)?,
            last_status_ns: 0,
            seq: 0,
            stop: false,
            resume: false,
        })
    }

    /// Publishes this node's status now.
    pub fn status(&mut self, st: u32, tick: u64, misses: u64) -> Result<(), IpcError> {
        self.seq += 1;
        self.last_status_ns = clock::now_ns();
        self.status.publish(&NodeStatus {
            seq: self.seq,
            publish_ns: self.last_status_ns,
            role: self.role,
            state: st,
            tick,
            misses,
            pid: std::process::id(),
            contract_version: contract::CONTRACT_VERSION,
        })
    }

    /// Publishes the status if the last one is older than 100 ms (a heartbeat; not on every
    /// tick, so the hot path stays lean).
    pub fn heartbeat(&mut self, st: u32, tick: u64, misses: u64) -> Result<(), IpcError> {
        if clock::now_ns().saturating_sub(self.last_status_ns) > 100_000_000 {
            self.status(st, tick, misses)?;
        }
        Ok(())
    }

    /// Reads the control topic: Some(start_ns) on START; sets `stop` on STOP or a signal.
    pub fn poll(&mut self) -> Result<Option<u64>, IpcError> {
        let mut start = None;
        while let Some(c) = self.control.receive()? {
            match c.command {
                command::START => start = Some(c.start_ns),
                command::STOP => self.stop = true,
                command::RESUME => self.resume = true,
                _ => {}
            }
        }
        if stop_requested() {
            self.stop = true;
        }
        Ok(start)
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
        self.heartbeat(state::READY, 0, 0)
    }
}

/// Writes `<run_dir>/<who>.json` (the paths' summaries plus `extra`) and one `.hgrm` per path.
pub fn write_summary(
    dir: &std::path::Path,
    who: &str,
    paths: &[&Path],
    extra: serde_json::Value,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut obj = serde_json::Map::new();
    for p in paths {
        obj.insert(p.name.clone(), p.summary());
        std::fs::write(dir.join(format!("{who}.{}.hgrm", p.name)), p.hgrm())?;
    }
    let doc = serde_json::json!({ "node": who, "paths": obj, "extra": extra });
    std::fs::write(
        dir.join(format!("{who}.json")),
        serde_json::to_string_pretty(&doc).unwrap_or_default(),
    )
}

/// Creates this process's iceoryx2 node, naming the run in the error.
pub fn node(
    run: &RunId,
    who: &str,
) -> Result<iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>, String> {
    ipc::node(run, who).map_err(|e| format!("{who}: run {}: {e}", run.as_str()))
}

#[derive(Parser)]
struct NodeCli {
    #[command(flatten)]
    args: NodeArgs,
}

/// The `main` of a node binary: parses the shared command line (named `who`, described by
/// `about`), installs the signal handlers and runs `body`; an error is printed with the
/// process's name and exits with 2.
pub fn main(
    who: &'static str,
    about: &'static str,
    body: fn(&NodeArgs) -> Result<std::process::ExitCode, String>,
) -> std::process::ExitCode {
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
    let _live = match cli.args.run().and_then(|run| {
        run.node_lock()
            .map_err(|e| format!("run {}: {e}", run.as_str()))
    }) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{who}: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    match body(&cli.args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{who}: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
