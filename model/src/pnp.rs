//! A pose from one frame's points (perspective-n-point), for re-initialising the observer when
//! its estimate is too far off for eq. (23)'s linearisation: a closed-form first guess, then
//! Gauss–Newton on the reprojection error with eq. (23) itself as the step.
//!
//! - A planar target (every point within 1e-9 m of one plane; the shipped scenarios' targets):
//!   the plane-to-image homography by the normalised direct linear transform, decomposed into
//!   `[r1 r2 t]` (Zhang's decomposition), the rotation made orthonormal by its polar factor.
//! - A non-planar target of at least 6 points: the 3×4 projection matrix by the normalised
//!   direct linear transform, `[λR | λp]`.
//! - A non-planar target of 4 or 5 points has no closed form here: refused.
//!
//! Fixed-size on the stack, no allocation.

use crate::ModelError;
use crate::camera::{self, Features, Intrinsics, MAX_POINTS, MIN_POINTS, Target};
use crate::se3::RigidMotion;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

/// Gauss–Newton steps after the closed form (each one an eq. (23) on the current pose).
const REFINE_STEPS: usize = 10;

/// A pose recovered from a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseFromPoints {
    /// g_co: the target in the camera frame.
    pub pose: RigidMotion,
    /// RMS over the points used of the reprojection error at `pose` (pixels).
    pub residual_rms_px: f64,
    pub used: usize,
}

/// The pose of `target` that best explains the valid points of `measured`.
pub fn pose_from_points(
    intr: &Intrinsics,
    target: &Target,
    measured: &Features,
) -> Result<PoseFromPoints, ModelError> {
    // The usable correspondences: normalised image coordinates x = K⁻¹ f.
    let mut obj = [Vector3::zeros(); MAX_POINTS];
    let mut img = [Vector2::zeros(); MAX_POINTS];
    let mut used = 0;
    for i in 0..target.len().min(measured.n) {
        if !measured.is_valid(i) {
            continue;
        }
        let f = measured.f[i];
        if !f.iter().all(|x| x.is_finite()) {
            return Err(ModelError::NonFinite {
                what: "feature point",
                index: i,
            });
        }
        obj[used] = target.points()[i];
        img[used] = Vector2::new((f.x - intr.cx()) / intr.fx(), (f.y - intr.cy()) / intr.fy());
        used += 1;
    }
    if used < MIN_POINTS {
        return Err(ModelError::TooFewPoints {
            usable: used,
            min: MIN_POINTS,
        });
    }
    let (obj, img) = (&obj[..used], &img[..used]);
    let first = match plane_of(obj) {
        Some(plane) => planar(obj, img, &plane),
        None if used >= 6 => general(obj, img),
        None => None,
    }
    .ok_or(ModelError::NoClosedFormPose { points: used })?;
    let pose = refine(intr, target, measured, first);
    let residual_rms_px = camera::reprojection_rms_px(intr, &pose, target, measured);
    if !(pose.is_finite() && residual_rms_px.is_finite()) {
        return Err(ModelError::NoClosedFormPose { points: used });
    }
    Ok(PoseFromPoints {
        pose,
        residual_rms_px,
        used,
    })
}

/// The plane the points lie on: its centroid and an orthonormal frame whose third axis is the
/// normal; None if some point is more than 1e-9 m (relative to the target's size) off it.
struct Plane {
    centroid: Vector3<f64>,
    axes: Matrix3<f64>,
}

fn plane_of(obj: &[Vector3<f64>]) -> Option<Plane> {
    let centroid = obj.iter().sum::<Vector3<f64>>() / obj.len() as f64;
    let scatter: Matrix3<f64> = obj
        .iter()
        .map(|p| (p - centroid) * (p - centroid).transpose())
        .sum();
    let eig = scatter.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let size = obj
        .iter()
        .map(|p| (p - centroid).norm())
        .fold(0.0_f64, f64::max);
    let e1: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
    let e2: Vector3<f64> = eig.eigenvectors.column(order[1]).into();
    let e3 = e1.cross(&e2);
    let off = obj
        .iter()
        .map(|p| (p - centroid).dot(&e3).abs())
        .fold(0.0_f64, f64::max);
    (off <= 1e-9 * size.max(1.0)).then(|| Plane {
        centroid,
        axes: Matrix3::from_columns(&[e1, e2, e3]),
    })
}

