//! `stall@T:PROCESS:D`: the executive stops the process (SIGSTOP) for D s (default 0.5), then
//! continues it (SIGCONT).

use super::{Acts, Arg, Kind, Param, kill::process_named, lasting};

pub(super) const KIND: Kind = Kind {
    name: "stall",
    acts: Acts::Supervisor,
    example: "stall@2:observer:0.5",
    args: &[
        Arg {
            param: Param::Process,
            default: None,
            required: Some("which process?"),
        },
        Arg {
            param: Param::Duration,
            default: Some("0.5"),
            required: None,
        },
    ],
    takes: &[Param::Process, Param::Duration],
    check: |f, key| {
        process_named(f, key)?;
        lasting(f, key)
    },
    describe: |f| {
        format!(
            "{} stopped for {} s",
            f.process.as_deref().unwrap_or("?"),
            f.duration_s
        )
    },
    frame: None,
};
