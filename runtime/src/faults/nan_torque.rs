//! `nan-torque@T`: the controller publishes a NaN torque once (the controller process acts).

use super::{Acts, Kind};

pub(super) const KIND: Kind = Kind {
    name: "nan-torque",
    acts: Acts::Controller,
    example: "nan-torque@3",
    args: &[],
    takes: &[],
    check: |_, _| Ok(()),
    describe: |_| "one NaN torque".into(),
    frame: None,
};
