//! The controller: the passivity-based visual feedback law u_c = K_c B(p_d) e_c (eq. 30) and
//! the robust torque law τ = Y θ0 + u_ξ (eqs. 38, 44) on the nominal parameters, with the
//! saturation-type auxiliary input u_s; optionally θ0 replaced by an estimate θ̂ that the
//! Slotine–Li update θ̂̇ = −Γ Yᵀξ moves within a box ([`adapt`]). The step is a pure function
//! (no clock, no I/O); [`ControllerStepper`] keeps θ̂ between ticks; `process` runs it as the
//! `controller` process of the loop.

pub mod process;

use model::robot::{JointVector, Model, Theta, jacobian_inverse};
use model::se3::{RigidMotion, b_matrix, e_r, hat, sk, vee};
use nalgebra::{Matrix3, Vector3, Vector6};
use runtime::scenario::{Adaptation, VelocityInput};

#[derive(Clone, Debug)]
pub struct ControllerConfig {
    /// The nominal model (θ0 and the kinematics with the camera mount).
    pub nominal: Model,
    /// g_d = (p_d, R_d).
    pub goal: RigidMotion,
    /// Diagonals of K_c and K_ξ.
    pub k_c: Vector6<f64>,
    pub k_xi: JointVector,
    pub robust: bool,
    pub rho: Theta,
    pub epsilon: Theta,
    pub torque_limit: JointVector,
    pub jacobian_condition_limit: f64,
    pub hold_damping: JointVector,
    /// The camera velocity the observer uses; ė_c follows the same equations (17).
    pub velocity_input: VelocityInput,
    /// The parameter update, if any, and the period it integrates over (s).
    pub adaptation: Option<Adaptation>,
    pub period_s: f64,
    /// A redundant arm's (n > 6) null-space task: q̇_r gets `N k_n (q_rest − q)`.
    pub null_space: NullSpace,
    /// A joint closer than this (rad) to a limit of the nominal model is not driven further.
    pub joint_limit_margin: f64,
    /// λ (1/s) of the posture hold: q̇_r = −λ (q − q_hold).
    pub posture_gain: f64,
}

/// The null-space term of a redundant arm's reference velocity: damping of the self-motion
/// toward a rest posture, `z = k_n (q_rest − q)` projected by `N = 1 − J_b⁺ J_b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NullSpace {
    /// k_n (1/s).
    pub gain: f64,
    pub rest: JointVector,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerInput {
    pub q: JointVector,
    pub qd: JointVector,
    /// (p̄, R̄) from the observer.
    pub estimate: RigidMotion,
    /// The observer's u_e (held since its last frame).
    pub u_e: Vector6<f64>,
    /// Whether the estimate rests on frames; anything but tracking holds the posture.
    pub vision: VisionState,
}

/// Which law made the torque: the contract's code ([`runtime::contract::ControllerMode`]);
/// `StaleHold` is the node's, when no fresh estimate came.
pub use runtime::contract::ControllerMode;
pub use runtime::contract::VisionState;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerOutput {
    pub tau: JointVector,
    pub mode: ControllerMode,
    /// Some torque was clipped to its limit.
    pub saturated: bool,
    pub u_c: Vector6<f64>,
    pub e_c: Vector6<f64>,
    pub xi: JointVector,
    pub qd_r: JointVector,
    pub qdd_r: JointVector,
    /// Yᵀξ and u_s of eq. (44).
    pub y_transpose_xi: Theta,
    pub u_s: Theta,
    /// The parameters the torque was computed with: θ0, or the update's θ̂ of this tick.
    pub theta_hat: Theta,
    /// The 1-norm condition number of J_b.
    pub jacobian_condition: f64,
}

impl ControllerOutput {
    fn hold(tau: JointVector, mode: ControllerMode, condition: f64) -> Self {
        Self {
            tau,
            mode,
            saturated: false,
            u_c: Vector6::zeros(),
            e_c: Vector6::zeros(),
            xi: JointVector::zeros(),
            qd_r: JointVector::zeros(),
            qdd_r: JointVector::zeros(),
            y_transpose_xi: Theta::zeros(),
            u_s: Theta::zeros(),
            theta_hat: Theta::zeros(),
            jacobian_condition: condition,
        }
    }
}

/// One period of the parameter update: θ̂ ← clip(θ̂ − h Γ s, lower, upper), s = Yᵀξ, component
/// by component. With Γ diagonal, clipping to the box is the Γ⁻¹-weighted projection onto it,
/// so for a true θ inside the box ½θ̃ᵀΓ⁻¹θ̃ never grows by the clipping.
pub fn adapt(adaptation: &Adaptation, theta_hat: &mut Theta, y_transpose_xi: &Theta, h: f64) {
    for i in 0..theta_hat.len() {
        let next = theta_hat[i] - h * adaptation.gamma[i] * y_transpose_xi[i];
        theta_hat[i] = next.clamp(adaptation.lower[i], adaptation.upper[i]);
    }
}

