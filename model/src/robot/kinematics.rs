//! Forward kinematics (base → joints → flange → camera) and the body Jacobians.

use super::{Jacobian, JacobianInverse, JointVector, Model, NJ};
use crate::error::{ModelError, check_finite};
use crate::se3::{RigidMotion, motion_cross, rot_z};
use nalgebra::{Matrix6, Vector6};

/// The quantities of one configuration `q`: every joint frame's pose, relative to its parent
/// and to the base, and the flange and camera poses. Built by [`Model::kinematics`], it is the
/// workspace every algorithm reads, so a tick computes the transforms once.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<'m> {
    pub(crate) model: &'m Model,
    pub(crate) q: JointVector,
    /// Joint j's frame in joint j−1's frame (the base for j = 0).
    pub(crate) parent: [RigidMotion; NJ],
    /// Joint j's frame in the base.
    pub(crate) world: [RigidMotion; NJ],
    flange: RigidMotion,
    camera: RigidMotion,
}

impl<'m> Kinematics<'m> {
    pub(crate) fn new(model: &'m Model, q: &JointVector) -> Result<Self, ModelError> {
        check_finite("q", q.iter())?;
        let g = &model.geometry;
        let n = g.n;
        let mut parent = [RigidMotion::identity(); NJ];
        let mut world = [RigidMotion::identity(); NJ];
        for j in 0..n {
            parent[j] = g.placement[j].compose(&RigidMotion::rotation(rot_z(q[j])));
            world[j] = if j == 0 {
                parent[0]
            } else {
                world[j - 1].compose(&parent[j])
            };
        }
        let flange = world[n - 1].compose(&g.flange);
        let camera = flange.compose(&g.mount);
        Ok(Self {
            model,
            q: *q,
            parent,
            world,
            flange,
            camera,
        })
    }

    pub fn model(&self) -> &'m Model {
        self.model
    }

    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// The flange (the tip link's frame) in the base, `T_flange`.
    pub fn flange(&self) -> &RigidMotion {
        &self.flange
    }

    /// The camera in the base, `g_wc`.
    pub fn camera(&self) -> &RigidMotion {
        &self.camera
    }

    /// Joint j's frame in the base (the identity for a padding joint).
    pub fn joint_frame(&self, j: usize) -> &RigidMotion {
        &self.world[j]
    }

    /// The body Jacobian of `frame` (a pose in the base rigidly attached to the last link):
    /// column j is joint j's unit twist expressed at and in that frame, rows `[v; ω]`.
    fn body_jacobian_of(&self, frame: &RigidMotion) -> Jacobian {
        let inv = frame.inverse();
        let axis = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let mut jac = Jacobian::zeros();
        for j in 0..self.model.dof() {
            let g = inv.compose(&self.world[j]);
            jac.set_column(j, &g.twist_to_parent(&axis));
        }
        jac
    }

    /// `J̇` of a body Jacobian: column j is `J_j × Σ_{k>j} J_k q̇_k`, the motion of joint j's
    /// axis as seen from the frame, which the joints beyond j move.
    fn body_jacobian_dot_of(jac: &Jacobian, qd: &JointVector, n: usize) -> Jacobian {
        let mut out = Jacobian::zeros();
        let mut outer = Vector6::zeros();
        for j in (0..n).rev() {
            let col = jac.column(j).into_owned();
            out.set_column(j, &motion_cross(&col, &outer));
            outer += col * qd[j];
        }
        out
    }

    /// The flange's body Jacobian (Pinocchio's LOCAL frame Jacobian of the tip frame).
    pub fn flange_jacobian(&self) -> Jacobian {
        self.body_jacobian_of(&self.flange)
    }

    /// The camera's body Jacobian `J_b` of eq. (31): `u_c = J_b q̇`.
    pub fn body_jacobian(&self) -> Jacobian {
        self.body_jacobian_of(&self.camera)
    }

    /// The time derivative of [`Kinematics::flange_jacobian`] along `qd`.
    pub fn flange_jacobian_dot(&self, qd: &JointVector) -> Result<Jacobian, ModelError> {
        check_finite("qd", qd.iter())?;
        Ok(Self::body_jacobian_dot_of(
            &self.flange_jacobian(),
            qd,
            self.model.dof(),
        ))
    }

    /// `J̇_b` along `qd`, with `J_b` already computed (the per-tick path computes it once).
    pub fn body_jacobian_dot(
        &self,
        jb: &Jacobian,
        qd: &JointVector,
    ) -> Result<Jacobian, ModelError> {
        check_finite("qd", qd.iter())?;
        Ok(Self::body_jacobian_dot_of(jb, qd, self.model.dof()))
    }
}

/// The 1-norm condition-number limit above which [`jacobian_inverse`] refuses.
pub const DEFAULT_JACOBIAN_CONDITION_LIMIT: f64 = 1e6;

/// A right inverse of the body Jacobian of an arm of `n` joints: `J⁻¹` for n = 6 and the
/// pseudo-inverse `Jᵀ (J Jᵀ)⁻¹` for n > 6 (the least-norm joint velocity), refused (an error,
/// never a NaN) when singular or when its 1-norm condition number exceeds `limit`. For n > 6
/// the condition number is that of `J Jᵀ`, square-rooted so that it measures `J` as for
/// n = 6. Returns the inverse (zero rows on the padding) and the condition number.
pub fn jacobian_inverse(
    jac: &Jacobian,
    n: usize,
    limit: f64,
) -> Result<(JacobianInverse, f64), ModelError> {
    let singular = |condition| ModelError::SingularJacobian {
        what: "body Jacobian",
        condition,
        limit,
    };
    check_finite("J_b", jac.iter())?;
    if n < 6 {
        return Err(ModelError::TooFewJoints { n, needed: 6 });
    }
    let square: Matrix6<f64> = if n == 6 {
        jac.fixed_columns::<6>(0).into_owned()
    } else {
        jac * jac.transpose()
    };
    let Some(inv) = square.lu().try_inverse() else {
        return Err(singular(f64::INFINITY));
    };
    let mut condition = norm1(&square) * norm1(&inv);
    if n > 6 {
        condition = condition.sqrt();
    }
    if !condition.is_finite() || condition > limit {
        return Err(singular(condition));
    }
    let right = if n == 6 {
        let mut r = JacobianInverse::zeros();
        r.fixed_rows_mut::<6>(0).copy_from(&inv);
        r
    } else {
        jac.transpose() * inv
    };
    Ok((right, condition))
}

fn norm1(m: &Matrix6<f64>) -> f64 {
    m.column_iter()
        .map(|c| c.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}
