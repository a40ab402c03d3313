//! The eye-in-hand camera: pinhole projection of the target's points at the camera's rate,
//! with Gaussian pixel noise, quantisation, dropout and a capture-to-publish latency.

use crate::rng::Rng;
use model::camera::{self, Features, Intrinsics, Target, Visibility};
use model::se3::RigidMotion;
use runtime::faults::{CameraFault, FrameEffect};
use runtime::scenario::ticks_per_frame;
use std::collections::VecDeque;

#[derive(Clone, Debug)]
pub struct CameraConfig {
    pub intrinsics: Intrinsics,
    pub target: Target,
    /// g_wo.
    pub target_pose: RigidMotion,
    pub rate_hz: f64,
    /// The plant's period (s): frames are captured on plant ticks.
    pub period_s: f64,
    /// Capture-to-publish latency in whole plant ticks.
    pub latency_ticks: u64,
    pub noise_px: f64,
    pub quantisation_px: f64,
    pub frame_dropout: f64,
    pub point_dropout: f64,
    pub seed: u64,
}

/// One camera frame: what the plant publishes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Capture counter; a dropped frame leaves a gap.
    pub seq: u64,
    pub capture_tick: u64,
    pub publish_tick: u64,
    pub features: Features,
}

#[derive(Clone, Debug)]
pub struct Camera {
    cfg: CameraConfig,
    faults: Vec<CameraFault>,
    /// The last frame sent: what a `freeze-frame` fault sends again.
    last_sent: Option<(u64, Features)>,
    /// Frames lost to an injected fault (not to the dropout probability).
    pub frames_lost_to_faults: u64,
    rng: Rng,
    next_capture: u64,
    pending: VecDeque<Frame>,
    pub frames_captured: u64,
    pub frames_dropped: u64,
}

impl Camera {
    pub fn new(cfg: CameraConfig) -> Self {
        let ticks_per_frame = ticks_per_frame(cfg.rate_hz, cfg.period_s).max(1.0);
        let cap = (cfg.latency_ticks as f64 / ticks_per_frame).ceil() as usize + 2;
        Self {
            rng: Rng::new(cfg.seed),
            cfg,
            faults: Vec::new(),
            last_sent: None,
            frames_lost_to_faults: 0,
            next_capture: 0,
            pending: VecDeque::with_capacity(cap),
            frames_captured: 0,
            frames_dropped: 0,
        }
    }

    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// The target is at `g_wo` from the next capture on (a `move-target` fault).
    pub fn move_target(&mut self, g_wo: RigidMotion) {
        self.cfg.target_pose = g_wo;
    }

    /// Faults to apply from now on (set before the run; the list is read, never grown, per tick).
    pub fn set_faults(&mut self, faults: Vec<CameraFault>) {
        self.faults = faults;
    }

    /// Applies the injected faults to a frame captured at tick k (changed in place, or put back
    /// to the last frame sent with its capture tick); false: the frame is lost.
    fn inject(&mut self, k: &mut u64, f: &mut Features) -> bool {
        let (mut keep, mut repeat) = (true, false);
        let at = *k;
        for fault in self.faults.iter_mut() {
            match fault.on_capture(at, f) {
                FrameEffect::Keep => {}
                FrameEffect::Lose => keep = false,
                FrameEffect::Repeat => repeat = true,
            }
        }
        if repeat && let Some((tick, last)) = self.last_sent {
            (*k, *f) = (tick, last);
        }
        keep
    }

    /// The tick of capture n: the first tick at or after n / rate.
    fn capture_tick(&self, n: u64) -> u64 {
        (n as f64 * ticks_per_frame(self.cfg.rate_hz, self.cfg.period_s) - 1e-9)
            .ceil()
            .max(0.0) as u64
    }

    /// Tick k with the camera at `g_wc`: captures if a capture is due, and returns the frame
    /// whose publish time has come, if any.
    pub fn tick(&mut self, k: u64, g_wc: &RigidMotion) -> Option<Frame> {
        if self.capture_tick(self.next_capture) <= k {
            let seq = self.next_capture;
            self.next_capture += 1;
            self.frames_captured += 1;
            let g_co = crate::relative_pose(g_wc, &self.cfg.target_pose);
            let mut features = self.sense(&g_co);
            let mut capture_tick = k;
            let keep = self.inject(&mut capture_tick, &mut features);
            // Draw the frame's dropout after its pixels so the noise sequence does not depend
            // on the dropout setting.
            if self.cfg.frame_dropout > 0.0 && self.rng.uniform() < self.cfg.frame_dropout {
                self.frames_dropped += 1;
            } else if !keep {
                self.frames_lost_to_faults += 1;
            } else if self.pending.len() < self.pending.capacity() {
                let publish_tick = k + self.cfg.latency_ticks;
                self.last_sent = Some((capture_tick, features));
                self.pending.push_back(Frame {
                    seq,
                    capture_tick,
                    publish_tick,
                    features,
                });
            }
        }
        match self.pending.front() {
            Some(f) if f.publish_tick <= k => self.pending.pop_front(),
            _ => None,
        }
    }

