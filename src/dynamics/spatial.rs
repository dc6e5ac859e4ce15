//! Spatial (6D) algebra in Featherstone's names, all vectors expressed in the inertial frame I
//! and taken about I's origin.
//!
//! Ordering follows Pinocchio: a motion vector is (linear, angular) = (v_O, omega), where v_O is
//! the velocity of the body point that currently sits at I's origin; a force vector is
//! (force, moment about the origin) = (f, n_O). With everything in one frame about one point,
//! composite inertias are plain sums and no spatial transforms are needed along a serial chain.

use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector (twist or spatial acceleration) in I about I's origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Linear part [m/s]: velocity of the body point at I's origin.
    pub lin: Vector3<f64>,
    /// Angular part [rad/s].
    pub ang: Vector3<f64>,
}

/// A spatial force vector (wrench) in I about I's origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    /// Force [N].
    pub lin: Vector3<f64>,
    /// Moment about I's origin [N m].
    pub ang: Vector3<f64>,
}

impl Motion {
    pub const ZERO: Motion = Motion {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// Velocity of the world point `p` moving with this twist.
    #[inline]
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.lin + self.ang.cross(p)
    }

    /// Featherstone's motion cross product `self x m` (crm).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
            ang: self.ang.cross(&m.ang),
        }
    }

    /// Featherstone's force cross product `self x* f` (crf).
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            lin: self.ang.cross(&f.lin),
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
        }
    }

    /// The power pairing `m . f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }

    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }

    #[inline]
    pub fn add(&self, m: &Motion) -> Motion {
        Motion {
            lin: self.lin + m.lin,
            ang: self.ang + m.ang,
        }
    }
}

impl Force {
    pub const ZERO: Force = Force {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    /// The wrench of a pure force `f` acting at world point `p`.
    #[inline]
    pub fn at_point(f: &Vector3<f64>, p: &Vector3<f64>) -> Force {
        Force {
            lin: *f,
            ang: p.cross(f),
        }
    }

    #[inline]
    pub fn add(&self, f: &Force) -> Force {
        Force {
            lin: self.lin + f.lin,
            ang: self.ang + f.ang,
        }
    }
}

/// A rigid-body spatial inertia in I about I's origin, stored as mass, first moment of mass
/// `h = m c` and rotational inertia about the origin. Sums of these are composite inertias.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inertia {
    /// Mass [kg].
    pub mass: f64,
    /// First moment of mass m c [kg m], c the centre of mass in I.
    pub first_moment: Vector3<f64>,
    /// Rotational inertia about I's origin [kg m^2].
    pub rotational: Matrix3<f64>,
}

impl Inertia {
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        first_moment: Vector3::new(0.0, 0.0, 0.0),
        rotational: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body of mass `mass` with centre of mass `com` (in I) and inertia `inertia_com` about its
    /// centre of mass (in I's axes).
    pub fn from_body(mass: f64, com: &Vector3<f64>, inertia_com: &Matrix3<f64>) -> Self {
        let c2 = com.dot(com);
        let parallel_axis = Matrix3::from_diagonal_element(c2) - com * com.transpose();
        Inertia {
            mass,
            first_moment: com * mass,
            rotational: inertia_com + parallel_axis * mass,
        }
    }

    /// `I m`: the momentum of a body moving with twist `m`.
    #[inline]
    pub fn mul_motion(&self, m: &Motion) -> Force {
        Force {
            lin: m.lin * self.mass + m.ang.cross(&self.first_moment),
            ang: self.first_moment.cross(&m.lin) + self.rotational * m.ang,
        }
    }

    #[inline]
    pub fn add(&self, o: &Inertia) -> Inertia {
        Inertia {
            mass: self.mass + o.mass,
            first_moment: self.first_moment + o.first_moment,
            rotational: self.rotational + o.rotational,
        }
    }

    /// Centre of mass [m] in I.
    pub fn com(&self) -> Vector3<f64> {
        self.first_moment / self.mass
    }
}

/// The skew-symmetric matrix of `v`, so that `skew(v) * w == v x w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inertia_momentum_matches_point_mass_sum() {
        // A point mass at c moving with twist m has momentum (m v_c, c x m v_c).
        let c = Vector3::new(0.3, -0.2, 1.1);
        let inertia = Inertia::from_body(2.0, &c, &Matrix3::zeros());
        let twist = Motion::new(Vector3::new(0.1, 0.4, -0.3), Vector3::new(0.5, -0.7, 0.2));
        let v_c = twist.point_velocity(&c);
        let h = inertia.mul_motion(&twist);
        assert!((h.lin - v_c * 2.0).norm() < 1e-14);
        assert!((h.ang - c.cross(&(v_c * 2.0))).norm() < 1e-14);
    }

    #[test]
    fn cross_products_are_dual() {
        // (v x m) . f == -m . (v x* f)
        let v = Motion::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(-0.4, 0.5, 0.6));
        let m = Motion::new(Vector3::new(0.7, -0.8, 0.9), Vector3::new(1.0, 1.1, -1.2));
        let f = Force {
            lin: Vector3::new(0.3, 0.1, -0.2),
            ang: Vector3::new(-0.5, 0.4, 0.9),
        };
        let lhs = v.cross_motion(&m).dot(&f);
        let rhs = -m.dot(&v.cross_force(&f));
        assert!((lhs - rhs).abs() < 1e-14);
    }
}