/// The similarity that moves 2-D points to their centroid and scales them to an RMS distance
/// of √2 (Hartley's normalisation), as (scale, centre).
fn normalisation(pts: impl Iterator<Item = Vector2<f64>> + Clone) -> (f64, Vector2<f64>) {
    let n = pts.clone().count() as f64;
    let c = pts.clone().sum::<Vector2<f64>>() / n;
    let rms = (pts.map(|p| (p - c).norm_squared()).sum::<f64>() / n).sqrt();
    let s = if rms > 0.0 {
        std::f64::consts::SQRT_2 / rms
    } else {
        1.0
    };
    (s, c)
}

/// The eigenvector of the smallest eigenvalue of a symmetric matrix (one function per size:
/// nalgebra's eigen-decomposition is not generic over a const size).
macro_rules! null_vector {
    ($name:ident, $n:literal) => {
        fn $name(ata: SMatrix<f64, $n, $n>) -> SVector<f64, $n> {
            let eig = ata.symmetric_eigen();
            let (i, _) =
                eig.eigenvalues
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |(bi, bv), (i, &v)| {
                            if v < bv { (i, v) } else { (bi, bv) }
                        },
                    );
            eig.eigenvectors.column(i).into()
        }
    };
}
null_vector!(null_vector9, 9);
null_vector!(null_vector12, 12);

/// The rotation nearest to `m` (its polar factor), with determinant +1.
fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(u * d * vt)
}

/// A planar target: the homography from plane coordinates to normalised image coordinates,
/// `H ∝ [r1 r2 t]` in the plane's frame, then the object frame's pose.
fn planar(obj: &[Vector3<f64>], img: &[Vector2<f64>], plane: &Plane) -> Option<RigidMotion> {
    let uv = |p: &Vector3<f64>| {
        let q = plane.axes.transpose() * (p - plane.centroid);
        Vector2::new(q.x, q.y)
    };
    let (so, co) = normalisation(obj.iter().map(uv));
    let (si, ci) = normalisation(img.iter().copied());
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (p, x) in obj.iter().zip(img) {
        let a = (uv(p) - co) * so;
        let b = (x - ci) * si;
        let r1 = SVector::<f64, 9>::from_column_slice(&[
            a.x,
            a.y,
            1.0,
            0.0,
            0.0,
            0.0,
            -b.x * a.x,
            -b.x * a.y,
            -b.x,
        ]);
        let r2 = SVector::<f64, 9>::from_column_slice(&[
            0.0,
            0.0,
            0.0,
            a.x,
            a.y,
            1.0,
            -b.y * a.x,
            -b.y * a.y,
            -b.y,
        ]);
        ata += r1 * r1.transpose() + r2 * r2.transpose();
    }
    let h = null_vector9(ata);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    // Undo the normalisations: H = Ti⁻¹ Hn To.
    let to = Matrix3::new(so, 0.0, -so * co.x, 0.0, so, -so * co.y, 0.0, 0.0, 1.0);
    let ti_inv = Matrix3::new(1.0 / si, 0.0, ci.x, 0.0, 1.0 / si, ci.y, 0.0, 0.0, 1.0);
    let hm = ti_inv * hn * to;
    let (c1, c2, c3) = (hm.column(0), hm.column(1), hm.column(2));
    let scale = 2.0 / (c1.norm() + c2.norm());
    // The target must be in front of the camera: t_z > 0.
    let scale = if c3[2] * scale < 0.0 { -scale } else { scale };
    let r1: Vector3<f64> = c1 * scale;
    let r2: Vector3<f64> = c2 * scale;
    let t: Vector3<f64> = c3 * scale;
    let rp = nearest_rotation(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]))?;
    // p_c = R_p E ᵀ (p_o − c) + t.
    let r = rp * plane.axes.transpose();
    Some(RigidMotion::new(t - r * plane.centroid, r))
}

