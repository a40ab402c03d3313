//! The Slotine–Li regressor `Y(q, q̇, q̇_r, q̈_r)` of eqs. (33) and (38).

use super::rnea::AXIS;
use super::{JointVector, Kinematics, NJ, NP, PARAMS_PER_JOINT};
use crate::error::{ModelError, check_finite};
use nalgebra::{SMatrix, Vector6};

/// `Y` with `Y θ = M q̈_r + C(q, q̇) q̇_r + g + F_v q̇_r`, C in the Christoffel form.
pub type Regressor = SMatrix<f64, NJ, NP>;

/// `uᵀ G(w)`, where `G(w) π = I w` for the 10 inertial parameters `π` of
/// [`super::Inertia::to_params`]: the power of the force `I w` against the twist `u`, as a
/// row over `π`. With `I w = (m w_l + w_a × h, Ī w_a − w_l × h)`.
#[inline]
fn power_row(u: &Vector6<f64>, w: &Vector6<f64>) -> [f64; 10] {
    let (ul, ua) = (u.fixed_rows::<3>(0), u.fixed_rows::<3>(3));
    let (wl, wa) = (w.fixed_rows::<3>(0), w.fixed_rows::<3>(3));
    // u_l · (ŵ_a h) − u_a · (ŵ_l h) = (u_l × w_a − u_a × w_l) · h
    let h = ul.cross(&wa) - ua.cross(&wl);
    [
        ul.dot(&wl),
        h.x,
        h.y,
        h.z,
        ua.x * wa.x,
        ua.x * wa.y + ua.y * wa.x,
        ua.y * wa.y,
        ua.x * wa.z + ua.z * wa.x,
        ua.y * wa.z + ua.z * wa.y,
        ua.z * wa.z,
    ]
}

/// The motion cross product `u ×ₘ v`, so that `uᵀ (v ×* f) = (u ×ₘ v)ᵀ f` for a force `f`.
#[inline]
fn motion_cross(u: &Vector6<f64>, v: &Vector6<f64>) -> Vector6<f64> {
    let (ul, ua) = (u.fixed_rows::<3>(0), u.fixed_rows::<3>(3));
    let (vl, va) = (v.fixed_rows::<3>(0), v.fixed_rows::<3>(3));
    let l = ua.cross(&vl) + ul.cross(&va);
    let a = ua.cross(&va);
    Vector6::new(l.x, l.y, l.z, a.x, a.y, a.z)
}

impl Kinematics<'_> {
    /// The regressor at `(q, q̇, q̇_r, q̈_r)`, with q from this configuration. Depends on the
    /// geometry only, never on the dynamic parameters.
    ///
    /// Link j's force is `I a_j + ½ (v_j(q̇) ×* I v_j(q̇_r) + v_j(q̇_r) ×* I v_j(q̇))`, linear in
    /// its parameters; each joint i ≤ j feels its component along joint i's axis.
    pub fn regressor(
        &self,
        qd: &JointVector,
        qd_r: &JointVector,
        qdd_r: &JointVector,
    ) -> Result<Regressor, ModelError> {
        check_finite("qd", qd.iter())?;
        check_finite("qd_r", qd_r.iter())?;
        check_finite("qdd_r", qdd_r.iter())?;
        let fp = self.forward_pass(qd, qd_r, qdd_r, true, qd == qd_r);
        let mut y = Regressor::zeros();
        // axes[i]: joint i's unit twist expressed in link j's frame, for i ≤ j. Joint i's
        // torque from link j's force f_j is S_iᵀ X*_{i←j} f_j = axes[i] · f_j.
        let mut axes = [Vector6::zeros(); NJ];
        for j in 0..self.model.dof() {
            for axis in axes.iter_mut().take(j) {
                *axis = self.parent[j].twist_to_child(axis);
            }
            axes[j] = AXIS;
            let col = PARAMS_PER_JOINT * j;
            for (i, axis) in axes.iter().enumerate().take(j + 1) {
                // axisᵀ (G(a) + ½ (v_x ×* G(v_y) + v_y ×* G(v_x))) over link j's parameters.
                let ga = power_row(axis, &fp.acc[j]);
                let gy = power_row(&motion_cross(axis, &fp.vx[j]), &fp.vy[j]);
                let gx = power_row(&motion_cross(axis, &fp.vy[j]), &fp.vx[j]);
                for k in 0..10 {
                    y[(i, col + k)] = ga[k] + 0.5 * (gy[k] + gx[k]);
                }
            }
            y[(j, col + 10)] = qdd_r[j];
            y[(j, col + 11)] = qd_r[j];
        }
        Ok(y)
    }
}
