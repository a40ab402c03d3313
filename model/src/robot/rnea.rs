//! Recursive Newton–Euler inverse dynamics, in a symmetric bilinear form.
//!
//! The velocity-product terms of the equations of motion are a quadratic form `h(q̇) = C(q, q̇) q̇`.
//! Its polarisation `Γ(x, y)`, symmetric and bilinear, is the Christoffel form:
//! `C(q, x) y = Γ(x, y)`. One Newton–Euler pass computes `M a + Γ(x, y) + g`, which gives RNEA
//! (`x = y = q̇`), the Coriolis matrix (`y = e_k`) and the Slotine–Li term `C(q, q̇) q̇_r`.

use super::spatial::{force_cross, force_to_parent};
use super::{JointVector, Kinematics, NJ};
use crate::error::{ModelError, check_finite};
use nalgebra::Vector6;

/// Joint j's motion subspace in its own frame: a revolute joint about z.
pub(crate) const AXIS: Vector6<f64> = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0);

/// Per-link velocities and the bilinear acceleration of one forward pass.
pub(crate) struct ForwardPass {
    pub vx: [Vector6<f64>; NJ],
    pub vy: [Vector6<f64>; NJ],
    pub acc: [Vector6<f64>; NJ],
}

impl Kinematics<'_> {
    /// Link twists for the joint velocities `x` and `y`, and the spatial acceleration
    /// `a_j = X a_{j−1} + S a_j + ½ (v_j(x) × S y_j + v_j(y) × S x_j)`, gravity entering as a
    /// base acceleration when `with_gravity`. `same` says `x == y` (inverse dynamics): the
    /// second pass is then skipped: `½ (c + c)` is `c` exactly, so the result is the same to the bit.
    pub(crate) fn forward_pass(
        &self,
        x: &JointVector,
        y: &JointVector,
        a: &JointVector,
        with_gravity: bool,
        same: bool,
    ) -> ForwardPass {
        let g = -self.model.geometry.gravity;
        let base_acc = if with_gravity {
            Vector6::new(g.x, g.y, g.z, 0.0, 0.0, 0.0)
        } else {
            Vector6::zeros()
        };
        let mut out = ForwardPass {
            vx: [Vector6::zeros(); NJ],
            vy: [Vector6::zeros(); NJ],
            acc: [Vector6::zeros(); NJ],
        };
        for j in 0..self.model.dof() {
            let x_j = &self.parent[j];
            let (vx0, vy0, a0) = if j == 0 {
                (Vector6::zeros(), Vector6::zeros(), base_acc)
            } else {
                (out.vx[j - 1], out.vy[j - 1], out.acc[j - 1])
            };
            let vx = x_j.twist_to_child(&vx0) + AXIS * x[j];
            // v × S q̇ for the revolute axis S = e_z(angular): (ω × 0 + v × e_z, ω × e_z) q̇.
            let cross_axis = |v: &Vector6<f64>, s: f64| {
                Vector6::new(v[1] * s, -v[0] * s, 0.0, v[4] * s, -v[3] * s, 0.0)
            };
            let (vy, velocity_product) = if same {
                (vx, cross_axis(&vx, x[j]))
            } else {
                let vy = x_j.twist_to_child(&vy0) + AXIS * y[j];
                (vy, (cross_axis(&vx, y[j]) + cross_axis(&vy, x[j])) * 0.5)
            };
            let acc = x_j.twist_to_child(&a0) + AXIS * a[j] + velocity_product;
            out.vx[j] = vx;
            out.vy[j] = vy;
            out.acc[j] = acc;
        }
        out
    }

    /// `M a + Γ(x, y) [+ g]`, the rigid-body part plus armature (no friction).
    pub(crate) fn bilinear_rnea(
        &self,
        x: &JointVector,
        y: &JointVector,
        a: &JointVector,
        with_gravity: bool,
    ) -> JointVector {
        self.bilinear_rnea_with(x, y, a, with_gravity, x == y)
    }

    /// [`Kinematics::bilinear_rnea`], told whether `x == y` (`same`).
    fn bilinear_rnea_with(
        &self,
        x: &JointVector,
        y: &JointVector,
        a: &JointVector,
        with_gravity: bool,
        same: bool,
    ) -> JointVector {
        let fp = self.forward_pass(x, y, a, with_gravity, same);
        let links = &self.model.dynamics.links;
        let n = self.model.dof();
        let mut f = [Vector6::zeros(); NJ];
        for j in 0..n {
            let i = &links[j];
            let velocity_product = if same {
                force_cross(&fp.vx[j], &i.apply(&fp.vx[j]))
            } else {
                (force_cross(&fp.vx[j], &i.apply(&fp.vy[j]))
                    + force_cross(&fp.vy[j], &i.apply(&fp.vx[j])))
                    * 0.5
            };
            f[j] = i.apply(&fp.acc[j]) + velocity_product;
        }
        let mut tau = JointVector::zeros();
        for j in (0..n).rev() {
            tau[j] = f[j][5] + self.model.dynamics.armature[j] * a[j];
            if j > 0 {
                let fj = force_to_parent(&self.parent[j], &f[j]);
                f[j - 1] += fj;
            }
        }
        tau
    }

    /// Inverse dynamics (RNEA): `τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + F_v q̇`, armature included in
    /// M, viscous friction `F_v` included, Coulomb friction not ([`super::Model::coulomb_friction`]).
    pub fn rnea(&self, qd: &JointVector, qdd: &JointVector) -> Result<JointVector, ModelError> {
        check_finite("qd", qd.iter())?;
        check_finite("qdd", qdd.iter())?;
        Ok(self.bilinear_rnea(qd, qd, qdd, true) + self.viscous(qd))
    }

    /// The generalised gravity `g(q)`.
    pub fn gravity(&self) -> JointVector {
        let z = JointVector::zeros();
        self.bilinear_rnea(&z, &z, &z, true)
    }

    /// `M q̈_r + C(q, q̇) q̇_r + g(q) + F_v q̇_r`: what the regressor times θ gives.
    pub fn slotine_li(
        &self,
        qd: &JointVector,
        qd_r: &JointVector,
        qdd_r: &JointVector,
    ) -> Result<JointVector, ModelError> {
        check_finite("qd", qd.iter())?;
        check_finite("qd_r", qd_r.iter())?;
        check_finite("qdd_r", qdd_r.iter())?;
        Ok(self.bilinear_rnea(qd, qd_r, qdd_r, true) + self.viscous(qd_r))
    }

    pub(crate) fn viscous(&self, v: &JointVector) -> JointVector {
        JointVector::from_fn(|j, _| self.model.dynamics.viscous[j] * v[j])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Model;

    /// Inverse dynamics through the one-pass shortcut equals the two-pass bilinear form to the
    /// bit (so the shortcut changes no trajectory), at states that reach every term.
    #[test]
    fn the_shortcut_for_equal_velocities_is_exact() {
        let m = Model::puma560(crate::se3::RigidMotion::identity());
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 6.0 - 3.0
        };
        for _ in 0..200 {
            let q = JointVector::from_fn(|_, _| next());
            let qd = JointVector::from_fn(|_, _| next());
            let qdd = JointVector::from_fn(|_, _| next());
            let kin = m.kinematics(&q).unwrap();
            for g in [true, false] {
                let one = kin.bilinear_rnea_with(&qd, &qd, &qdd, g, true);
                let two = kin.bilinear_rnea_with(&qd, &qd, &qdd, g, false);
                let bits = |v: &JointVector| v.map(f64::to_bits);
                assert_eq!(bits(&one), bits(&two), "q {q:?} qd {qd:?} qdd {qdd:?}");
                assert_ne!(one, kin.bilinear_rnea_with(&qd, &qdd, &qdd, g, false));
            }
        }
    }
}