/// A non-planar target of at least 6 points: `P = [M | m] ∝ [R | p]` by the direct linear
/// transform on normalised image coordinates.
fn general(obj: &[Vector3<f64>], img: &[Vector2<f64>]) -> Option<RigidMotion> {
    let n = obj.len() as f64;
    let co = obj.iter().sum::<Vector3<f64>>() / n;
    let rms = (obj.iter().map(|p| (p - co).norm_squared()).sum::<f64>() / n).sqrt();
    let so = if rms > 0.0 { 3f64.sqrt() / rms } else { 1.0 };
    let mut ata = SMatrix::<f64, 12, 12>::zeros();
    for (p, x) in obj.iter().zip(img) {
        let a = (p - co) * so;
        let (u, v) = (x.x, x.y);
        let r1 = SVector::<f64, 12>::from_column_slice(&[
            a.x,
            a.y,
            a.z,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            -u * a.x,
            -u * a.y,
            -u * a.z,
            -u,
        ]);
        let r2 = SVector::<f64, 12>::from_column_slice(&[
            0.0,
            0.0,
            0.0,
            0.0,
            a.x,
            a.y,
            a.z,
            1.0,
            -v * a.x,
            -v * a.y,
            -v * a.z,
            -v,
        ]);
        ata += r1 * r1.transpose() + r2 * r2.transpose();
    }
    let pv = null_vector12(ata);
    let m = Matrix3::new(
        pv[0], pv[1], pv[2], pv[4], pv[5], pv[6], pv[8], pv[9], pv[10],
    );
    let col = Vector3::new(pv[3], pv[7], pv[11]);
    // In normalised object coordinates a = so (p − co): P a = (so M) p + (col − so M co), so
    // λR = so M and λp = col − so M co, with λ = ∛det(so M) (the sign of P drops out).
    let ms = m * so;
    let lambda = ms.determinant().cbrt();
    if lambda == 0.0 || !lambda.is_finite() {
        return None;
    }
    let r = nearest_rotation(&(ms / lambda))?;
    let g = RigidMotion::new((col - ms * co) / lambda, r);
    obj.iter().all(|q| g.act(q).z > 0.0).then_some(g)
}

