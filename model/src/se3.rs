//! Rigid motions on SE(3) = R³ × SO(3) and the error function on SO(3) (paper, section 2).
//!
//! Twists are 6-vectors ordered `[v; ω]`, as the paper's body velocity `u_c = [v_wcᵀ ω_wcᵀ]ᵀ`.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// `â`: the skew-symmetric matrix with `â b = a × b` (section 2.1).
#[inline]
pub fn hat(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// `A^∨`: the vector of a skew-symmetric matrix (the inverse of [`hat`]). Reads the strictly
/// lower triangle; apply it to `sk(A)` when `A` is not already skew.
#[inline]
pub fn vee(a: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(a[(2, 1)], a[(0, 2)], a[(1, 0)])
}

/// `sk(A) = ½(A − Aᵀ)`.
#[inline]
pub fn sk(a: &Matrix3<f64>) -> Matrix3<f64> {
    (a - a.transpose()) * 0.5
}

/// The error function `φ(R) = ½ tr(I − R)`, eq. (5). Equals `1 − cos θ` for a rotation by θ.
#[inline]
pub fn phi(r: &Matrix3<f64>) -> f64 {
    0.5 * (3.0 - r.trace())
}

/// `e_R(R) = sk(R)^∨` (Property 1.2). Equals `sin θ · n` for a rotation by θ about `n`.
#[inline]
pub fn e_r(r: &Matrix3<f64>) -> Vector3<f64> {
    vee(&sk(r))
}

/// The constants of Property 1.3, `b₂‖e_R‖² ≤ φ ≤ b₁‖e_R‖²` whenever `φ(R) < 1`.
///
/// With `φ = 1 − cos θ` and `‖e_R‖ = sin θ`, `φ/‖e_R‖² = 1/(1 + cos θ)`; `φ < 1` means
/// `cos θ > 0`, so the ratio lies in `[½, 1)`: `b₂ = ½` (attained at θ → 0), `b₁ = 1` (the
/// supremum as θ → π/2).
pub const PROPERTY_1_3_B1: f64 = 1.0;
/// See [`PROPERTY_1_3_B1`].
pub const PROPERTY_1_3_B2: f64 = 0.5;

/// SO(3) exponential (Rodrigues), with series expansions near θ = 0.
pub fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = w.norm_squared();
    let t = t2.sqrt();
    // a = sin θ / θ, b = (1 − cos θ) / θ²
    let (a, b) = if t < 1e-4 {
        (1.0 - t2 / 6.0, 0.5 - t2 / 24.0)
    } else {
        (t.sin() / t, (1.0 - t.cos()) / t2)
    };
    let w_hat = hat(w);
    Matrix3::identity() + w_hat * a + w_hat * w_hat * b
}

/// The SO(3) left Jacobian `∫₀¹ exp(s ŵ) ds = I + (1 − cos θ)/θ² ŵ + (θ − sin θ)/θ³ ŵ²`:
/// the translation part of the SE(3) exponential, and the variation-of-constants factor of
/// `ẋ = ŵ x + b` held over one step.
pub fn so3_left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = w.norm_squared();
    let t = t2.sqrt();
    let (b, c) = if t < 1e-4 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let wh = hat(w);
    Matrix3::identity() + wh * b + wh * wh * c
}

/// SO(3) logarithm: the rotation vector `θ n` with θ ∈ [0, π]. Accurate near 0 (series) and
/// near π (axis from the symmetric part of R, sign from its skew part).
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let s_vec = e_r(r); // sin θ · n
    let s = s_vec.norm();
    let c = (0.5 * (r.trace() - 1.0)).clamp(-1.0, 1.0);
    let theta = s.atan2(c);
    if theta < 1e-4 {
        // θ / sin θ ≈ 1 + θ²/6
        return s_vec * (1.0 + theta * theta / 6.0);
    }
    if theta < std::f64::consts::PI - 1e-3 {
        return s_vec * (theta / s);
    }
    // Near π: (R + Rᵀ)/2 = cos θ I + (1 − cos θ) n nᵀ.
    let sym = (r + r.transpose()) * 0.5;
    let nnt = (sym - Matrix3::identity() * c) / (1.0 - c);
    let k = (0..3)
        .max_by(|&i, &j| nnt[(i, i)].total_cmp(&nnt[(j, j)]))
        .unwrap_or(0);
    let mut n = Vector3::new(nnt[(0, k)], nnt[(1, k)], nnt[(2, k)]);
    n /= n.norm();
    if n.dot(&s_vec) < 0.0 {
        n = -n;
    }
    n * theta
}

