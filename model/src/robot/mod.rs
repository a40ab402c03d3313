//! The Puma 560: standard DH kinematics, rigid-body dynamics and the Slotine–Li regressor.
//!
//! The robot's constants ([`Model`]) are kept apart from what one configuration yields
//! ([`Kinematics`], computed once per tick from `q` and reused by every algorithm). Each
//! algorithm has its own file and the textbook's name: [`Kinematics::rnea`],
//! [`Kinematics::crba`], [`Kinematics::coriolis_matrix`], [`Kinematics::regressor`], ...
//!
//! Frames follow Featherstone and Pinocchio: joint j's frame is DH frame j−1 turned by `q_j`
//! about its z axis; link j's inertia is expressed in that frame; spatial vectors are ordered
//! `[linear; angular]`.

mod coriolis;
mod crba;
mod forward_dynamics;
mod kinematics;
mod regressor;
mod rnea;
mod spatial;
mod urdf;

pub use kinematics::{DEFAULT_JACOBIAN_CONDITION_LIMIT, Kinematics, jacobian_inverse};
pub use regressor::Regressor;
pub use spatial::Inertia;

use crate::error::{ModelError, check_finite};
use crate::se3::{RigidMotion, rot_x};
use nalgebra::{Matrix3, SVector, Vector3, Vector6};

/// Number of joints.
pub const NJ: usize = 6;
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

/// Joint-space vector.
pub type JointVector = Vector6<f64>;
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
    pub dh: [Dh; NJ],
    /// Joint j's frame before its rotation, in joint j−1's frame (the base for j = 0).
    pub placement: [RigidMotion; NJ],
    /// The flange (DH frame 6) in joint 6's frame.
    pub flange: RigidMotion,
    /// The camera frame on the flange, `g_fc`.
    pub mount: RigidMotion,
    /// Gravity in the base frame (m/s²).
    pub gravity: Vector3<f64>,
}

impl Geometry {
    pub fn from_dh(dh: [Dh; NJ], mount: RigidMotion) -> Self {
        let mut placement = [RigidMotion::identity(); NJ];
        for j in 1..NJ {
            placement[j] = dh[j - 1].constant();
        }
        Self {
            dh,
            placement,
            flange: dh[NJ - 1].constant(),
            mount,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }
}

/// The dynamic parameters: one spatial inertia per link (in its joint frame), reflected motor
/// inertia, viscous and Coulomb friction, all joint-side.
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

/// The robot: geometry plus dynamic parameters, and joint limits.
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
    /// A point mass at the camera frame's origin (kg), carried by link 6.
    pub payload_kg: f64,
    /// Replace link 3's published inertia by the physically valid one (Iyy = 0.0785).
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

/// Link 3's published Iyy (0.086) breaks the triangle inequality; Ixx + Izz = 0.0785 is the
/// largest physically valid value (`puma560.md`).
pub const LINK3_PHYSICAL_IYY: f64 = 0.0785;

impl Model {
    /// The published Puma 560 (Armstrong, Khatib and Burdick 1986; Corke and
    /// Armstrong-Hélouvry 1994) as `puma560.md` tabulates it, link 3 as published, with the
    /// camera mounted at `mount` on the flange.
    pub fn puma560(mount: RigidMotion) -> Self {
        use std::f64::consts::FRAC_PI_2;
        let dh = [
            Dh {
                d: 0.67183,
                a: 0.0,
                alpha: FRAC_PI_2,
            },
            Dh {
                d: 0.0,
                a: 0.4318,
                alpha: 0.0,
            },
            Dh {
                d: 0.15005,
                a: 0.0203,
                alpha: -FRAC_PI_2,
            },
            Dh {
                d: 0.4318,
                a: 0.0,
                alpha: FRAC_PI_2,
            },
            Dh {
                d: 0.0,
                a: 0.0,
                alpha: -FRAC_PI_2,
            },
            Dh {
                d: 0.0,
                a: 0.0,
                alpha: 0.0,
            },
        ];
        let link = |m: f64, r: [f64; 3], i: [f64; 3]| LinkTable {
            mass: m,
            com: Vector3::from(r),
            inertia_com: Matrix3::from_diagonal(&Vector3::from(i)),
        };
        let table = [
            link(0.0, [0.0, 0.0, 0.0], [0.0, 0.35, 0.0]),
            link(17.4, [-0.3638, 0.006, 0.2275], [0.13, 0.524, 0.539]),
            link(4.8, [-0.0203, -0.0141, 0.070], [0.066, 0.086, 0.0125]),
            link(0.82, [0.0, 0.019, 0.0], [1.8e-3, 1.3e-3, 1.8e-3]),
            link(0.34, [0.0, 0.0, 0.0], [0.3e-3, 0.4e-3, 0.3e-3]),
            link(0.09, [0.0, 0.0, 0.032], [0.15e-3, 0.15e-3, 0.04e-3]),
        ];
        let jm = [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6];
        let gear = [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686];
        let b = [1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6];
        let tc_pos = [0.395, 0.126, 0.132, 11.2e-3, 9.26e-3, 3.96e-3];
        let tc_neg = [-0.435, -0.071, -0.105, -16.9e-3, -14.5e-3, -10.5e-3];
        let qlim_deg: [(f64, f64); NJ] = [
            (-160.0, 160.0),
            (-45.0, 225.0),
            (-225.0, 45.0),
            (-110.0, 170.0),
            (-100.0, 100.0),
            (-266.0, 266.0),
        ];
        let geometry = Geometry::from_dh(dh, mount);
        let mut links = [Inertia::zero(); NJ];
        for j in 0..NJ {
            links[j] = Inertia::from_table(&table[j], &dh[j].constant());
        }
        let mut dynamics = Dynamics {
            links,
            armature: [0.0; NJ],
            viscous: [0.0; NJ],
            coulomb_pos: [0.0; NJ],
            coulomb_neg: [0.0; NJ],
        };
        let mut q_min = [0.0; NJ];
        let mut q_max = [0.0; NJ];
        for j in 0..NJ {
            let g2 = gear[j] * gear[j];
            dynamics.armature[j] = g2 * jm[j];
            dynamics.viscous[j] = g2 * b[j];
            dynamics.coulomb_pos[j] = gear[j].abs() * tc_pos[j];
            dynamics.coulomb_neg[j] = gear[j].abs() * tc_neg[j];
            q_min[j] = qlim_deg[j].0.to_radians();
            q_max[j] = qlim_deg[j].1.to_radians();
        }
        Model {
            geometry,
            dynamics,
            q_min,
            q_max,
        }
    }

