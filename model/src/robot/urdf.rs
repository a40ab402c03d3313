//! The arm as a URDF document, for viewers (Foxglove's 3D panel draws the arm from it and the
//! link frames the run log's transforms give).
//!
//! Links `base_link`, `link1` … `linkn`, `flange`, `camera`; revolute joints `joint1` …
//! `jointn` about their frames' z axes, placed as [`super::Geometry::placement`] places them,
//! so that link j's frame is joint j's frame of the model (the frame its inertia is given in);
//! fixed joints to the flange and the camera. Each link is drawn as a cylinder from its
//! origin to the next joint and a sphere at its joint. Inertials are the model's (about the
//! centre of mass, as URDF wants them). Joint limits are the model's; URDF requires an
//! effort and a velocity limit, which the model does not have: both are written as 0 ("not
//! given", as [`Model::from_urdf`] reads them). Friction and armature go in `<dynamics>`:
//! `damping` (viscous), `friction` (Coulomb for positive velocity) and two attributes of
//! ours, `friction_negative` (for negative velocity, when it differs) and `armature`.

use super::Model;
use crate::se3::{RigidMotion, rotation_z_to};
use nalgebra::{Matrix3, Vector3};
use std::fmt::Write as _;

/// The link frames' names the written URDF uses: `base_link`, then `link1` … `linkn`, the
/// model's joint frames (what a viewer's transforms must be named to move the drawing).
pub fn link_names(n: usize) -> Vec<String> {
    std::iter::once("base_link".to_string())
        .chain((1..=n).map(|j| format!("link{j}")))
        .collect()
}

/// Radius of the drawn links (m).
const RADIUS: f64 = 0.035;

impl Model {
    /// This arm and its camera as a URDF document named `name`, its joints named
    /// `joint_names` (`joint1` … where the list is short).
    pub fn urdf(&self, name: &str, joint_names: &[String]) -> String {
        self.write_urdf(name, joint_names, true)
    }

    /// The arm alone, up to its flange (what `robots/puma560.urdf` holds): what
    /// [`Model::from_urdf`] reads back as this model, with base `base_link` and tip `flange`.
    pub fn arm_urdf(&self, name: &str) -> String {
        self.write_urdf(name, &[], false)
    }

    fn write_urdf(&self, name: &str, joint_names: &[String], with_camera: bool) -> String {
        let escape = |t: &str| {
            t.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('"', "&quot;")
        };
        let g = &self.geometry;
        let mut u = String::new();
        let name = escape(name);
        let _ = writeln!(u, "<?xml version=\"1.0\"?>\n<robot name=\"{name}\">");
        let n = self.dof();
        let links = link_names(n);
        let _ = writeln!(u, "  <link name=\"{}\"/>", links[0]);
        for j in 0..n {
            let link = &links[j + 1];
            // The next frame's origin in this link's frame: the next joint, or the flange.
            let next = if j + 1 < n {
                g.placement[j + 1].p
            } else {
                g.flange.p
            };
            let _ = writeln!(u, "  <link name=\"{link}\">");
            self.inertial(&mut u, j);
            visual(&mut u, &next);
            u.push_str("  </link>\n");
            let parent = &links[j];
            let d = &self.dynamics;
            let limited = self.q_min[j].is_finite() && self.q_max[j].is_finite();
            let _ = writeln!(
                u,
                "  <joint name=\"{}\" type=\"{}\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{link}\"/>\n    {}\n    <axis xyz=\"0 0 1\"/>",
                joint_names
                    .get(j)
                    .map_or_else(|| format!("joint{}", j + 1), |n| escape(n)),
                if limited { "revolute" } else { "continuous" },
                origin(&g.placement[j]),
            );
            if limited {
                let _ = writeln!(
                    u,
                    "    <limit lower=\"{}\" upper=\"{}\" effort=\"0\" velocity=\"0\"/>",
                    self.q_min[j], self.q_max[j]
                );
            }
            let _ = writeln!(
                u,
                "    <dynamics damping=\"{}\" friction=\"{}\" friction_negative=\"{}\" armature=\"{}\"/>\n  </joint>",
                d.viscous[j], d.coulomb_pos[j], -d.coulomb_neg[j], d.armature[j]
            );
        }
        let camera = ("camera", "flange".to_string(), &g.mount);
        let fixed = [("flange", links[n].clone(), &g.flange), camera];
        for (link, parent, at) in &fixed[..if with_camera { 2 } else { 1 }] {
            let _ = writeln!(
                u,
                "  <link name=\"{link}\"/>\n  <joint name=\"{link}_joint\" type=\"fixed\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{link}\"/>\n    {}\n  </joint>",
                origin(at)
            );
        }
        u.push_str("</robot>\n");
        u
    }

