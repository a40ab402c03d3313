//! The terms of Ẇ that the closed-loop tests check along a run: xᵀQx of eq. (47) and the
//! viscous friction's dissipation ξᵀF_vξ (shared by `closed_loop` and `adaptation`).

use model::robot::JointVector;
use model::se3::b_matrix;
use nalgebra::{Matrix6, Vector6};
use runtime::scenario::Scenario;

pub struct Dissipation {
    k_xi: JointVector,
    /// B(p_d)ᵀ K_c B(p_d).
    k_ctrl: Matrix6<f64>,
    k_e: Vector6<f64>,
    /// The true robot's viscous friction.
    f_v: JointVector,
}

impl Dissipation {
    /// For an arm scenario (None for the free camera).
    pub fn of(scenario: &Scenario) -> Option<Self> {
        let arm = scenario.arm.as_ref()?;
        let b = b_matrix(&scenario.goal.p);
        let kc = Matrix6::from_diagonal(&Vector6::from_column_slice(&scenario.spec.controller.k_c));
        Some(Self {
            k_xi: arm.k_xi,
            k_ctrl: b.transpose() * kc * b,
            k_e: scenario.k_e(),
            f_v: JointVector::from_column_slice(&arm.truth.dynamics.viscous),
        })
    }

    /// xᵀQx = ξᵀK_ξξ + e_cᵀBᵀK_cB e_c + e_eᵀK_e e_e.
    pub fn xqx(&self, xi: &JointVector, e_c: &Vector6<f64>, e_e: &Vector6<f64>) -> f64 {
        xi.dot(&self.k_xi.component_mul(xi))
            + e_c.dot(&(self.k_ctrl * e_c))
            + e_e.dot(&self.k_e.component_mul(e_e))
    }

    /// ξᵀF_vξ.
    pub fn friction(&self, xi: &JointVector) -> f64 {
        xi.dot(&self.f_v.component_mul(xi))
    }
}