/// `e_c = [p̄ − p_d; e_R(R̄ R_dᵀ)]`, eq. (18) on the estimate.
pub fn e_c(estimate: &RigidMotion, goal: &RigidMotion) -> Vector6<f64> {
    let p = estimate.p - goal.p;
    let r = e_r(&(estimate.r * goal.r.transpose()));
    Vector6::new(p.x, p.y, p.z, r.x, r.y, r.z)
}

/// u_s of eq. (44), component by component: `−ρ_i sgn(s_i)` outside the boundary layer
/// `|s_i| > ε_i`, `−(ρ_i/ε_i) s_i` inside, with `s = Yᵀξ`.
pub fn u_s(y_transpose_xi: &Theta, rho: &Theta, epsilon: &Theta) -> Theta {
    Theta::from_fn(|i, _| {
        let s = y_transpose_xi[i];
        if s.abs() > epsilon[i] {
            -rho[i] * s.signum()
        } else {
            -rho[i] / epsilon[i] * s
        }
    })
}

/// The time derivative of e_c along the observer's equations (17), with the camera moving at
/// `u_cam` and the correction `u_e`:
/// `ṗ̄ = −v + p̄̂ ω + u_ep`, `Ṙ̄ = −ω̂ R̄ + R̄ û_eω`, `d/dt e_R(X) = (sk Ẋ)^∨` for X = R̄ R_dᵀ.
pub fn e_c_dot(
    estimate: &RigidMotion,
    goal: &RigidMotion,
    u_cam: &Vector6<f64>,
    u_e: &Vector6<f64>,
) -> Vector6<f64> {
    let v = Vector3::new(u_cam[0], u_cam[1], u_cam[2]);
    let w = Vector3::new(u_cam[3], u_cam[4], u_cam[5]);
    let uep = Vector3::new(u_e[0], u_e[1], u_e[2]);
    let uew = Vector3::new(u_e[3], u_e[4], u_e[5]);
    let pd = -v + estimate.p.cross(&w) + uep;
    let rdot: Matrix3<f64> = -hat(&w) * estimate.r + estimate.r * hat(&uew);
    let xd = rdot * goal.r.transpose();
    let ed = vee(&sk(&xd));
    Vector6::new(pd.x, pd.y, pd.z, ed.x, ed.y, ed.z)
}

impl ControllerConfig {
    /// Gravity compensation plus joint damping on the nominal model: the safe torque.
    pub fn hold_torque(&self, q: &JointVector, qd: &JointVector) -> JointVector {
        match self.nominal.kinematics(q) {
            Ok(kin) => {
                let g = kin.gravity();
                let d = if qd.iter().all(|x| x.is_finite()) {
                    self.hold_damping.component_mul(qd)
                } else {
                    JointVector::zeros()
                };
                self.saturate(&(g - d)).0
            }
            Err(_) => JointVector::zeros(),
        }
    }

    fn saturate(&self, tau: &JointVector) -> (JointVector, bool) {
        let mut out = *tau;
        let mut hit = false;
        for j in 0..self.nominal.dof() {
            let l = self.torque_limit[j];
            if out[j].abs() > l {
                out[j] = out[j].clamp(-l, l);
                hit = true;
            }
        }
        (out, hit)
    }

    /// The posture hold: the robust law (38), (44) about a fixed joint posture, with the
    /// reference velocity `q̇_r = −λ (q − q_hold)`, `q̈_r = −λ q̇` in place of the visual one:
    /// `τ = Y θ − K_ξ ξ + Y u_s`, `ξ = q̇ − q̇_r`. With W = ½ξᵀMξ, Ẇ = −ξᵀK_ξξ + (Yᵀξ)ᵀ(θ̃ + u_s),
    /// the same ultimate bound in ξ as Theorem 1's, so q settles near q_hold whatever the
    /// parameter error within ρ. (Gravity compensation plus damping would let the arm sink at
    /// the rate of the gravity error over the damping: about 0.3 rad/s on the Puma's shoulder
    /// with the 20 % mass error of puma-eye-in-hand.)
    pub fn posture_hold(
        &self,
        (q, qd): (&JointVector, &JointVector),
        theta: &Theta,
        q_hold: &JointVector,
        mode: ControllerMode,
    ) -> ControllerOutput {
        if !q.iter().chain(qd.iter()).all(|x| x.is_finite()) {
            return ControllerOutput::hold(
                self.hold_torque(q, qd),
                ControllerMode::InvalidInput,
                f64::NAN,
            );
        }
        let Ok(kin) = self.nominal.kinematics(q) else {
            return ControllerOutput::hold(
                JointVector::zeros(),
                ControllerMode::InvalidInput,
                f64::NAN,
            );
        };
        let n = self.nominal.dof();
        let mask = |v: JointVector| JointVector::from_fn(|j, _| if j < n { v[j] } else { 0.0 });
        let qd_r = mask((q_hold - q) * self.posture_gain);
        let qdd_r = mask(-qd * self.posture_gain);
        self.robust_torque(
            &kin,
            (q, qd),
            (qd_r, qdd_r),
            &JointVector::zeros(),
            theta,
            (mode, f64::NAN),
        )
    }

