//! The plant: the true robot (Euler–Lagrange dynamics with the true θ) and its eye-in-hand
//! camera, or the free-flying camera of section 3. Step functions with no clock, no I/O and no allocation per tick;
//! `process` runs them as the `plant` process of the loop, `safety` is its safe stop.

pub mod camera;
pub mod free_camera;
pub mod process;
pub mod rng;
pub mod safety;
pub mod stepper;

pub use camera::{Camera, CameraConfig, Frame};
pub use free_camera::FreeCamera;
pub use stepper::{PlantOutput, PlantStepper};

use model::ModelError;
use model::robot::{JointVector, Model};
use model::se3::RigidMotion;

/// Flags a step raises; none is a panic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlantFlags {
    /// Some commanded torque exceeded its limit and was clipped.
    pub torque_saturated: bool,
    /// Some joint is outside its limits.
    pub joint_limit: bool,
    /// The command was not finite and was replaced by the previous one.
    pub torque_rejected: bool,
    /// The dynamics could not be evaluated (state or parameters broke); the state was held.
    pub integration_failed: bool,
    /// A camera frame is published at this tick (before its joint state).
    pub frame: bool,
}

impl PlantFlags {
    /// As `JointState.flags` bits ([`runtime::contract::flags`]).
    pub fn bits(&self) -> u32 {
        use runtime::contract::flags;
        let mut b = 0;
        if self.torque_saturated {
            b |= flags::TORQUE_SATURATED;
        }
        if self.joint_limit {
            b |= flags::JOINT_LIMIT;
        }
        if self.torque_rejected {
            b |= flags::TORQUE_REJECTED;
        }
        if self.integration_failed {
            b |= flags::INTEGRATION_FAILED;
        }
        if self.frame {
            b |= flags::FRAME;
        }
        b
    }
}

/// The joint state `(q, q̇)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    pub q: JointVector,
    pub qd: JointVector,
}

/// The arm's configuration: the true robot and how to integrate it.
#[derive(Clone, Debug)]
pub struct ArmConfig {
    pub truth: Model,
    pub period_s: f64,
    pub substeps: u32,
    pub coulomb_friction: bool,
    pub torque_limit: JointVector,
}

/// The true robot, integrated by RK4 over each period with the torque held (zero-order hold).
#[derive(Clone, Debug)]
pub struct Arm {
    cfg: ArmConfig,
    state: ArmState,
    last_tau: JointVector,
}

impl Arm {
    pub fn new(cfg: ArmConfig, q0: JointVector) -> Self {
        Self {
            cfg,
            state: ArmState {
                q: q0,
                qd: JointVector::zeros(),
            },
            last_tau: JointVector::zeros(),
        }
    }

    pub fn state(&self) -> &ArmState {
        &self.state
    }

    pub fn model(&self) -> &Model {
        &self.cfg.truth
    }

    /// The torque actually applied in the last step (after limits).
    pub fn applied_torque(&self) -> &JointVector {
        &self.last_tau
    }

    /// The camera pose in the world, g_wc, at the current state.
    pub fn camera_pose(&self) -> Result<RigidMotion, ModelError> {
        Ok(*self.cfg.truth.kinematics(&self.state.q)?.camera())
    }

    fn accel(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
    ) -> Result<JointVector, ModelError> {
        let kin = self.cfg.truth.kinematics(q)?;
        let net = if self.cfg.coulomb_friction {
            tau - self.cfg.truth.coulomb_friction(qd)
        } else {
            *tau
        };
        kin.forward_dynamics(qd, &net)
    }

