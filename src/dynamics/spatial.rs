//! Spatial (6D) algebra in Featherstone's names, all vectors expressed in the inertial frame I
//! and taken about I's origin, generic over the scalar ([`Real`]).
//!
//! Ordering follows Pinocchio: a motion vector is (linear, angular) = (v_O, omega), where v_O is
//! the velocity of the body point that currently sits at I's origin; a force vector is
//! (force, moment about the origin) = (f, n_O). With everything in one frame about one point,
//! composite inertias are plain sums and no spatial transforms are needed along a serial chain.

use crate::real::Real;
use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector (twist or spatial acceleration) in I about I's origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion<S: Real = f64> {
    /// Linear part [m/s]: velocity of the body point at I's origin.
    pub lin: Vector3<S>,
    /// Angular part [rad/s].
    pub ang: Vector3<S>,
}

/// A spatial force vector (wrench) in I about I's origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force<S: Real = f64> {
    /// Force [N].
    pub lin: Vector3<S>,
    /// Moment about I's origin [N m].
    pub ang: Vector3<S>,
}

/// The zero vector.
#[inline(always)]
pub fn zero3<S: Real>() -> Vector3<S> {
    Vector3::new(S::zero(), S::zero(), S::zero())
}

/// Euclidean norm of a 3-vector.
#[inline(always)]
pub fn norm3<S: Real>(v: &Vector3<S>) -> S {
    v.dot3(v).sqrt()
}

/// The zero 6-vector.
#[inline(always)]
pub fn zero6<S: Real>() -> nalgebra::Vector6<S> {
    let z = S::zero();
    nalgebra::Vector6::new(z, z, z, z, z, z)
}

/// Per lane: `a` where `m` is set, else `b`.
#[inline(always)]
pub fn select3<S: Real>(m: S::Mask, a: &Vector3<S>, b: &Vector3<S>) -> Vector3<S> {
    Vector3::new(
        S::select(m, a.x, b.x),
        S::select(m, a.y, b.y),
        S::select(m, a.z, b.z),
    )
}

/// Per lane: `a` where `m` is set, else `b`.
#[inline(always)]
pub fn select6<S: Real>(
    m: S::Mask,
    a: &nalgebra::Vector6<S>,
    b: &nalgebra::Vector6<S>,
) -> nalgebra::Vector6<S> {
    let mut out = *b;
    for r in 0..6 {
        out[r] = S::select(m, a[r], b[r]);
    }
    out
}

/// A vector of `f64` constants in every lane.
#[inline(always)]
pub fn splat3<S: Real>(v: &Vector3<f64>) -> Vector3<S> {
    v.map(S::splat)
}

/// A matrix of `f64` constants in every lane.
#[inline(always)]
pub fn splat33<S: Real>(m: &Matrix3<f64>) -> Matrix3<S> {
    m.map(S::splat)
}

// Small matrix products written out, always inlined: inside the batch backend's vector entry
// points a generic library call would be compiled apart, for the baseline instruction set.
// Each sum runs in the order nalgebra's products use, so `f64` results are unchanged.

/// Cross and dot products of 3-vectors, always inlined (nalgebra's own are compiled apart in
/// the vector entry points of the batch backend).
pub trait Vec3Ops<S: Real> {
    /// `self x o`.
    fn cross3(&self, o: &Vector3<S>) -> Vector3<S>;
    /// `self . o`.
    fn dot3(&self, o: &Vector3<S>) -> S;
}

impl<S: Real> Vec3Ops<S> for Vector3<S> {
    #[inline(always)]
    fn cross3(&self, o: &Vector3<S>) -> Vector3<S> {
        Vector3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    #[inline(always)]
    fn dot3(&self, o: &Vector3<S>) -> S {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
}

/// `m v`.
#[inline(always)]
pub fn mat_vec<S: Real>(m: &Matrix3<S>, v: &Vector3<S>) -> Vector3<S> {
    Vector3::new(
        m[(0, 0)] * v.x + m[(0, 1)] * v.y + m[(0, 2)] * v.z,
        m[(1, 0)] * v.x + m[(1, 1)] * v.y + m[(1, 2)] * v.z,
        m[(2, 0)] * v.x + m[(2, 1)] * v.y + m[(2, 2)] * v.z,
    )
}

/// `m^T v`.
#[inline(always)]
pub fn mat_t_vec<S: Real>(m: &Matrix3<S>, v: &Vector3<S>) -> Vector3<S> {
    Vector3::new(
        m[(0, 0)] * v.x + m[(1, 0)] * v.y + m[(2, 0)] * v.z,
        m[(0, 1)] * v.x + m[(1, 1)] * v.y + m[(2, 1)] * v.z,
        m[(0, 2)] * v.x + m[(1, 2)] * v.y + m[(2, 2)] * v.z,
    )
}

/// `a b`.
#[inline(always)]
pub fn mat_mat<S: Real>(a: &Matrix3<S>, b: &Matrix3<S>) -> Matrix3<S> {
    let e =
        |i: usize, j: usize| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)];
    Matrix3::new(
        e(0, 0),
        e(0, 1),
        e(0, 2),
        e(1, 0),
        e(1, 1),
        e(1, 2),
        e(2, 0),
        e(2, 1),
        e(2, 2),
    )
}