    /// The first joint that is within the margin of a limit and that `qd_r` drives toward it.
    pub fn joint_driven_into_limit(&self, q: &JointVector, qd_r: &JointVector) -> Option<usize> {
        let m = self.joint_limit_margin;
        (0..self.nominal.dof()).find(|&j| {
            (q[j] >= self.nominal.q_max[j] - m && qd_r[j] > 0.0)
                || (q[j] <= self.nominal.q_min[j] + m && qd_r[j] < 0.0)
        })
    }

    /// One control step on the nominal parameters θ0. Never returns a non-finite torque.
    pub fn step(&self, input: &ControllerInput) -> ControllerOutput {
        self.step_with(input, &self.nominal.dynamics.theta())
    }

    /// One control step with `theta` in place of θ0 in τ = Y θ + u_ξ. Never returns a
    /// non-finite torque.
    pub fn step_with(&self, input: &ControllerInput, theta: &Theta) -> ControllerOutput {
        let finite = input.q.iter().chain(input.qd.iter()).all(|x| x.is_finite())
            && input.estimate.is_finite()
            && input.u_e.iter().all(|x| x.is_finite());
        if !finite {
            return ControllerOutput::hold(
                self.hold_torque(&input.q, &input.qd),
                ControllerMode::InvalidInput,
                f64::NAN,
            );
        }
        let Ok(kin) = self.nominal.kinematics(&input.q) else {
            return ControllerOutput::hold(
                JointVector::zeros(),
                ControllerMode::InvalidInput,
                f64::NAN,
            );
        };
        let jb = kin.body_jacobian();
        let n = self.nominal.dof();
        let (jinv, condition) = match jacobian_inverse(&jb, n, self.jacobian_condition_limit) {
            Ok(x) => x,
            Err(e) => {
                let c = match e {
                    model::ModelError::SingularJacobian { condition, .. } => condition,
                    _ => f64::INFINITY,
                };
                return ControllerOutput::hold(
                    self.hold_torque(&input.q, &input.qd),
                    ControllerMode::SingularHold,
                    c,
                );
            }
        };
        let b = b_matrix(&self.goal.p);
        let e_c = e_c(&input.estimate, &self.goal);
        // Eq. (30): u_c = K_c B(p_d) e_c.
        let u_c = self.k_c.component_mul(&(b * e_c));
        // A redundant arm: the least-norm J_b⁺ u_c plus the null-space task N z (computed for
        // n > 6 only).
        let null = (n > 6).then(|| {
            let z = (self.null_space.rest - input.q) * self.null_space.gain;
            (model::robot::JointMatrix::identity() - jinv * jb, z)
        });
        let qd_r = match &null {
            Some((null, z)) => jinv * u_c + null * z,
            None => jinv * u_c,
        };
        // q̈_r = J_b⁻¹ (u̇_c − J̇_b q̇_r), with u̇_c = K_c B(p_d) ė_c from eq. (17).
        let u_cam = match self.velocity_input {
            VelocityInput::Measured => jb * input.qd,
            VelocityInput::Commanded => u_c,
        };
        let e_c_dot = e_c_dot(&input.estimate, &self.goal, &u_cam, &input.u_e);
        let u_c_dot = self.k_c.component_mul(&(b * e_c_dot));
        let Ok(jd) = kin.body_jacobian_dot(&jb, &input.qd) else {
            return ControllerOutput::hold(
                self.hold_torque(&input.q, &input.qd),
                ControllerMode::InvalidInput,
                condition,
            );
        };
        let qdd_r = match &null {
            // d/dt (J⁺ u_c + N z), term by term: the derivative the passivity argument needs.
            Some((null, z)) => {
                redundant_qdd_r(&jb, &jd, &jinv, null, &u_c, &u_c_dot, z, &input.qd, self)
            }
            None => jinv * (u_c_dot - jd * qd_r),
        };
        // Eq. (44) with the sign that makes the cross terms of Ẇ cancel (see the README):
        // u_ξ = +J_bᵀ B(p_d) e_c − K_ξ ξ + Y u_s.
        let feedback = jb.transpose() * b * e_c;
        let mut out = self.robust_torque(
            &kin,
            (&input.q, &input.qd),
            (qd_r, qdd_r),
            &feedback,
            theta,
            (ControllerMode::Track, condition),
        );
        if out.mode == ControllerMode::Track {
            (out.u_c, out.e_c) = (u_c, e_c);
        }
        out
    }

