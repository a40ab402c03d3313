//! Properties that could fail: each compares the model with a closed form, a finite difference
//! or a structural identity of the mathematics, never with the code's own earlier output.

use model::ModelError;
use model::camera::{self, Intrinsics, Target};
use model::robot::{
    JointMatrix, JointVector, Model, NJ, Perturbation, UrdfRobot, jacobian_inverse, joint_vector,
};
use model::se3::*;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use proptest::prelude::*;
use std::f64::consts::PI;
use std::sync::OnceLock;

fn mount() -> RigidMotion {
    // A camera 8 cm beyond the flange, turned 90° about the tool axis and tilted slightly.
    RigidMotion::new(
        Vector3::new(0.01, -0.02, 0.08),
        rot_z(PI / 2.0) * rot_x(0.05),
    )
}

fn true_robot() -> Model {
    let p = Perturbation {
        mass_scale: [1.0, 1.2, 0.8, 1.1, 0.9, 1.2, 1.0],
        payload_kg: 0.5,
        physical_link3: true,
    };
    Model::puma560(mount())
        .perturbed(&p)
        .expect("valid perturbation")
}

/// The arms every property is checked on: the perturbed Puma from its table, the UR5 (axes
/// other than z) and the 7-joint Panda (viscous friction, its hand folded in, a payload) from
/// their URDFs.
fn arm(i: usize) -> &'static Model {
    static ARMS: OnceLock<[Model; 3]> = OnceLock::new();
    let arms = ARMS.get_or_init(|| {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/");
        let load = |file: &str, base: &str, tip: &str| {
            UrdfRobot::load(
                std::path::Path::new(&format!("{root}{file}")),
                base,
                tip,
                mount(),
            )
            .expect("committed URDF loads")
            .model
        };
        let panda = load("panda.urdf", "panda_link0", "panda_link8");
        let heavy = Perturbation {
            mass_scale: [1.1, 0.9, 1.2, 1.0, 0.8, 1.1, 1.3],
            payload_kg: 0.4,
            physical_link3: false,
        };
        [
            true_robot(),
            load("ur5_robot.urdf", "base_link", "tool0"),
            panda.perturbed(&heavy).unwrap(),
        ]
    });
    &arms[i]
}

/// Which arm, and a joint vector for it (zero on its padding).
fn arm_and(scale: f64) -> impl Strategy<Value = (usize, JointVector)> {
    (0..3usize, prop::array::uniform7(-scale..scale)).prop_map(|(i, a)| {
        let n = arm(i).dof();
        (
            i,
            JointVector::from_fn(|j, _| if j < n { a[j] } else { 0.0 }),
        )
    })
}

/// A joint vector of `scale` for arm `i` (zero on its padding).
fn rates_for(i: usize, a: [f64; NJ], scale: f64) -> JointVector {
    let n = arm(i).dof();
    JointVector::from_fn(|j, _| if j < n { a[j] * scale } else { 0.0 })
}

fn unit7() -> impl Strategy<Value = [f64; NJ]> {
    prop::array::uniform7(-1.0..1.0f64)
}

fn unit_vector() -> impl Strategy<Value = Vector3<f64>> {
    (0.0..2.0 * PI, -1.0..1.0f64).prop_map(|(az, z): (f64, f64)| {
        let r = (1.0 - z * z).sqrt();
        Vector3::new(r * az.cos(), r * az.sin(), z)
    })
}

fn rotation() -> impl Strategy<Value = Matrix3<f64>> {
    (unit_vector(), 0.0..PI).prop_map(|(n, t)| exp_so3(&(n * t)))
}

