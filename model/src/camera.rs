//! The pinhole camera of section 3.2 (eqs. 14–16), its image Jacobian (eqs. 21–22) and the
//! measurement `y = J†(f − f̄)` of eq. (23), in pixel units. Lens distortion is left out, as in
//! the paper.

use crate::error::ModelError;
use crate::se3::{RigidMotion, hat};
use nalgebra::{Matrix2x3, Matrix6, SMatrix, Vector2, Vector3, Vector6};

/// Fixed capacity of a target and of a camera frame.
pub const MAX_POINTS: usize = 16;
/// Fewest points for a pose (6 unknowns, 2 equations a point; 3 points leave ambiguities).
pub const MIN_POINTS: usize = 4;
/// Points closer to the image plane than this (m) count as behind the camera.
pub const MIN_DEPTH: f64 = 1e-6;
/// Default limit on the image Jacobian's condition number for eq. (23).
pub const DEFAULT_CONDITION_LIMIT: f64 = 1e6;

/// Pinhole intrinsics in pixels: `u = f_x x/z + c_x`, `v = f_y y/z + c_y`. Only exists valid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: f64,
    height: f64,
}

impl Intrinsics {
    /// Focal lengths and image size must be finite and positive, the principal point finite.
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: f64,
        height: f64,
    ) -> Result<Self, ModelError> {
        for (key, value) in [("fx", fx), ("fy", fy), ("width", width), ("height", height)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ModelError::InvalidIntrinsics { key, value });
            }
        }
        for (key, value) in [("cx", cx), ("cy", cy)] {
            if !value.is_finite() {
                return Err(ModelError::InvalidIntrinsics { key, value });
            }
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    pub fn fx(&self) -> f64 {
        self.fx
    }
    pub fn fy(&self) -> f64 {
        self.fy
    }
    pub fn cx(&self) -> f64 {
        self.cx
    }
    pub fn cy(&self) -> f64 {
        self.cy
    }
    pub fn width(&self) -> f64 {
        self.width
    }
    pub fn height(&self) -> f64 {
        self.height
    }

    /// Whether a pixel lies on the sensor, `[0, width) × [0, height)`.
    pub fn in_image(&self, f: &Vector2<f64>) -> bool {
        f.x >= 0.0 && f.x < self.width && f.y >= 0.0 && f.y < self.height
    }

    /// `∂f/∂p_c` at a camera-frame point, the left factor of eq. (21) in pixels.
    fn projection_jacobian(&self, pc: &Vector3<f64>) -> Matrix2x3<f64> {
        let iz = 1.0 / pc.z;
        Matrix2x3::new(
            self.fx * iz,
            0.0,
            -self.fx * pc.x * iz * iz,
            0.0,
            self.fy * iz,
            -self.fy * pc.y * iz * iz,
        )
    }

    fn pixel(&self, pc: &Vector3<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * pc.x / pc.z + self.cx,
            self.fy * pc.y / pc.z + self.cy,
        )
    }
}

/// The target's feature points `p_oi` in the object frame Σo: 4 to 16, finite, not all on one
/// line. Only exists valid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    n: usize,
    points: [Vector3<f64>; MAX_POINTS],
}

impl Target {
    pub fn new(points: &[Vector3<f64>]) -> Result<Self, ModelError> {
        if points.len() > MAX_POINTS {
            return Err(ModelError::TooManyPoints {
                given: points.len(),
                max: MAX_POINTS,
            });
        }
        if points.len() < MIN_POINTS {
            return Err(ModelError::TooFewPoints {
                usable: points.len(),
                min: MIN_POINTS,
            });
        }
        for (i, p) in points.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(ModelError::NonFinite {
                    what: "target point",
                    index: i,
                });
            }
        }
        let mut arr = [Vector3::zeros(); MAX_POINTS];
        arr[..points.len()].copy_from_slice(points);
        Ok(Self {
            n: points.len(),
            points: arr,
        })
    }

    /// Whether the points span at least a plane (no line fits them all within 1e-9 m).
    pub fn is_collinear(&self) -> bool {
        let p0 = self.points[0];
        let Some(dir) = self.points[1..self.n]
            .iter()
            .map(|p| p - p0)
            .max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))
        else {
            return true;
        };
        if dir.norm() < 1e-9 {
            return true;
        }
        let d = dir / dir.norm();
        self.points[..self.n]
            .iter()
            .all(|p| (p - p0).cross(&d).norm() < 1e-9)
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points[..self.n]
    }
}

