//! The nonlinear visual motion observer of eq. (17), corrected from image features through
//! `y = J†(f − f̄)` (eq. 23) and `u_e = K_e y` (eq. 30), held between frames. Step functions
//! with no clock, no I/O and no allocation per tick; `process` runs them as the `observer`
//! process of the loop.
//!
//! When frames stop, the estimate is predicted from the joint states alone. u_e = K_e y is
//! held for at most `correction_hold_ticks` after the frame that set it, then drops to zero:
//! y of eq. (23) is the error the frame measured, and eq. (17) with u_e held applies
//! K_e y t of correction after a time t, all of y at t = 1/K_e; held any longer, it corrects
//! an error nobody measured and the estimate drifts at the rate of the frozen u_e. With
//! u_e = 0, eq. (17) is the relative-motion model (13) itself, driven by the measured camera
//! velocity: the estimation error is carried along, not grown. After `lost_after_ticks`
//! without an accepted frame the estimate is [`VisionState::Lost`]; frames accepted again
//! bring it through [`VisionState::Settling`] (`settle_frames` in a row) back to tracking.
//! Frames that fail the residual gate `reinit_after` times in a row, when the estimate is
//! too far off for eq. (23)'s linearisation, re-initialise it from the frame itself
//! ([`model::pnp`]), provided the pose found explains the frame within the same gate.

pub mod process;

use model::ModelError;
use model::camera::{self, Features, Intrinsics, Measurement, Target};
use model::se3::{RigidMotion, exp_so3, so3_left_jacobian};
use nalgebra::{Vector3, Vector6};
pub use runtime::contract::VisionState;
use runtime::scenario::VelocityInput;

#[derive(Clone, Debug)]
pub struct ObserverConfig {
    pub intrinsics: Intrinsics,
    pub target: Target,
    /// Diagonal of K_e.
    pub k_e: Vector6<f64>,
    pub velocity_input: VelocityInput,
    pub condition_limit: f64,
    pub period_s: f64,
    pub latency_compensation: bool,
    /// How many past ticks are kept for latency compensation (≥ the latency in ticks + 1).
    pub history_ticks: usize,
    /// A frame whose residual after eq. (23) has an RMS above this (pixels) is an outlier and
    /// is rejected.
    pub max_residual_px: f64,
    /// `[vision]` in ticks: how long u_e acts after its frame, when the estimate is lost, the
    /// frames that settle it, the gate failures in a row that re-initialise it.
    pub vision: runtime::scenario::VisionTicks,
}

/// A camera frame as the observer receives it.
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    pub seq: u64,
    pub capture_tick: u64,
    pub features: &'a Features,
}

/// Why a frame was not used.
#[derive(Clone, Debug, PartialEq)]
pub enum Rejection {
    /// Eq. (23) refused it: too few points, rank-deficient or badly conditioned J, NaN.
    Measurement(ModelError),
    /// Captured before the oldest estimate the observer still remembers, or in the future.
    OutOfHistory { capture_tick: u64, now: u64 },
    /// The features do not fit any pose near the estimate: the residual RMS of eq. (23)'s
    /// linearised fit, or of the frame against the pose that fit gives, is far above the noise
    /// level.
    Residual { rms_px: f64, limit_px: f64 },
    /// Not captured after the last accepted frame: out of order after a link cut (the newer
    /// frame's correction already stands), or the same capture sent again (a frozen camera).
    Stale { capture_tick: u64, newest: u64 },
}

/// What the observer publishes each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub tick: u64,
    /// (p̄, R̄), the estimate of g_co.
    pub pose: RigidMotion,
    /// u_e = K_e y, held until the next accepted frame.
    pub u_e: Vector6<f64>,
    /// The last accepted frame's sequence number, if any.
    pub frame_seq: Option<u64>,
    /// Ticks since the capture of the last accepted frame (since the observer's first tick
    /// before any).
    pub age_ticks: u64,
    pub vision: VisionState,
    /// Re-initialisations from a frame so far.
    pub reinitialisations: u64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Past {
    pose: RigidMotion,
    /// ∫ u_e dt from t = 0 to this tick.
    ue_integral: Vector6<f64>,
}