    /// Link j's inertial element: mass, centre of mass, inertia about the centre of mass
    /// (none for a link with neither mass nor inertia; a massless link with a rotational
    /// inertia, as the Puma's link 1, has its "centre of mass" at the origin).
    fn inertial(&self, u: &mut String, j: usize) {
        let i = &self.dynamics.links[j];
        if i.m <= 0.0 && i.ibar == Matrix3::zeros() {
            return;
        }
        let c = if i.m > 0.0 {
            i.h / i.m
        } else {
            Vector3::zeros()
        };
        // Ī about the frame's origin = I_c + m (|c|² 1 − c cᵀ).
        let ic = i.ibar - i.m * (Matrix3::identity() * c.norm_squared() - c * c.transpose());
        let _ = writeln!(
            u,
            "    <inertial>\n      <origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/>\n      <mass value=\"{}\"/>\n      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>\n    </inertial>",
            c.x,
            c.y,
            c.z,
            i.m,
            ic[(0, 0)],
            ic[(0, 1)],
            ic[(0, 2)],
            ic[(1, 1)],
            ic[(1, 2)],
            ic[(2, 2)]
        );
    }
}

/// A sphere at the link's origin and a cylinder from there to `next`.
fn visual(u: &mut String, next: &Vector3<f64>) {
    let _ = writeln!(
        u,
        "    <visual>\n      <geometry><sphere radius=\"{}\"/></geometry>\n    </visual>",
        1.3 * RADIUS
    );
    let len = next.norm();
    if len < 1e-6 {
        return;
    }
    let rot = rotation_z_to(&(next / len));
    let mid = RigidMotion::new(next / 2.0, rot);
    let _ = writeln!(
        u,
        "    <visual>\n      {}\n      <geometry><cylinder radius=\"{RADIUS}\" length=\"{len}\"/></geometry>\n    </visual>",
        origin(&mid)
    );
}

/// `<origin xyz rpy>` of a placement; rpy as URDF defines it: R = Rz(yaw) Ry(pitch) Rx(roll).
fn origin(g: &RigidMotion) -> String {
    let r = &g.r;
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let pitch = (-r[(2, 0)]).atan2(r[(2, 1)].hypot(r[(2, 2)]));
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    format!(
        "<origin xyz=\"{} {} {}\" rpy=\"{roll} {pitch} {yaw}\"/>",
        g.p.x, g.p.y, g.p.z
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{JointVector, joint_vector};
    use crate::se3::{rot_x, rot_z};

    /// The numbers of `attr="a b c"` in `tag`.
    fn numbers(tag: &str, attr: &str) -> Vec<f64> {
        let at = tag.find(&format!("{attr}=\"")).unwrap() + attr.len() + 2;
        let end = at + tag[at..].find('"').unwrap();
        tag[at..end]
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect()
    }

    fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
        let ry = Matrix3::new(
            pitch.cos(),
            0.0,
            pitch.sin(),
            0.0,
            1.0,
            0.0,
            -pitch.sin(),
            0.0,
            pitch.cos(),
        );
        rot_z(yaw) * ry * rot_x(roll)
    }

    /// Chaining the document's joint origins with the joint rotations gives the model's
    /// camera pose: the URDF is the model's kinematics, not just something like it.
    #[test]
    fn the_urdf_chain_is_the_models_forward_kinematics() {
        let mount = RigidMotion::new(Vector3::new(0.01, -0.02, 0.1), rot_x(0.3) * rot_z(-1.1));
        let m = Model::puma560(mount);
        let doc = m.urdf("puma560", &[]);
        let origins: Vec<RigidMotion> = doc
            .split("<joint ")
            .skip(1)
            .map(|j| {
                let o = &j[j.find("<origin").unwrap()..];
                let xyz = numbers(o, "xyz");
                let a = numbers(o, "rpy");
                RigidMotion::new(Vector3::new(xyz[0], xyz[1], xyz[2]), rpy(a[0], a[1], a[2]))
            })
            .collect();
        assert_eq!(origins.len(), 6 + 2);
        for q in [
            JointVector::zeros(),
            joint_vector([0.3, -1.2, 0.7, 2.1, -0.4, 1.9]),
            joint_vector([-2.0, 0.5, -0.3, -1.0, 1.2, -2.8]),
        ] {
            let mut g = RigidMotion::identity();
            for (j, o) in origins.iter().enumerate() {
                g = g.compose(o);
                if j < 6 {
                    g = g.compose(&RigidMotion::rotation(rot_z(q[j])));
                }
            }
            let want = *m.kinematics(&q).unwrap().camera();
            assert!((g.p - want.p).norm() < 1e-12, "{q:?}");
            assert!((g.r - want.r).norm() < 1e-12, "{q:?}");
        }
        assert!(doc.contains("<joint name=\"joint6\" type=\"revolute\">"));
        assert!(doc.contains("<child link=\"camera\"/>"));
    }

    #[test]
    fn a_cylinder_points_at_the_next_joint() {
        for d in [Vector3::new(0.2, -0.1, 0.4), -Vector3::z(), Vector3::z()] {
            let u = d.normalize();
            assert!(
                (rotation_z_to(&u) * Vector3::z() - u).norm() < 1e-12,
                "{d:?}"
            );
            assert!((rotation_z_to(&u).determinant() - 1.0).abs() < 1e-12);
        }
    }
}
