//! Serial arms of up to [`NJ`] revolute joints: kinematics, rigid-body dynamics and the
//! Slotine–Li regressor. The Puma 560 comes from its published table ([`Model::puma560`]),
//! any other arm from its URDF ([`Model::from_urdf`]).
//!
//! The robot's constants ([`Model`]) are kept apart from what one configuration yields
//! ([`Kinematics`], computed once per tick from `q` and reused by every algorithm). Each
//! algorithm has its own file and the textbook's name: [`Kinematics::rnea`],
//! [`Kinematics::crba`], [`Kinematics::coriolis_matrix`], [`Kinematics::regressor`], ...
//!
//! Frames follow Featherstone and Pinocchio: joint j's frame is turned by `q_j` about its own
//! z axis (a URDF joint about another axis gets a frame whose z axis is that axis); link j's
//! inertia is expressed in that frame; spatial vectors are ordered `[linear; angular]`.
//!
//! Every joint-space quantity is sized for the largest arm, [`NJ`] joints, so that one type
//! serves every robot and nothing is allocated: an arm of `n < NJ` joints ([`Model::dof`])
//! leaves the entries from `n` on as padding. Padding joints have no inertia, no friction and
//! an identity placement; the algorithms never touch them; vectors and Jacobian columns are
//! zero there, and the mass matrix is the identity there (so that it stays invertible and
//! the padding's acceleration is zero).

mod coriolis;
mod crba;
mod forward_dynamics;
mod from_urdf;
mod kinematics;
mod puma560;
mod regressor;
mod rnea;
mod spatial;
mod urdf;

pub use from_urdf::{UrdfError, UrdfRobot};
pub use kinematics::{DEFAULT_JACOBIAN_CONDITION_LIMIT, Kinematics, jacobian_inverse};
pub use puma560::LINK3_PHYSICAL_IYY;
pub use regressor::Regressor;
pub use spatial::Inertia;
pub use urdf::link_names;

use crate::error::{ModelError, check_finite};
use crate::se3::{RigidMotion, rot_x};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The largest number of joints an arm may have (a redundant 7-joint arm).
pub const NJ: usize = 7;
/// Parameters per joint in θ: 10 inertial (see [`Inertia::to_params`]), armature, viscous friction.
pub const PARAMS_PER_JOINT: usize = 12;
/// Length of θ.
pub const NP: usize = NJ * PARAMS_PER_JOINT;

/// θ's parameter groups, over every joint, in the order [`param_group`] numbers them.
pub const PARAM_GROUPS: [&str; 5] = ["mass", "first_moment", "inertia", "armature", "viscous"];

/// The group of component `i` of θ (an index into [`PARAM_GROUPS`]).
pub const fn param_group(i: usize) -> usize {
    match i % PARAMS_PER_JOINT {
        0 => 0,
        1..=3 => 1,
        4..=9 => 2,
        10 => 3,
        _ => 4,
    }
}

/// ‖θ̂_g − θ_g‖ for each group g of `PARAM_GROUPS`, in that order; one pass, no allocation
/// (the recorder derives the run log's `/controller/theta_distance` with it every tick).
pub fn distances(theta_hat: &[f64], theta: &Theta) -> [f64; PARAM_GROUPS.len()] {
    let mut d = [0.0; PARAM_GROUPS.len()];
    for (i, (a, b)) in theta_hat.iter().zip(theta.iter()).enumerate() {
        d[param_group(i)] += (a - b).powi(2);
    }
    d.map(f64::sqrt)
}

/// Joint-space vector (entries from [`Model::dof`] on are padding).
pub type JointVector = SVector<f64, NJ>;
/// The joint vector of the `K ≤ NJ` values given, padded with zeros.
pub fn joint_vector<const K: usize>(values: [f64; K]) -> JointVector {
    const { assert!(K <= NJ) };
    JointVector::from_fn(|j, _| if j < K { values[j] } else { 0.0 })
}

/// A joint-space matrix: the mass matrix (the identity on the padding), the Coriolis matrix
/// (zero there).
pub type JointMatrix = SMatrix<f64, NJ, NJ>;
/// A body Jacobian, rows `[v; ω]`, one column per joint (zero on the padding).
pub type Jacobian = SMatrix<f64, 6, NJ>;
/// A right inverse of a [`Jacobian`]: `J J⁺ = 1` (zero rows on the padding).
pub type JacobianInverse = SMatrix<f64, NJ, 6>;
/// The parameter vector θ of eq. (33): per joint `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy,
/// I_xz, I_yz, I_zz, armature, viscous]`, inertia about the joint frame's origin.
pub type Theta = SVector<f64, NP>;

/// One row of a standard DH table: `T = Rz(q) Tz(d) Tx(a) Rx(α)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dh {
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
}

