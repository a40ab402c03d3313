//! A serial arm from a URDF document: the chain of joints from a base link to a tip link.
//!
//! - Revolute and continuous joints on the chain move; fixed joints on it are folded into
//!   their parent (their placement into the next joint's, their links' inertias into the
//!   moving link before them). Prismatic, floating and planar joints on the chain are refused.
//! - Everything else hanging off the chain (a gripper's fingers, sensors, a tool) is carried
//!   rigidly by the link it hangs from, its joints held at zero. What hangs off the base, or
//!   above it, does not move and does not count.
//! - A joint about an axis other than z gets the model's joint frame `F = L ∘ origin ∘ R_a`,
//!   with `R_a` turning z into the axis, so every algorithm turns about z; the URDF link frame
//!   is `F ∘ R_aᵀ`, and the link's inertia is re-expressed in `F`.
//! - Limits: a revolute joint's `lower`/`upper` (continuous: none), `effort` and `velocity`
//!   (0, which writers put when they have none, reads as no limit);
//!   `<dynamics damping>` is viscous friction, `friction` Coulomb friction; two attributes of
//!   ours: `friction_negative`, Coulomb friction for negative velocity where it differs
//!   (the Puma's), and `armature`, the reflected motor inertia (0 when absent).
//! - Gravity is −9.81 m/s² along the URDF root's z axis, expressed in the base.

use super::spatial::Inertia;
use super::{Dynamics, Geometry, Model, NJ};
use crate::se3::{RigidMotion, rot_x, rot_y, rot_z, rotation_z_to};
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// An arm read from a URDF file, with the names a viewer or a client needs.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfRobot {
    /// The `<robot name>`.
    pub name: String,
    pub model: Model,
    /// The n moving joints, base to tip.
    pub joint_names: Vec<String>,
    /// The base link, the n links the joints move (each joint's child) and the tip link.
    pub base: String,
    pub links: Vec<String>,
    pub tip: String,
    /// `<limit effort>` (N m) and `<limit velocity>` (rad/s) per joint; ∞ where not given.
    pub effort_limit: [f64; NJ],
    pub velocity_limit: [f64; NJ],
}

/// Why a URDF document could not be turned into an arm. `line` is the line of the element
/// at fault in the document.
#[derive(Debug)]
pub enum UrdfError {
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    Xml(roxmltree::Error),
    /// The document element is not `<robot>`.
    NotARobot {
        root: String,
    },
    /// A required element or attribute is missing.
    Missing {
        element: String,
        line: u32,
        what: &'static str,
    },
    /// An attribute is not the number, or the three numbers, it must be.
    BadNumber {
        element: String,
        line: u32,
        attribute: &'static str,
        value: String,
    },
    /// Two links or two joints share a name.
    Duplicate {
        element: String,
        line: u32,
    },
    /// `role` names a link the document does not have.
    UnknownLink {
        name: String,
        role: &'static str,
    },
    /// A link is the child of two joints.
    TwoParents {
        link: String,
        line: u32,
    },
    /// Following the joints up from a link comes back to it.
    Cycle {
        link: String,
    },
    /// The tip does not hang below the base.
    NotAChain {
        base: String,
        tip: String,
    },
    /// A joint of a kind the chain cannot move along.
    UnsupportedJoint {
        joint: String,
        line: u32,
        kind: String,
    },
    /// The chain has no moving joint, or more than the model holds.
    JointCount {
        joints: usize,
        max: usize,
    },
    /// A joint's axis is the zero vector.
    ZeroAxis {
        joint: String,
        line: u32,
    },
    /// A negative or non-finite mass, or a non-finite inertia.
    BadInertia {
        link: String,
        line: u32,
    },
    /// An inertia tensor (about the centre of mass) with a negative principal moment: no body
    /// has it, and the mass matrix it gives may not be positive definite.
    InertiaNotPositive {
        link: String,
        line: u32,
        principal_moment: f64,
    },
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UrdfError::Read { path, source } => {
                write!(f, "cannot read URDF {}: {source}", path.display())
            }
            UrdfError::Xml(e) => write!(f, "URDF is not well-formed XML: {e}"),
            UrdfError::NotARobot { root } => {
                write!(f, "URDF's document element is <{root}>, not <robot>")
            }
            UrdfError::Missing {
                element,
                line,
                what,
            } => write!(f, "line {line}: {element} has no {what}"),
            UrdfError::BadNumber {
                element,
                line,
                attribute,
                value,
            } => write!(
                f,
                "line {line}: {element}: `{attribute}` = \"{value}\" is not a finite number or triple"
            ),
            UrdfError::Duplicate { element, line } => {
                write!(f, "line {line}: a second {element}")
            }
            UrdfError::UnknownLink { name, role } => {
                write!(f, "the {role} link `{name}` is not in the URDF")
            }
            UrdfError::TwoParents { link, line } => {
                write!(
                    f,
                    "line {line}: link `{link}` is the child of a second joint"
                )
            }
            UrdfError::Cycle { link } => {
                write!(f, "the joints above link `{link}` form a cycle, not a tree")
            }
            UrdfError::NotAChain { base, tip } => {
                write!(
                    f,
                    "the tip link `{tip}` does not hang below the base `{base}`"
                )
            }
            UrdfError::UnsupportedJoint { joint, line, kind } => write!(
                f,
                "line {line}: joint `{joint}` is {kind}; the chain may hold revolute, continuous and fixed joints only"
            ),
            UrdfError::JointCount { joints, max } => write!(
                f,
                "the chain has {joints} moving joints; 1 to {max} are supported"
            ),
            UrdfError::ZeroAxis { joint, line } => {
                write!(f, "line {line}: joint `{joint}` has a zero axis")
            }
            UrdfError::BadInertia { link, line } => write!(
                f,
                "line {line}: link `{link}` has a negative or non-finite mass or inertia"
            ),
            UrdfError::InertiaNotPositive {
                link,
                line,
                principal_moment,
            } => write!(
                f,
                "line {line}: link `{link}`'s inertia is not positive semi-definite: a principal \
                 moment is {principal_moment:.3e} kg m² (ixx, iyy, izz and the products must \
                 describe a body: every eigenvalue ≥ 0)"
            ),
        }
    }
}