    fn sense(&mut self, g_co: &RigidMotion) -> Features {
        let c = &self.cfg;
        let mut f = camera::project(&c.intrinsics, g_co, &c.target);
        for i in 0..f.n {
            if f.visibility[i] == Visibility::BehindCamera {
                continue;
            }
            if c.noise_px > 0.0 {
                f.f[i].x += c.noise_px * self.rng.normal();
                f.f[i].y += c.noise_px * self.rng.normal();
            }
            if c.quantisation_px > 0.0 {
                f.f[i] = f.f[i].map(|x| (x / c.quantisation_px).round() * c.quantisation_px);
            }
            f.visibility[i] = if c.intrinsics.in_image(&f.f[i]) {
                Visibility::Visible
            } else {
                Visibility::OutsideImage
            };
            if c.point_dropout > 0.0 && self.rng.uniform() < c.point_dropout {
                f.visibility[i] = Visibility::Dropped;
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn cfg(rate_hz: f64, latency_ticks: u64) -> CameraConfig {
        CameraConfig {
            intrinsics: Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).unwrap(),
            target: Target::new(&[
                Vector3::new(-0.05, -0.05, 0.0),
                Vector3::new(0.05, -0.05, 0.0),
                Vector3::new(0.05, 0.05, 0.0),
                Vector3::new(-0.05, 0.05, 0.0),
            ])
            .unwrap(),
            target_pose: RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5)),
            rate_hz,
            period_s: 1e-3,
            latency_ticks,
            noise_px: 0.0,
            quantisation_px: 0.0,
            frame_dropout: 0.0,
            point_dropout: 0.0,
            seed: 1,
        }
    }

    #[test]
    fn sixty_hertz_with_one_frame_of_latency() {
        let mut cam = Camera::new(cfg(60.0, 17));
        let mut published = Vec::new();
        for k in 0..1000 {
            if let Some(f) = cam.tick(k, &RigidMotion::identity()) {
                published.push(f);
            }
        }
        // Captures at ceil(n · 16.67 ms): 0, 17, 34, 50, 67, ...; each published 17 ticks later.
        assert_eq!(published[0].capture_tick, 0);
        assert_eq!(published[0].publish_tick, 17);
        assert_eq!(published[3].capture_tick, 50);
        assert_eq!(cam.frames_captured, 60);
        assert!(
            published
                .iter()
                .all(|f| f.publish_tick == f.capture_tick + 17)
        );
        assert_eq!(
            published.len(),
            59,
            "the 60th frame is still in flight at tick 999"
        );
    }

    #[test]
    fn noise_has_the_configured_spread_and_quantisation_rounds() {
        let mut c = cfg(1000.0, 0);
        c.noise_px = 0.5;
        let mut cam = Camera::new(c.clone());
        let exact = camera::project(&c.intrinsics, &c.target_pose, &c.target);
        let mut ss = 0.0;
        let n = 2000;
        for k in 0..n {
            let f = cam.tick(k, &RigidMotion::identity()).unwrap();
            ss += (f.features.f[0] - exact.f[0]).norm_squared();
        }
        let sigma = (ss / (2.0 * n as f64)).sqrt();
        assert!((sigma - 0.5).abs() < 0.03, "sigma {sigma}");
        c.quantisation_px = 1.0;
        let mut cam = Camera::new(c);
        let f = cam.tick(0, &RigidMotion::identity()).unwrap();
        assert!(
            f.features.f[..4]
                .iter()
                .all(|p| p.x.fract() == 0.0 && p.y.fract() == 0.0)
        );
    }

    /// `freeze-frame@0.1:0.05` at 100 Hz: the frames captured in [100, 150) are the last one
    /// before (captured at 90) again, features and capture tick, under new sequence numbers.
    #[test]
    fn a_frozen_camera_sends_its_last_frame_again() {
        let mut c = cfg(100.0, 0);
        c.noise_px = 0.5;
        let mut cam = Camera::new(c);
        let fault = runtime::faults::FaultSpec::parse("freeze-frame@0.1:0.05").unwrap();
        cam.set_faults(CameraFault::of(&[fault], 1e-3));
        let frames: Vec<Frame> = (0..200)
            .filter_map(|k| cam.tick(k, &RigidMotion::identity()))
            .collect();
        assert_eq!(frames.len(), 20);
        let last_real = frames[9].clone();
        assert_eq!(last_real.capture_tick, 90);
        for f in &frames[10..15] {
            assert_eq!((f.capture_tick, f.features.f), (90, last_real.features.f));
        }
        assert_eq!(
            frames.iter().map(|f| f.seq).collect::<Vec<_>>(),
            (0..20).collect::<Vec<_>>()
        );
        // After it: new captures, with new noise.
        assert_eq!(frames[15].capture_tick, 150);
        assert_ne!(frames[15].features.f, last_real.features.f);
    }

    #[test]
    fn dropout_loses_frames_and_points() {
        let mut c = cfg(1000.0, 0);
        c.frame_dropout = 0.3;
        c.point_dropout = 0.2;
        let mut cam = Camera::new(c);
        let (mut frames, mut points) = (0, 0);
        for k in 0..5000 {
            if let Some(f) = cam.tick(k, &RigidMotion::identity()) {
                frames += 1;
                points += f.features.valid_count();
            }
        }
        let fr = frames as f64 / 5000.0;
        let pr = points as f64 / (4.0 * frames as f64);
        assert!((fr - 0.7).abs() < 0.03, "frames kept {fr}");
        assert!((pr - 0.8).abs() < 0.03, "points kept {pr}");
        assert_eq!(cam.frames_dropped + frames as u64, 5000);
    }
}