#[derive(Clone, Debug)]
pub struct Observer {
    cfg: ObserverConfig,
    tick: u64,
    /// The first tick of the history (0, or where a restarted observer joined).
    first_tick: u64,
    pose: RigidMotion,
    u_e: Vector6<f64>,
    ue_integral: Vector6<f64>,
    history: Vec<Past>,
    frame_seq: Option<u64>,
    /// The tick u_e was last set at (by an accepted frame).
    u_e_since: u64,
    /// The capture tick of the last accepted frame.
    last_capture: Option<u64>,
    vision: VisionState,
    /// Frames accepted in a row while settling; frames failing the gate in a row.
    settled_in_row: u32,
    gate_failures_in_row: u32,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    pub reinitialisations: u64,
    pub last_measurement: Option<Measurement>,
    /// The largest residual RMS of any frame so far (pixels).
    pub max_residual_seen: f64,
}

impl Observer {
    /// Starts at tick 0 from the estimate `g0`, with u_e = 0.
    pub fn new(cfg: ObserverConfig, g0: RigidMotion) -> Self {
        let n = cfg.history_ticks.max(1);
        let mut history = vec![Past::default(); n];
        history[0] = Past {
            pose: g0,
            ue_integral: Vector6::zeros(),
        };
        Self {
            cfg,
            tick: 0,
            first_tick: 0,
            pose: g0,
            u_e: Vector6::zeros(),
            ue_integral: Vector6::zeros(),
            history,
            frame_seq: None,
            u_e_since: 0,
            last_capture: None,
            vision: VisionState::Tracking,
            settled_in_row: 0,
            gate_failures_in_row: 0,
            frames_accepted: 0,
            frames_rejected: 0,
            reinitialisations: 0,
            last_measurement: None,
            max_residual_seen: 0.0,
        }
    }

    /// Starts again at `tick` from the current estimate (a restarted observer joins a run
    /// under way): no propagation over the ticks it did not see, the history holds only this
    /// tick, so frames captured before it are out of history and rejected.
    pub fn restart_at(&mut self, tick: u64) {
        self.tick = tick;
        self.first_tick = tick;
        self.u_e_since = tick;
        self.last_capture = None;
        let n = self.history.len();
        self.history[(tick as usize) % n] = Past {
            pose: self.pose,
            ue_integral: self.ue_integral,
        };
    }

    pub fn config(&self) -> &ObserverConfig {
        &self.cfg
    }

    pub fn estimate(&self) -> Estimate {
        Estimate {
            tick: self.tick,
            pose: self.pose,
            u_e: self.u_e,
            frame_seq: self.frame_seq,
            age_ticks: self.age_ticks(),
            vision: self.vision,
            reinitialisations: self.reinitialisations,
        }
    }

    /// Ticks since the capture of the last accepted frame.
    pub fn age_ticks(&self) -> u64 {
        self.tick - self.last_capture.unwrap_or(self.first_tick).min(self.tick)
    }

    /// The vision state as of now: lost once the estimate is older than `lost_after`.
    fn update_vision(&mut self) {
        if self.age_ticks() > self.cfg.vision.lost_after {
            self.vision = VisionState::Lost;
            self.settled_in_row = 0;
        }
    }

