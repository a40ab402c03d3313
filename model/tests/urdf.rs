//! Arms from URDF: the Puma's committed URDF against its table, a joint about an oblique axis
//! against the URDF's own definition of a revolute joint, the padding of an arm shorter than
//! the largest, and every refusal naming what is wrong.

use model::robot::{JointVector, Model, NJ, UrdfError, UrdfRobot};
use model::se3::{RigidMotion, exp_so3, rot_x, rot_y, rot_z};
use nalgebra::Vector3;
use std::path::PathBuf;

fn repo() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn mount() -> RigidMotion {
    RigidMotion::new(Vector3::new(0.01, -0.02, 0.08), rot_z(0.7) * rot_x(0.05))
}

/// A deterministic stream of numbers in [−scale, scale).
fn stream(seed: u64) -> impl FnMut(f64) -> f64 {
    let mut s = seed;
    move |scale| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * scale
    }
}

fn close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + y.abs()),
            "{what}[{k}]: {x:e} vs {y:e}"
        );
    }
}

#[test]
fn the_committed_puma_urdf_is_what_the_writer_writes() {
    let committed = std::fs::read_to_string(repo().join("robots/puma560.urdf")).unwrap();
    assert_eq!(
        committed,
        Model::puma560(RigidMotion::identity()).arm_urdf("puma560"),
        "robots/puma560.urdf is stale: write it again from Model::arm_urdf"
    );
}

#[test]
fn the_puma_from_its_urdf_is_the_puma_from_its_table() {
    let table = Model::puma560(mount());
    let urdf = UrdfRobot::load(
        &repo().join("robots/puma560.urdf"),
        "base_link",
        "flange",
        mount(),
    )
    .expect("robots/puma560.urdf loads");
    let m = &urdf.model;
    assert_eq!(m.dof(), 6);
    assert_eq!(urdf.name, "puma560");
    assert_eq!(
        urdf.joint_names,
        ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]
    );
    let (g, t) = (&m.geometry, &table.geometry);
    for j in 0..NJ {
        close(
            "placement.p",
            g.placement[j].p.as_slice(),
            t.placement[j].p.as_slice(),
            1e-12,
        );
        close(
            "placement.r",
            g.placement[j].r.as_slice(),
            t.placement[j].r.as_slice(),
            1e-12,
        );
        let (a, b) = (
            m.dynamics.links[j].to_params(),
            table.dynamics.links[j].to_params(),
        );
        close(&format!("link {j}"), &a, &b, 1e-12);
    }
    close(
        "flange.p",
        g.flange.p.as_slice(),
        t.flange.p.as_slice(),
        1e-12,
    );
    close(
        "flange.r",
        g.flange.r.as_slice(),
        t.flange.r.as_slice(),
        1e-12,
    );
    close("gravity", g.gravity.as_slice(), t.gravity.as_slice(), 1e-12);
    let (d, e) = (&m.dynamics, &table.dynamics);
    close("armature", &d.armature, &e.armature, 1e-12);
    close("viscous", &d.viscous, &e.viscous, 1e-12);
    close("coulomb_pos", &d.coulomb_pos, &e.coulomb_pos, 1e-12);
    close("coulomb_neg", &d.coulomb_neg, &e.coulomb_neg, 1e-12);
    close("q_min", &m.q_min, &table.q_min, 1e-12);
    close("q_max", &m.q_max, &table.q_max, 1e-12);
    let mut next = stream(0x5eed);
    for _ in 0..20 {
        let q = JointVector::from_fn(|j, _| if j < 6 { next(3.0) } else { 0.0 });
        let qd = JointVector::from_fn(|j, _| if j < 6 { next(2.0) } else { 0.0 });
        let (a, b) = (m.kinematics(&q).unwrap(), table.kinematics(&q).unwrap());
        close(
            "camera",
            a.camera().to_homogeneous().as_slice(),
            b.camera().to_homogeneous().as_slice(),
            1e-12,
        );
        close("M", a.crba().as_slice(), b.crba().as_slice(), 1e-12);
        close(
            "J_b",
            a.body_jacobian().as_slice(),
            b.body_jacobian().as_slice(),
            1e-12,
        );
        let (ta, tb) = (a.rnea(&qd, &qd).unwrap(), b.rnea(&qd, &qd).unwrap());
        close("rnea", ta.as_slice(), tb.as_slice(), 1e-12);
    }
}

