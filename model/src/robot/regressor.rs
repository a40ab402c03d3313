//! The Slotine–Li regressor `Y(q, q̇, q̇_r, q̈_r)` of eqs. (33) and (38).

use super::rnea::AXIS;
use super::{JointVector, Kinematics, NJ, NP, PARAMS_PER_JOINT};
use crate::error::{ModelError, check_finite};
use crate::se3::hat;
use nalgebra::{SMatrix, Vector3, Vector6};

/// `Y` with `Y θ = M q̈_r + C(q, q̇) q̇_r + g + F_v q̇_r`, C in the Christoffel form.
pub type Regressor = SMatrix<f64, NJ, NP>;

type LinkBlock = SMatrix<f64, 6, 10>;

/// `G(w)` with `G(w) π = I w` for the 10 inertial parameters `π` of [`super::Inertia::to_params`].
#[inline]
fn momentum_block(w: &Vector6<f64>) -> LinkBlock {
    let (lx, ly, lz) = (w[0], w[1], w[2]);
    let (ax, ay, az) = (w[3], w[4], w[5]);
    let mut g = LinkBlock::zeros();
    // linear: m w_l + ŵ_a h
    g[(0, 0)] = lx;
    g[(1, 0)] = ly;
    g[(2, 0)] = lz;
    g.fixed_view_mut::<3, 3>(0, 1)
        .copy_from(&hat(&Vector3::new(ax, ay, az)));
    // angular: ī w_a − ŵ_l h
    g.fixed_view_mut::<3, 3>(3, 1)
        .copy_from(&(-hat(&Vector3::new(lx, ly, lz))));
    // ī w_a over [I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]
    g[(3, 4)] = ax;
    g[(3, 5)] = ay;
    g[(3, 7)] = az;
    g[(4, 5)] = ax;
    g[(4, 6)] = ay;
    g[(4, 8)] = az;
    g[(5, 7)] = ax;
    g[(5, 8)] = ay;
    g[(5, 9)] = az;
    g
}

/// `v ×*` applied to every column of a 6×10 block.
#[inline]
fn force_cross_block(v: &Vector6<f64>, b: &LinkBlock) -> LinkBlock {
    let lv = hat(&Vector3::new(v[0], v[1], v[2]));
    let w = hat(&Vector3::new(v[3], v[4], v[5]));
    let top = b.fixed_rows::<3>(0);
    let bottom = b.fixed_rows::<3>(3);
    let mut out = LinkBlock::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&(w * top));
    out.fixed_rows_mut::<3>(3)
        .copy_from(&(w * bottom + lv * top));
    out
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
        let fp = self.forward_pass(qd, qd_r, qdd_r, true);
        let mut y = Regressor::zeros();
        // axes[i]: joint i's unit twist expressed in link j's frame, for i ≤ j. Joint i's
        // torque from link j's force f_j is S_iᵀ X*_{i←j} f_j = axes[i] · f_j.
        let mut axes = [Vector6::zeros(); NJ];
        for j in 0..NJ {
            for axis in axes.iter_mut().take(j) {
                *axis = self.parent[j].twist_to_child(axis);
            }
            axes[j] = AXIS;
            let gx = momentum_block(&fp.vx[j]);
            let gy = momentum_block(&fp.vy[j]);
            let b = momentum_block(&fp.acc[j])
                + (force_cross_block(&fp.vx[j], &gy) + force_cross_block(&fp.vy[j], &gx)) * 0.5;
            let col = PARAMS_PER_JOINT * j;
            for (i, axis) in axes.iter().enumerate().take(j + 1) {
                let row = axis.transpose() * b;
                for k in 0..10 {
                    y[(i, col + k)] = row[k];
                }
            }
            y[(j, col + 10)] = qdd_r[j];
            y[(j, col + 11)] = qd_r[j];
        }
        Ok(y)
    }
}