    /// Eq. (17) over one period, t_k → t_{k+1}, with the camera velocity `u_c` and u_e held.
    /// Exact for held inputs: `R̄ ← exp(−ω̂_c h) R̄ exp(û_eω h)`, and p̄ by the variation of
    /// constants of `ṗ̄ = −ω̂_c p̄ + (u_ep − v_c)`. A non-finite u_c is taken as zero.
    pub fn propagate(&mut self, u_c: &Vector6<f64>) {
        let h = self.cfg.period_s;
        if self.tick - self.u_e_since.min(self.tick) >= self.cfg.vision.correction_hold {
            // The held correction has applied all the error its frame measured.
            self.u_e = Vector6::zeros();
        }
        let u_c = if u_c.iter().all(|x| x.is_finite()) {
            *u_c
        } else {
            Vector6::zeros()
        };
        let v = Vector3::new(u_c[0], u_c[1], u_c[2]);
        let w = Vector3::new(u_c[3], u_c[4], u_c[5]);
        let uep = Vector3::new(self.u_e[0], self.u_e[1], self.u_e[2]);
        let uew = Vector3::new(self.u_e[3], self.u_e[4], self.u_e[5]);
        let a = -w * h;
        let e = exp_so3(&a);
        let p = e * self.pose.p + so3_left_jacobian(&a) * ((uep - v) * h);
        let r = e * self.pose.r * exp_so3(&(uew * h));
        self.pose = RigidMotion::new(p, r);
        self.ue_integral += self.u_e * h;
        self.tick += 1;
        let n = self.history.len();
        self.history[(self.tick as usize) % n] = Past {
            pose: self.pose,
            ue_integral: self.ue_integral,
        };
        self.update_vision();
    }

    /// Eq. (23) on a frame, and the new u_e = K_e y. A rejected frame leaves u_e as it was.
    ///
    /// With latency compensation the frame is compared with the estimate at its capture tick,
    /// and the correction applied since (∫u_e) is subtracted, so a late frame neither compares
    /// features with an estimate that has moved on, nor asks again for a correction already made.
    pub fn correct(&mut self, frame: &FrameInput<'_>) -> Result<Measurement, Rejection> {
        let r = self.try_correct(frame);
        match &r {
            Ok(_) => {
                self.gate_failures_in_row = 0;
                self.settled_in_row = self.settled_in_row.saturating_add(1);
                if self.vision == VisionState::Lost {
                    self.vision = VisionState::Settling;
                }
                if self.vision == VisionState::Settling
                    && self.settled_in_row >= self.cfg.vision.settle_frames
                {
                    self.vision = VisionState::Tracking;
                }
            }
            Err(e) => {
                self.frames_rejected += 1;
                self.settled_in_row = 0;
                if matches!(e, Rejection::Residual { .. }) {
                    self.gate_failures_in_row += 1;
                    if self.gate_failures_in_row >= self.cfg.vision.reinit_after {
                        self.reinitialise(frame);
                    }
                }
            }
        }
        self.update_vision();
        r
    }

    /// Eq. (23) on a frame and the new u_e; counts nothing but an acceptance.
    fn try_correct(&mut self, frame: &FrameInput<'_>) -> Result<Measurement, Rejection> {
        // Not captured after the last frame taken: out of order (a link cut), or the same
        // capture again (a frozen camera); either way it says nothing new, and taking it
        // would make vision look fresh.
        if let Some(newest) = self.last_capture
            && frame.capture_tick <= newest
        {
            return Err(Rejection::Stale {
                capture_tick: frame.capture_tick,
                newest,
            });
        }
        let n = self.history.len() as u64;
        let (pose, applied) = if self.cfg.latency_compensation {
            if !self.remembers(frame.capture_tick) {
                return Err(Rejection::OutOfHistory {
                    capture_tick: frame.capture_tick,
                    now: self.tick,
                });
            }
            let past = &self.history[(frame.capture_tick % n) as usize];
            (past.pose, self.ue_integral - past.ue_integral)
        } else {
            (self.pose, Vector6::zeros())
        };
        match camera::measurement(
            &self.cfg.intrinsics,
            &pose,
            &self.cfg.target,
            frame.features,
            self.cfg.condition_limit,
        ) {
            Ok(m) => {
                // The linearised fit's residual, and the frame against the pose the fit says
                // it shows: a frame far from the estimate can fit eq. (23)'s linear model
                // well and still point at a pose that does not reproduce it.
                let far = camera::reprojection_rms_px(
                    &self.cfg.intrinsics,
                    &camera::corrected(&pose, &m.y),
                    &self.cfg.target,
                    frame.features,
                );
                let rms_px = m.residual_rms_px.max(far);
                self.max_residual_seen = self.max_residual_seen.max(rms_px);
                if !(rms_px <= self.cfg.max_residual_px) {
                    return Err(Rejection::Residual {
                        rms_px,
                        limit_px: self.cfg.max_residual_px,
                    });
                }
                let y = m.y - applied;
                self.u_e = self.cfg.k_e.component_mul(&y);
                self.u_e_since = self.tick;
                self.frame_seq = Some(frame.seq);
                self.last_capture = Some(frame.capture_tick);
                self.frames_accepted += 1;
                self.last_measurement = Some(m);
                Ok(m)
            }
            Err(e) => Err(Rejection::Measurement(e)),
        }
    }