/// Why a projected point is or is not usable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Visibility {
    #[default]
    Visible,
    BehindCamera,
    OutsideImage,
    /// Lost by the camera (dropout), not a geometric reason.
    Dropped,
}

/// One camera frame's image features: pixel coordinates and, per point, its visibility.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Features {
    pub n: usize,
    pub f: [Vector2<f64>; MAX_POINTS],
    pub visibility: [Visibility; MAX_POINTS],
}

impl Features {
    pub fn is_valid(&self, i: usize) -> bool {
        i < self.n && self.visibility[i] == Visibility::Visible
    }

    pub fn valid_count(&self) -> usize {
        (0..self.n).filter(|&i| self.is_valid(i)).count()
    }
}

/// `f = π(p, R)`: eqs. (14)–(15) for every point of the target seen from the relative pose
/// `g = g_co`. A point behind the camera gets `f = (0, 0)` and [`Visibility::BehindCamera`].
pub fn project(intr: &Intrinsics, g: &RigidMotion, target: &Target) -> Features {
    let mut out = Features {
        n: target.n,
        f: [Vector2::zeros(); MAX_POINTS],
        visibility: [Visibility::Visible; MAX_POINTS],
    };
    for i in 0..target.n {
        let pc = g.act(&target.points[i]);
        if pc.z < MIN_DEPTH {
            out.visibility[i] = Visibility::BehindCamera;
            continue;
        }
        out.f[i] = intr.pixel(&pc);
        if !intr.in_image(&out.f[i]) {
            out.visibility[i] = Visibility::OutsideImage;
        }
    }
    out
}

/// `L(p̄, R̄; p_oi)` of eq. (22) in pixels: `∂f_i/∂p_c · [I  −R̄ p̂_oi]`, so that
/// `f_i ≈ f̄_i + L e_e`. Eq. (21) as printed has `λx̄/z̄` in the upper-left entry; the
/// Taylor expansion of eq. (15) gives `λ/z̄`, which is what this uses (the finite-difference
/// test checks it).
pub fn interaction_block(
    intr: &Intrinsics,
    g_bar: &RigidMotion,
    p_o: &Vector3<f64>,
) -> Option<SMatrix<f64, 2, 6>> {
    let pc = g_bar.act(p_o);
    if pc.z < MIN_DEPTH {
        return None;
    }
    let d = intr.projection_jacobian(&pc);
    let mut l = SMatrix::<f64, 2, 6>::zeros();
    l.fixed_view_mut::<2, 3>(0, 0).copy_from(&d);
    l.fixed_view_mut::<2, 3>(0, 3)
        .copy_from(&(d * (-(g_bar.r * hat(p_o)))));
    Some(l)
}

/// The stacked image Jacobian `J(p̄, R̄)` of eq. (22), 2 rows a point (rows of points behind
/// the estimated camera left zero), up to [`MAX_POINTS`] points.
pub fn image_jacobian(
    intr: &Intrinsics,
    g_bar: &RigidMotion,
    target: &Target,
) -> SMatrix<f64, { 2 * MAX_POINTS }, 6> {
    let mut j = SMatrix::<f64, { 2 * MAX_POINTS }, 6>::zeros();
    for i in 0..target.n {
        if let Some(l) = interaction_block(intr, g_bar, &target.points[i]) {
            j.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(&l);
        }
    }
    j
}

/// The result of eq. (23).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// `y = J†(f − f̄)`, an estimate of `e_e = [p_ee; e_R(R_ee)]` (eq. 24).
    pub y: Vector6<f64>,
    /// The 2-norm condition number of the J built from the points used.
    pub condition: f64,
    /// How many points were used.
    pub used: usize,
    /// RMS of the residual `f − f̄ − J y` over the points used (pixels).
    pub residual_rms_px: f64,
}

