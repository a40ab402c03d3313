//! `kill@T:PROCESS`: the executive sends SIGKILL to the process (plant, observer or
//! controller); the supervision policy decides what follows.

use super::{Acts, Arg, FaultSpec, Kind, Param};
use crate::scenario::error::{ScenarioError, err};

pub(super) const KIND: Kind = Kind {
    name: "kill",
    acts: Acts::Supervisor,
    example: "kill@2:controller",
    args: &[Arg {
        param: Param::Process,
        default: None,
        required: Some("which process?"),
    }],
    takes: &[Param::Process],
    check: process_named,
    describe: |f| format!("SIGKILL to {}", f.process.as_deref().unwrap_or("?")),
    frame: None,
};

/// `process` is one of the set (kill and stall).
pub(super) fn process_named(
    f: &FaultSpec,
    key: &dyn Fn(&str) -> String,
) -> Result<(), ScenarioError> {
    match f.process.as_deref() {
        Some("plant" | "observer" | "controller") => Ok(()),
        Some(x) => Err(err(
            key("process"),
            format!("must be plant, observer or controller, got `{x}`"),
        )),
        None => Err(err(
            key("process"),
            "must be given: plant, observer or controller",
        )),
    }
}