impl std::error::Error for UrdfError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            UrdfError::Read { source, .. } => Some(source),
            UrdfError::Xml(e) => Some(e),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Revolute,
    Continuous,
    Fixed,
    /// Prismatic, floating, planar: held at zero off the chain, refused on it.
    Other,
}

struct Joint<'a> {
    name: &'a str,
    line: u32,
    kind: Kind,
    kind_name: &'a str,
    parent: &'a str,
    child: &'a str,
    origin: RigidMotion,
    axis: Vector3<f64>,
    lower: f64,
    upper: f64,
    effort: f64,
    velocity: f64,
    damping: f64,
    friction: f64,
    friction_negative: f64,
    armature: f64,
}

struct Link {
    /// The link's inertia about its frame's origin, in its frame.
    inertia: Inertia,
}

/// A URDF's links and joints, checked to form a tree: names unique, every joint's links
/// known, one parent per link, no cycle.
struct Tree<'a> {
    links: HashMap<&'a str, Link>,
    /// In document order: a body's inertia is summed in this order, the same in every
    /// process (a HashMap's order is not), so that every process builds the same bits.
    link_order: Vec<&'a str>,
    joints: Vec<Joint<'a>>,
    /// The joint above each link that has one.
    parent_of: HashMap<&'a str, usize>,
}

impl<'a> Tree<'a> {
    fn read(
        root: roxmltree::Node<'a, '_>,
        line: impl Fn(roxmltree::Node) -> u32,
    ) -> Result<Self, UrdfError> {
        let mut links: HashMap<&str, Link> = HashMap::new();
        let mut link_order: Vec<&str> = Vec::new();
        let mut joints: Vec<Joint> = Vec::new();
        for node in root.children().filter(|n| n.is_element()) {
            match node.tag_name().name() {
                "link" => {
                    let name = required(node, "name", "link", line(node))?;
                    let link = read_link(node, name, line(node))?;
                    link_order.push(name);
                    if links.insert(name, link).is_some() {
                        return Err(UrdfError::Duplicate {
                            element: format!("link `{name}`"),
                            line: line(node),
                        });
                    }
                }
                "joint" => joints.push(read_joint(node, line(node))?),
                _ => {}
            }
        }
        let mut parent_of: HashMap<&str, usize> = HashMap::new();
        for (i, j) in joints.iter().enumerate() {
            if joints[..i].iter().any(|o| o.name == j.name) {
                return Err(UrdfError::Duplicate {
                    element: format!("joint `{}`", j.name),
                    line: j.line,
                });
            }
            for (link, role) in [(j.parent, "parent"), (j.child, "child")] {
                if !links.contains_key(link) {
                    return Err(UrdfError::UnknownLink {
                        name: link.to_string(),
                        role,
                    });
                }
            }
            if parent_of.insert(j.child, i).is_some() {
                return Err(UrdfError::TwoParents {
                    link: j.child.to_string(),
                    line: j.line,
                });
            }
        }
        // Every walk up the tree below ends at the root: a cycle is refused here, once.
        for link in &link_order {
            let mut at = *link;
            for _ in 0..=joints.len() {
                match parent_of.get(at) {
                    Some(&j) => at = joints[j].parent,
                    None => break,
                }
            }
            if parent_of.contains_key(at) {
                return Err(UrdfError::Cycle {
                    link: link.to_string(),
                });
            }
        }
        Ok(Self {
            links,
            link_order,
            joints,
            parent_of,
        })
    }