/// The estimate `g` corrected by a measurement's `y` in full: (p̄ + y_p, R̄ exp(ŷ_ω)), the pose
/// eq. (23)'s linearisation says the frame shows.
pub fn corrected(g: &RigidMotion, y: &Vector6<f64>) -> RigidMotion {
    RigidMotion::new(
        g.p + Vector3::new(y[0], y[1], y[2]),
        g.r * crate::se3::exp_so3(&Vector3::new(y[3], y[4], y[5])),
    )
}

/// RMS over the valid points of `measured` of their distance to the target's points projected
/// at `g` (pixels); infinite if `g` puts one of them behind the camera or none is valid.
pub fn reprojection_rms_px(
    intr: &Intrinsics,
    g: &RigidMotion,
    target: &Target,
    measured: &Features,
) -> f64 {
    let (mut ss, mut used) = (0.0, 0usize);
    for i in 0..target.n.min(measured.n) {
        if !measured.is_valid(i) {
            continue;
        }
        let pc = g.act(&target.points[i]);
        if pc.z < MIN_DEPTH {
            return f64::INFINITY;
        }
        ss += (intr.pixel(&pc) - measured.f[i]).norm_squared();
        used += 1;
    }
    if used == 0 {
        return f64::INFINITY;
    }
    (ss / used as f64).sqrt()
}