fn is_skew(a: &JointMatrix, tol: f64) -> bool {
    (a + a.transpose()).norm() <= tol
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite((i, q) in arm_and(PI)) {
        let m = arm(i);
        let mass = m.kinematics(&q).unwrap().crba();
        prop_assert!((mass - mass.transpose()).norm() < 1e-12);
        let eig = mass.symmetric_eigenvalues();
        prop_assert!(eig.min() > 0.0, "eigenvalues {eig}");
    }

    #[test]
    fn mdot_minus_2c_is_skew((i, q) in arm_and(PI), qd in unit7()) {
        let (m, qd) = (arm(i), rates_for(i, qd, 2.0));
        let h = 1e-6;
        let mp = m.kinematics(&(q + qd * h)).unwrap().crba();
        let mm = m.kinematics(&(q - qd * h)).unwrap().crba();
        let mdot = (mp - mm) / (2.0 * h);
        let c = m.kinematics(&q).unwrap().coriolis_matrix(&qd).unwrap();
        let n = mdot - c * 2.0;
        // Central differences are accurate to ~1e-8 here; a wrong C is off by O(1).
        prop_assert!(is_skew(&n, 1e-6 * (1.0 + mdot.norm())), "N + Nᵀ = {}", n + n.transpose());
    }

    #[test]
    fn coriolis_matrix_is_built_from_the_christoffel_symbols_of_m((i, q) in arm_and(PI), x in unit7()) {
        // C_ij = Σ_k c_ijk ẋ_k with c_ijk = ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i), the
        // derivatives of the mass matrix taken by central differences: independent of how
        // the model computes C (a transposed C, say, still makes Ṁ − 2C skew).
        let (m, x) = (arm(i), rates_for(i, x, 2.0));
        let n = m.dof();
        let h = 1e-6;
        let dm: Vec<JointMatrix> = (0..n)
            .map(|k| {
                let mut e = JointVector::zeros();
                e[k] = h;
                let mp = m.kinematics(&(q + e)).unwrap().crba();
                let mm = m.kinematics(&(q - e)).unwrap().crba();
                (mp - mm) / (2.0 * h)
            })
            .collect();
        let c_fd = JointMatrix::from_fn(|i, j| {
            if i >= n || j >= n {
                return 0.0;
            }
            (0..n)
                .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * x[k])
                .sum::<f64>()
        });
        let c = m.kinematics(&q).unwrap().coriolis_matrix(&x).unwrap();
        prop_assert!((c - c_fd).norm() < 1e-6 * (1.0 + c.norm()), "C {c} vs Christoffel {c_fd}");
    }

    #[test]
    fn regressor_times_theta_is_rnea_along_the_trajectory((i, q) in arm_and(PI), qd in unit7(), qdd in unit7()) {
        let (m, qd, qdd) = (arm(i), rates_for(i, qd, 2.0), rates_for(i, qdd, 5.0));
        let kin = m.kinematics(&q).unwrap();
        let y = kin.regressor(&qd, &qd, &qdd).unwrap();
        let tau = kin.rnea(&qd, &qdd).unwrap();
        let yt = y * m.dynamics.theta();
        prop_assert!((yt - tau).norm() < 1e-10 * (1.0 + tau.norm()), "Yθ {yt} vs RNEA {tau}");
    }

    #[test]
    fn regressor_is_m_qddr_plus_c_qdr_plus_g((i, q) in arm_and(PI), qd in unit7(), qdr in unit7(), qddr in unit7()) {
        let m = arm(i);
        let (qd, qdr, qddr) = (rates_for(i, qd, 2.0), rates_for(i, qdr, 2.0), rates_for(i, qddr, 5.0));
        let kin = m.kinematics(&q).unwrap();
        let y = kin.regressor(&qd, &qdr, &qddr).unwrap();
        // M is the identity on the padding, where q̈_r is zero.
        let expect = kin.crba() * qddr + kin.coriolis_matrix(&qd).unwrap() * qdr + kin.gravity()
            + JointVector::from_fn(|j, _| m.dynamics.viscous[j] * qdr[j]);
        let yt = y * m.dynamics.theta();
        prop_assert!((yt - expect).norm() < 1e-10 * (1.0 + expect.norm()));
    }

    #[test]
    fn forward_dynamics_inverts_rnea((i, q) in arm_and(PI), qd in unit7(), tau in unit7()) {
        let (m, qd, tau) = (arm(i), rates_for(i, qd, 2.0), rates_for(i, tau, 50.0));
        let kin = m.kinematics(&q).unwrap();
        let qdd = kin.forward_dynamics(&qd, &tau).unwrap();
        let back = kin.rnea(&qd, &qdd).unwrap();
        prop_assert!((back - tau).norm() < 1e-9 * (1.0 + tau.norm()));
    }

    #[test]
    fn body_jacobian_dot_matches_finite_differences((i, q) in arm_and(PI), qd in unit7()) {
        let (m, qd) = (arm(i), rates_for(i, qd, 2.0));
        let h = 1e-6;
        let jp = m.kinematics(&(q + qd * h)).unwrap().body_jacobian();
        let jm = m.kinematics(&(q - qd * h)).unwrap().body_jacobian();
        let fd = (jp - jm) / (2.0 * h);
        let kin = m.kinematics(&q).unwrap();
        let jd = kin.body_jacobian_dot(&kin.body_jacobian(), &qd).unwrap();
        prop_assert!((jd - fd).norm() < 1e-7 * (1.0 + fd.norm()), "{jd} vs {fd}");
    }

    #[test]
    fn body_jacobian_gives_the_camera_body_velocity((i, q) in arm_and(PI), qd in unit7()) {
        // u_c = J_b q̇ (eq. 31) against the body velocity of the camera pose's motion:
        // g(t)⁻¹ ġ(t) from a central difference of g_wc.
        let (m, qd) = (arm(i), rates_for(i, qd, 2.0));
        let h = 1e-6;
        let g0 = *m.kinematics(&q).unwrap().camera();
        let gp = *m.kinematics(&(q + qd * h)).unwrap().camera();
        let gm = *m.kinematics(&(q - qd * h)).unwrap().camera();
        let v = g0.r.transpose() * (gp.p - gm.p) / (2.0 * h);
        let w = vee(&sk(&(g0.r.transpose() * (gp.r - gm.r)))) / (2.0 * h);
        let u = m.kinematics(&q).unwrap().body_jacobian() * qd;
        let fd = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        prop_assert!((u - fd).norm() < 1e-7 * (1.0 + fd.norm()));
    }

    #[test]
    fn exp_of_log_is_identity(r in rotation()) {
        let w = log_so3(&r);
        prop_assert!(w.norm() <= PI + 1e-12);
        prop_assert!((exp_so3(&w) - r).norm() < 1e-12);
    }

    #[test]
    fn exp_of_log_within_1e_6_of_pi(n in unit_vector(), d in 0.0..1e-6f64) {
        let r = exp_so3(&(n * (PI - d)));
        let w = log_so3(&r);
        prop_assert!((w.norm() - (PI - d)).abs() < 1e-9);
        prop_assert!((exp_so3(&w) - r).norm() < 1e-12);
    }

    #[test]
    fn log_of_exp_near_zero(n in unit_vector(), t in 0.0..1e-3f64) {
        let w = n * t;
        prop_assert!((log_so3(&exp_so3(&w)) - w).norm() < 1e-15 + 1e-12 * t);
    }

    #[test]
    fn phi_is_symmetric_nonnegative_and_zero_only_at_identity(r in rotation()) {
        let p = phi(&r);
        prop_assert!((p - phi(&r.transpose())).abs() < 1e-15);
        prop_assert!(p >= 0.0);
        let angle = log_so3(&r).norm();
        // φ = 1 − cos θ: zero exactly when θ = 0, i.e. R = I.
        prop_assert!((p - (1.0 - angle.cos())).abs() < 1e-12);
        if (r - Matrix3::identity()).norm() > 1e-6 {
            prop_assert!(p > 0.0);
        }
    }

    #[test]
    fn property_1_3_bounds_phi(n in unit_vector(), t in 0.0..(PI / 2.0f64)) {
        let r = exp_so3(&(n * t));
        let p = phi(&r);
        prop_assume!(p < 1.0);
        let e2 = e_r(&r).norm_squared();
        prop_assert!(PROPERTY_1_3_B2 * e2 <= p + 1e-15, "b2: {} > {}", PROPERTY_1_3_B2 * e2, p);
        prop_assert!(p <= PROPERTY_1_3_B1 * e2 + 1e-15, "b1: {} < {}", PROPERTY_1_3_B1 * e2, p);
    }

    #[test]
    fn image_jacobian_matches_finite_differences(
        pose in pose_in_front(), dp in prop::array::uniform3(-1.0..1.0f64), dw in prop::array::uniform3(-1.0..1.0f64)
    ) {
        let (intr, target) = setup();
        let jac = camera::image_jacobian(&intr, &pose, &target);
        let h = 1e-6;
        let dp = Vector3::from(dp);
        let dw = Vector3::from(dw);
        // (p, R) = (p̄ + h δp, R̄ exp(h δω̂)) so that e_e = (h δp, ≈ h δω).
        let plus = RigidMotion::new(pose.p + dp * h, pose.r * exp_so3(&(dw * h)));
        let minus = RigidMotion::new(pose.p - dp * h, pose.r * exp_so3(&(-dw * h)));
        let fp = camera::project(&intr, &plus, &target);
        let fm = camera::project(&intr, &minus, &target);
        let e = Vector6::new(dp.x, dp.y, dp.z, dw.x, dw.y, dw.z);
        let lin = jac * e;
        for i in 0..target.len() {
            let fd = (fp.f[i] - fm.f[i]) / (2.0 * h);
            let row = nalgebra::Vector2::new(lin[2 * i], lin[2 * i + 1]);
            prop_assert!((fd - row).norm() < 1e-5 * (1.0 + fd.norm()), "point {i}: {fd} vs {row}");
        }
    }

    #[test]
    fn measurement_recovers_small_estimation_errors(
        pose in pose_in_front(), dp in prop::array::uniform3(-1e-3..1e-3f64), dw in prop::array::uniform3(-1e-3..1e-3f64)
    ) {
        // Eq. (24): y = J†(f − f̄) = e_e up to second order in the estimation error.
        let (intr, target) = setup();
        let truth = RigidMotion::new(pose.p + Vector3::from(dp), pose.r * exp_so3(&Vector3::from(dw)));
        let f = camera::project(&intr, &truth, &target);
        prop_assert_eq!(f.valid_count(), target.len());
        let m = camera::measurement(&intr, &pose, &target, &f, camera::DEFAULT_CONDITION_LIMIT).unwrap();
        let p_ee = truth.p - pose.p;
        let r_ee = pose.r.transpose() * truth.r;
        let er = e_r(&r_ee);
        let e_e = Vector6::new(p_ee.x, p_ee.y, p_ee.z, er.x, er.y, er.z);
        prop_assert!((m.y - e_e).norm() <= 50.0 * e_e.norm_squared() + 1e-12,
            "y {} vs e_e {} (|e_e| = {:e})", m.y, e_e, e_e.norm());
    }
}

