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
//! Gravity, Coriolis and the visual loop are slower than these modes and left out.

use super::{Arm, ScenarioError, err};
use nalgebra::DMatrix;

/// RK4's stability bound on the negative real axis: |R(z)| ≤ 1 for z ∈ [−2.785, 0].
pub const RK4_REAL_BOUND: f64 = 2.785;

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
}

/// The joint-space matrices at q0, of size n.
struct Matrices {
    m: DMatrix<f64>,
    d: DMatrix<f64>,
}

fn matrices(arm: &Arm) -> Result<Matrices, ScenarioError> {
    let n = arm.truth.dof();
    let kin = arm
        .truth
        .kinematics(&arm.q0)
        .map_err(|e| err("plant.initial_q_deg", e.to_string()))?;
    let full = kin.crba();
    let m = DMatrix::from_fn(n, n, |i, j| full[(i, j)]);
    let d = DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            arm.truth.dynamics.viscous[i]
        } else {
            0.0
        }
    });
    Ok(Matrices { m, d })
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

/// ξ_{k+1} = (Φ − Γ K) ξ_k for a torque −K ξ_k held over `h`: its spectral radius.
fn sampled_radius(x: &Matrices, k: &DMatrix<f64>, h: f64, m_inv: &DMatrix<f64>) -> f64 {
    let n = x.m.nrows();
    // exp(h [[−M⁻¹D, M⁻¹], [0, 0]]) = [[Φ, Γ], [0, 1]].
    let mut aug = DMatrix::zeros(2 * n, 2 * n);
    aug.view_mut((0, 0), (n, n))
        .copy_from(&(-(m_inv * &x.d) * h));
    aug.view_mut((0, n), (n, n)).copy_from(&(m_inv * h));
    let e = aug.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, n)).into_owned();
    spectral_radius(&(phi - gamma * k))
}

/// The figures of `arm` with a period of `h` and `substeps` RK4 steps per period; an error
/// names the joint when the mass matrix is singular.
pub fn of(
    arm: &Arm,
    joint_names: &[String],
    h: f64,
    substeps: u32,
) -> Result<Stability, ScenarioError> {
    let x = matrices(arm)?;
    let n = x.m.nrows();
    let Some(chol) = x.m.clone().cholesky() else {
        let j = (0..n)
            .min_by(|&a, &b| x.m[(a, a)].total_cmp(&x.m[(b, b)]))
            .unwrap_or(0);
        return Err(err(
            "plant",
            format!(
                "the mass matrix at the initial posture is singular: joint `{}` moves no mass, \
                 inertia or armature (M_jj = {:.3e}); give its link an <inertial> or the joint an \
                 armature",
                joint_names.get(j).map_or("?", String::as_str),
                x.m[(j, j)]
            ),
        ));
    };
    let m_inv = chol.inverse();
    // M = L Lᵀ: the rates of M⁻¹D are the eigenvalues of L⁻¹ D L⁻ᵀ (symmetric).
    let l = chol.l();
    let l_inv = l
        .clone()
        .try_inverse()
        .unwrap_or_else(|| DMatrix::identity(n, n));
    let sym = &l_inv * &x.d * l_inv.transpose();
    let eig = sym.symmetric_eigen();
    let (i, rate) = eig
        .eigenvalues
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((0, 0.0));
    let mode = l_inv.transpose() * eig.eigenvectors.column(i);
    let joint = mode.iamax();
    let rk4_step = rate * h / f64::from(substeps);
    let substeps_needed = ((rate * h / RK4_REAL_BOUND).ceil() as u32).max(1);
    let k_xi = diagonal(&arm.k_xi.as_slice()[..n]);
    let hold = diagonal(&arm.hold_damping.as_slice()[..n]);
    Ok(Stability {
        damping_rate: rate,
        damping_joint: joint,
        rk4_step,
        substeps_needed,
        track_radius: sampled_radius(&x, &k_xi, h, &m_inv),
        hold_radius: sampled_radius(&x, &hold, h, &m_inv),
    })
}

/// The largest value of joint `j`'s entry in `gains` that keeps the sampled loop stable
/// (bisection; the others as they are).
fn largest_stable(arm: &Arm, gains: &[f64], j: usize, h: f64) -> Result<f64, ScenarioError> {
    let x = matrices(arm)?;
    let m_inv = x.m.clone().cholesky().map(|c| c.inverse()).ok_or_else(|| {
        err(
            "plant",
            "the mass matrix at the initial posture is singular",
        )
    })?;
    let stable = |g: f64| {
        let mut v = gains.to_vec();
        v[j] = g;
        sampled_radius(&x, &diagonal(&v), h, &m_inv) <= 1.0 + RADIUS_TOLERANCE
    };
    let (mut lo, mut hi) = (0.0, gains[j]);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo)
}

/// The joint whose gain most affects the sampled loop: the one whose gain over its diagonal
/// mass is largest.
fn stiffest(arm: &Arm, gains: &[f64]) -> Result<usize, ScenarioError> {
    let x = matrices(arm)?;
    Ok((0..gains.len())
        .max_by(|&a, &b| (gains[a] / x.m[(a, a)]).total_cmp(&(gains[b] / x.m[(b, b)])))
        .unwrap_or(0))
}

/// Refuses an arm the loop cannot integrate or hold, naming the key, the number, the bound and
/// the fix.
pub fn check(arm: &Arm, h: f64, substeps: u32) -> Result<Stability, ScenarioError> {
    let names = &arm.joint_names;
    let s = of(arm, names, h, substeps)?;
    let name = |j: usize| names.get(j).map_or("?", String::as_str).to_string();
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
            let j = stiffest(arm, gains)?;
            let most = largest_stable(arm, gains, j, h)?;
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
                    matrices(arm)?.m[(j, j)]
                ),
            ));
        }
    }
    Ok(s)
}