/// Gauss–Newton on the reprojection error: each step is eq. (23) at the current pose,
/// `p ← p + y_p`, `R ← R exp(y_ω)`. Stops early when a step fails (too few points in front).
fn refine(intr: &Intrinsics, target: &Target, measured: &Features, g0: RigidMotion) -> RigidMotion {
    let mut g = g0;
    for _ in 0..REFINE_STEPS {
        let Ok(m) = camera::measurement(intr, &g, target, measured, f64::INFINITY) else {
            break;
        };
        g = camera::corrected(&g, &m.y);
        if m.y.norm() < 1e-12 {
            break;
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Visibility, project};
    use crate::se3::{exp_so3, log_so3, rot_x, rot_y, rot_z};

    fn intrinsics() -> Intrinsics {
        Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).unwrap()
    }

    /// The shipped scenarios' target: a 12 cm square and a fifth point, in one plane.
    fn planar_target() -> Target {
        Target::new(&[
            Vector3::new(-0.06, -0.06, 0.0),
            Vector3::new(0.06, -0.06, 0.0),
            Vector3::new(0.06, 0.06, 0.0),
            Vector3::new(-0.06, 0.06, 0.0),
            Vector3::new(0.02, 0.03, 0.0),
        ])
        .unwrap()
    }

    fn cube_target() -> Target {
        Target::new(&[
            Vector3::new(-0.05, -0.05, 0.0),
            Vector3::new(0.05, -0.05, 0.0),
            Vector3::new(0.05, 0.05, 0.0),
            Vector3::new(-0.05, 0.05, 0.0),
            Vector3::new(-0.04, 0.03, 0.06),
            Vector3::new(0.03, -0.04, 0.08),
            Vector3::new(0.0, 0.0, 0.05),
        ])
        .unwrap()
    }

    /// Poses with the whole target in view (checked where used).
    fn poses() -> [RigidMotion; 4] {
        [
            RigidMotion::new(Vector3::new(0.0, 0.0, 0.4), Matrix3::identity()),
            RigidMotion::new(Vector3::new(0.05, -0.03, 0.5), rot_z(0.26) * rot_x(0.09)),
            RigidMotion::new(Vector3::new(-0.08, 0.04, 0.7), rot_y(0.5) * rot_z(-1.2)),
            RigidMotion::new(Vector3::new(0.02, 0.05, 0.45), rot_x(-0.6) * rot_z(2.8)),
        ]
    }

    fn errors(a: &RigidMotion, b: &RigidMotion) -> (f64, f64) {
        ((a.p - b.p).norm(), log_so3(&(a.r.transpose() * b.r)).norm())
    }

    /// Noise-free features: the pose comes back to rounding, planar and not.
    #[test]
    fn exact_features_give_the_pose_back() {
        let intr = intrinsics();
        for target in [planar_target(), cube_target()] {
            for g in poses() {
                let f = project(&intr, &g, &target);
                assert_eq!(f.valid_count(), target.len(), "in view at {g:?}");
                let r = pose_from_points(&intr, &target, &f).unwrap();
                let (ep, er) = errors(&r.pose, &g);
                assert!(ep < 1e-9 && er < 1e-9, "{ep:e} m {er:e} rad at {g:?}");
                assert!(r.residual_rms_px < 1e-6, "{}", r.residual_rms_px);
                assert_eq!(r.used, target.len());
            }
        }
    }

    /// Noisy features: the pose found is the least-squares fit, whose error is to first order
    /// J†n (eq. (23) at the true pose with the noise n as f − f̄). At 0.05 px the second-order
    /// remainder is below a tenth of it; at 0.5 px (the scenarios' noise; 1.7° of tilt on this
    /// target at 0.5 m) eq. (23) at the fit asks for no further step. The noise is a fixed
    /// pattern, not random.
    #[test]
    fn noisy_features_give_the_least_squares_pose() {
        let intr = intrinsics();
        let target = planar_target();
        let noise = [0.4, -0.5, 0.3, 0.6, -0.2, -0.4, 0.5, 0.1, -0.6, 0.3];
        for (g, scale) in poses().into_iter().flat_map(|g| [(g, 0.1), (g, 1.0)]) {
            let mut f = project(&intr, &g, &target);
            for i in 0..f.n {
                f.f[i] += Vector2::new(noise[2 * i], noise[2 * i + 1]) * scale;
            }
            let r = pose_from_points(&intr, &target, &f).unwrap();
            assert!(r.residual_rms_px < 1.0, "{}", r.residual_rms_px);
            let m = camera::measurement(&intr, &r.pose, &target, &f, f64::INFINITY).unwrap();
            assert!(m.y.norm() < 1e-9, "{}", m.y);
            if scale == 1.0 {
                continue;
            }
            let y = camera::measurement(&intr, &g, &target, &f, f64::INFINITY)
                .unwrap()
                .y;
            let first_order = RigidMotion::new(
                g.p + Vector3::new(y[0], y[1], y[2]),
                g.r * exp_so3(&Vector3::new(y[3], y[4], y[5])),
            );
            let (ep, er) = errors(&r.pose, &first_order);
            let (yp, yr) = (y.fixed_rows::<3>(0).norm(), y.fixed_rows::<3>(3).norm());
            assert!(
                ep < 0.1 * yp && er < 0.1 * yr,
                "{ep:e} m {er:e} rad from J†n = ({yp:e} m, {yr:e} rad) at {g:?}"
            );
        }
    }

    /// A frame far from any earlier estimate (what the observer needs after a loss): no
    /// starting guess is used, so the distance does not matter.
    #[test]
    fn dropped_points_are_left_out_and_too_few_are_refused() {
        let intr = intrinsics();
        let target = planar_target();
        let g = poses()[1];
        let mut f = project(&intr, &g, &target);
        f.visibility[4] = Visibility::Dropped;
        f.f[4] = Vector2::new(1e6, -1e6);
        let r = pose_from_points(&intr, &target, &f).unwrap();
        assert_eq!(r.used, 4);
        assert!(errors(&r.pose, &g).0 < 1e-9);
        f.visibility[0] = Visibility::OutsideImage;
        assert_eq!(
            pose_from_points(&intr, &target, &f).unwrap_err(),
            ModelError::TooFewPoints { usable: 3, min: 4 }
        );
        f.visibility[0] = Visibility::Visible;
        f.f[1].x = f64::NAN;
        assert!(matches!(
            pose_from_points(&intr, &target, &f),
            Err(ModelError::NonFinite { index: 1, .. })
        ));
    }

    /// Features no pose explains (every point shifted by ±40 px, alternating: the outliers
    /// fault) leave a residual far above the noise: the observer's gate refuses the pose.
    #[test]
    fn features_no_pose_explains_leave_a_large_residual() {
        let intr = intrinsics();
        let target = planar_target();
        for g in poses() {
            let mut f = project(&intr, &g, &target);
            for i in 0..f.n {
                let s = if i % 2 == 0 { 40.0 } else { -40.0 };
                f.f[i] += Vector2::new(s, s);
            }
            if let Ok(r) = pose_from_points(&intr, &target, &f) {
                assert!(
                    r.residual_rms_px > 10.0,
                    "{} px at {g:?}",
                    r.residual_rms_px
                );
            }
        }
    }

    /// Five points off one plane have no closed form here: refused, with the reason.
    #[test]
    fn a_non_planar_target_of_five_points_is_refused() {
        let intr = intrinsics();
        let pts: Vec<Vector3<f64>> = cube_target().points()[..5].to_vec();
        let target = Target::new(&pts).unwrap();
        let f = project(&intr, &poses()[0], &target);
        assert_eq!(
            pose_from_points(&intr, &target, &f).unwrap_err(),
            ModelError::NoClosedFormPose { points: 5 }
        );
    }
}