    /// The joints from `base` down to `tip`, each revolute, continuous or fixed.
    fn chain(&self, base: &str, tip: &str) -> Result<Vec<usize>, UrdfError> {
        let (links, joints, parent_of) = (&self.links, &self.joints, &self.parent_of);
        for (name, role) in [(base, "base"), (tip, "tip")] {
            if !links.contains_key(name) {
                return Err(UrdfError::UnknownLink {
                    name: name.to_string(),
                    role,
                });
            }
        }
        let not_a_chain = || UrdfError::NotAChain {
            base: base.to_string(),
            tip: tip.to_string(),
        };
        // The joints from the base down to the tip.
        let mut path = Vec::new();
        let mut at = tip;
        while at != base {
            let j = *parent_of.get(at).ok_or_else(not_a_chain)?;
            path.push(j);
            at = joints[j].parent;
        }
        path.reverse();
        for &j in &path {
            let joint = &joints[j];
            if joint.kind == Kind::Other {
                return Err(UrdfError::UnsupportedJoint {
                    joint: joint.name.to_string(),
                    line: joint.line,
                    kind: joint.kind_name.to_string(),
                });
            }
        }
        Ok(path)
    }

    /// The inertia of each body, in its frame: body k is the link joint `moving[k]` moves
    /// and everything rigidly below it.
    fn body_inertias(&self, base: &str, moving: &[usize]) -> [Inertia; NJ] {
        let (links, joints, parent_of) = (&self.links, &self.joints, &self.parent_of);
        // Body k is the link joint k moves and everything rigidly below it.
        let body_frame: HashMap<&str, usize> = moving
            .iter()
            .enumerate()
            .map(|(k, &j)| (joints[j].child, k))
            .collect();
        let mut inertia = [Inertia::zero(); NJ];
        for name in &self.link_order {
            let link = &links[name];
            // Up from the link to its body's frame, through joints held at zero.
            let mut pose = RigidMotion::identity();
            let mut at = *name;
            let body = loop {
                if let Some(&k) = body_frame.get(at) {
                    break Some(k);
                }
                match parent_of.get(at) {
                    Some(&j) if at != base => {
                        pose = joints[j].origin.compose(&pose);
                        at = joints[j].parent;
                    }
                    _ => break None,
                }
            };
            if let Some(k) = body {
                inertia[k] = inertia[k].add(&link.inertia.to_parent(&pose));
            }
        }
        inertia
    }

    /// The pose of `link` in the root, through whatever joints are above it, held at zero.
    fn pose_in_root(&self, link: &str) -> RigidMotion {
        let mut pose = RigidMotion::identity();
        let mut at = link;
        while let Some(&j) = self.parent_of.get(at) {
            pose = self.joints[j].origin.compose(&pose);
            at = self.joints[j].parent;
        }
        pose
    }
}