/// Two joints about oblique axes, a tilted base and a fixed tool: the loader's frames (joint
/// axes turned onto z) give the pose the URDF defines, `origin ∘ Rot(axis, q)` down the chain,
/// and the velocity of the tip its finite difference.
#[test]
fn a_joint_about_any_axis_moves_as_the_urdf_defines_it() {
    let doc = r#"<robot name="tilted">
      <link name="world"/>
      <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
        <origin xyz="0.1 0 0.2" rpy="0.3 0 0"/></joint>
      <link name="base"/>
      <joint name="a" type="revolute"><parent link="base"/><child link="l1"/>
        <origin xyz="0 0 0.3" rpy="0.1 -0.2 0.4"/><axis xyz="0.6 0 -0.8"/>
        <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
      <link name="l1"><inertial><origin xyz="0.05 0.01 0.1" rpy="0.2 0.1 0"/><mass value="2"/>
        <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0" izz="0.01"/></inertial></link>
      <joint name="b" type="continuous"><parent link="l1"/><child link="l2"/>
        <origin xyz="0.2 0 0.1"/><axis xyz="0 -1 0"/></joint>
      <link name="l2"><inertial><mass value="1"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
      <joint name="tool" type="fixed"><parent link="l2"/><child link="tip"/>
        <origin xyz="0 0.1 0.05" rpy="0 0.5 0"/></joint>
      <link name="tip"/>
    </robot>"#;
    let r = Model::from_urdf(doc, "base", "tip", RigidMotion::identity()).unwrap();
    assert_eq!(r.model.dof(), 2);
    assert_eq!(
        (r.model.q_min[1], r.model.q_max[1]),
        (f64::NEG_INFINITY, f64::INFINITY)
    );
    assert_eq!((r.effort_limit[0], r.velocity_limit[0]), (10.0, 2.0));
    // Gravity along the root's −z, seen from the base tilted by 0.3 rad about x.
    close(
        "gravity",
        r.model.geometry.gravity.as_slice(),
        (rot_x(0.3).transpose() * Vector3::new(0.0, 0.0, -9.81)).as_slice(),
        1e-15,
    );
    let rpy = |r: f64, p: f64, y: f64| rot_z(y) * rot_y(p) * rot_x(r);
    let urdf_pose = |q: &JointVector| {
        let a = Vector3::new(0.6, 0.0, -0.8);
        let b = Vector3::new(0.0, -1.0, 0.0);
        RigidMotion::new(Vector3::new(0.0, 0.0, 0.3), rpy(0.1, -0.2, 0.4))
            .compose(&RigidMotion::rotation(exp_so3(&(a * q[0]))))
            .compose(&RigidMotion::translation(Vector3::new(0.2, 0.0, 0.1)))
            .compose(&RigidMotion::rotation(exp_so3(&(b * q[1]))))
            .compose(&RigidMotion::new(
                Vector3::new(0.0, 0.1, 0.05),
                rpy(0.0, 0.5, 0.0),
            ))
    };
    let mut next = stream(7);
    for _ in 0..20 {
        let q = JointVector::from_fn(|j, _| if j < 2 { next(3.0) } else { 0.0 });
        let kin = r.model.kinematics(&q).unwrap();
        let want = urdf_pose(&q);
        close(
            "tip",
            kin.flange().to_homogeneous().as_slice(),
            want.to_homogeneous().as_slice(),
            1e-13,
        );
        let qd = JointVector::from_fn(|j, _| if j < 2 { next(1.0) } else { 0.0 });
        let h = 1e-6;
        let (plus, minus) = (urdf_pose(&(q + qd * h)), urdf_pose(&(q - qd * h)));
        let v = want.r.transpose() * (plus.p - minus.p) / (2.0 * h);
        let twist = kin.flange_jacobian() * qd;
        close(
            "tip velocity",
            twist.fixed_rows::<3>(0).as_slice(),
            v.as_slice(),
            1e-7,
        );
    }
}

