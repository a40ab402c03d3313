//! What `executive run` is asked to do, typed. The binary turns its command line into a
//! [`RunPlan`]; the library works from the plan alone, and hands on only the part each step
//! needs ([`RunKind`] to the supervision loop, the recorder and the report).

use super::policy::Role;
use runtime::clock::Strategy;
use runtime::cpus::Cpus;
use runtime::driver::Mode;
use runtime::faults::FaultSpec;
use runtime::ipc::RunId;
use runtime::placement::Endpoints;
use runtime::scenario::OnFailure;
use std::path::PathBuf;

/// One `executive run`.
#[derive(Clone, Debug)]
pub struct RunPlan {
    /// The scenario file.
    pub scenario: PathBuf,
    /// The command line's changes to the scenario.
    pub overrides: Overrides,
    /// The output folder; None: `runs/<scenario>-<mode>`.
    pub out: Option<PathBuf>,
    /// The run's iceoryx2 identity; None: a fresh one.
    pub run_id: Option<RunId>,
    pub kind: RunKind,
    /// SCHED_FIFO priority of the plant (the observer and the controller get one and two
    /// less); 0 keeps SCHED_OTHER. Realtime only.
    pub priority: u8,
    pub cpus: Cpus,
    /// The progress line on a terminal.
    pub progress: bool,
    /// Where the Prometheus endpoint and the live view listen (HOST:PORT), if they are on.
    pub metrics: Option<String>,
    pub live: Option<String>,
    /// This host's end of the link to the process on another host ([`RunKind::remote`]).
    pub link: Endpoints,
    /// Where monitoring hosts connect for read-only copies (none: no read-only link).
    pub monitor_listen: Vec<String>,
}

/// How the run's processes run, and where: what the supervision loop, the recorder and the
/// report need of the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunKind {
    pub mode: Mode,
    pub strategy: Strategy,
    /// The process on another host, if one is.
    pub remote: Option<Role>,
}

/// The command line's changes to the scenario file.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    pub duration_s: Option<f64>,
    /// Added to the scenario's own faults.
    pub faults: Vec<FaultSpec>,
    pub on_failure: Option<OnFailure>,
}

impl Overrides {
    /// The flags that changed the scenario, for an error that names them.
    pub fn flags(&self) -> Vec<&'static str> {
        let mut what = vec![];
        if self.duration_s.is_some() {
            what.push("--duration");
        }
        if !self.faults.is_empty() {
            what.push("--fault");
        }
        if self.on_failure.is_some() {
            what.push("--on-failure");
        }
        what
    }
}

/// `--on-failure`: `stop` or `restart`.
pub fn parse_on_failure(s: &str) -> Result<OnFailure, NotAPolicy> {
    match s {
        "stop" => Ok(OnFailure::Stop),
        "restart" => Ok(OnFailure::Restart),
        _ => Err(NotAPolicy(s.to_string())),
    }
}

/// An `--on-failure` that is neither `stop` nor `restart`.
#[derive(Debug)]
pub struct NotAPolicy(pub String);

impl std::fmt::Display for NotAPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: must be stop or restart", self.0)
    }
}

impl std::error::Error for NotAPolicy {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overrides_name_the_flags_that_made_them() {
        let mut o = Overrides::default();
        assert!(o.flags().is_empty());
        o.duration_s = Some(1.0);
        o.on_failure = Some(OnFailure::Restart);
        assert_eq!(o.flags(), ["--duration", "--on-failure"]);
        o.faults.push(FaultSpec::parse("kill@1:observer").unwrap());
        assert_eq!(o.flags(), ["--duration", "--fault", "--on-failure"]);
    }

    #[test]
    fn on_failure_is_stop_or_restart() {
        assert_eq!(parse_on_failure("stop").unwrap(), OnFailure::Stop);
        assert_eq!(parse_on_failure("restart").unwrap(), OnFailure::Restart);
        let e = parse_on_failure("retry").unwrap_err();
        assert_eq!(e.to_string(), "`retry`: must be stop or restart");
    }
}