/// `a b^T`.
#[inline(always)]
pub fn mat_mat_t<S: Real>(a: &Matrix3<S>, b: &Matrix3<S>) -> Matrix3<S> {
    let e =
        |i: usize, j: usize| a[(i, 0)] * b[(j, 0)] + a[(i, 1)] * b[(j, 1)] + a[(i, 2)] * b[(j, 2)];
    Matrix3::new(
        e(0, 0),
        e(0, 1),
        e(0, 2),
        e(1, 0),
        e(1, 1),
        e(1, 2),
        e(2, 0),
        e(2, 1),
        e(2, 2),
    )
}

/// `r i r^T` for a symmetric `i` (diagonal where `diagonal`), computed on one triangle.
#[inline(always)]
pub fn rotate_inertia<S: Real>(r: &Matrix3<S>, i: &Matrix3<S>, diagonal: bool) -> Matrix3<S> {
    let a = if diagonal {
        let (d0, d1, d2) = (i[(0, 0)], i[(1, 1)], i[(2, 2)]);
        Matrix3::new(
            r[(0, 0)] * d0,
            r[(0, 1)] * d1,
            r[(0, 2)] * d2,
            r[(1, 0)] * d0,
            r[(1, 1)] * d1,
            r[(1, 2)] * d2,
            r[(2, 0)] * d0,
            r[(2, 1)] * d1,
            r[(2, 2)] * d2,
        )
    } else {
        mat_mat(r, i)
    };
    let e =
        |p: usize, q: usize| a[(p, 0)] * r[(q, 0)] + a[(p, 1)] * r[(q, 1)] + a[(p, 2)] * r[(q, 2)];
    let (m00, m01, m02, m11, m12, m22) = (e(0, 0), e(0, 1), e(0, 2), e(1, 1), e(1, 2), e(2, 2));
    Matrix3::new(m00, m01, m02, m01, m11, m12, m02, m12, m22)
}

/// `r rot_c(angle)`: `r` turned about its own coordinate axis `c` (0, 1, 2) by the angle whose
/// sine and cosine are given.
#[inline(always)]
pub fn turn_about_axis<S: Real>(r: &Matrix3<S>, c: usize, sin: S, cos: S) -> Matrix3<S> {
    // The two other columns, in cyclic order: rot_c maps them (a, b) -> (a cos + b sin, ...).
    let (a, b) = ((c + 1) % 3, (c + 2) % 3);
    let mut out = *r;
    for row in 0..3 {
        let (ra, rb) = (r[(row, a)], r[(row, b)]);
        out[(row, a)] = ra * cos + rb * sin;
        out[(row, b)] = rb * cos - ra * sin;
    }
    out
}

/// `a b^T` of two vectors.
#[inline(always)]
pub fn outer<S: Real>(a: &Vector3<S>, b: &Vector3<S>) -> Matrix3<S> {
    Matrix3::new(
        a.x * b.x,
        a.x * b.y,
        a.x * b.z,
        a.y * b.x,
        a.y * b.y,
        a.y * b.z,
        a.z * b.x,
        a.z * b.y,
        a.z * b.z,
    )
}

/// `m v` for 6 x 6.
#[inline(always)]
pub fn mat6_vec<S: Real>(
    m: &nalgebra::Matrix6<S>,
    v: &nalgebra::Vector6<S>,
) -> nalgebra::Vector6<S> {
    let mut out = zero6();
    for i in 0..6 {
        let mut s = m[(i, 0)] * v[0];
        for k in 1..6 {
            s += m[(i, k)] * v[k];
        }
        out[i] = s;
    }
    out
}

impl<S: Real> Motion<S> {
    #[inline(always)]
    pub fn zero() -> Self {
        Motion {
            lin: zero3(),
            ang: zero3(),
        }
    }

    #[inline(always)]
    pub fn new(lin: Vector3<S>, ang: Vector3<S>) -> Self {
        Self { lin, ang }
    }

    /// Velocity of the world point `p` moving with this twist.
    #[inline(always)]
    pub fn point_velocity(&self, p: &Vector3<S>) -> Vector3<S> {
        self.lin + self.ang.cross3(p)
    }