impl Model {
    /// The arm from `base` to `tip` in the URDF document `text`, the camera at `mount` on the
    /// tip link's frame (the flange).
    pub fn from_urdf(
        text: &str,
        base: &str,
        tip: &str,
        mount: RigidMotion,
    ) -> Result<UrdfRobot, UrdfError> {
        let doc = roxmltree::Document::parse(text).map_err(UrdfError::Xml)?;
        let root = doc.root_element();
        if root.tag_name().name() != "robot" {
            return Err(UrdfError::NotARobot {
                root: root.tag_name().name().to_string(),
            });
        }
        let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
        let tree = Tree::read(root, line)?;
        let path = tree.chain(base, tip)?;
        let joints = &tree.joints;
        let moving: Vec<usize> = path
            .iter()
            .copied()
            .filter(|&j| joints[j].kind != Kind::Fixed)
            .collect();
        let n = moving.len();
        if n == 0 || n > NJ {
            return Err(UrdfError::JointCount { joints: n, max: NJ });
        }
        let inertia = tree.body_inertias(base, &moving);
        let mut geometry = Geometry {
            n,
            placement: [RigidMotion::identity(); NJ],
            flange: RigidMotion::identity(),
            mount,
            gravity: Vector3::zeros(),
        };
        let mut dynamics = Dynamics {
            links: [Inertia::zero(); NJ],
            armature: [0.0; NJ],
            viscous: [0.0; NJ],
            coulomb_pos: [0.0; NJ],
            coulomb_neg: [0.0; NJ],
        };
        let (mut q_min, mut q_max) = ([0.0; NJ], [0.0; NJ]);
        let (mut effort_limit, mut velocity_limit) = ([f64::INFINITY; NJ], [f64::INFINITY; NJ]);
        let mut joint_names = Vec::with_capacity(n);
        let mut moved_links = Vec::with_capacity(n);
        // `from`: the current frame (the base, then each joint's URDF link frame) to `at`.
        let mut from = RigidMotion::identity();
        let mut turn_back = RigidMotion::identity();
        let mut k = 0;
        for &j in &path {
            let joint = &joints[j];
            from = from.compose(&joint.origin);
            if joint.kind == Kind::Fixed {
                continue;
            }
            let r_a = RigidMotion::rotation(rotation_z_to(&joint.axis));
            geometry.placement[k] = turn_back.compose(&from).compose(&r_a);
            turn_back = r_a.inverse();
            dynamics.links[k] = inertia[k].to_parent(&turn_back);
            dynamics.armature[k] = joint.armature;
            dynamics.viscous[k] = joint.damping;
            dynamics.coulomb_pos[k] = joint.friction;
            dynamics.coulomb_neg[k] = -joint.friction_negative;
            (q_min[k], q_max[k]) = match joint.kind {
                Kind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                _ => (joint.lower, joint.upper),
            };
            effort_limit[k] = joint.effort;
            velocity_limit[k] = joint.velocity;
            joint_names.push(joint.name.to_string());
            moved_links.push(joint.child.to_string());
            from = RigidMotion::identity();
            k += 1;
        }
        geometry.flange = turn_back.compose(&from);
        let base_in_root = tree.pose_in_root(base);
        geometry.gravity = base_in_root.r.transpose() * Vector3::new(0.0, 0.0, -9.81);
        Ok(UrdfRobot {
            name: root.attribute("name").unwrap_or("").to_string(),
            model: Model {
                geometry,
                dynamics,
                q_min,
                q_max,
            },
            joint_names,
            base: base.to_string(),
            links: moved_links,
            tip: tip.to_string(),
            effort_limit,
            velocity_limit,
        })
    }
}

impl UrdfRobot {
    /// [`Model::from_urdf`] on the file at `path`.
    pub fn load(
        path: &Path,
        base: &str,
        tip: &str,
        mount: RigidMotion,
    ) -> Result<UrdfRobot, UrdfError> {
        let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Model::from_urdf(&text, base, tip, mount)
    }
}

fn required<'a>(
    node: roxmltree::Node<'a, '_>,
    attribute: &'static str,
    element: &str,
    line: u32,
) -> Result<&'a str, UrdfError> {
    node.attribute(attribute).ok_or_else(|| UrdfError::Missing {
        element: element.to_string(),
        line,
        what: match attribute {
            "name" => "name",
            "link" => "link attribute",
            "type" => "type",
            _ => "required attribute",
        },
    })
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

