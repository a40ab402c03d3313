//! `nan-frame@T`: the first frame captured at or after T carries NaN features.

use super::{Acts, CameraFault, FrameEffect, Kind};
use model::camera::Features;

pub(super) const KIND: Kind = Kind {
    name: "nan-frame",
    acts: Acts::Camera,
    example: "nan-frame@1",
    args: &[],
    takes: &[],
    check: |_, _| Ok(()),
    describe: |_| "one frame of NaN features".into(),
    frame: Some(frame),
};

fn frame(c: &mut CameraFault, k: u64, f: &mut Features) -> FrameEffect {
    if k >= c.from && !c.fired {
        c.fired = true;
        for p in f.f[..f.n].iter_mut() {
            *p = nalgebra::Vector2::new(f64::NAN, f64::NAN);
        }
    }
    FrameEffect::Keep
}