/// An arm of n < NJ joints: the padding is what the model promises — zero Jacobian columns,
/// the identity in the mass matrix, no acceleration, no regressor entries.
#[test]
fn a_short_arm_leaves_its_padding_inert() {
    let r = UrdfRobot::load(
        &repo().join("robots/ur5_robot.urdf"),
        "base_link",
        "tool0",
        mount(),
    )
    .unwrap();
    let m = &r.model;
    let n = m.dof();
    assert_eq!(n, 6);
    let mut next = stream(11);
    let q = JointVector::from_fn(|j, _| if j < n { next(3.0) } else { 0.0 });
    let qd = JointVector::from_fn(|j, _| if j < n { next(2.0) } else { 0.0 });
    let kin = m.kinematics(&q).unwrap();
    let mass = kin.crba();
    let c = kin.coriolis_matrix(&qd).unwrap();
    let jb = kin.body_jacobian();
    let y = kin.regressor(&qd, &qd, &qd).unwrap();
    for p in n..NJ {
        for k in 0..NJ {
            assert_eq!(mass[(p, k)], if p == k { 1.0 } else { 0.0 }, "M[{p},{k}]");
            assert_eq!(mass[(k, p)], if p == k { 1.0 } else { 0.0 }, "M[{k},{p}]");
            assert_eq!((c[(p, k)], c[(k, p)]), (0.0, 0.0), "C at {p},{k}");
        }
        assert!(jb.column(p).iter().all(|x| *x == 0.0), "J_b column {p}");
        assert!(y.row(p).iter().all(|x| *x == 0.0), "Y row {p}");
        assert!(
            y.columns(12 * p, 12).iter().all(|x| *x == 0.0),
            "Y columns of joint {p}"
        );
    }
    let tau = JointVector::from_fn(|j, _| if j < n { next(20.0) } else { 0.0 });
    let qdd = kin.forward_dynamics(&qd, &tau).unwrap();
    assert!(qdd.as_slice()[n..].iter().all(|x| *x == 0.0), "{qdd:?}");
    assert!(
        m.dynamics.theta().as_slice()[12 * n..]
            .iter()
            .all(|x| *x == 0.0)
    );
}

fn refusal(doc: &str, base: &str, tip: &str) -> UrdfError {
    Model::from_urdf(doc, base, tip, RigidMotion::identity()).unwrap_err()
}

const LINKS: &str = r#"<link name="b"/><link name="l1"/><link name="l2"/>"#;