impl Dh {
    /// The constant part `Tz(d) Tx(a) Rx(α)`.
    pub fn constant(&self) -> RigidMotion {
        RigidMotion::new(Vector3::new(self.a, 0.0, self.d), rot_x(self.alpha))
    }
}

/// A link as a table gives it: mass, centre of mass and inertia about the centre of mass, both
/// in DH frame j.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkTable {
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia_com: Matrix3<f64>,
}

/// The constant, parameter-free geometry of the arm: joint placements, the flange, the camera
/// mount and gravity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// The number of joints, 1 ..= [`NJ`].
    pub n: usize,
    /// Joint j's frame before its rotation, in joint j−1's frame (the base for j = 0).
    pub placement: [RigidMotion; NJ],
    /// The flange (the tip link's frame) in the last joint's frame.
    pub flange: RigidMotion,
    /// The camera frame on the flange, `g_fc`.
    pub mount: RigidMotion,
    /// Gravity in the base frame (m/s²).
    pub gravity: Vector3<f64>,
}

impl Geometry {
    /// The placements of a standard DH table of `K ≤ NJ` rows.
    pub fn from_dh<const K: usize>(dh: [Dh; K], mount: RigidMotion) -> Self {
        const { assert!(K >= 1 && K <= NJ) };
        let mut placement = [RigidMotion::identity(); NJ];
        for j in 1..K {
            placement[j] = dh[j - 1].constant();
        }
        Self {
            n: K,
            placement,
            flange: dh[K - 1].constant(),
            mount,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }
}

/// The dynamic parameters: one spatial inertia per link (in its joint frame), reflected motor
/// inertia, viscous and Coulomb friction, all joint-side (all zero on the padding).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dynamics {
    pub links: [Inertia; NJ],
    /// G²Jm (kg m²).
    pub armature: [f64; NJ],
    /// G²B (N m s/rad).
    pub viscous: [f64; NJ],
    /// |G|Tc for positive velocity (N m, ≥ 0).
    pub coulomb_pos: [f64; NJ],
    /// |G|Tc for negative velocity (N m, ≤ 0).
    pub coulomb_neg: [f64; NJ],
}

impl Dynamics {
    /// θ as laid out in [`Theta`].
    pub fn theta(&self) -> Theta {
        let mut t = Theta::zeros();
        for j in 0..NJ {
            let p = self.links[j].to_params();
            for k in 0..10 {
                t[PARAMS_PER_JOINT * j + k] = p[k];
            }
            t[PARAMS_PER_JOINT * j + 10] = self.armature[j];
            t[PARAMS_PER_JOINT * j + 11] = self.viscous[j];
        }
        t
    }

    /// Replaces the parameters that θ carries (inertias, armature, viscous friction); Coulomb
    /// friction, which θ does not carry, is kept.
    pub fn with_theta(&self, theta: &Theta) -> Result<Self, ModelError> {
        check_finite("theta", theta.iter())?;
        let mut d = *self;
        for j in 0..NJ {
            let b = PARAMS_PER_JOINT * j;
            let mut p = [0.0; 10];
            p.copy_from_slice(&theta.as_slice()[b..b + 10]);
            d.links[j] = Inertia::from_params(&p);
            d.armature[j] = theta[b + 10];
            d.viscous[j] = theta[b + 11];
        }
        Ok(d)
    }

    /// The same parameters without any friction (viscous and Coulomb set to zero).
    pub fn without_friction(&self) -> Self {
        Self {
            viscous: [0.0; NJ],
            coulomb_pos: [0.0; NJ],
            coulomb_neg: [0.0; NJ],
            ..*self
        }
    }
}

/// The robot: geometry plus dynamic parameters, and joint limits (padding: 0 and 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    pub geometry: Geometry,
    pub dynamics: Dynamics,
    /// Joint limits (rad).
    pub q_min: [f64; NJ],
    pub q_max: [f64; NJ],
}

/// How to turn the published parameters into a "true" robot for the plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Perturbation {
    /// Scale of each link's mass; the centre of mass stays, the inertia scales with the mass
    /// (a uniformly denser or lighter link).
    pub mass_scale: [f64; NJ],
    /// A point mass at the camera frame's origin (kg), carried by the last link.
    pub payload_kg: f64,
    /// The Puma's only: replace link 3's published inertia by the physically valid one
    /// (Iyy = 0.0785).
    pub physical_link3: bool,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            mass_scale: [1.0; NJ],
            payload_kg: 0.0,
            physical_link3: false,
        }
    }
}