fn setup() -> (Intrinsics, Target) {
    let intr = Intrinsics::new(800.0, 780.0, 320.0, 240.0, 640.0, 480.0).unwrap();
    let target = Target::new(&[
        Vector3::new(-0.05, -0.05, 0.0),
        Vector3::new(0.05, -0.05, 0.0),
        Vector3::new(0.05, 0.05, 0.0),
        Vector3::new(-0.05, 0.05, 0.0),
        Vector3::new(0.0, 0.02, 0.01),
    ])
    .unwrap();
    (intr, target)
}

/// Relative poses g_co with the target 0.4–0.8 m in front of the camera, off-centre by up to
/// 3 cm and tilted up to 0.3 rad: every point stays in the image.
fn pose_in_front() -> impl Strategy<Value = RigidMotion> {
    (
        prop::array::uniform2(-0.03..0.03f64),
        0.4..0.8f64,
        unit_vector(),
        0.0..0.3f64,
    )
        .prop_map(|(xy, z, n, t)| {
            RigidMotion::new(Vector3::new(xy[0], xy[1], z), exp_so3(&(n * t)))
        })
}

#[test]
fn non_finite_joint_vector_is_refused_by_name() {
    let m = true_robot();
    let mut q = JointVector::zeros();
    q[3] = f64::NAN;
    let e = m.kinematics(&q).unwrap_err();
    assert_eq!(
        e,
        ModelError::NonFinite {
            what: "q",
            index: 3
        }
    );
    assert_eq!(e.to_string(), "q[3] is not a finite number");
    let kin = m.kinematics(&JointVector::zeros()).unwrap();
    let mut qd = JointVector::zeros();
    qd[0] = f64::INFINITY;
    assert_eq!(
        kin.rnea(&qd, &JointVector::zeros()).unwrap_err(),
        ModelError::NonFinite {
            what: "qd",
            index: 0
        }
    );
    assert!(matches!(
        kin.regressor(&JointVector::zeros(), &qd, &qd),
        Err(ModelError::NonFinite { what: "qd_r", .. })
    ));
}