    /// Whether the history still holds the estimate of `tick`.
    fn remembers(&self, tick: u64) -> bool {
        let n = self.history.len() as u64;
        tick <= self.tick && self.tick - tick < n && tick >= self.first_tick
    }

    /// The estimate re-initialised from `frame`: the pose its points give at its capture tick
    /// ([`model::pnp`]), carried to now by the motion the estimate has made since (g ← Δ g_f
    /// with Δ = ḡ(now) ḡ(capture)⁻¹, the camera's own motion while u_e is zero), and the
    /// history from the capture tick on rewritten the same way, so that later frames compare
    /// with it. Refused (nothing changes) when the pose does not explain the frame within the
    /// residual gate, or the capture tick is out of history. Then the estimate settles again.
    fn reinitialise(&mut self, frame: &FrameInput<'_>) {
        if !self.remembers(frame.capture_tick) {
            return;
        }
        let Ok(found) =
            model::pnp::pose_from_points(&self.cfg.intrinsics, &self.cfg.target, frame.features)
        else {
            return;
        };
        if found.residual_rms_px > self.cfg.max_residual_px {
            return;
        }
        let n = self.history.len() as u64;
        let at_capture = self.history[(frame.capture_tick % n) as usize].pose;
        let back = at_capture.inverse();
        for k in frame.capture_tick..=self.tick {
            let slot = &mut self.history[(k % n) as usize];
            slot.pose = slot.pose.compose(&back).compose(&found.pose);
            // No correction counts as applied since: the new estimate owes nothing to it.
            slot.ue_integral = self.ue_integral;
        }
        self.pose = self.history[(self.tick % n) as usize].pose;
        self.u_e = Vector6::zeros();
        self.u_e_since = self.tick;
        self.last_capture = Some(frame.capture_tick);
        self.frame_seq = Some(frame.seq);
        self.gate_failures_in_row = 0;
        self.settled_in_row = 0;
        self.vision = VisionState::Settling;
        self.reinitialisations += 1;
    }
}

