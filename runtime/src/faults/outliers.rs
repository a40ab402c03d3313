//! `outliers@T:D`: frames captured for D s (default 0.2) have every feature shifted by
//! `magnitude_px` (default 40), alternating in sign.

use super::{Acts, Arg, CameraFault, FrameEffect, Kind, Param, lasting};
use crate::scenario::error::positive;
use model::camera::Features;

/// The shift when `magnitude_px` is not given (px).
pub(super) const DEFAULT_PX: f64 = 40.0;

pub(super) const KIND: Kind = Kind {
    name: "outliers",
    acts: Acts::Camera,
    example: "outliers@1:0.2",
    args: &[Arg {
        param: Param::Duration,
        default: Some("0.2"),
        required: None,
    }],
    takes: &[Param::Duration, Param::Magnitude],
    check: |f, key| {
        if let Some(m) = f.magnitude_px {
            positive(&key("magnitude_px"), m)?;
        }
        lasting(f, key)
    },
    describe: |f| format!("features {} px off for {} s", f.magnitude(), f.duration_s),
    frame: Some(frame),
};

fn frame(c: &mut CameraFault, k: u64, f: &mut Features) -> FrameEffect {
    if c.covers(k) {
        let px = c.spec.magnitude();
        for (i, p) in f.f[..f.n].iter_mut().enumerate() {
            let s = if i % 2 == 0 { px } else { -px };
            *p += nalgebra::Vector2::new(s, s);
        }
    }
    FrameEffect::Keep
}
