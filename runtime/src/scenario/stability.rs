//! Whether the arm and the 1 kHz loop can work together, judged before anything runs, from the
//! mass matrix at the initial posture:
//!
//! - the mass matrix must be positive definite (a joint that moves no mass, inertia or armature
//!   makes it singular, and the plant cannot integrate);
//! - the plant's explicit RK4 must be stable on the arm's fastest damping mode: with the viscous
//!   friction D, the modes of M ξ̇ = −D ξ decay at the rates λ of M⁻¹D, and RK4 with step
//!   h/substeps is stable on them only while λ·h/substeps ≤ [`RK4_REAL_BOUND`];
//! - the sampled damping of the controller (K_ξ, tracking) and of the hold mode (the hold
//!   damping) must be stable: a torque −K ξ_k held over the period gives, for the linear part of
//!   the dynamics, ξ_{k+1} = (Φ − Γ K) ξ_k with Φ = exp(−M⁻¹D h) and Γ = ∫₀ʰ exp(−M⁻¹D s) ds M⁻¹;
//!   its spectral radius must be below 1.
//!
//! - holding the initial posture against gravity must be within every joint's torque limit.
//!
//! Beyond that, gravity, Coriolis and the visual loop are slower than these modes and left out.

use super::{Arm, ScenarioError, err};
use nalgebra::DMatrix;

/// RK4's stability bound on the negative real axis: |R(z)| ≤ 1 for z ∈ [−2.785, 0].
pub const RK4_REAL_BOUND: f64 = 2.785;

/// What `plant.substeps = "auto"` keeps λ·h/substeps at or below: half of RK4's bound.
pub const AUTO_STEP: f64 = RK4_REAL_BOUND / 2.0;

/// The most substeps "auto" may choose (the key's own limit).
pub const MAX_SUBSTEPS: u32 = 100;

/// How far above 1 the sampled loop's spectral radius must be to be refused: the estimate's
/// own error (‖A^4096‖^(1/4096)) is below it.
pub const RADIUS_TOLERANCE: f64 = 1e-3;

/// The loop's figures for one arm.
#[derive(Clone, Debug, PartialEq)]
pub struct Stability {
    /// The fastest damping mode's rate (1/s) and the joint that moves most in it.
    pub damping_rate: f64,
    pub damping_joint: usize,
    /// λ · h / substeps against [`RK4_REAL_BOUND`].
    pub rk4_step: f64,
    /// The smallest substeps that keep RK4 stable.
    pub substeps_needed: u32,
    /// Spectral radius of the sampled loop with K_ξ, and with the hold damping.
    pub track_radius: f64,
    pub hold_radius: f64,
    /// The largest share of a joint's torque limit that holding the initial posture against
    /// gravity takes (the true robot, payload included), and that joint.
    pub gravity_share: f64,
    pub gravity_joint: usize,
}

/// The arm's linear damping dynamics at q0 (size n) and its sampled loop over one period:
/// M ξ̇ = −D ξ + τ with τ held over h gives ξ_{k+1} = Φ ξ_k + Γ τ_k.
struct Sampled {
    m: DMatrix<f64>,
    m_inv: DMatrix<f64>,
    d: DMatrix<f64>,
    phi: DMatrix<f64>,
    gamma: DMatrix<f64>,
    /// g(q0) of the true robot, per joint.
    gravity: Vec<f64>,
}

impl Sampled {
    /// From the true robot at q0; an error names the joint when M is singular.
    fn at(arm: &Arm, h: f64) -> Result<Self, ScenarioError> {
        let n = arm.truth.dof();
        let kin = arm
            .truth
            .kinematics(&arm.q0)
            .map_err(|e| err("plant.initial_q_deg", e.to_string()))?;
        let full = kin.crba();
        let gravity = kin.gravity().as_slice()[..n].to_vec();
        let m = DMatrix::from_fn(n, n, |i, j| full[(i, j)]);
        let d = diagonal(&arm.truth.dynamics.viscous.as_slice()[..n]);
        let Some(chol) = m.clone().cholesky() else {
            let j = (0..n)
                .min_by(|&a, &b| m[(a, a)].total_cmp(&m[(b, b)]))
                .unwrap_or(0);
            return Err(err(
                "plant",
                format!(
                    "the mass matrix at the initial posture is singular: joint `{}` moves no \
                     mass, inertia or armature (M_jj = {:.3e}); give its link an <inertial> or the \
                     joint an armature",
                    arm.joint_names.get(j).map_or("?", String::as_str),
                    m[(j, j)]
                ),
            ));
        };
        let m_inv = chol.inverse();
        // exp(h [[−M⁻¹D, M⁻¹], [0, 0]]) = [[Φ, Γ], [0, 1]].
        let mut aug = DMatrix::zeros(2 * n, 2 * n);
        aug.view_mut((0, 0), (n, n))
            .copy_from(&(-(&m_inv * &d) * h));
        aug.view_mut((0, n), (n, n)).copy_from(&(&m_inv * h));
        let e = aug.exp();
        Ok(Self {
            phi: e.view((0, 0), (n, n)).into_owned(),
            gamma: e.view((0, n), (n, n)).into_owned(),
            gravity,
            m,
            m_inv,
            d,
        })
    }