/// The nearest rotation matrix (polar decomposition via SVD), for re-orthonormalising an
/// integrated attitude.
pub fn reorthonormalize(r: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = r.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return *r;
    };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * v_t
}

/// `B(a) = [I 0; â I]`, eq. (30).
pub fn b_matrix(a: &Vector3<f64>) -> Matrix6<f64> {
    let mut b = Matrix6::identity();
    b.fixed_view_mut::<3, 3>(3, 0).copy_from(&hat(a));
    b
}

/// A rigid motion `g = (p, R)`, acting on points as `g(x) = R x + p` (eq. 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidMotion {
    pub p: Vector3<f64>,
    pub r: Matrix3<f64>,
}

impl Default for RigidMotion {
    fn default() -> Self {
        Self::identity()
    }
}

impl RigidMotion {
    pub fn new(p: Vector3<f64>, r: Matrix3<f64>) -> Self {
        Self { p, r }
    }

    pub fn identity() -> Self {
        Self {
            p: Vector3::zeros(),
            r: Matrix3::identity(),
        }
    }

    /// A pure translation.
    pub fn translation(p: Vector3<f64>) -> Self {
        Self {
            p,
            r: Matrix3::identity(),
        }
    }

    /// A pure rotation.
    pub fn rotation(r: Matrix3<f64>) -> Self {
        Self {
            p: Vector3::zeros(),
            r,
        }
    }

    /// `g_ab ∘ g_bc = (p_ab + R_ab p_bc, R_ab R_bc)`, eq. (2).
    #[inline]
    pub fn compose(&self, other: &RigidMotion) -> RigidMotion {
        RigidMotion {
            p: self.p + self.r * other.p,
            r: self.r * other.r,
        }
    }

    /// `g⁻¹ = (−Rᵀp, Rᵀ)`.
    #[inline]
    pub fn inverse(&self) -> RigidMotion {
        let rt = self.r.transpose();
        RigidMotion {
            p: -(rt * self.p),
            r: rt,
        }
    }

    /// `g(x) = R x + p`, eq. (1).
    #[inline]
    pub fn act(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x + self.p
    }

    /// The 4×4 homogeneous matrix.
    pub fn to_homogeneous(&self) -> nalgebra::Matrix4<f64> {
        let mut t = nalgebra::Matrix4::identity();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        t.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.p);
        t
    }

    /// Expresses a twist `[v; ω]` of the frame this motion lands in (its "child" frame B,
    /// for `g = g_ab`) in frame B's coordinates, given the twist of frame A in A's
    /// coordinates: the body velocity of a frame rigidly attached to A at `g`. This is
    /// `Ad_{g⁻¹}`.
    #[inline]
    pub fn twist_to_child(&self, t: &Vector6<f64>) -> Vector6<f64> {
        let v = t.fixed_rows::<3>(0).into_owned();
        let w = t.fixed_rows::<3>(3).into_owned();
        let rt = self.r.transpose();
        let vc = rt * (v + w.cross(&self.p));
        let wc = rt * w;
        Vector6::new(vc.x, vc.y, vc.z, wc.x, wc.y, wc.z)
    }

    /// `Ad_g`: a twist of the child frame in child coordinates, expressed at and in the parent.
    #[inline]
    pub fn twist_to_parent(&self, t: &Vector6<f64>) -> Vector6<f64> {
        let v = t.fixed_rows::<3>(0).into_owned();
        let w = t.fixed_rows::<3>(3).into_owned();
        let wp = self.r * w;
        let vp = self.r * v + self.p.cross(&wp);
        Vector6::new(vp.x, vp.y, vp.z, wp.x, wp.y, wp.z)
    }

    /// The 6×6 matrix of [`RigidMotion::twist_to_child`], `Ad_{g⁻¹}`.
    pub fn adjoint_inverse(&self) -> Matrix6<f64> {
        let rt = self.r.transpose();
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-rt * hat(&self.p)));
        a.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
        a
    }

    /// Every entry finite.
    pub fn is_finite(&self) -> bool {
        self.p.iter().chain(self.r.iter()).all(|x| x.is_finite())
    }
}

