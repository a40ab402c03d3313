//! Why a run could not be set up or supervised: a typed error whose variants name what broke,
//! with iceoryx2's error kept as the source of a port's failure.

use super::disk::{DiskUse, REPORT_BYTES, mb};
use super::locks::LockError;
use super::metrics::ListenError;
use super::policy::Role;
use crate::runlog::{RunLogError, describe_io};
use runtime::cpus::CpusError;
use runtime::ipc::{BadRunId, IpcError};
use runtime::owned::OwnedError;
use runtime::placement::PlacementError;
use runtime::scenario::ScenarioError;
use std::path::PathBuf;

#[derive(Debug)]
pub enum SupervisorError {
    /// A port of the executive (recorder, control, status) failed.
    Ipc(IpcError),
    /// A process exited before the run started.
    ExitedBeforeStart { role: Role, code: i32 },
    /// SIGINT or SIGTERM before the run started.
    InterruptedBeforeStart,
    /// Not every process reported READY in time (plant, observer, controller).
    NotReady { ready: [bool; 3], within_s: u64 },
    /// A process speaks another version of the sample contract.
    ContractMismatch {
        role: Option<Role>,
        theirs: u32,
        ours: u32,
    },
    /// The placement, or a binary it needs, is refused.
    Placement(PlacementError),
    /// The scenario file, or the command line's `overrides` of it, are refused.
    Scenario {
        path: PathBuf,
        overrides: Vec<&'static str>,
        source: ScenarioError,
    },
    /// The run's locks: a bad id, a live run, a lock file that is not ours.
    Lock(LockError),
    /// The output folder (`--out`) is not ours to use or cannot be made.
    Out { path: PathBuf, source: OwnedError },
    /// The output folder's file system cannot hold the run.
    OutTooSmall {
        path: PathBuf,
        free: u64,
        needs: DiskUse,
    },
    /// A file of the run could not be read or written.
    File {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The run log could not be begun.
    RunLog(RunLogError),
    /// A server of the run (`--metrics`, `--live`) cannot listen.
    Listen(ListenError),
    /// `--cpus` is refused.
    Cpus(CpusError),
    /// A process (`what`: its name or its program) could not be started.
    Start {
        what: String,
        source: std::io::Error,
    },
    /// A link ended, or took too long, before it was ready (`done`: what it had to do;
    /// `flag`: the command-line flag it came from, if any).
    Link {
        flag: Option<String>,
        done: &'static str,
        why: LinkWait,
    },
}

/// Why the wait for a link ended early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkWait {
    Exited(i32),
    /// SIGINT or SIGTERM reached this process.
    Interrupted,
    TimedOut {
        within_s: u64,
    },
}

impl std::fmt::Display for SupervisorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SupervisorError::Ipc(e) => write!(f, "the executive's ports: {e}"),
            SupervisorError::ExitedBeforeStart { role, code } => write!(
                f,
                "{role} exited with code {code} before the run started (see its message above)"
            ),
            SupervisorError::InterruptedBeforeStart => {
                f.write_str("interrupted before the run started")
            }
            SupervisorError::NotReady { ready, within_s } => write!(
                f,
                "not every process became ready within {within_s} s: ready {ready:?} (plant, observer, controller)"
            ),
            SupervisorError::ContractMismatch { role, theirs, ours } => write!(
                f,
                "{} speaks contract v{theirs}, this executive v{ours}",
                role.map_or("a process of unknown role", Role::name)
            ),
            SupervisorError::Placement(e) => e.fmt(f),
            SupervisorError::Scenario {
                path,
                overrides,
                source,
            } if overrides.is_empty() => write!(f, "{}: {source}", path.display()),
            SupervisorError::Scenario {
                path,
                overrides,
                source,
            } => write!(
                f,
                "{} with {} applied: {source}",
                path.display(),
                overrides.join(" and ")
            ),
            SupervisorError::Lock(e) => e.fmt(f),
            SupervisorError::Out { path, source } => {
                write!(f, "--out {}: {source}", path.display())
            }
            SupervisorError::OutTooSmall { path, free, needs } => write!(
                f,
                "--out {}: its file system has {} free; this run writes about {} (run log {}, trajectory.csv {}, report {}): shorten the run, keep fewer log files (output.log_keep_files) or fewer trajectory rows (output.trajectory_max_rows)",
                path.display(),
                mb(*free),
                mb(needs.needed()),
                mb(needs.log_kept),
                mb(needs.csv),
                mb(REPORT_BYTES)
            ),
            SupervisorError::File { path, source } => {
                write!(f, "{}: {}", path.display(), describe_io(source))
            }
            SupervisorError::RunLog(e) => e.fmt(f),
            SupervisorError::Listen(e) => e.fmt(f),
            SupervisorError::Cpus(e) => write!(f, "--cpus: {e}"),
            SupervisorError::Start { what, source } => write!(f, "starting {what}: {source}"),
            SupervisorError::Link { flag, done, why } => {
                if let Some(flag) = flag {
                    write!(f, "{flag}: ")?;
                }
                match why {
                    LinkWait::Exited(code) => {
                        write!(f, "the link exited with code {code} before it {done}")
                    }
                    LinkWait::Interrupted => {
                        write!(f, "stopped by a signal before the link {done}")
                    }
                    LinkWait::TimedOut { within_s } => {
                        write!(f, "the link has not {done} within {within_s} s")
                    }
                }
            }
        }
    }
}