    /// Featherstone's motion cross product `self x m` (crm).
    #[inline(always)]
    pub fn cross_motion(&self, m: &Motion<S>) -> Motion<S> {
        Motion {
            lin: self.ang.cross3(&m.lin) + self.lin.cross3(&m.ang),
            ang: self.ang.cross3(&m.ang),
        }
    }

    /// Featherstone's force cross product `self x* f` (crf).
    #[inline(always)]
    pub fn cross_force(&self, f: &Force<S>) -> Force<S> {
        Force {
            lin: self.ang.cross3(&f.lin),
            ang: self.ang.cross3(&f.ang) + self.lin.cross3(&f.lin),
        }
    }

    /// The power pairing `m . f`.
    #[inline(always)]
    pub fn dot(&self, f: &Force<S>) -> S {
        self.lin.dot3(&f.lin) + self.ang.dot3(&f.ang)
    }

    #[inline(always)]
    pub fn scale(&self, s: S) -> Motion<S> {
        Motion {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }

    #[inline(always)]
    pub fn add(&self, m: &Motion<S>) -> Motion<S> {
        Motion {
            lin: self.lin + m.lin,
            ang: self.ang + m.ang,
        }
    }
}

impl Motion<f64> {
    pub const ZERO: Motion<f64> = Motion {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };
}

impl<S: Real> Force<S> {
    #[inline(always)]
    pub fn zero() -> Self {
        Force {
            lin: zero3(),
            ang: zero3(),
        }
    }

    /// The wrench of a pure force `f` acting at world point `p`.
    #[inline(always)]
    pub fn at_point(f: &Vector3<S>, p: &Vector3<S>) -> Force<S> {
        Force {
            lin: *f,
            ang: p.cross3(f),
        }
    }

    #[inline(always)]
    pub fn add(&self, f: &Force<S>) -> Force<S> {
        Force {
            lin: self.lin + f.lin,
            ang: self.ang + f.ang,
        }
    }
}

impl Force<f64> {
    pub const ZERO: Force<f64> = Force {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };
}

/// A rigid-body spatial inertia in I about I's origin, stored as mass, first moment of mass
/// `h = m c` and rotational inertia about the origin. Sums of these are composite inertias.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inertia<S: Real = f64> {
    /// Mass [kg].
    pub mass: S,
    /// First moment of mass m c [kg m], c the centre of mass in I.
    pub first_moment: Vector3<S>,
    /// Rotational inertia about I's origin [kg m^2].
    pub rotational: Matrix3<S>,
}

impl<S: Real> Inertia<S> {
    #[inline(always)]
    pub fn zero() -> Self {
        Inertia {
            mass: S::zero(),
            first_moment: zero3(),
            rotational: {
                let z = S::zero();
                Matrix3::new(z, z, z, z, z, z, z, z, z)
            },
        }
    }

    /// A body of mass `mass` with centre of mass `com` (in I) and inertia `inertia_com` about its
    /// centre of mass (in I's axes).
    #[inline(always)]
    pub fn from_body(mass: S, com: &Vector3<S>, inertia_com: &Matrix3<S>) -> Self {
        let c2 = com.dot3(com);
        let parallel_axis = Matrix3::from_diagonal_element(c2) - outer(com, com);
        Inertia {
            mass,
            first_moment: com * mass,
            rotational: inertia_com + parallel_axis * mass,
        }
    }

    /// `I m`: the momentum of a body moving with twist `m`.
    #[inline(always)]
    pub fn mul_motion(&self, m: &Motion<S>) -> Force<S> {
        Force {
            lin: m.lin * self.mass + m.ang.cross3(&self.first_moment),
            ang: self.first_moment.cross3(&m.lin) + mat_vec(&self.rotational, &m.ang),
        }
    }

    #[inline(always)]
    pub fn add(&self, o: &Inertia<S>) -> Inertia<S> {
        Inertia {
            mass: self.mass + o.mass,
            first_moment: self.first_moment + o.first_moment,
            rotational: self.rotational + o.rotational,
        }
    }

    /// Centre of mass [m] in I.
    #[inline(always)]
    pub fn com(&self) -> Vector3<S> {
        self.first_moment / self.mass
    }
}