/// The velocity to hold over [t_{k−1}, t_k]: with measured input, the mean of the camera body
/// velocities J_b q̇ at both ends (second-order accurate); with commanded input, the u_c the
/// controller sent at t_{k−1}, as in the paper.
pub fn interval_velocity(
    input: VelocityInput,
    measured_prev: &Vector6<f64>,
    measured_now: &Vector6<f64>,
    commanded_prev: &Vector6<f64>,
) -> Vector6<f64> {
    match input {
        VelocityInput::Measured => (measured_prev + measured_now) * 0.5,
        VelocityInput::Commanded => *commanded_prev,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::se3::{rot_x, rot_z};

    fn cfg() -> ObserverConfig {
        ObserverConfig {
            intrinsics: Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).unwrap(),
            target: Target::new(&[
                Vector3::new(-0.05, -0.05, 0.0),
                Vector3::new(0.05, -0.05, 0.0),
                Vector3::new(0.05, 0.05, 0.0),
                Vector3::new(-0.05, 0.05, 0.0),
                Vector3::new(0.01, 0.03, 0.0),
            ])
            .unwrap(),
            k_e: Vector6::repeat(20.0),
            velocity_input: VelocityInput::Measured,
            condition_limit: 1e6,
            period_s: 1e-3,
            latency_compensation: true,
            history_ticks: 64,
            max_residual_px: 10.0,
            vision: runtime::scenario::VisionTicks {
                correction_hold: 50,
                lost_after: 200,
                safe_stop_after: 6000,
                settle_frames: 3,
                reinit_after: 3,
            },
        }
    }

    /// The true relative motion under a held camera velocity, integrated independently by
    /// many small Euler steps of eq. (13).
    fn true_motion(g: &RigidMotion, u: &Vector6<f64>, h: f64) -> RigidMotion {
        let n = 10_000;
        let dt = h / n as f64;
        let v = Vector3::new(u[0], u[1], u[2]);
        let w = Vector3::new(u[3], u[4], u[5]);
        let mut p = g.p;
        let mut r = g.r;
        for _ in 0..n {
            p += (-v - w.cross(&p)) * dt;
            r = exp_so3(&(-w * dt)) * r;
        }
        RigidMotion::new(p, r)
    }

    #[test]
    fn propagation_matches_the_relative_motion_model() {
        // With u_e = 0, eq. (17) is eq. (13): the estimate moves as the true pose would.
        let g0 = RigidMotion::new(Vector3::new(0.02, -0.01, 0.5), rot_x(0.1));
        let mut o = Observer::new(cfg(), g0);
        let u = Vector6::new(0.1, -0.05, 0.2, 0.3, -0.2, 0.5);
        o.propagate(&u);
        let t = true_motion(&g0, &u, 1e-3);
        assert!((o.estimate().pose.p - t.p).norm() < 1e-9);
        assert!((o.estimate().pose.r - t.r).norm() < 1e-9);
    }

    #[test]
    fn pure_translation_error_gives_a_pure_translation_correction() {
        let truth = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let est = RigidMotion::translation(Vector3::new(1e-3, 0.0, 0.5));
        let c = cfg();
        let f = camera::project(&c.intrinsics, &truth, &c.target);
        let mut o = Observer::new(c, est);
        let m = o
            .correct(&FrameInput {
                seq: 0,
                capture_tick: 0,
                features: &f,
            })
            .unwrap();
        // y ≈ e_e = (p − p̄, e_R(R̄ᵀR)) = (−1 mm, 0, 0, 0, 0, 0), to second order.
        assert!(
            (m.y - Vector6::new(-1e-3, 0.0, 0.0, 0.0, 0.0, 0.0)).norm() < 1e-5,
            "{}",
            m.y
        );
        assert!((o.estimate().u_e - m.y * 20.0).norm() < 1e-12);
    }

    #[test]
    fn the_observer_converges_on_a_static_scene() {
        // A camera at rest: the estimate converges to the truth at rate K_e = 20/s; after
        // 1.5 s the 4 cm error is down by e^-30.
        let c = cfg();
        let truth = RigidMotion::new(Vector3::new(0.01, 0.0, 0.5), rot_z(0.2));
        let f = camera::project(&c.intrinsics, &truth, &c.target);
        let est = RigidMotion::new(
            truth.p + Vector3::new(0.02, -0.01, 0.03),
            truth.r * rot_x(0.1),
        );
        let mut o = Observer::new(c, est);
        for k in 0..1500 {
            o.correct(&FrameInput {
                seq: k,
                capture_tick: k,
                features: &f,
            })
            .unwrap();
            o.propagate(&Vector6::zeros());
        }
        let g = o.estimate().pose;
        assert!((g.p - truth.p).norm() < 1e-8, "{}", (g.p - truth.p).norm());
        assert!(model::se3::log_so3(&(g.r.transpose() * truth.r)).norm() < 1e-8);
    }

    #[test]
    fn frames_with_too_few_points_are_rejected_and_counted() {
        let c = cfg();
        let truth = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let mut f = camera::project(&c.intrinsics, &truth, &c.target);
        f.visibility[0] = camera::Visibility::Dropped;
        f.visibility[1] = camera::Visibility::OutsideImage;
        let mut o = Observer::new(c, truth);
        let e = o
            .correct(&FrameInput {
                seq: 3,
                capture_tick: 0,
                features: &f,
            })
            .unwrap_err();
        assert_eq!(
            e,
            Rejection::Measurement(ModelError::TooFewPoints { usable: 3, min: 4 })
        );
        assert_eq!(o.frames_rejected, 1);
        assert_eq!(o.estimate().u_e, Vector6::zeros());
        assert_eq!(o.estimate().frame_seq, None);
    }

    #[test]
    fn a_frame_older_than_the_history_is_rejected() {
        let c = cfg();
        let truth = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let f = camera::project(&c.intrinsics, &truth, &c.target);
        let mut o = Observer::new(c, truth);
        for _ in 0..100 {
            o.propagate(&Vector6::zeros());
        }
        let e = o
            .correct(&FrameInput {
                seq: 0,
                capture_tick: 10,
                features: &f,
            })
            .unwrap_err();
        assert_eq!(
            e,
            Rejection::OutOfHistory {
                capture_tick: 10,
                now: 100
            }
        );
    }

    /// A frame as the camera delivers it: captured at `capture`, published `latency` later.
    struct Sent {
        seq: u64,
        capture: u64,
        features: Features,
    }

    /// A camera moving at a held body velocity over a static target, a 60 Hz camera with one
    /// frame of latency and 0.5 px of noise; the link to the observer is cut for 3 s. After
    /// the cut the observer gets the backlog of those 3 s in a burst: every joint state (the velocity
    /// of each tick) and the frames of the cut, late, once in their order and once in reverse,
    /// with each state repeated (a stale duplicate). Against the true pose, integrated apart,
    /// the estimate must stay within the residual gate at every tick and be back within a
    /// millimetre once frames flow again. With u_e held through the cut (the old observer) it
    /// drifts past the gate and every frame after is rejected.
    #[test]
    fn a_backlog_after_a_cut_keeps_the_estimate_within_the_gate() {
        for reversed in [false, true] {
            let mut c = cfg();
            c.k_e = Vector6::repeat(10.0);
            c.history_ticks = 17 + 17 + 2;
            c.vision.correction_hold = 100;
            let gate = c.max_residual_px;
            let (intr, target) = (c.intrinsics, c.target);
            let u = Vector6::new(0.01, -0.01, 0.005, 0.02, -0.02, 0.2);
            let truth0 = RigidMotion::new(Vector3::new(0.01, -0.02, 0.5), rot_z(0.1));
            let start = RigidMotion::new(
                truth0.p + Vector3::new(0.004, -0.003, 0.005),
                truth0.r * rot_x(0.01),
            );
            let mut o = Observer::new(c, start);
            let (cut_from, cut_to, end) = (300u64, 3300u64, 4300u64);
            let mut truth = vec![truth0];
            for k in 0..end {
                let g = true_motion(&truth[k as usize], &u, 1e-3);
                truth.push(g);
            }
            // 0.5 px of noise (a sum of uniforms from a fixed LCG).
            let mut state = 12345u64;
            let mut noise = move || {
                let mut x = 0.0;
                for _ in 0..12 {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    x += (state >> 11) as f64 / (1u64 << 53) as f64;
                }
                0.5 * (x - 6.0)
            };
            let frames: Vec<Sent> = (0..)
                .map(|n: u64| (n * 1000).div_ceil(60))
                .take_while(|&cap| cap + 17 <= end)
                .enumerate()
                .map(|(n, capture)| {
                    let mut features = camera::project(&intr, &truth[capture as usize], &target);
                    for p in features.f[..features.n].iter_mut() {
                        *p += nalgebra::Vector2::new(noise(), noise());
                    }
                    Sent {
                        seq: n as u64,
                        capture,
                        features,
                    }
                })
                .collect();
            let within_gate = |o: &Observer, k: u64| {
                let f = camera::project(&intr, &truth[k as usize], &target);
                let rms = camera::reprojection_rms_px(&intr, &o.estimate().pose, &target, &f);
                assert!(
                    rms <= gate,
                    "reversed {reversed}: tick {k}: the estimate is {rms:.1} px off the truth (gate {gate} px)"
                );
            };
            let step = |o: &mut Observer, k: u64, sent: &[&Sent]| {
                while o.estimate().tick < k {
                    o.propagate(&u);
                }
                for f in sent {
                    let _ = o.correct(&FrameInput {
                        seq: f.seq,
                        capture_tick: f.capture,
                        features: &f.features,
                    });
                }
            };
            let published_at = |k: u64| frames.iter().filter(move |f| f.capture + 17 == k);
            for k in 0..cut_from {
                let sent: Vec<&Sent> = published_at(k).collect();
                step(&mut o, k, &sent);
                if k >= 200 {
                    within_gate(&o, k);
                }
            }
            // The backlog: the cut's states one after another, each twice; the cut's frames
            // with its last state.
            let mut late: Vec<&Sent> = frames
                .iter()
                .filter(|f| (cut_from..cut_to).contains(&(f.capture + 17)))
                .collect();
            if reversed {
                late.reverse();
            }
            for k in cut_from..cut_to {
                let sent: &[&Sent] = if k + 1 == cut_to { &late } else { &[] };
                step(&mut o, k, sent);
                step(&mut o, k - 1, &[]);
                within_gate(&o, k);
            }
            assert_ne!(
                o.estimate().vision,
                VisionState::Tracking,
                "reversed {reversed}"
            );
            for k in cut_to..end {
                let sent: Vec<&Sent> = published_at(k).collect();
                step(&mut o, k, &sent);
                within_gate(&o, k);
            }
            let e = &o.estimate();
            assert_eq!(e.vision, VisionState::Tracking, "reversed {reversed}");
            let off = (e.pose.p - truth[(end - 1) as usize].p).norm();
            assert!(off < 1e-3, "reversed {reversed}: {off} m off at the end");
        }
    }

    /// Frames out of order (after a link cut): one captured before the last accepted frame is
    /// refused as stale and changes nothing; the next newer one is taken.
    #[test]
    fn a_frame_older_than_the_last_accepted_one_is_refused() {
        let c = cfg();
        let truth = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let f = camera::project(&c.intrinsics, &truth, &c.target);
        let est = RigidMotion::translation(Vector3::new(0.002, 0.0, 0.5));
        let mut o = Observer::new(c, est);
        for _ in 0..30 {
            o.propagate(&Vector6::zeros());
        }
        let frame = |seq, capture_tick| FrameInput {
            seq,
            capture_tick,
            features: &f,
        };
        o.correct(&frame(2, 20)).unwrap();
        let before = o.estimate();
        let e = o.correct(&frame(1, 10)).unwrap_err();
        assert_eq!(
            e,
            Rejection::Stale {
                capture_tick: 10,
                newest: 20
            }
        );
        assert_eq!(o.estimate(), before);
        assert_eq!((o.frames_accepted, o.frames_rejected), (1, 1));
        // The same capture again (a frozen camera), under a new sequence number: refused too.
        assert_eq!(
            o.correct(&frame(4, 20)).unwrap_err(),
            Rejection::Stale {
                capture_tick: 20,
                newest: 20
            }
        );
        assert_eq!(o.estimate(), before);
        assert_eq!((o.frames_accepted, o.frames_rejected), (1, 2));
        o.correct(&frame(3, 25)).unwrap();
        assert_eq!(o.estimate().frame_seq, Some(3));
    }

    #[test]
    fn a_restarted_observer_uses_only_frames_from_its_own_ticks() {
        let c = cfg();
        let truth = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let f = camera::project(&c.intrinsics, &truth, &c.target);
        let est = RigidMotion::translation(Vector3::new(0.01, 0.0, 0.5));
        let mut o = Observer::new(c, est);
        o.restart_at(5000);
        assert_eq!(o.estimate().tick, 5000);
        assert_eq!(o.estimate().pose, est);
        // Captured before the restart: the ring slot exists but holds no estimate of that tick.
        let e = o
            .correct(&FrameInput {
                seq: 1,
                capture_tick: 4990,
                features: &f,
            })
            .unwrap_err();
        assert_eq!(
            e,
            Rejection::OutOfHistory {
                capture_tick: 4990,
                now: 5000
            }
        );
        o.propagate(&Vector6::zeros());
        let m = o
            .correct(&FrameInput {
                seq: 2,
                capture_tick: 5000,
                features: &f,
            })
            .unwrap();
        // Compared with the estimate at 5000 (1 cm off in x), not with anything older.
        assert!((m.y[0] + 0.01).abs() < 1e-4, "{}", m.y);
        assert_eq!(o.estimate().tick, 5001);
    }
}