/// Rotation about x by `a` radians.
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `a` radians.
pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `a` radians.
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The rotation that turns the z axis into the unit vector `d` (Rodrigues): the identity for
/// z itself, half a turn about x for −z.
pub fn rotation_z_to(d: &Vector3<f64>) -> Matrix3<f64> {
    let z = Vector3::z();
    let axis = z.cross(d);
    let s = axis.norm();
    let c = z.dot(d);
    if s < 1e-12 {
        return if c > 0.0 {
            Matrix3::identity()
        } else {
            // Half a turn about x.
            Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
        };
    }
    let k = hat(&(axis / s));
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// The motion cross product `m₁ × m₂` for twists `[v; ω]`:
/// `(ω₁ × v₂ + v₁ × ω₂, ω₁ × ω₂)`.
#[inline]
pub fn motion_cross(m1: &Vector6<f64>, m2: &Vector6<f64>) -> Vector6<f64> {
    let v1 = m1.fixed_rows::<3>(0);
    let w1 = m1.fixed_rows::<3>(3);
    let v2 = m2.fixed_rows::<3>(0);
    let w2 = m2.fixed_rows::<3>(3);
    let a = w1.cross(&v2) + v1.cross(&w2);
    let b = w1.cross(&w2);
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hat_is_cross_product() {
        let a = Vector3::new(1.0, -2.0, 0.5);
        let b = Vector3::new(0.3, 0.7, -1.1);
        assert!((hat(&a) * b - a.cross(&b)).norm() < 1e-15);
        assert_eq!(vee(&hat(&a)), a);
    }

    #[test]
    fn b_matrix_blocks() {
        let a = Vector3::new(0.1, 0.2, 0.3);
        let b = b_matrix(&a);
        let x = Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        let y = b * x;
        let top = Vector3::new(1.0, 2.0, 3.0);
        let bottom = a.cross(&top) + Vector3::new(4.0, 5.0, 6.0);
        assert!((y.fixed_rows::<3>(0) - top).norm() < 1e-15);
        assert!((y.fixed_rows::<3>(3) - bottom).norm() < 1e-15);
    }

    #[test]
    fn phi_and_e_r_of_a_rotation_about_z() {
        let t = 0.7_f64;
        let r = rot_z(t);
        assert!((phi(&r) - (1.0 - t.cos())).abs() < 1e-15);
        assert!((e_r(&r) - Vector3::new(0.0, 0.0, t.sin())).norm() < 1e-15);
    }

    #[test]
    fn log_at_exactly_pi() {
        let r = rot_x(std::f64::consts::PI);
        let w = log_so3(&r);
        assert!((w.norm() - std::f64::consts::PI).abs() < 1e-12);
        assert!((exp_so3(&w) - r).norm() < 1e-12);
    }

    #[test]
    fn reorthonormalize_restores_a_rotation() {
        let r = rot_z(0.3) * rot_x(1.1);
        let noisy = r + Matrix3::new(1e-3, 0.0, 2e-3, 0.0, -1e-3, 0.0, 1e-3, 0.0, 0.0);
        let q = reorthonormalize(&noisy);
        assert!((q.transpose() * q - Matrix3::identity()).norm() < 1e-14);
        assert!((q.determinant() - 1.0).abs() < 1e-14);
        assert!((q - r).norm() < 5e-3);
    }
}
