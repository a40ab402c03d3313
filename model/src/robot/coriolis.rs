//! The Coriolis matrix in the Christoffel form, for which `Ṁ − 2C` is skew-symmetric.

use super::{JointMatrix, JointVector, Kinematics};
use crate::error::{ModelError, check_finite};

impl Kinematics<'_> {
    /// `C(q, q̇)` with column k equal to `Γ(q̇, e_k)`, the Christoffel form's bilinear
    /// velocity product (see the module docs of RNEA).
    pub fn coriolis_matrix(&self, qd: &JointVector) -> Result<JointMatrix, ModelError> {
        check_finite("qd", qd.iter())?;
        let z = JointVector::zeros();
        let mut c = JointMatrix::zeros();
        for k in 0..self.model.dof() {
            let mut e = JointVector::zeros();
            e[k] = 1.0;
            c.set_column(k, &self.bilinear_rnea(qd, &e, &z, false));
        }
        Ok(c)
    }
}
