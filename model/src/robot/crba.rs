//! The composite-rigid-body algorithm for the joint-space mass matrix.

use super::spatial::{Inertia, force_to_parent};
use super::{JointMatrix, Kinematics, NJ};

impl Kinematics<'_> {
    /// The mass matrix `M(q)` (CRBA), reflected motor inertia on the diagonal. Symmetric; the
    /// identity on the padding.
    pub fn crba(&self) -> JointMatrix {
        let d = &self.model.dynamics;
        let n = self.model.dof();
        let mut composite: [Inertia; NJ] = d.links;
        for j in (1..n).rev() {
            let up = composite[j].to_parent(&self.parent[j]);
            composite[j - 1] = composite[j - 1].add(&up);
        }
        let mut m = JointMatrix::identity();
        for i in 0..n {
            let mut f = composite[i].apply(&super::rnea::AXIS);
            m[(i, i)] = f[5] + d.armature[i];
            for j in (0..i).rev() {
                f = force_to_parent(&self.parent[j + 1], &f);
                m[(j, i)] = f[5];
                m[(i, j)] = f[5];
            }
        }
        m
    }
}
