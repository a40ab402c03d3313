//! Forward dynamics by the mass matrix and its Cholesky factor.

use super::{JointVector, Kinematics};
use crate::error::{ModelError, check_finite};

impl Kinematics<'_> {
    /// `q̈ = M⁻¹ (τ − C q̇ − g − F_v q̇)` for the net joint torque `tau` (subtract Coulomb
    /// friction before calling, if the plant models it).
    pub fn forward_dynamics(
        &self,
        qd: &JointVector,
        tau: &JointVector,
    ) -> Result<JointVector, ModelError> {
        check_finite("tau", tau.iter())?;
        let bias = self.rnea(qd, &JointVector::zeros())?;
        let chol = self
            .crba()
            .cholesky()
            .ok_or(ModelError::MassMatrixNotPositiveDefinite)?;
        Ok(chol.solve(&(tau - bias)))
    }
}