    /// Advances one period under `tau`. A non-finite command is refused (the previous torque
    /// is held and flagged); a command over the limit is clipped; the state never becomes NaN.
    pub fn step(&mut self, tau: &JointVector) -> PlantFlags {
        let mut flags = PlantFlags::default();
        let n = self.cfg.truth.dof();
        // Only the arm's joints are driven: the padding's entries are not torques.
        let mut applied = JointVector::from_fn(|j, _| if j < n { tau[j] } else { 0.0 });
        if !applied.iter().all(|x| x.is_finite()) {
            flags.torque_rejected = true;
            applied = self.last_tau;
        }
        for j in 0..n {
            let lim = self.cfg.torque_limit[j];
            if applied[j].abs() > lim {
                applied[j] = applied[j].clamp(-lim, lim);
                flags.torque_saturated = true;
            }
        }
        self.last_tau = applied;
        let h = self.cfg.period_s / f64::from(self.cfg.substeps);
        for _ in 0..self.cfg.substeps {
            match self.rk4(h, &applied) {
                Ok(next) if next.q.iter().chain(next.qd.iter()).all(|x| x.is_finite()) => {
                    self.state = next
                }
                _ => {
                    flags.integration_failed = true;
                    break;
                }
            }
        }
        flags.joint_limit = self
            .cfg
            .truth
            .joint_limits_hit(&self.state.q)
            .iter()
            .any(|&b| b);
        flags
    }

    fn rk4(&self, h: f64, tau: &JointVector) -> Result<ArmState, ModelError> {
        let ArmState { q, qd } = self.state;
        let a1 = self.accel(&q, &qd, tau)?;
        let (q2, v2) = (q + qd * (h / 2.0), qd + a1 * (h / 2.0));
        let a2 = self.accel(&q2, &v2, tau)?;
        let (q3, v3) = (q + v2 * (h / 2.0), qd + a2 * (h / 2.0));
        let a3 = self.accel(&q3, &v3, tau)?;
        let (q4, v4) = (q + v3 * h, qd + a3 * h);
        let a4 = self.accel(&q4, &v4, tau)?;
        Ok(ArmState {
            q: q + (qd + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0),
            qd: qd + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0),
        })
    }
}