/// The observer as one node of the loop (what the `observer` binary wraps).
#[derive(Clone, Debug)]
pub struct ObserverStepper {
    pub observer: Observer,
    /// The nominal kinematics for the measured camera velocity J_b q̇ (Puma only).
    nominal: Option<model::robot::Model>,
    prev_measured: Vector6<f64>,
}

impl ObserverStepper {
    pub fn from_scenario(scenario: &runtime::scenario::Scenario) -> Self {
        let o = &scenario.spec.observer;
        let frame_ticks = scenario.max_ticks_between_frames() as usize;
        let cfg = ObserverConfig {
            intrinsics: scenario.intrinsics,
            target: scenario.target,
            k_e: scenario.k_e(),
            velocity_input: o.velocity_input,
            condition_limit: o.condition_limit,
            period_s: scenario.period_s,
            latency_compensation: o.latency_compensation,
            history_ticks: scenario.latency_ticks() as usize + frame_ticks + 2,
            max_residual_px: o.max_residual_px,
            vision: scenario.vision_ticks(),
        };
        Self {
            observer: Observer::new(cfg, scenario.initial_estimate),
            nominal: scenario.arm.as_ref().map(|a| a.nominal),
            prev_measured: Vector6::zeros(),
        }
    }

    /// The camera body velocity J_b(q) q̇ on the nominal kinematics (zero for the free camera,
    /// whose observer uses the commanded velocity).
    pub fn measured_velocity(
        &self,
        q: &model::robot::JointVector,
        qd: &model::robot::JointVector,
    ) -> Vector6<f64> {
        match &self.nominal {
            Some(m) => match m.kinematics(q) {
                Ok(kin) => kin.body_jacobian() * qd,
                Err(_) => Vector6::zeros(),
            },
            None => Vector6::zeros(),
        }
    }

