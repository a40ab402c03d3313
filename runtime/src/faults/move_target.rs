//! `move-target@T:M:DEG`: the target is moved by M m (default 0.05) along its own x axis and
//! turned by DEG (default 0) about its z axis, as when someone bumps it: frames from then on
//! see it there, and the goal is relative to it. Put inside a `drop-frames` loss, the first
//! frames back are far from the prediction. The plant moves the target.

use super::{Acts, Arg, Kind, Param};
use crate::scenario::error::err;

/// The shift when `shift_m` is not given (m).
pub(super) const DEFAULT_SHIFT_M: f64 = 0.05;

pub(super) const KIND: Kind = Kind {
    name: "move-target",
    acts: Acts::Target,
    example: "move-target@3:0.05:30",
    args: &[
        Arg {
            param: Param::Shift,
            default: None,
            required: None,
        },
        Arg {
            param: Param::Turn,
            default: None,
            required: None,
        },
    ],
    takes: &[Param::Shift, Param::Turn],
    check: |f, key| {
        for (name, value, bound, unit) in [
            ("shift_m", f.shift_m, 1.0, "m"),
            ("turn_deg", f.turn_deg, 180.0, "deg"),
        ] {
            if let Some(x) = value
                && !(x.is_finite() && x.abs() <= bound)
            {
                return Err(err(
                    key(name),
                    format!("must be within +-{bound} {unit}, got {x}"),
                ));
            }
        }
        Ok(())
    },
    describe: |f| {
        format!(
            "the target moved {} m along its x axis and turned {} deg about its z axis",
            f.shift(),
            f.turn()
        )
    },
    frame: None,
};