    /// The robust law's torque for the reference (q̇_r, q̈_r): ξ = q̇ − q̇_r (eq. 36),
    /// `τ = Y θ + u_ξ` with `u_ξ = feedback − K_ξ ξ + Y u_s` (eqs. 38, 44), saturated; the hold
    /// of [`ControllerMode::InvalidInput`] if the regressor or the torque is not finite. `mode` and the
    /// Jacobian's condition go into the output; u_c and e_c are left zero.
    fn robust_torque(
        &self,
        kin: &model::robot::Kinematics,
        (q, qd): (&JointVector, &JointVector),
        (qd_r, qdd_r): (JointVector, JointVector),
        feedback: &JointVector,
        theta: &Theta,
        (mode, condition): (ControllerMode, f64),
    ) -> ControllerOutput {
        let xi = qd - qd_r;
        let Ok(y) = kin.regressor(qd, &qd_r, &qdd_r) else {
            return ControllerOutput::hold(
                self.hold_torque(q, qd),
                ControllerMode::InvalidInput,
                condition,
            );
        };
        let y_transpose_xi: Theta = y.transpose() * xi;
        let u_s = if self.robust {
            u_s(&y_transpose_xi, &self.rho, &self.epsilon)
        } else {
            Theta::zeros()
        };
        let u_xi = feedback - self.k_xi.component_mul(&xi) + y * u_s;
        let tau = y * theta + u_xi;
        if !tau.iter().all(|x| x.is_finite()) {
            return ControllerOutput::hold(
                self.hold_torque(q, qd),
                ControllerMode::InvalidInput,
                condition,
            );
        }
        let (tau, saturated) = self.saturate(&tau);
        ControllerOutput {
            tau,
            mode,
            saturated,
            u_c: Vector6::zeros(),
            e_c: Vector6::zeros(),
            xi,
            qd_r,
            qdd_r,
            y_transpose_xi,
            u_s,
            theta_hat: *theta,
            jacobian_condition: condition,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::robot::NJ;
    use model::se3::{exp_so3, rot_z};
    use std::f64::consts::PI;

    fn config() -> ControllerConfig {
        let nominal = Model::puma560(RigidMotion::translation(Vector3::new(0.0, 0.0, 0.05)));
        ControllerConfig {
            nominal,
            goal: RigidMotion::translation(Vector3::new(0.0, 0.0, 0.4)),
            k_c: Vector6::repeat(1.5),
            k_xi: JointVector::repeat(40.0),
            robust: true,
            rho: Theta::repeat(0.1),
            epsilon: Theta::repeat(0.02),
            torque_limit: JointVector::repeat(1e4),
            jacobian_condition_limit: 1e3,
            hold_damping: JointVector::repeat(5.0),
            velocity_input: VelocityInput::Measured,
            adaptation: None,
            period_s: 1e-3,
            null_space: NullSpace {
                gain: 0.0,
                rest: JointVector::zeros(),
            },
            joint_limit_margin: 5f64.to_radians(),
            posture_gain: 5.0,
        }
    }

    /// For the redundant Panda, q̈_r is the time derivative of q̇_r = J⁺u_c + N k_n (q_rest − q):
    /// with u_c held (u̇_c = 0), against a central difference of q̇_r along q̇; and q̇_r moves
    /// the camera as u_c asks (J N = 0), whatever the null-space term.
    #[test]
    fn a_redundant_arms_qdd_r_is_the_derivative_of_its_qd_r() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/panda.urdf");
        let mount = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.05));
        let robot = model::robot::UrdfRobot::load(
            std::path::Path::new(path),
            "panda_link0",
            "panda_link8",
            mount,
        )
        .unwrap();
        let rest = model::robot::joint_vector([0.0, -0.5, 0.0, -2.1, 0.0, 1.6, 0.8]);
        let mut law = config();
        law.nominal = robot.model;
        law.null_space = NullSpace { gain: 2.0, rest };
        let q = model::robot::joint_vector([0.2, -0.3, 0.4, -1.8, 0.3, 1.9, 0.5]);
        let qd = model::robot::joint_vector([0.3, -0.2, 0.5, 0.4, -0.6, 0.2, 0.7]);
        let u_c = Vector6::new(0.05, -0.02, 0.03, 0.1, -0.2, 0.15);
        let qd_r_at = |q: &JointVector| {
            let jb = law.nominal.kinematics(q).unwrap().body_jacobian();
            let (jinv, _) = jacobian_inverse(&jb, 7, 1e6).unwrap();
            let null = model::robot::JointMatrix::identity() - jinv * jb;
            (jinv * u_c + null * ((rest - q) * 2.0), jb)
        };
        let kin = law.nominal.kinematics(&q).unwrap();
        let jb = kin.body_jacobian();
        let (jinv, _) = jacobian_inverse(&jb, 7, 1e6).unwrap();
        let null = model::robot::JointMatrix::identity() - jinv * jb;
        let jd = kin.body_jacobian_dot(&jb, &qd).unwrap();
        let z = (rest - q) * 2.0;
        let qdd_r = redundant_qdd_r(
            &jb,
            &jd,
            &jinv,
            &null,
            &u_c,
            &Vector6::zeros(),
            &z,
            &qd,
            &law,
        );
        let h = 1e-6;
        let fd = (qd_r_at(&(q + qd * h)).0 - qd_r_at(&(q - qd * h)).0) / (2.0 * h);
        assert!(
            (qdd_r - fd).norm() < 1e-7 * (1.0 + fd.norm()),
            "{qdd_r} vs {fd}"
        );
        let (qd_r, jb) = qd_r_at(&q);
        assert!((jb * qd_r - u_c).norm() < 1e-12);
        // The null-space term is not idle here: without it q̇_r is another vector.
        assert!((qd_r - jinv * u_c).norm() > 1e-2);
    }

    fn qn_down() -> JointVector {
        model::robot::joint_vector([0.0, 45.0, -180.0, 0.0, -45.0, 0.0].map(f64::to_radians))
    }

    #[test]
    fn the_update_steps_by_minus_h_gamma_s_and_stops_at_the_box() {
        let mut a = Adaptation {
            gamma: Theta::repeat(2.0),
            lower: Theta::repeat(-1.0),
            upper: Theta::repeat(1.0),
        };
        a.gamma[3] = 0.0;
        let mut t = Theta::zeros();
        let mut s = Theta::repeat(0.5);
        s[1] = -0.5;
        s[2] = 1e4; // pushes far below the box
        s[3] = 1e4; // but Γ = 0 here
        adapt(&a, &mut t, &s, 1e-3);
        assert_eq!(t[0], -1e-3); // −h Γ s
        assert_eq!(t[1], 1e-3);
        assert_eq!(t[2], -1.0); // clipped to the box
        assert_eq!(t[3], 0.0);
        // At the box, a step back inward is taken at once.
        s[2] = -100.0;
        adapt(&a, &mut t, &s, 1e-3);
        assert_eq!(t[2], -1.0 + 0.2);
    }

    /// A joint the law drives toward a limit less than the margin away is held at its
    /// posture (LIMIT_HOLD); with the limit on the other side the law tracks; vision lost
    /// holds the posture it had when the loss began, and the hold pulls the arm back to it.
    #[test]
    fn a_joint_at_the_margin_of_its_limit_is_held_and_a_lost_vision_holds_the_posture() {
        let est = RigidMotion::new(Vector3::new(0.03, -0.02, 0.5), rot_z(0.2));
        let input = ControllerInput {
            q: qn_down(),
            qd: JointVector::zeros(),
            estimate: est,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        let free = config().step(&input);
        assert_eq!(free.mode, ControllerMode::Track);
        let j = (0..6)
            .max_by(|&a, &b| free.qd_r[a].abs().total_cmp(&free.qd_r[b].abs()))
            .unwrap();
        let margin = config().joint_limit_margin;
        for toward in [true, false] {
            let mut law = config();
            // The limit half a margin away from q_j, on the side the law drives it to (or the
            // other side).
            let up = (free.qd_r[j] > 0.0) == toward;
            if up {
                law.nominal.q_max[j] = input.q[j] + 0.5 * margin;
            } else {
                law.nominal.q_min[j] = input.q[j] - 0.5 * margin;
            }
            let theta0 = law.nominal.dynamics.theta();
            let mut node = ControllerStepper::Arm {
                law,
                theta_hat: theta0,
                q_hold: None,
            };
            let (tau, out) = node.on_tick(&input);
            if toward {
                assert_eq!(out.mode, ControllerMode::LimitHold, "joint {j}");
                assert_eq!(out.qd_r, JointVector::zeros(), "held where it is");
                assert_ne!(tau, free.tau);
            } else {
                assert_eq!(out.mode, ControllerMode::Track, "joint {j}");
                assert_eq!(tau, free.tau);
            }
        }
        // Vision lost: the posture at the first lost tick is held; moved off it, the hold's
        // reference velocity points back.
        let mut node = ControllerStepper::Arm {
            law: config(),
            theta_hat: config().nominal.dynamics.theta(),
            q_hold: None,
        };
        let mut lost = input;
        lost.vision = VisionState::Lost;
        let (_, out) = node.on_tick(&lost);
        assert_eq!(out.mode, ControllerMode::VisionHold);
        lost.q[1] += 0.01;
        let (_, out) = node.on_tick(&lost);
        assert_eq!(out.mode, ControllerMode::VisionHold);
        assert!(
            (out.qd_r[1] + 0.01 * config().posture_gain).abs() < 1e-12,
            "{}",
            out.qd_r
        );
        // Tracking again: the law's own command.
        lost.vision = VisionState::Tracking;
        let (_, out) = node.on_tick(&lost);
        assert_eq!(out.mode, ControllerMode::Track);
    }

    #[test]
    fn a_hold_does_not_adapt_and_a_tracking_step_does() {
        let mut law = config();
        law.adaptation = Some(Adaptation {
            gamma: Theta::repeat(1.0),
            lower: Theta::repeat(-1e3),
            upper: Theta::repeat(1e3),
        });
        let theta0 = law.nominal.dynamics.theta();
        let mut node = ControllerStepper::Arm {
            law,
            theta_hat: theta0,
            q_hold: None,
        };
        let est = RigidMotion::translation(Vector3::new(0.02, -0.01, 0.45));
        let mut input = ControllerInput {
            q: qn_down(),
            qd: JointVector::repeat(0.1),
            estimate: est,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        let (_, out) = node.on_tick(&input);
        assert_eq!(out.mode, ControllerMode::Track);
        assert_eq!(out.theta_hat, theta0, "the torque used θ̂ as it was");
        let moved = *node.theta_hat().unwrap();
        assert_eq!(moved, theta0 - out.y_transpose_xi * 1e-3, "θ̂ ← θ̂ − h Γ Yᵀξ");
        input.qd[0] = f64::NAN;
        let (_, out) = node.on_tick(&input);
        assert_eq!(out.mode, ControllerMode::InvalidInput);
        assert_eq!(*node.theta_hat().unwrap(), moved);
    }

    #[test]
    fn u_s_at_half_the_boundary_layer() {
        // |s| = ε/2: inside the layer, u_s = −(ρ/ε) s = ∓ρ/2, where the term
        // ρ|s| − (ρ/ε) s² of eq. (50) reaches its largest value ερ/4.
        let rho = Theta::repeat(0.3);
        let eps = Theta::repeat(0.02);
        let mut s = Theta::zeros();
        s[0] = 0.01;
        s[1] = -0.01;
        s[2] = 0.05; // outside: saturated
        s[3] = -0.05;
        let u = u_s(&s, &rho, &eps);
        assert!((u[0] + 0.15).abs() < 1e-15);
        assert!((u[1] - 0.15).abs() < 1e-15);
        assert_eq!(u[2], -0.3);
        assert_eq!(u[3], 0.3);
        let excess = rho[0] * s[0].abs() + s[0] * u[0];
        assert!((excess - eps[0] * rho[0] / 4.0).abs() < 1e-15);
    }

    #[test]
    fn pure_translation_error_commands_a_pure_translation() {
        let c = config();
        let est = RigidMotion::translation(c.goal.p + Vector3::new(0.02, -0.01, 0.05));
        let e = e_c(&est, &c.goal);
        assert!((e - Vector6::new(0.02, -0.01, 0.05, 0.0, 0.0, 0.0)).norm() < 1e-15);
        let input = ControllerInput {
            q: qn_down(),
            qd: JointVector::zeros(),
            estimate: est,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        let out = c.step(&input);
        assert_eq!(out.mode, ControllerMode::Track);
        // u_c = K_c B(p_d) e_c: v = 1.5 e_p, ω = 1.5 p̂_d e_p.
        let v = Vector3::new(0.03, -0.015, 0.075);
        let w = c.goal.p.cross(&Vector3::new(0.02, -0.01, 0.05)) * 1.5;
        assert!((out.u_c - Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)).norm() < 1e-15);
        // The camera is asked to move towards the target: target too far (z error > 0) → v_z > 0.
        assert!(out.u_c[2] > 0.0);
        // q̇_r realises u_c: J_b q̇_r = u_c.
        let jb = c.nominal.kinematics(&qn_down()).unwrap().body_jacobian();
        assert!((jb * out.qd_r - out.u_c).norm() < 1e-12);
    }

    #[test]
    fn rotation_of_pi_minus_0_1_about_the_optical_axis() {
        // e_R = sk(R)^∨ = sin θ n: small but correctly signed near π.
        let c = config();
        let t = PI - 0.1;
        let est = RigidMotion::new(c.goal.p, rot_z(t));
        let e = e_c(&est, &c.goal);
        assert!((e - Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, t.sin())).norm() < 1e-15);
        let input = ControllerInput {
            q: qn_down(),
            qd: JointVector::zeros(),
            estimate: est,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        let out = c.step(&input);
        // ω = K_c (p̂_d · 0 + e_R) about +z: turning back the short way.
        assert!((out.u_c[5] - 1.5 * t.sin()).abs() < 1e-15);
        assert!(out.u_c.fixed_rows::<5>(0).norm() < 1e-15);
    }

    #[test]
    fn at_rest_on_target_the_torque_is_nominal_gravity() {
        let mut c = config();
        c.robust = false;
        let input = ControllerInput {
            q: qn_down(),
            qd: JointVector::zeros(),
            estimate: c.goal,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        let out = c.step(&input);
        let g = c.nominal.kinematics(&qn_down()).unwrap().gravity();
        assert!((out.tau - g).norm() < 1e-10);
        assert_eq!(out.xi, JointVector::zeros());
    }

    #[test]
    fn e_c_dot_matches_a_finite_difference_of_the_observer_flow() {
        let c = config();
        let est = RigidMotion::new(
            Vector3::new(0.03, -0.02, 0.45),
            rot_z(0.3) * exp_so3(&Vector3::new(0.1, 0.05, 0.0)),
        );
        let u = Vector6::new(0.05, 0.02, -0.03, 0.1, -0.2, 0.3);
        let ue = Vector6::new(0.01, -0.02, 0.03, -0.05, 0.02, 0.04);
        let flow = |h: f64| {
            // Eq. (17) for a short time h by small Euler steps.
            let n = 1000;
            let dt = h / n as f64;
            let mut p = est.p;
            let mut r = est.r;
            let v = Vector3::new(u[0], u[1], u[2]);
            let w = Vector3::new(u[3], u[4], u[5]);
            let uep = Vector3::new(ue[0], ue[1], ue[2]);
            let uew = Vector3::new(ue[3], ue[4], ue[5]);
            for _ in 0..n {
                p += (-v + p.cross(&w) + uep) * dt;
                r = exp_so3(&(-w * dt)) * r * exp_so3(&(uew * dt));
            }
            RigidMotion::new(p, r)
        };
        let h = 1e-5;
        let fd = (e_c(&flow(h), &c.goal) - e_c(&flow(-h), &c.goal)) / (2.0 * h);
        let an = e_c_dot(&est, &c.goal, &u, &ue);
        assert!((fd - an).norm() < 1e-6, "{fd} vs {an}");
    }

    #[test]
    fn singular_jacobian_holds_with_gravity_and_damping_never_nan() {
        let c = config();
        let q = JointVector::zeros(); // qz: exactly singular
        let qd = JointVector::repeat(0.1);
        let out = c.step(&ControllerInput {
            q,
            qd,
            estimate: c.goal,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        });
        assert_eq!(out.mode, ControllerMode::SingularHold);
        let g = c.nominal.kinematics(&q).unwrap().gravity();
        assert!((out.tau - (g - qd * 5.0)).norm() < 1e-12);
        let mut bad = ControllerInput {
            q: qn_down(),
            qd,
            estimate: c.goal,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        bad.u_e[2] = f64::NAN;
        let out = c.step(&bad);
        assert_eq!(out.mode, ControllerMode::InvalidInput);
        assert!(out.tau.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn torque_saturation_clips_and_flags() {
        let mut c = config();
        c.torque_limit = JointVector::repeat(1.0);
        let input = ControllerInput {
            q: qn_down(),
            qd: JointVector::zeros(),
            estimate: c.goal,
            u_e: Vector6::zeros(),
            vision: VisionState::Tracking,
        };
        let unclipped = config().step(&input);
        assert!(!unclipped.saturated);
        assert!(
            unclipped.tau.iter().any(|t| t.abs() > 1.0),
            "{}",
            unclipped.tau
        );
        let out = c.step(&input);
        assert!(out.saturated);
        // Each component is the unclipped torque clipped to its limit: the ones within keep
        // their value, the others sit at the limit with their sign.
        for j in 0..NJ {
            assert_eq!(out.tau[j], unclipped.tau[j].clamp(-1.0, 1.0), "joint {j}");
        }
    }
}

/// The controller as one node of the loop (what the `controller` binary wraps).
/// `q̈_r = d/dt (J⁺ u_c + N z)` for a redundant arm, with `J⁺ = Jᵀ A⁻¹`, `A = J Jᵀ`:
/// `J̇⁺ = J̇ᵀ A⁻¹ − J⁺ (J̇ Jᵀ + J J̇ᵀ) A⁻¹`, `Ṅ = −(J̇⁺ J + J⁺ J̇)`, `ż = −k_n q̇` (padding stays 0).
#[allow(clippy::too_many_arguments)]
fn redundant_qdd_r(
    jb: &model::robot::Jacobian,
    jd: &model::robot::Jacobian,
    jinv: &model::robot::JacobianInverse,
    null: &model::robot::JointMatrix,
    u_c: &Vector6<f64>,
    u_c_dot: &Vector6<f64>,
    z: &JointVector,
    qd: &JointVector,
    law: &ControllerConfig,
) -> JointVector {
    let n = law.nominal.dof();
    // A⁻¹ from J⁺ itself: J⁺ᵀ J⁺ = A⁻¹ J Jᵀ A⁻¹ = A⁻¹.
    let a_inv = jinv.transpose() * jinv;
    let a_dot = jd * jb.transpose() + jb * jd.transpose();
    let jinv_dot = jd.transpose() * a_inv - jinv * a_dot * a_inv;
    let null_dot = -(jinv_dot * jb + jinv * jd);
    let z_dot = JointVector::from_fn(|j, _| {
        if j < n {
            -law.null_space.gain * qd[j]
        } else {
            0.0
        }
    });
    jinv_dot * u_c + jinv * u_c_dot + null_dot * z + null * z_dot
}

/// The free camera's body velocity as a command (the first six entries of a joint vector).
pub fn free_command(u_c: &Vector6<f64>) -> JointVector {
    JointVector::from_fn(|j, _| if j < 6 { u_c[j] } else { 0.0 })
}

#[derive(Clone, Debug)]
pub enum ControllerStepper {
    /// The robust torque law on the Puma, with the parameters it uses (θ0, or θ̂ as the
    /// update has moved it).
    Arm {
        law: ControllerConfig,
        theta_hat: Theta,
        /// The posture held since a vision or joint-limit hold began.
        q_hold: Option<JointVector>,
    },
    /// The free camera: u_c = K_c B(p_d) e_c is the command.
    Free {
        goal: RigidMotion,
        k_c: Vector6<f64>,
    },
}

/// The posture hold about the posture held since the hold began (this tick's, if it begins
/// now).
fn hold_posture(
    law: &ControllerConfig,
    theta_hat: &Theta,
    q_hold: &mut Option<JointVector>,
    state: (&JointVector, &JointVector),
    mode: ControllerMode,
) -> ControllerOutput {
    let held = *q_hold.get_or_insert(*state.0);
    law.posture_hold(state, theta_hat, &held, mode)
}

impl ControllerStepper {
    pub fn from_scenario(scenario: &runtime::scenario::Scenario) -> Self {
        let k_c = Vector6::from_column_slice(&scenario.spec.controller.k_c);
        match &scenario.arm {
            Some(arm) => ControllerStepper::Arm {
                theta_hat: arm.nominal.dynamics.theta(),
                q_hold: None,
                law: ControllerConfig {
                    nominal: arm.nominal,
                    goal: scenario.goal,
                    k_c,
                    k_xi: arm.k_xi,
                    robust: arm.robust,
                    rho: arm.rho,
                    epsilon: arm.epsilon,
                    torque_limit: arm.torque_limit,
                    jacobian_condition_limit: scenario.spec.controller.jacobian_condition_limit,
                    hold_damping: arm.hold_damping,
                    velocity_input: scenario.spec.observer.velocity_input,
                    adaptation: arm.adaptation,
                    period_s: scenario.period_s,
                    null_space: NullSpace {
                        gain: arm.null_space_gain,
                        rest: arm.rest_q,
                    },
                    joint_limit_margin: scenario
                        .spec
                        .controller
                        .joint_limit_margin_deg
                        .to_radians(),
                    posture_gain: scenario.spec.controller.posture_hold_gain,
                },
            },
            None => ControllerStepper::Free {
                goal: scenario.goal,
                k_c,
            },
        }
    }

    /// One tick: the command (joint torque, or the free camera's body velocity in its first
    /// six entries) and the telemetry. With the parameter update, θ̂ then moves by one
    /// period, unless the law held (a hold's torque does not come from θ̂, and its ξ is not
    /// the law's).
    pub fn on_tick(&mut self, input: &ControllerInput) -> (JointVector, ControllerOutput) {
        match self {
            ControllerStepper::Arm {
                law,
                theta_hat,
                q_hold,
            } => {
                let state = (&input.q, &input.qd);
                let mut out = if input.vision == VisionState::Tracking {
                    law.step_with(input, theta_hat)
                } else {
                    hold_posture(law, theta_hat, q_hold, state, ControllerMode::VisionHold)
                };
                if out.mode == ControllerMode::Track {
                    if law.joint_driven_into_limit(&input.q, &out.qd_r).is_some() {
                        out =
                            hold_posture(law, theta_hat, q_hold, state, ControllerMode::LimitHold);
                    } else {
                        *q_hold = None;
                    }
                }
                out.theta_hat = *theta_hat;
                if let Some(a) = &law.adaptation
                    && out.mode == ControllerMode::Track
                {
                    adapt(a, theta_hat, &out.y_transpose_xi, law.period_s);
                }
                (out.tau, out)
            }
            ControllerStepper::Free { goal, k_c } => {
                if input.vision != VisionState::Tracking {
                    let out = ControllerOutput::hold(
                        JointVector::zeros(),
                        ControllerMode::VisionHold,
                        f64::NAN,
                    );
                    return (JointVector::zeros(), out);
                }
                let e = e_c(&input.estimate, goal);
                let u_c = k_c.component_mul(&(b_matrix(&goal.p) * e));
                let u_c = if u_c.iter().all(|x| x.is_finite()) {
                    u_c
                } else {
                    Vector6::zeros()
                };
                let mut out =
                    ControllerOutput::hold(JointVector::zeros(), ControllerMode::Track, f64::NAN);
                out.u_c = u_c;
                out.e_c = e;
                (free_command(&u_c), out)
            }
        }
    }

    /// No fresh estimate: the arm holds the posture it had when the hold began (the posture
    /// hold, mode `StaleHold`), as for vision lost; the free camera stops (no telemetry).
    pub fn stale_hold(
        &mut self,
        q: &JointVector,
        qd: &JointVector,
    ) -> (JointVector, Option<ControllerOutput>) {
        match self {
            ControllerStepper::Arm {
                law,
                theta_hat,
                q_hold,
            } => {
                let mut out =
                    hold_posture(law, theta_hat, q_hold, (q, qd), ControllerMode::StaleHold);
                out.theta_hat = *theta_hat;
                (out.tau, Some(out))
            }
            ControllerStepper::Free { .. } => (JointVector::zeros(), None),
        }
    }

    /// The number of entries of the command: the arm's joints, or the free camera's six.
    pub fn dof(&self) -> usize {
        match self {
            ControllerStepper::Arm { law, .. } => law.nominal.dof(),
            ControllerStepper::Free { .. } => 6,
        }
    }

    /// The parameters the arm's law uses now (None for the free camera).
    pub fn theta_hat(&self) -> Option<&Theta> {
        match self {
            ControllerStepper::Arm { theta_hat, .. } => Some(theta_hat),
            ControllerStepper::Free { .. } => None,
        }
    }
}
