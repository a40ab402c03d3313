//! `executive run`'s options.

use super::policy::Role;
use clap::Args;
use runtime::clock::Strategy;
use runtime::driver::Mode;
use runtime::scenario::OnFailure;
use std::path::PathBuf;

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
    #[arg(long = "fault", value_parser = runtime::faults::FaultSpec::parse, help = runtime::faults::help())]
    pub faults: Vec<runtime::faults::FaultSpec>,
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