impl Inertia<f64> {
    pub const ZERO: Inertia<f64> = Inertia {
        mass: 0.0,
        first_moment: Vector3::new(0.0, 0.0, 0.0),
        rotational: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// The skew-symmetric matrix of `v`, so that `skew(v) * w == v x w`.
pub fn skew<S: Real>(v: &Vector3<S>) -> Matrix3<S> {
    let z = S::zero();
    Matrix3::new(z, -v.z, v.y, v.z, z, -v.x, -v.y, v.x, z)
}

/// The rotation by `angle` about the unit `axis` (Rodrigues' formula, written as nalgebra's
/// `Rotation3::from_axis_angle` writes it).
#[inline(always)]
pub fn axis_angle_rotation<S: Real>(axis: &Vector3<S>, angle: S) -> Matrix3<S> {
    let (sin, cos) = angle.sin_cos();
    let (ux, uy, uz) = (axis.x, axis.y, axis.z);
    let (sqx, sqy, sqz) = (ux * ux, uy * uy, uz * uz);
    let one = S::one();
    let one_m_cos = one - cos;
    Matrix3::new(
        sqx + (one - sqx) * cos,
        ux * uy * one_m_cos - uz * sin,
        ux * uz * one_m_cos + uy * sin,
        ux * uy * one_m_cos + uz * sin,
        sqy + (one - sqy) * cos,
        uy * uz * one_m_cos - ux * sin,
        ux * uz * one_m_cos - uy * sin,
        uy * uz * one_m_cos + ux * sin,
        sqz + (one - sqz) * cos,
    )
}

/// A unit quaternion (w, x, y, z) over [`Real`]: the attitudes of base and target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat<S: Real = f64> {
    pub w: S,
    pub x: S,
    pub y: S,
    pub z: S,
}

impl<S: Real> Quat<S> {
    #[inline(always)]
    pub fn identity() -> Self {
        Quat {
            w: S::one(),
            x: S::zero(),
            y: S::zero(),
            z: S::zero(),
        }
    }

    /// The Hamilton product `self * o`.
    #[inline(always)]
    pub fn mul(&self, o: &Quat<S>) -> Quat<S> {
        Quat {
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        }
    }

    /// The rotation by the rotation vector `v` (angle |v| about v / |v|; identity for v = 0).
    #[inline(always)]
    pub fn from_scaled_axis(v: &Vector3<S>) -> Quat<S> {
        let angle = norm3(v);
        let (s, c) = (angle * S::splat(0.5)).sin_cos();
        let zero = angle.eq_mask(S::zero());
        // s / angle is NaN at angle 0: the identity is selected there.
        let k = s / angle;
        Quat {
            w: S::select(zero, S::one(), c),
            x: S::select(zero, S::zero(), v.x * k),
            y: S::select(zero, S::zero(), v.y * k),
            z: S::select(zero, S::zero(), v.z * k),
        }
    }

    /// This quaternion divided by its norm.
    #[inline(always)]
    pub fn normalized(&self) -> Quat<S> {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        Quat {
            w: self.w / n,
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
        }
    }

    /// The rotation matrix (body axes into I).
    #[inline(always)]
    pub fn to_rotation_matrix(&self) -> Matrix3<S> {
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        let two = S::splat(2.0);
        let one = S::one();
        let (xx, yy, zz) = (x * x, y * y, z * z);
        let (xy, xz, yz) = (x * y, x * z, y * z);
        let (wx, wy, wz) = (w * x, w * y, w * z);
        Matrix3::new(
            one - two * (yy + zz),
            two * (xy - wz),
            two * (xz + wy),
            two * (xy + wz),
            one - two * (xx + zz),
            two * (yz - wx),
            two * (xz - wy),
            two * (yz + wx),
            one - two * (xx + yy),
        )
    }
}

crate::impl_lanewise!(Quat {
    lanes: [w, x, y, z]
});
crate::impl_lanewise!(Motion { lanes: [lin, ang] });

impl Quat<f64> {
    /// As a nalgebra unit quaternion.
    pub fn to_unit_quaternion(&self) -> nalgebra::UnitQuaternion<f64> {
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            self.w, self.x, self.y, self.z,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit, UnitQuaternion};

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

    #[test]
    fn rotations_agree_with_nalgebra() {
        let axis = Vector3::new(0.2, -0.5, 0.8).normalize();
        for &angle in &[0.0, 1e-7, 0.4, -2.9, 7.0] {
            let ours = axis_angle_rotation(&axis, angle);
            let theirs = Rotation3::from_axis_angle(&Unit::new_unchecked(axis), angle);
            assert!((ours - theirs.matrix()).norm() < 1e-15, "{angle}");
            let v = axis * angle;
            let q = Quat::from_scaled_axis(&v);
            let nq = UnitQuaternion::from_scaled_axis(v);
            assert!((q.to_rotation_matrix() - nq.to_rotation_matrix().matrix()).norm() < 1e-14);
            let p = Quat::from_scaled_axis(&Vector3::new(0.3, 0.1, -0.2));
            let np = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 0.1, -0.2));
            let pq = p.mul(&q).to_rotation_matrix();
            let miss = (pq - (np * nq).to_rotation_matrix().matrix()).norm();
            assert!(miss < 1e-14, "{angle}: {miss:e}");
        }
    }
}