    /// Joins a run under way at `tick` (a restarted observer): the scenario's initial
    /// estimate, placed at this tick, with the velocity measured now as the interval's start.
    pub fn rejoin(
        &mut self,
        tick: u64,
        q: &model::robot::JointVector,
        qd: &model::robot::JointVector,
    ) {
        self.observer.restart_at(tick);
        self.prev_measured = self.measured_velocity(q, qd);
    }

    /// Tick k: propagate from k−1 (for k > 0) with the velocity of [`interval_velocity`],
    /// then correct from the frames that arrived (normally none or one), in order.
    /// `commanded_prev` is the u_c of tick k−1. Returns the estimate and how many of the
    /// frames were accepted.
    pub fn on_tick(
        &mut self,
        tick: u64,
        q: &model::robot::JointVector,
        qd: &model::robot::JointVector,
        commanded_prev: &Vector6<f64>,
        frames: &[FrameInput<'_>],
    ) -> (Estimate, usize) {
        let measured = self.measured_velocity(q, qd);
        let input = if self.nominal.is_some() {
            self.observer.config().velocity_input
        } else {
            VelocityInput::Commanded
        };
        while self.observer.estimate().tick < tick {
            let u = interval_velocity(input, &self.prev_measured, &measured, commanded_prev);
            self.observer.propagate(&u);
        }
        self.prev_measured = measured;
        let accepted = frames
            .iter()
            .filter(|f| self.observer.correct(f).is_ok())
            .count();
        (self.observer.estimate(), accepted)
    }
}