    /// The fastest rate (1/s) of M⁻¹D and the joint that moves most in its mode. M⁻¹D has the
    /// eigenvalues of the symmetric D^½ M⁻¹ D^½; its eigenvector y gives the mode M⁻¹ D^½ y.
    fn fastest_damping(&self) -> (f64, usize) {
        let root = self.d.map(f64::sqrt);
        let eig = (&root * &self.m_inv * &root).symmetric_eigen();
        let (i, rate) = eig
            .eigenvalues
            .iter()
            .copied()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        let mode = &self.m_inv * &root * eig.eigenvectors.column(i);
        (rate, mode.iamax())
    }

    /// The spectral radius of Φ − Γ K for a damping torque −K ξ_k held over the period.
    fn radius(&self, gains: &[f64]) -> f64 {
        spectral_radius(&(&self.phi - &self.gamma * diagonal(gains)))
    }

    /// The largest value of joint `j`'s entry in `gains` that keeps the sampled loop stable
    /// (bisection; the others as they are).
    fn largest_stable(&self, gains: &[f64], j: usize) -> f64 {
        let mut v = gains.to_vec();
        let (mut lo, mut hi) = (0.0, gains[j]);
        for _ in 0..40 {
            v[j] = 0.5 * (lo + hi);
            if self.radius(&v) <= 1.0 + RADIUS_TOLERANCE {
                lo = v[j];
            } else {
                hi = v[j];
            }
        }
        lo
    }

    /// The joint whose gain most affects the sampled loop: the largest gain over its diagonal
    /// mass.
    fn stiffest(&self, gains: &[f64]) -> usize {
        let m = &self.m;
        (0..gains.len())
            .max_by(|&a, &b| (gains[a] / m[(a, a)]).total_cmp(&(gains[b] / m[(b, b)])))
            .unwrap_or(0)
    }

    fn figures(&self, arm: &Arm, h: f64, substeps: u32) -> Stability {
        let n = self.m.nrows();
        let (rate, joint) = self.fastest_damping();
        let (gravity_joint, gravity_share) = (0..n)
            .map(|j| (j, self.gravity[j].abs() / arm.torque_limit[j]))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        Stability {
            gravity_share,
            gravity_joint,
            damping_rate: rate,
            damping_joint: joint,
            rk4_step: rate * h / f64::from(substeps),
            substeps_needed: ((rate * h / RK4_REAL_BOUND).ceil() as u32).max(1),
            track_radius: self.radius(&arm.k_xi.as_slice()[..n]),
            hold_radius: self.radius(&arm.hold_damping.as_slice()[..n]),
        }
    }
}

fn diagonal(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(v))
}

/// The spectral radius of `a`, from ‖a^(2^k)‖^(1/2^k) (Gelfand), squared with the scale kept
/// apart so that nothing overflows.
fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    let mut p = a.clone();
    let mut log_scale = 0.0; // log of the factor divided out so far, per unit of the power
    let mut power = 1.0;
    for _ in 0..12 {
        let norm = p.norm();
        if norm == 0.0 || !norm.is_finite() {
            return if norm == 0.0 { 0.0 } else { f64::INFINITY };
        }
        p /= norm;
        log_scale += norm.ln() / power;
        p = &p * &p;
        power *= 2.0;
    }
    (log_scale + p.norm().ln() / power).exp()
}

/// The figures of `arm` with a period of `h` and `substeps` RK4 steps per period; an error
/// names the joint when the mass matrix is singular.
pub fn of(arm: &Arm, h: f64, substeps: u32) -> Result<Stability, ScenarioError> {
    Ok(Sampled::at(arm, h)?.figures(arm, h, substeps))
}

/// `plant.substeps = "auto"`: the fewest RK4 steps per period that keep the arm's fastest
/// damping mode at or below [`AUTO_STEP`]; refused when that is more than [`MAX_SUBSTEPS`].
fn auto_substeps(sampled: &Sampled, h: f64) -> Result<u32, ScenarioError> {
    let (rate, _) = sampled.fastest_damping();
    let needed = (rate * h / AUTO_STEP).ceil().max(1.0);
    if needed > f64::from(MAX_SUBSTEPS) {
        return Err(err(
            "plant.substeps",
            format!(
                "\"auto\" would need {needed} RK4 steps per period for the arm's fastest damping \
                 mode ({rate:.4} 1/s), more than {MAX_SUBSTEPS}: lower the joint's damping or the period"
            ),
        ));
    }
    Ok(needed as u32)
}

