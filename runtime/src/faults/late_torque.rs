//! `late-torque@T:N`: the controller publishes its torque after the deadline for N ticks
//! (default 10; realtime only: lockstep has no deadline to miss). The controller process acts.

use super::{Acts, Arg, Kind, Param};
use crate::scenario::error::err;

pub(super) const KIND: Kind = Kind {
    name: "late-torque",
    acts: Acts::Controller,
    example: "late-torque@2:30",
    args: &[Arg {
        param: Param::Ticks,
        default: Some("10"),
        required: None,
    }],
    takes: &[Param::Ticks],
    check: |f, key| {
        if f.ticks == 0 {
            return Err(err(key("ticks"), "must be at least 1 for late-torque"));
        }
        Ok(())
    },
    describe: |f| format!("{} torques late (realtime only)", f.ticks),
    frame: None,
};
