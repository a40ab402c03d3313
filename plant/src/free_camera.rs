//! The free-flying camera of section 3: its body velocity u_c is applied directly,
//! `ṗ_wc = R_wc v`, `Ṙ_wc = R_wc ω̂` (eqs. 9–10).

use model::se3::{RigidMotion, exp_so3, so3_left_jacobian};
use nalgebra::{Vector3, Vector6};

#[derive(Clone, Debug)]
pub struct FreeCamera {
    pose: RigidMotion,
}

impl FreeCamera {
    pub fn new(g_wc: RigidMotion) -> Self {
        Self { pose: g_wc }
    }

    pub fn pose(&self) -> &RigidMotion {
        &self.pose
    }

    /// Holds the body velocity `u_c = [v; ω]` for `h` seconds: the exact flow
    /// `g ← g · exp(h û_c)` on SE(3). A non-finite u_c leaves the camera still.
    pub fn step(&mut self, u_c: &Vector6<f64>, h: f64) {
        if !u_c.iter().all(|x| x.is_finite()) {
            return;
        }
        let v = Vector3::new(u_c[0], u_c[1], u_c[2]) * h;
        let w = Vector3::new(u_c[3], u_c[4], u_c[5]) * h;
        let step = RigidMotion::new(so3_left_jacobian(&w) * v, exp_so3(&w));
        self.pose = self.pose.compose(&step);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_compose_into_one_exact_flow() {
        // Holding u_c for 1 s in 1000 steps equals one step of 1 s: the flow is exact.
        let u = Vector6::new(0.1, -0.2, 0.05, 0.3, 0.1, -0.4);
        let mut a = FreeCamera::new(RigidMotion::identity());
        for _ in 0..1000 {
            a.step(&u, 1e-3);
        }
        let mut b = FreeCamera::new(RigidMotion::identity());
        b.step(&u, 1.0);
        assert!((a.pose().p - b.pose().p).norm() < 1e-12);
        assert!((a.pose().r - b.pose().r).norm() < 1e-12);
    }

    #[test]
    fn a_body_rotation_turns_the_camera_the_right_way() {
        // ω about the body z axis for t: R = Rz(ωt), the right-hand way (a flow turning the
        // wrong way would give Rz(−ωt)); and about a turned body x axis, R = R0 Rx(ωt).
        let mut a = FreeCamera::new(RigidMotion::identity());
        a.step(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.7), 1.0);
        assert!((a.pose().r - model::se3::rot_z(0.7)).norm() < 1e-12);
        let r0 = model::se3::rot_z(0.4);
        let mut b = FreeCamera::new(RigidMotion::rotation(r0));
        b.step(&Vector6::new(0.0, 0.0, 0.0, 0.3, 0.0, 0.0), 1.0);
        assert!((b.pose().r - r0 * model::se3::rot_x(0.3)).norm() < 1e-12);
        assert!(b.pose().p.norm() < 1e-15);
    }

    #[test]
    fn pure_translation_moves_along_the_body_axis() {
        let mut a = FreeCamera::new(RigidMotion::rotation(model::se3::rot_z(
            std::f64::consts::FRAC_PI_2,
        )));
        a.step(&Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.5);
        // body x is world y after the 90° turn about z.
        assert!((a.pose().p - Vector3::new(0.0, 0.5, 0.0)).norm() < 1e-15);
    }
}
