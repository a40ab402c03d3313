//! `drop-frames@T:D`: the camera loses every frame captured for D s (default 0.2).

use super::{Acts, Arg, CameraFault, FrameEffect, Kind, Param, lasting};
use model::camera::Features;

pub(super) const KIND: Kind = Kind {
    name: "drop-frames",
    acts: Acts::Camera,
    example: "drop-frames@1:0.3",
    args: &[Arg {
        param: Param::Duration,
        default: Some("0.2"),
        required: None,
    }],
    takes: &[Param::Duration],
    check: lasting,
    describe: |f| format!("frames lost for {} s", f.duration_s),
    frame: Some(frame),
};

fn frame(c: &mut CameraFault, k: u64, _: &mut Features) -> FrameEffect {
    if c.covers(k) {
        FrameEffect::Lose
    } else {
        FrameEffect::Keep
    }
}
