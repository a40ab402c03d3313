//! The `executive` binary's command lines (clap), each turned into the library's typed plan.

use clap::Args;
use executive::replay::ReplayPlan;
use executive::supervisor::agent::AgentPlan;
use executive::supervisor::plan::{Overrides, RunKind, RunPlan, parse_on_failure};
use executive::supervisor::watch::WatchPlan;
use runtime::clock::Strategy;
use runtime::contract::Role;
use runtime::cpus::Cpus;
use runtime::driver::Mode;
use runtime::faults::FaultSpec;
use runtime::ipc::RunId;
use runtime::placement::{Endpoints, parse_remote};
use runtime::scenario::OnFailure;
use std::path::PathBuf;

/// `executive run`.
#[derive(Args)]
pub struct RunCmd {
    scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    mode: Mode,
    /// Override the scenario's duration (s).
    #[arg(long)]
    duration: Option<f64>,
    /// Output folder (default: runs/<scenario>-<mode>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// How the processes wait for inputs: event, spin or hybrid.
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    strategy: Strategy,
    /// SCHED_FIFO priority of the plant (observer and controller get one and two less);
    /// 0 keeps SCHED_OTHER. Realtime mode only.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    priority: u8,
    /// CPUs for plant,observer,controller, e.g. `1,0,0`; `auto` (the default): in realtime
    /// the plant alone on the last CPU, the others on CPU 0; in lockstep all three on the
    /// last CPU and the executive off it; `none`: no pinning.
    #[arg(long, default_value = "auto", value_parser = Cpus::parse)]
    cpus: Cpus,
    /// The run's iceoryx2 identity (default: a fresh one).
    #[arg(long, value_parser = RunId::new)]
    run_id: Option<RunId>,
    /// Do not print the progress line.
    #[arg(long)]
    quiet: bool,
    #[arg(long = "fault", value_parser = FaultSpec::parse, help = runtime::faults::help())]
    faults: Vec<FaultSpec>,
    /// Override the scenario's supervision.on_failure: `stop` (orderly stop of the rest,
    /// the robot in its safe stop) or `restart` (start a dead observer or controller again,
    /// at most supervision.max_restarts times).
    #[arg(long, value_parser = parse_on_failure)]
    on_failure: Option<OnFailure>,
    /// Serve the run's figures in Prometheus' text format at http://ADDR/metrics while it
    /// runs (ADDR is HOST:PORT; port 0 takes a free one, printed at the start)
    #[arg(long, value_name = "ADDR")]
    metrics: Option<String>,
    /// Serve the run log's standard channels live over the Foxglove WebSocket protocol:
    /// `--live` at ws://127.0.0.1:8765, `--live=HOST:PORT` elsewhere (port 0 takes a free
    /// one); per-tick channels at 50 Hz, the camera's at its rate
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = executive::supervisor::live::DEFAULT_ADDR
    )]
    live: Option<String>,
    /// Run this process on another host, reached through a Zenoh link: `observer` (the
    /// plant and the controller always share this host: the torque loop never crosses). The
    /// other host runs `executive agent --role observer` with the same scenario.
    #[arg(long, value_parser = parse_remote)]
    remote: Option<Role>,
    /// With --remote: a Zenoh endpoint this host's link listens on, e.g. tcp/0.0.0.0:7447
    /// (repeatable)
    #[arg(long)]
    link_listen: Vec<String>,
    /// With --remote: the other host's link, e.g. tcp/10.0.0.2:7447 (repeatable)
    #[arg(long)]
    link_connect: Vec<String>,
    /// A Zenoh endpoint where monitoring hosts (`executive watch` there) connect for
    /// read-only copies of every topic, e.g. tcp/0.0.0.0:7448 (repeatable): nothing they
    /// publish comes in
    #[arg(long)]
    monitor_listen: Vec<String>,
}