/// Refuses an arm the loop cannot integrate or hold, naming the key, the number, the bound and
/// the fix; with `"auto"` substeps, chooses them first. Returns the figures and the substeps
/// judged.
pub fn check(
    arm: &Arm,
    h: f64,
    substeps: super::Substeps,
) -> Result<(Stability, u32), ScenarioError> {
    let sampled = Sampled::at(arm, h)?;
    let substeps = match substeps {
        super::Substeps::Count(n) => n,
        super::Substeps::Auto => auto_substeps(&sampled, h)?,
    };
    let s = sampled.figures(arm, h, substeps);
    let name = |j: usize| {
        arm.joint_names
            .get(j)
            .map_or("?", String::as_str)
            .to_string()
    };
    if s.gravity_share > 1.0 {
        let j = s.gravity_joint;
        return Err(err(
            format!("plant.torque_limit_nm[{j}]"),
            format!(
                "joint `{}` needs {:.2} N m to hold the initial posture against gravity (the true \
                 robot, its payload included), above its torque limit of {} N m: the arm would \
                 fall from the first tick; raise the limit or start from another \
                 plant.initial_q_deg",
                name(j),
                sampled.gravity[j].abs(),
                arm.torque_limit[j]
            ),
        ));
    }
    if s.rk4_step > RK4_REAL_BOUND {
        return Err(err(
            "plant.substeps",
            format!(
                "the plant's RK4 is unstable on this arm: its fastest damping mode (mostly joint \
                 `{}`) decays at {:.4} 1/s, and that times the step h/substeps is {:.3}, above RK4's \
                 bound {RK4_REAL_BOUND}; substeps = {} or more makes it stable",
                name(s.damping_joint),
                s.damping_rate,
                s.rk4_step,
                s.substeps_needed
            ),
        ));
    }
    let n = arm.truth.dof();
    for (key, radius, gains) in [
        ("controller.k_xi", s.track_radius, &arm.k_xi.as_slice()[..n]),
        (
            "controller.hold_damping",
            s.hold_radius,
            &arm.hold_damping.as_slice()[..n],
        ),
    ] {
        // A joint without damping keeps its mode at 1 (not unstable); the estimate of the
        // radius is good to about 1e-3.
        if radius > 1.0 + RADIUS_TOLERANCE {
            let j = sampled.stiffest(gains);
            let most = sampled.largest_stable(gains, j);
            return Err(err(
                key,
                format!(
                    "the sampled loop is unstable: a damping torque held over the {} ms period \
                     grows by a factor {radius:.3} per tick (it must be below 1); joint `{}` has \
                     {} N m s/rad on an inertia of {:.3e} kg m², and at most {most:.4} keeps the \
                     loop stable (half of that leaves a margin)",
                    h * 1e3,
                    name(j),
                    gains[j],
                    sampled.m[(j, j)]
                ),
            ));
        }
    }
    Ok((s, substeps))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RK4's amplification on ẋ = λx is R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 with z = hλ: the
    /// bound is where |R| crosses 1 on the negative real axis.
    #[test]
    fn the_rk4_bound_is_where_its_amplification_reaches_one() {
        let r = |z: f64| 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0;
        assert!(r(-RK4_REAL_BOUND).abs() <= 1.0);
        assert!(r(-RK4_REAL_BOUND - 0.001).abs() > 1.0);
        assert!((0..=2785).all(|i| r(-(i as f64) * 1e-3).abs() <= 1.0));
    }

    /// The spectral radius of known matrices: a diagonal, a rotation-like block whose norm
    /// exceeds its radius, and a non-normal (Jordan-like) one.
    #[test]
    fn spectral_radius_of_known_matrices() {
        let diag = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.5, -0.9, 0.1]));
        assert!((spectral_radius(&diag) - 0.9).abs() < 1e-3);
        let rot = DMatrix::from_row_slice(2, 2, &[0.0, -1.2, 1.2, 0.0]);
        assert!((spectral_radius(&rot) - 1.2).abs() < 1e-3);
        let jordan = DMatrix::from_row_slice(2, 2, &[0.8, 5.0, 0.0, 0.8]);
        assert!(
            (spectral_radius(&jordan) - 0.8).abs() < 5e-3,
            "{}",
            spectral_radius(&jordan)
        );
    }
}
