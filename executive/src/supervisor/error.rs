//! Why a run could not be set up or supervised: a typed error whose variants name what broke,
//! with iceoryx2's error kept as the source of a port's failure.

use super::policy::Role;
use runtime::ipc::IpcError;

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
    /// Setting the run up failed; the message names the flag, file or key.
    Setup(String),
    /// The placement, or a binary it needs, is refused.
    Placement(runtime::placement::PlacementError),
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
            SupervisorError::Setup(m) => f.write_str(m),
            SupervisorError::Placement(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for SupervisorError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SupervisorError::Ipc(e) => Some(e),
            SupervisorError::Placement(e) => Some(e),
            _ => None,
        }
    }
}

impl From<IpcError> for SupervisorError {
    fn from(e: IpcError) -> Self {
        SupervisorError::Ipc(e)
    }
}

impl From<runtime::placement::PlacementError> for SupervisorError {
    fn from(e: runtime::placement::PlacementError) -> Self {
        SupervisorError::Placement(e)
    }
}

impl From<String> for SupervisorError {
    fn from(m: String) -> Self {
        SupervisorError::Setup(m)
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