impl RunCmd {
    pub fn plan(self) -> RunPlan {
        RunPlan {
            scenario: self.scenario,
            overrides: Overrides {
                duration_s: self.duration,
                faults: self.faults,
                on_failure: self.on_failure,
            },
            out: self.out,
            run_id: self.run_id,
            kind: RunKind {
                mode: self.mode,
                strategy: self.strategy,
                remote: self.remote,
            },
            priority: self.priority,
            cpus: self.cpus,
            progress: !self.quiet,
            metrics: self.metrics,
            live: self.live,
            link: Endpoints {
                listen: self.link_listen,
                connect: self.link_connect,
            },
            monitor_listen: self.monitor_listen,
        }
    }
}

/// `executive agent`.
#[derive(Args)]
pub struct AgentCmd {
    /// The run's scenario (the same file as the other host's)
    scenario: PathBuf,
    /// The process this host runs: `observer`
    #[arg(long, value_parser = parse_remote)]
    role: Role,
    /// The run's identity on this host
    #[arg(long, value_parser = RunId::new)]
    run_id: RunId,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    mode: Mode,
    /// How the process waits for inputs: event, spin or hybrid
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    strategy: Strategy,
    /// SCHED_FIFO priority of the plant on the other host (the observer here gets one less,
    /// as there); 0 keeps SCHED_OTHER. Realtime mode only
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    priority: u8,
    /// Where the process writes its summary and histograms (default runs/<scenario>-<mode>-<role>)
    #[arg(long)]
    out: Option<PathBuf>,
    /// A Zenoh endpoint this host's link listens on, e.g. tcp/0.0.0.0:7447 (repeatable)
    #[arg(long)]
    link_listen: Vec<String>,
    /// The other host's link, e.g. tcp/10.0.0.1:7447 (repeatable)
    #[arg(long)]
    link_connect: Vec<String>,
}

impl AgentCmd {
    pub fn plan(self) -> AgentPlan {
        AgentPlan {
            scenario: self.scenario,
            role: self.role,
            run_id: self.run_id,
            mode: self.mode,
            strategy: self.strategy,
            priority: self.priority,
            out: self.out,
            link: Endpoints {
                listen: self.link_listen,
                connect: self.link_connect,
            },
        }
    }
}

/// `executive watch`.
#[derive(Args)]
pub struct WatchCmd {
    /// The run's identity on this host: its copies appear in this host's iceoryx2 under it
    #[arg(long, value_parser = RunId::new)]
    run_id: RunId,
    /// The robot host's read-only link (its `executive run --monitor-listen`), e.g.
    /// tcp/10.0.0.1:7448 (repeatable)
    #[arg(long, required = true)]
    link_connect: Vec<String>,
    /// Where the link writes link.json (what came in, per topic)
    #[arg(long, default_value = "runs/watch")]
    out: PathBuf,
}

impl WatchCmd {
    pub fn plan(self) -> WatchPlan {
        WatchPlan {
            run_id: self.run_id,
            link_connect: self.link_connect,
            out: self.out,
        }
    }
}

/// `executive replay`.
#[derive(Args)]
pub struct ReplayCmd {
    /// The output folder of a recorded run (its run.mcap and scenario.toml)
    run_dir: PathBuf,
    /// The observer binary to replay into (default: the one next to the executive)
    #[arg(long)]
    observer: Option<PathBuf>,
    /// The controller binary to replay into (default: the one next to the executive)
    #[arg(long)]
    controller: Option<PathBuf>,
    /// The scenario the observer and controller load (default: the run's own); to try
    /// changed gains on a recorded run
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Where the replay's report and the processes' summaries go (default RUN_DIR/replay)
    #[arg(long)]
    out: Option<PathBuf>,
}

impl ReplayCmd {
    pub fn plan(self) -> ReplayPlan {
        ReplayPlan {
            run_dir: self.run_dir,
            observer: self.observer,
            controller: self.controller,
            scenario: self.scenario,
            out: self.out,
        }
    }
}