impl Model {
    /// The published model perturbed into a "true" robot: masses scaled per link, a payload
    /// at the camera, optionally link 3's inertia made physical.
    pub fn perturbed(&self, p: &Perturbation) -> Result<Self, ModelError> {
        check_finite("mass_scale", p.mass_scale.iter())?;
        check_finite("payload_kg", [p.payload_kg].iter())?;
        let mut m = *self;
        if p.physical_link3 {
            puma560::make_link3_physical(&mut m);
        }
        let n = m.dof();
        for j in 0..n {
            m.dynamics.links[j] = m.dynamics.links[j].scaled(p.mass_scale[j]);
        }
        // The camera origin in the last joint's frame: flange ∘ mount.
        let c = m.geometry.flange.compose(&m.geometry.mount).p;
        m.dynamics.links[n - 1] =
            m.dynamics.links[n - 1].add(&Inertia::point_mass(p.payload_kg, &c));
        Ok(m)
    }

    /// The number of joints n.
    pub fn dof(&self) -> usize {
        self.geometry.n
    }

    /// Computes the configuration-dependent quantities at `q`; every algorithm starts here.
    pub fn kinematics(&self, q: &JointVector) -> Result<Kinematics<'_>, ModelError> {
        Kinematics::new(self, q)
    }

    /// Coulomb friction torque at joint velocity `qd` (outside the regressor): `|G|Tc+` for
    /// positive, `|G|Tc−` for negative and zero for zero velocity.
    pub fn coulomb_friction(&self, qd: &JointVector) -> JointVector {
        JointVector::from_fn(|j, _| {
            if qd[j] > 0.0 {
                self.dynamics.coulomb_pos[j]
            } else if qd[j] < 0.0 {
                self.dynamics.coulomb_neg[j]
            } else {
                0.0
            }
        })
    }

    /// Which joints are outside their limits (never a padding joint).
    pub fn joint_limits_hit(&self, q: &JointVector) -> [bool; NJ] {
        std::array::from_fn(|j| j < self.dof() && (q[j] < self.q_min[j] || q[j] > self.q_max[j]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_side_equivalents_match_the_table() {
        let m = Model::puma560(RigidMotion::identity());
        let armature = [0.784, 2.325, 0.577, 0.191, 0.171, 0.194];
        let viscous = [5.80, 9.50, 3.98, 0.412, 0.427, 0.216];
        assert_eq!(m.dof(), 6);
        for j in 0..6 {
            assert!(
                (m.dynamics.armature[j] - armature[j]).abs() < 5e-3,
                "armature {j}"
            );
            assert!(
                (m.dynamics.viscous[j] - viscous[j]).abs() < 5e-3,
                "viscous {j}"
            );
        }
    }

    #[test]
    fn with_theta_gives_the_dynamics_of_the_theta_it_is_given() {
        // θ of another robot (heavier links, a payload, link 3's physical inertia), set into
        // the nominal Puma: its θ is that θ, and its inverse dynamics the other robot's.
        let m = Model::puma560(RigidMotion::translation(Vector3::new(0.0, 0.0, 0.1)));
        let other = m
            .perturbed(&Perturbation {
                mass_scale: [1.3, 0.8, 1.1, 1.5, 0.7, 1.2, 1.0],
                payload_kg: 0.5,
                physical_link3: true,
            })
            .expect("valid perturbation");
        let t = other.dynamics.theta();
        assert!((t - m.dynamics.theta()).norm() > 1.0, "the two θ differ");
        let set = Model {
            dynamics: m.dynamics.with_theta(&t).expect("finite theta"),
            ..m
        };
        assert!((set.dynamics.theta() - t).norm() < 1e-12);
        let q = joint_vector([0.3, -0.7, 0.4, 0.9, -0.5, 1.1]);
        let qd = joint_vector([0.5, -0.2, 0.8, -1.0, 0.3, 0.6]);
        let qdd = joint_vector([1.0, 0.4, -0.6, 0.2, -1.5, 0.7]);
        let tau = |model: &Model| model.kinematics(&q).unwrap().rnea(&qd, &qdd).unwrap();
        let (want, got, before) = (tau(&other), tau(&set), tau(&m));
        assert!((got - want).norm() < 1e-9 * want.norm(), "{got} vs {want}");
        assert!(
            (before - want).norm() > 1e-3 * want.norm(),
            "{before} vs {want}"
        );
    }

    #[test]
    fn payload_adds_its_mass_to_link_6() {
        let m = Model::puma560(RigidMotion::translation(Vector3::new(0.0, 0.0, 0.1)));
        let p = Perturbation {
            payload_kg: 0.5,
            ..Default::default()
        };
        let t = m
            .perturbed(&p)
            .expect("valid perturbation")
            .dynamics
            .theta();
        assert!((t[60] - (0.09 + 0.5)).abs() < 1e-15);
        // first moment m c_z = 0.09 · 0.032 + 0.5 · 0.1
        assert!((t[63] - (0.09 * 0.032 + 0.05)).abs() < 1e-15);
    }
}
