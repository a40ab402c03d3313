//! The Puma 560 from its published table (`shared/data/puma560.md`).

use super::{Dh, Dynamics, Geometry, Inertia, LinkTable, Model, NJ};
use crate::se3::RigidMotion;
use nalgebra::{Matrix3, Vector3};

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
        let qlim_deg: [(f64, f64); 6] = [
            (-160.0, 160.0),
            (-45.0, 225.0),
            (-225.0, 45.0),
            (-110.0, 170.0),
            (-100.0, 100.0),
            (-266.0, 266.0),
        ];
        let geometry = Geometry::from_dh(dh, mount);
        let mut links = [Inertia::zero(); NJ];
        for j in 0..6 {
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
        for j in 0..6 {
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
}

/// Replaces link 3's published inertia by the physically valid one. Link 3's DH frame is
/// joint 4's placement (`placement[j] = dh[j − 1]`).
pub(crate) fn make_link3_physical(m: &mut Model) {
    let mut t = link3_published();
    t.inertia_com[(1, 1)] = LINK3_PHYSICAL_IYY;
    m.dynamics.links[2] = Inertia::from_table(&t, &m.geometry.placement[3]);
}

fn link3_published() -> LinkTable {
    LinkTable {
        mass: 4.8,
        com: Vector3::new(-0.0203, -0.0141, 0.070),
        inertia_com: Matrix3::from_diagonal(&Vector3::new(0.066, 0.086, 0.0125)),
    }
}