    /// The published model perturbed into a "true" robot: masses scaled per link, a payload
    /// at the camera, optionally link 3's inertia made physical.
    pub fn perturbed(&self, p: &Perturbation) -> Result<Self, ModelError> {
        check_finite("mass_scale", p.mass_scale.iter())?;
        check_finite("payload_kg", [p.payload_kg].iter())?;
        let mut m = *self;
        if p.physical_link3 {
            let mut t = link3_published();
            t.inertia_com[(1, 1)] = LINK3_PHYSICAL_IYY;
            m.dynamics.links[2] = Inertia::from_table(&t, &m.geometry.dh[2].constant());
        }
        for j in 0..NJ {
            m.dynamics.links[j] = m.dynamics.links[j].scaled(p.mass_scale[j]);
        }
        // The camera origin in joint 6's frame: flange ∘ mount.
        let c = m.geometry.flange.compose(&m.geometry.mount).p;
        m.dynamics.links[NJ - 1] =
            m.dynamics.links[NJ - 1].add(&Inertia::point_mass(p.payload_kg, &c));
        Ok(m)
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

    /// Which joints are outside their limits.
    pub fn joint_limits_hit(&self, q: &JointVector) -> [bool; NJ] {
        std::array::from_fn(|j| q[j] < self.q_min[j] || q[j] > self.q_max[j])
    }
}

fn link3_published() -> LinkTable {
    LinkTable {
        mass: 4.8,
        com: Vector3::new(-0.0203, -0.0141, 0.070),
        inertia_com: Matrix3::from_diagonal(&Vector3::new(0.066, 0.086, 0.0125)),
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
        for j in 0..NJ {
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
    fn theta_round_trip() {
        let m = Model::puma560(RigidMotion::identity());
        let t = m.dynamics.theta();
        let d = m.dynamics.with_theta(&t).expect("finite theta");
        assert!((d.theta() - t).norm() < 1e-15);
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
