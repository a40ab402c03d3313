//! Spatial algebra for `[linear; angular]` motion and force vectors (Featherstone).

use super::LinkTable;
use crate::se3::{RigidMotion, hat};
use nalgebra::{Matrix3, Vector3, Vector6};

/// A rigid body's spatial inertia about a frame's origin, in that frame: mass `m`, first
/// moment `h = m c` and rotational inertia `ī` about the origin (not the centre of mass).
/// Linear in the 10 inertial parameters, which is what makes the regressor possible.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    pub m: f64,
    pub h: Vector3<f64>,
    pub ibar: Matrix3<f64>,
}

impl Inertia {
    pub fn zero() -> Self {
        Self {
            m: 0.0,
            h: Vector3::zeros(),
            ibar: Matrix3::zeros(),
        }
    }

    /// From a table's mass, centre of mass and inertia about it, all in the link's DH frame,
    /// re-expressed in the joint frame where the DH frame sits at `dh_in_joint`.
    pub fn from_table(t: &LinkTable, dh_in_joint: &RigidMotion) -> Self {
        let c = hat(&t.com);
        let in_dh = Inertia {
            m: t.mass,
            h: t.com * t.mass,
            ibar: t.inertia_com - c * c * t.mass,
        };
        in_dh.to_parent(dh_in_joint)
    }

    /// A point mass at `p`.
    pub fn point_mass(m: f64, p: &Vector3<f64>) -> Self {
        let c = hat(p);
        Inertia {
            m,
            h: p * m,
            ibar: -(c * c) * m,
        }
    }

    /// `[m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]` (Pinocchio's dynamic parameters).
    pub fn to_params(&self) -> [f64; 10] {
        let i = &self.ibar;
        [
            self.m,
            self.h.x,
            self.h.y,
            self.h.z,
            i[(0, 0)],
            i[(0, 1)],
            i[(1, 1)],
            i[(0, 2)],
            i[(1, 2)],
            i[(2, 2)],
        ]
    }

    /// The inverse of [`Inertia::to_params`].
    pub fn from_params(p: &[f64; 10]) -> Self {
        Inertia {
            m: p[0],
            h: Vector3::new(p[1], p[2], p[3]),
            ibar: Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]),
        }
    }

    /// Scales mass, first moment and inertia alike.
    pub fn scaled(&self, s: f64) -> Self {
        Inertia {
            m: self.m * s,
            h: self.h * s,
            ibar: self.ibar * s,
        }
    }

    pub fn add(&self, o: &Inertia) -> Self {
        Inertia {
            m: self.m + o.m,
            h: self.h + o.h,
            ibar: self.ibar + o.ibar,
        }
    }

    /// `I v`: the momentum of the body moving with twist `v`.
    #[inline]
    pub fn apply(&self, v: &Vector6<f64>) -> Vector6<f64> {
        let lin = v.fixed_rows::<3>(0);
        let ang = v.fixed_rows::<3>(3);
        let f = lin * self.m - self.h.cross(&ang);
        let n = self.ibar * ang + self.h.cross(&lin);
        Vector6::new(f.x, f.y, f.z, n.x, n.y, n.z)
    }

    /// The same body, described in the parent frame where this frame sits at `g`.
    pub fn to_parent(&self, g: &RigidMotion) -> Self {
        let rh = g.r * self.h;
        let p = hat(&g.p);
        let rhh = hat(&rh);
        Inertia {
            m: self.m,
            h: rh + g.p * self.m,
            ibar: g.r * self.ibar * g.r.transpose() - p * p * self.m - p * rhh - rhh * p,
        }
    }
}

/// `v ×* f`: the force cross product, `(ω × f, ω × n + v × f)`.
#[inline]
pub fn force_cross(v: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let lv = v.fixed_rows::<3>(0);
    let w = v.fixed_rows::<3>(3);
    let lf = f.fixed_rows::<3>(0);
    let n = f.fixed_rows::<3>(3);
    let a = w.cross(&lf);
    let b = w.cross(&n) + lv.cross(&lf);
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// A force `[f; n]` in a child frame at `g` (child in parent), expressed at and in the parent.
#[inline]
pub fn force_to_parent(g: &RigidMotion, f: &Vector6<f64>) -> Vector6<f64> {
    let fp = g.r * f.fixed_rows::<3>(0);
    let np = g.r * f.fixed_rows::<3>(3) + g.p.cross(&fp);
    Vector6::new(fp.x, fp.y, fp.z, np.x, np.y, np.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::rot_z;

    #[test]
    fn point_mass_momentum() {
        // A point mass at p moving with the frame's twist has momentum m (v + ω × p).
        let p = Vector3::new(0.3, -0.2, 0.5);
        let i = Inertia::point_mass(2.0, &p);
        let v = Vector6::new(0.1, 0.2, 0.3, -0.4, 0.5, 0.6);
        let lin = Vector3::new(0.1, 0.2, 0.3);
        let w = Vector3::new(-0.4, 0.5, 0.6);
        let expect = (lin + w.cross(&p)) * 2.0;
        assert!((i.apply(&v).fixed_rows::<3>(0) - expect).norm() < 1e-14);
        let ang = p.cross(&expect);
        assert!((i.apply(&v).fixed_rows::<3>(3) - ang).norm() < 1e-14);
    }

    #[test]
    fn to_parent_of_a_point_mass_moves_the_point() {
        let g = RigidMotion::new(Vector3::new(1.0, 2.0, -0.5), rot_z(0.4));
        let p = Vector3::new(0.3, -0.2, 0.5);
        let a = Inertia::point_mass(1.5, &p).to_parent(&g);
        let b = Inertia::point_mass(1.5, &g.act(&p));
        assert!((a.h - b.h).norm() < 1e-14);
        assert!((a.ibar - b.ibar).norm() < 1e-13);
    }
}