#[test]
fn a_bad_document_is_refused_naming_the_element_and_line() {
    let two = |first: &str, second: &str| {
        format!(
            "<robot name=\"r\">\n{LINKS}\n<joint name=\"j1\" type=\"{first}\"><parent link=\"b\"/><child link=\"l1\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\"/></joint>\n<joint name=\"j2\" type=\"{second}\"><parent link=\"l1\"/><child link=\"l2\"/><limit lower=\"-1\" upper=\"1\"/></joint>\n</robot>"
        )
    };
    let e = refusal(&two("revolute", "prismatic"), "b", "l2");
    assert!(
        matches!(&e, UrdfError::UnsupportedJoint { joint, line: 4, .. } if joint == "j2"),
        "{e}"
    );
    assert!(
        e.to_string().contains("j2") && e.to_string().contains("prismatic"),
        "{e}"
    );
    let e = refusal(&two("revolute", "revolute"), "b", "l9");
    assert!(
        matches!(&e, UrdfError::UnknownLink { name, role: "tip" } if name == "l9"),
        "{e}"
    );
    let e = refusal(&two("revolute", "revolute"), "l2", "b");
    assert!(matches!(e, UrdfError::NotAChain { .. }), "{e}");
    let e = refusal(&two("fixed", "fixed"), "b", "l2");
    assert!(matches!(e, UrdfError::JointCount { joints: 0, .. }), "{e}");
    let e = refusal(
        &two("revolute", "revolute").replace(
            "upper=\"1\"/></joint>\n</robot>",
            "upper=\"x\"/></joint>\n</robot>",
        ),
        "b",
        "l2",
    );
    assert!(
        matches!(&e, UrdfError::BadNumber { attribute: "upper", line: 4, value, .. } if value == "x"),
        "{e}"
    );
    let e = refusal(
        &two("revolute", "revolute").replace(
            "<limit lower=\"-1\" upper=\"1\"/></joint>\n</robot>",
            "</joint>\n</robot>",
        ),
        "b",
        "l2",
    );
    assert!(
        matches!(&e, UrdfError::Missing { element, line: 4, .. } if element == "joint `j2`"),
        "{e}"
    );
    let e = refusal(
        &two("revolute", "revolute").replace("xyz=\"0 0 1\"", "xyz=\"0 0 0\""),
        "b",
        "l2",
    );
    assert!(
        matches!(&e, UrdfError::ZeroAxis { joint, .. } if joint == "j1"),
        "{e}"
    );
    let e = refusal(
        &two("revolute", "revolute").replace(
            "<link name=\"l1\"/>",
            "<link name=\"l1\"><inertial><mass value=\"-1\"/></inertial></link>",
        ),
        "b",
        "l2",
    );
    assert!(
        matches!(&e, UrdfError::BadInertia { link, .. } if link == "l1"),
        "{e}"
    );
    // An inertia with a negative principal moment (ixx < 0), refused by name and line; the same
    // body with ixx > 0 is accepted.
    let body = |ixx: &str| {
        two("revolute", "revolute").replace(
            "<link name=\"l1\"/>",
            &format!(
                "<link name=\"l1\"><inertial><mass value=\"1\"/><inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial></link>"
            ),
        )
    };
    let e = refusal(&body("-0.01"), "b", "l2");
    assert!(
        matches!(&e, UrdfError::InertiaNotPositive { link, principal_moment, .. } if link == "l1" && *principal_moment < 0.0),
        "{e}"
    );
    assert!(e.to_string().starts_with("line "), "{e}");
    assert!(Model::from_urdf(&body("0.01"), "b", "l2", RigidMotion::identity()).is_ok());
    let cyclic = "<robot>\n<link name=\"a\"/><link name=\"b\"/>\n<joint name=\"x\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n<joint name=\"y\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint>\n</robot>";
    assert!(matches!(refusal(cyclic, "a", "b"), UrdfError::Cycle { .. }));
    assert!(matches!(
        refusal("<robot><link", "a", "b"),
        UrdfError::Xml(_)
    ));
    assert!(matches!(
        refusal("<sdf/>", "a", "b"),
        UrdfError::NotARobot { .. }
    ));
    let e = UrdfRobot::load(
        &repo().join("robots/none.urdf"),
        "a",
        "b",
        RigidMotion::identity(),
    )
    .unwrap_err();
    assert!(
        matches!(e, UrdfError::Read { .. }) && e.to_string().contains("none.urdf"),
        "{e}"
    );
}

#[test]
fn an_arm_of_more_than_seven_joints_is_refused() {
    let mut doc = String::from("<robot name=\"long\"><link name=\"l0\"/>");
    for j in 1..=8 {
        doc += &format!(
            "<link name=\"l{j}\"/><joint name=\"j{j}\" type=\"continuous\"><parent link=\"l{}\"/><child link=\"l{j}\"/><axis xyz=\"0 0 1\"/></joint>",
            j - 1
        );
    }
    doc += "</robot>";
    let e = refusal(&doc, "l0", "l8");
    assert!(
        matches!(e, UrdfError::JointCount { joints: 8, max: 7 }),
        "{e}"
    );
    let seven = Model::from_urdf(&doc, "l0", "l7", RigidMotion::identity()).unwrap();
    assert_eq!(seven.model.dof(), 7);
}

/// Every load of a file gives the same bits (the processes of a run each load it, and
/// lockstep must equal the in-process run): nothing depends on a hash map's order, which
/// differs from one map to the next.
#[test]
fn loading_a_urdf_twice_gives_the_same_bits() {
    let load = || {
        UrdfRobot::load(
            &repo().join("robots/panda.urdf"),
            "panda_link0",
            "panda_link8",
            mount(),
        )
        .unwrap()
    };
    let first = load();
    for _ in 0..30 {
        assert!(load() == first);
    }
}