/// The true relative pose `g_co = g_wc⁻¹ g_wo`, eqs. (7)–(8).
pub fn relative_pose(g_wc: &RigidMotion, g_wo: &RigidMotion) -> RigidMotion {
    g_wc.inverse().compose(g_wo)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::robot::NJ;

    /// The Panda's limits come from its URDF (joint 4: [−3.0718, −0.0698] rad): a state past
    /// one is flagged, one inside is not, and a padding joint never is.
    #[test]
    fn a_urdf_arms_joint_limits_are_flagged() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/panda.urdf");
        let truth = model::robot::UrdfRobot::load(
            std::path::Path::new(path),
            "panda_link0",
            "panda_link8",
            RigidMotion::identity(),
        )
        .unwrap()
        .model;
        assert_eq!((truth.q_min[3], truth.q_max[3]), (-3.0718, -0.0698));
        let cfg = ArmConfig {
            truth,
            period_s: 1e-3,
            substeps: 1,
            coulomb_friction: false,
            torque_limit: JointVector::repeat(87.0),
        };
        let inside = model::robot::joint_vector([0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.7]);
        let mut a = Arm::new(cfg.clone(), inside);
        let g = a.model().kinematics(&inside).unwrap().gravity();
        assert!(!a.step(&g).joint_limit);
        let mut past = inside;
        past[3] = -0.05;
        let mut b = Arm::new(cfg, past);
        let g = b.model().kinematics(&past).unwrap().gravity();
        assert!(b.step(&g).joint_limit);
    }

    fn arm(coulomb: bool) -> Arm {
        let mut truth = Model::puma560(RigidMotion::identity());
        truth.dynamics.viscous = [0.0; NJ];
        let cfg = ArmConfig {
            truth,
            period_s: 1e-3,
            substeps: 1,
            coulomb_friction: coulomb,
            torque_limit: JointVector::repeat(500.0),
        };
        Arm::new(
            cfg,
            model::robot::joint_vector([0.0, 0.8, -2.5, 0.3, -0.6, 0.2]),
        )
    }

    /// The gravity torques Pinocchio computed for the published table
    /// (`model/tests/data/puma560_pinocchio.json`): an independent reference.
    fn pinocchio_gravity() -> Vec<(JointVector, JointVector)> {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../model/tests/data/puma560_pinocchio.json"
        ))
        .expect("the golden file is committed");
        let g: serde_json::Value = serde_json::from_str(&text).expect("it parses");
        let vec6 =
            |v: &serde_json::Value| JointVector::from_fn(|j, _| v[j].as_f64().unwrap_or(0.0));
        g["states"]
            .as_array()
            .expect("states")
            .iter()
            .map(|s| (vec6(&s["q"]), vec6(&s["g"])))
            .collect()
    }

    #[test]
    fn gravity_compensation_holds_the_arm_still() {
        // Held by Pinocchio's gravity torques, not by our own `gravity()`: the plant's
        // dynamics must balance them exactly for the arm to stay where it is.
        for (q0, g) in pinocchio_gravity().into_iter().take(8) {
            let mut a = arm(false);
            a.state = ArmState {
                q: q0,
                qd: JointVector::zeros(),
            };
            for _ in 0..1000 {
                a.step(&g);
            }
            let drift = (a.state().q - q0).norm();
            assert!(drift < 1e-9, "at q0 = {q0}: drifted {drift}");
        }
    }

    #[test]
    fn energy_is_conserved_without_friction_or_torque_except_gravity_work() {
        // Unforced (τ = 0) frictionless motion conserves kinetic + potential energy; RK4 at
        // 1 ms keeps it to a small drift over one second.
        let mut a = arm(false);
        let energy = |a: &Arm| {
            let kin = a.model().kinematics(&a.state().q).unwrap();
            let ke = 0.5 * a.state().qd.dot(&(kin.crba() * a.state().qd));
            // potential: −Σ m_j gᵀ c_j, from each link's first moment in the world.
            let g = a.model().geometry.gravity;
            let pe: f64 = (0..NJ)
                .map(|j| {
                    let l = &a.model().dynamics.links[j];
                    let w = kin.joint_frame(j);
                    -g.dot(&(w.r * l.h + w.p * l.m))
                })
                .sum();
            ke + pe
        };
        let e0 = energy(&a);
        for _ in 0..1000 {
            a.step(&JointVector::zeros());
        }
        let e1 = energy(&a);
        assert!(a.state().qd.norm() > 0.1, "the arm should have fallen");
        assert!(
            (e1 - e0).abs() < 1e-6 * (1.0 + e0.abs()),
            "energy {e0} → {e1}"
        );
    }

    #[test]
    fn nan_torque_is_refused_and_the_previous_torque_held_instead() {
        // A twin given the previous torque again is where the refused step must end: the
        // command was replaced, not integrated (nor the state merely kept finite by the
        // integration guard, which would raise integration_failed instead).
        let mut a = arm(false);
        let mut twin = arm(false);
        let previous = model::robot::joint_vector([3.0, -20.0, 5.0, 0.5, -0.2, 0.1]);
        a.step(&previous);
        twin.step(&previous);
        let mut tau = previous;
        tau[2] = f64::NAN;
        let f = a.step(&tau);
        let ft = twin.step(&previous);
        assert!(f.torque_rejected);
        assert!(!f.integration_failed && !ft.torque_rejected);
        assert_eq!(a.state(), twin.state());
        assert_eq!(a.applied_torque(), &previous);
        assert!(a.state().qd.norm() > 0.0);
    }

    #[test]
    fn torque_over_the_limit_is_clipped_and_flagged() {
        let mut a = arm(false);
        let f = a.step(&JointVector::repeat(1e4));
        assert!(f.torque_saturated);
        let applied = a.applied_torque().as_slice();
        assert!(applied[..6].iter().all(|t| (t - 500.0).abs() < 1e-12));
        assert_eq!(applied[6], 0.0, "the padding is never driven");
    }

    #[test]
    fn coulomb_friction_opposes_motion() {
        let mut a = arm(true);
        let half = model::robot::joint_vector([0.5; 6]);
        a.state.qd = half;
        let g = a.model().kinematics(&a.state().q).unwrap().gravity();
        let mut b = arm(false);
        b.state.qd = half;
        a.step(&g);
        b.step(&g);
        // With friction, every joint is slower than without.
        for j in 0..6 {
            assert!(a.state().qd[j] < b.state().qd[j], "joint {j}");
        }
    }
}
