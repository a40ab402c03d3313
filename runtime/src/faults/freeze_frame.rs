//! `freeze-frame@T:D`: for D s (default 0.5) the camera sends its last frame again in place of
//! each new one, as a camera whose driver keeps handing out the same buffer does: the same
//! features and the same capture time, under new sequence numbers. Nothing in the frame is
//! wrong but its age: the observer refuses a frame not captured after the last one it took,
//! so the frozen frames correct nothing, vision ages, and a long freeze is a vision loss.

use super::{Acts, Arg, CameraFault, FrameEffect, Kind, Param, lasting};
use model::camera::Features;

pub(super) const KIND: Kind = Kind {
    name: "freeze-frame",
    acts: Acts::Camera,
    example: "freeze-frame@1:0.5",
    args: &[Arg {
        param: Param::Duration,
        default: Some("0.5"),
        required: None,
    }],
    takes: &[Param::Duration],
    check: lasting,
    describe: |f| format!("the last frame sent again for {} s", f.duration_s),
    frame: Some(frame),
};

fn frame(c: &mut CameraFault, k: u64, _: &mut Features) -> FrameEffect {
    if c.covers(k) {
        FrameEffect::Repeat
    } else {
        FrameEffect::Keep
    }
}