#[test]
fn singular_jacobian_inverse_is_refused() {
    // qz = 0 is exactly singular (puma560.md); qn_down is a good working pose.
    let m = Model::puma560(RigidMotion::identity());
    let jb = m.kinematics(&JointVector::zeros()).unwrap().body_jacobian();
    let e = jacobian_inverse(&jb, 6, 1e6).unwrap_err();
    assert!(matches!(e, ModelError::SingularJacobian { .. }), "{e}");
    assert!(e.to_string().contains("body Jacobian is singular"));
    let qn = joint_vector([0.0, 45.0, -180.0, 0.0, -45.0, 0.0].map(f64::to_radians));
    let jb = m.kinematics(&qn).unwrap().body_jacobian();
    let (inv, cond) = jacobian_inverse(&jb, 6, 1e6).unwrap();
    assert!((jb * inv - Matrix6::identity()).norm() < 1e-12);
    assert!(inv.row(6).iter().all(|x| *x == 0.0));
    assert!(cond > 1.0 && cond < 1e3);
}

#[test]
fn qn_down_matches_the_published_pose() {
    // puma560.md: flange at about (0.596, −0.150, 0.657) m, tool z pointing down, smallest
    // singular value of J_b ≈ 0.242.
    let m = Model::puma560(RigidMotion::identity());
    let qn = joint_vector([0.0, 45.0, -180.0, 0.0, -45.0, 0.0].map(f64::to_radians));
    let kin = m.kinematics(&qn).unwrap();
    let f = kin.flange();
    assert!(
        (f.p - Vector3::new(0.596, -0.150, 0.657)).norm() < 2e-3,
        "{}",
        f.p
    );
    assert!((f.r.column(2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
    let sv = kin.flange_jacobian().singular_values();
    assert!((sv.min() - 0.242).abs() < 2e-3, "{sv}");
}

#[test]
fn gravity_vanishes_without_gravity_and_rnea_is_linear_in_qdd() {
    let mut m = true_robot();
    let q = joint_vector([0.3, 0.9, -2.0, 0.4, -0.7, 1.1]);
    let qd = JointVector::zeros();
    let a = joint_vector([1.0, -2.0, 0.5, 3.0, -1.0, 0.2]);
    let kin = m.kinematics(&q).unwrap();
    let lhs = kin.rnea(&qd, &a).unwrap() - kin.gravity();
    assert!((lhs - kin.crba() * a).norm() < 1e-10);
    m.geometry.gravity = Vector3::zeros();
    assert!(m.kinematics(&q).unwrap().gravity().norm() == 0.0);
}

/// For the 7-joint Panda the right inverse is the least-norm one: `J J⁺ = 1`, and `J⁺ u` is
/// orthogonal to the null space of J (any `q̇` with the same camera velocity is longer).
#[test]
fn a_redundant_arms_jacobian_inverse_is_the_least_norm_right_inverse() {
    let m = arm(2);
    assert_eq!(m.dof(), 7);
    let q = joint_vector([0.1, -0.4, 0.3, -2.0, 0.2, 1.6, 0.7]);
    let jb = m.kinematics(&q).unwrap().body_jacobian();
    let (inv, cond) = jacobian_inverse(&jb, 7, 1e6).unwrap();
    assert!((jb * inv - Matrix6::identity()).norm() < 1e-10);
    assert!(cond > 1.0 && cond.is_finite());
    let u = Vector6::new(0.1, -0.2, 0.05, 0.3, 0.1, -0.2);
    let least = inv * u;
    let null = JointVector::identity_generic(nalgebra::Const::<NJ>, nalgebra::Const::<1>);
    let projector = JointMatrix::identity() - inv * jb;
    let z = projector * null;
    assert!(
        (jb * z).norm() < 1e-10 && z.norm() > 1e-3,
        "a null-space direction"
    );
    assert!(
        least.dot(&z).abs() < 1e-10,
        "J⁺u is orthogonal to the null space"
    );
    assert!((least + z * 0.5).norm() > least.norm());
    let e = jacobian_inverse(&jb, 5, 1e6).unwrap_err();
    assert!(
        matches!(e, ModelError::TooFewJoints { n: 5, needed: 6 }),
        "{e}"
    );
}