/// `y = J†(f − f̄)`, eq. (23), from the valid points of `measured` that the estimate puts in
/// front of the camera. Refuses, with the reason, fewer than [`MIN_POINTS`] usable points or a
/// J whose condition number exceeds `condition_limit` (rank below 6 gives ∞).
pub fn measurement(
    intr: &Intrinsics,
    g_bar: &RigidMotion,
    target: &Target,
    measured: &Features,
    condition_limit: f64,
) -> Result<Measurement, ModelError> {
    let mut a = Matrix6::<f64>::zeros();
    let mut b = Vector6::<f64>::zeros();
    let mut used = 0;
    let mut blocks = [(SMatrix::<f64, 2, 6>::zeros(), Vector2::zeros()); MAX_POINTS];
    for i in 0..target.n.min(measured.n) {
        if !measured.is_valid(i) {
            continue;
        }
        if !measured.f[i].iter().all(|x| x.is_finite()) {
            return Err(ModelError::NonFinite {
                what: "feature point",
                index: i,
            });
        }
        let Some(l) = interaction_block(intr, g_bar, &target.points[i]) else {
            continue;
        };
        let f_bar = intr.pixel(&g_bar.act(&target.points[i]));
        let r = measured.f[i] - f_bar;
        a += l.transpose() * l;
        b += l.transpose() * r;
        blocks[used] = (l, r);
        used += 1;
    }
    if used < MIN_POINTS {
        return Err(ModelError::TooFewPoints {
            usable: used,
            min: MIN_POINTS,
        });
    }
    let eig = a.symmetric_eigenvalues();
    let (lo, hi) = eig.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &x| {
        (lo.min(x), hi.max(x))
    });
    let condition = if lo > 0.0 {
        (hi / lo).sqrt()
    } else {
        f64::INFINITY
    };
    if !condition.is_finite() || condition > condition_limit {
        return Err(ModelError::IllConditionedImageJacobian {
            condition,
            limit: condition_limit,
        });
    }
    let Some(chol) = a.cholesky() else {
        return Err(ModelError::IllConditionedImageJacobian {
            condition: f64::INFINITY,
            limit: condition_limit,
        });
    };
    let y = chol.solve(&b);
    let ss: f64 = blocks[..used]
        .iter()
        .map(|(l, r)| (r - l * y).norm_squared())
        .sum();
    Ok(Measurement {
        y,
        condition,
        used,
        residual_rms_px: (ss / used as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Target {
        Target::new(&[
            Vector3::new(-0.05, -0.05, 0.0),
            Vector3::new(0.05, -0.05, 0.0),
            Vector3::new(0.05, 0.05, 0.0),
            Vector3::new(-0.05, 0.05, 0.0),
        ])
        .expect("valid target")
    }

    #[test]
    fn centre_point_lands_on_the_principal_point() {
        let intr = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).expect("valid");
        let t = Target::new(&[
            Vector3::zeros(),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.0, 0.1, 0.0),
            Vector3::new(0.1, 0.1, 0.0),
        ])
        .expect("valid");
        let g = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let f = project(&intr, &g, &t);
        assert_eq!(f.f[0], Vector2::new(320.0, 240.0));
        assert!((f.f[1] - Vector2::new(320.0 + 800.0 * 0.1 / 0.5, 240.0)).norm() < 1e-12);
        assert_eq!(f.valid_count(), 4);
    }

    #[test]
    fn visibility_flags() {
        let intr = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).expect("valid");
        let behind = project(
            &intr,
            &RigidMotion::translation(Vector3::new(0.0, 0.0, -0.5)),
            &square(),
        );
        assert!(
            behind.visibility[..4]
                .iter()
                .all(|v| *v == Visibility::BehindCamera)
        );
        let aside = project(
            &intr,
            &RigidMotion::translation(Vector3::new(2.0, 0.0, 0.5)),
            &square(),
        );
        assert!(
            aside.visibility[..4]
                .iter()
                .all(|v| *v == Visibility::OutsideImage)
        );
    }

    #[test]
    fn bad_intrinsics_name_the_key() {
        let e = Intrinsics::new(-1.0, 800.0, 320.0, 240.0, 640.0, 480.0).unwrap_err();
        assert_eq!(
            e,
            ModelError::InvalidIntrinsics {
                key: "fx",
                value: -1.0
            }
        );
        assert!(e.to_string().contains("`fx`"));
        let e = Intrinsics::new(800.0, 0.0, 320.0, 240.0, 640.0, 480.0).unwrap_err();
        assert_eq!(
            e,
            ModelError::InvalidIntrinsics {
                key: "fy",
                value: 0.0
            }
        );
        let e = Intrinsics::new(800.0, 800.0, f64::NAN, 240.0, 640.0, 480.0).unwrap_err();
        assert!(matches!(e, ModelError::InvalidIntrinsics { key: "cx", .. }));
    }

    #[test]
    fn too_few_and_collinear_points() {
        let e = Target::new(&[Vector3::zeros(); 3]).unwrap_err();
        assert_eq!(e, ModelError::TooFewPoints { usable: 3, min: 4 });
        let e = Target::new(&[Vector3::zeros(); 17]).unwrap_err();
        assert_eq!(e, ModelError::TooManyPoints { given: 17, max: 16 });
        let line: Vec<_> = (0..5)
            .map(|i| Vector3::new(i as f64 * 0.1, 0.0, 0.0))
            .collect();
        assert!(Target::new(&line).expect("5 points").is_collinear());
        assert!(!square().is_collinear());
    }

    #[test]
    fn measurement_refuses_three_visible_points() {
        let intr = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).expect("valid");
        let g = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let mut f = project(&intr, &g, &square());
        f.visibility[2] = Visibility::OutsideImage;
        let e = measurement(&intr, &g, &square(), &f, DEFAULT_CONDITION_LIMIT).unwrap_err();
        assert_eq!(e, ModelError::TooFewPoints { usable: 3, min: 4 });
    }

    #[test]
    fn measurement_refuses_collinear_points_as_rank_deficient() {
        let intr = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).expect("valid");
        let line: Vec<_> = (0..5)
            .map(|i| Vector3::new(i as f64 * 0.02 - 0.04, 0.0, 0.0))
            .collect();
        let t = Target::new(&line).expect("5 points");
        let g = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let f = project(&intr, &g, &t);
        let e = measurement(&intr, &g, &t, &f, DEFAULT_CONDITION_LIMIT).unwrap_err();
        assert!(
            matches!(e, ModelError::IllConditionedImageJacobian { .. }),
            "{e}"
        );
    }

    #[test]
    fn measurement_refuses_nan_features() {
        let intr = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).expect("valid");
        let g = RigidMotion::translation(Vector3::new(0.0, 0.0, 0.5));
        let mut f = project(&intr, &g, &square());
        f.f[1].x = f64::NAN;
        let e = measurement(&intr, &g, &square(), &f, DEFAULT_CONDITION_LIMIT).unwrap_err();
        assert_eq!(
            e,
            ModelError::NonFinite {
                what: "feature point",
                index: 1
            }
        );
    }
}