impl std::error::Error for SupervisorError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SupervisorError::Ipc(e) => Some(e),
            SupervisorError::Placement(e) => Some(e),
            SupervisorError::Scenario { source, .. } => Some(source),
            SupervisorError::Lock(e) => Some(e),
            SupervisorError::Out { source, .. } => Some(source),
            SupervisorError::File { source, .. } | SupervisorError::Start { source, .. } => {
                Some(source)
            }
            SupervisorError::RunLog(e) => Some(e),
            SupervisorError::Listen(e) => Some(e),
            SupervisorError::Cpus(e) => Some(e),
            _ => None,
        }
    }
}

impl From<IpcError> for SupervisorError {
    fn from(e: IpcError) -> Self {
        SupervisorError::Ipc(e)
    }
}

impl From<PlacementError> for SupervisorError {
    fn from(e: PlacementError) -> Self {
        SupervisorError::Placement(e)
    }
}

impl From<LockError> for SupervisorError {
    fn from(e: LockError) -> Self {
        SupervisorError::Lock(e)
    }
}

impl From<BadRunId> for SupervisorError {
    fn from(e: BadRunId) -> Self {
        SupervisorError::Lock(LockError::RunId(e))
    }
}

impl From<RunLogError> for SupervisorError {
    fn from(e: RunLogError) -> Self {
        SupervisorError::RunLog(e)
    }
}

impl From<ListenError> for SupervisorError {
    fn from(e: ListenError) -> Self {
        SupervisorError::Listen(e)
    }
}

impl From<CpusError> for SupervisorError {
    fn from(e: CpusError) -> Self {
        SupervisorError::Cpus(e)
    }
}

impl SupervisorError {
    /// `--out`'s refusal.
    pub fn out(path: &std::path::Path) -> impl FnOnce(OwnedError) -> Self + '_ {
        move |source| SupervisorError::Out {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A file's error.
    pub fn file(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| SupervisorError::File {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A scenario file that would not load.
    pub fn scenario(path: &std::path::Path) -> impl FnOnce(ScenarioError) -> Self + '_ {
        move |source| SupervisorError::Scenario {
            path: path.to_path_buf(),
            overrides: vec![],
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error;

    #[test]
    fn a_contract_mismatch_names_both_versions_and_the_process() {
        let e = SupervisorError::ContractMismatch {
            role: Some(Role::Controller),
            theirs: 1,
            ours: 2,
        };
        assert_eq!(
            e.to_string(),
            "controller speaks contract v1, this executive v2"
        );
    }

    #[test]
    fn a_port_failure_keeps_the_ipc_error_as_its_source() {
        let e = SupervisorError::from(IpcError::new("opening vfx/joint_state"));
        assert!(e.to_string().contains("opening vfx/joint_state"), "{e}");
        assert!(e.source().is_some());
    }
}