/// The numbers of `attribute` (`N` of them), or `default` when it is absent.
fn numbers<const N: usize>(
    node: roxmltree::Node,
    attribute: &'static str,
    default: [f64; N],
    element: &str,
    line: u32,
) -> Result<[f64; N], UrdfError> {
    let Some(text) = node.attribute(attribute) else {
        return Ok(default);
    };
    let bad = || UrdfError::BadNumber {
        element: element.to_string(),
        line,
        attribute,
        value: text.to_string(),
    };
    let mut out = [0.0; N];
    let mut parts = text.split_whitespace();
    for x in out.iter_mut() {
        *x = parts
            .next()
            .and_then(|p| p.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .ok_or_else(bad)?;
    }
    if parts.next().is_some() {
        return Err(bad());
    }
    Ok(out)
}

/// `<origin xyz rpy>` under `node` (the identity when absent); R = Rz(yaw) Ry(pitch) Rx(roll).
fn origin(node: roxmltree::Node, element: &str, line: u32) -> Result<RigidMotion, UrdfError> {
    let Some(o) = child(node, "origin") else {
        return Ok(RigidMotion::identity());
    };
    let xyz = numbers(o, "xyz", [0.0; 3], element, line)?;
    let [roll, pitch, yaw] = numbers(o, "rpy", [0.0; 3], element, line)?;
    Ok(RigidMotion::new(
        Vector3::from(xyz),
        rot_z(yaw) * rot_y(pitch) * rot_x(roll),
    ))
}

fn read_link(node: roxmltree::Node, name: &str, line: u32) -> Result<Link, UrdfError> {
    let element = format!("link `{name}`");
    let Some(inertial) = child(node, "inertial") else {
        return Ok(Link {
            inertia: Inertia::zero(),
        });
    };
    let at = origin(inertial, &element, line)?;
    let [mass] = match child(inertial, "mass") {
        Some(m) => numbers(m, "value", [f64::NAN], &element, line)?,
        None => [0.0],
    };
    let i = match child(inertial, "inertia") {
        Some(t) => {
            let get = |a| numbers(t, a, [0.0], &element, line).map(|[v]| v);
            let (xx, xy, xz) = (get("ixx")?, get("ixy")?, get("ixz")?);
            let (yy, yz, zz) = (get("iyy")?, get("iyz")?, get("izz")?);
            Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
        }
        None => Matrix3::zeros(),
    };
    if !(mass >= 0.0 && mass.is_finite() && i.iter().all(|x| x.is_finite())) {
        return Err(UrdfError::BadInertia {
            link: name.to_string(),
            line,
        });
    }
    // A principal moment below zero (beyond rounding of the file's digits) is no body's.
    let least = i.symmetric_eigenvalues().min();
    if least < -1e-9 * i.norm().max(1e-12) {
        return Err(UrdfError::InertiaNotPositive {
            link: name.to_string(),
            line,
            principal_moment: least,
        });
    }
    let about_com = Inertia {
        m: mass,
        h: Vector3::zeros(),
        ibar: i,
    };
    Ok(Link {
        inertia: about_com.to_parent(&at),
    })
}

fn read_joint<'a>(node: roxmltree::Node<'a, '_>, line: u32) -> Result<Joint<'a>, UrdfError> {
    let name = required(node, "name", "joint", line)?;
    let element = format!("joint `{name}`");
    let kind_name = required(node, "type", &element, line)?;
    let kind = match kind_name {
        "revolute" => Kind::Revolute,
        "continuous" => Kind::Continuous,
        "fixed" => Kind::Fixed,
        _ => Kind::Other,
    };
    let link_of = |tag: &'static str| {
        child(node, tag)
            .and_then(|c| c.attribute("link"))
            .ok_or(UrdfError::Missing {
                element: element.clone(),
                line,
                what: if tag == "parent" {
                    "<parent link>"
                } else {
                    "<child link>"
                },
            })
    };
    let (parent, child_link) = (link_of("parent")?, link_of("child")?);
    let axis = match child(node, "axis") {
        Some(a) => Vector3::from(numbers(a, "xyz", [1.0, 0.0, 0.0], &element, line)?),
        None => Vector3::x(),
    };
    if kind != Kind::Fixed && axis.norm() == 0.0 {
        return Err(UrdfError::ZeroAxis {
            joint: name.to_string(),
            line,
        });
    }
    let limit = child(node, "limit");
    if kind == Kind::Revolute && limit.is_none() {
        return Err(UrdfError::Missing {
            element,
            line,
            what: "<limit> (a revolute joint needs one; use continuous for none)",
        });
    }
    let get = |n: Option<roxmltree::Node>, a, d| match n {
        Some(n) => numbers(n, a, [d], &element, line).map(|[v]| v),
        None => Ok(d),
    };
    let dynamics = child(node, "dynamics");
    let friction = get(dynamics, "friction", 0.0)?;
    let no_limit_if_zero = |x: f64| if x == 0.0 { f64::INFINITY } else { x };
    Ok(Joint {
        name,
        line,
        kind,
        kind_name,
        parent,
        child: child_link,
        origin: origin(node, &element, line)?,
        axis: if axis.norm() > 0.0 {
            axis.normalize()
        } else {
            axis
        },
        lower: get(limit, "lower", 0.0)?,
        upper: get(limit, "upper", 0.0)?,
        effort: no_limit_if_zero(get(limit, "effort", 0.0)?),
        velocity: no_limit_if_zero(get(limit, "velocity", 0.0)?),
        damping: get(dynamics, "damping", 0.0)?,
        friction,
        friction_negative: get(dynamics, "friction_negative", friction)?,
        armature: get(dynamics, "armature", 0.0)?,
    })
}
