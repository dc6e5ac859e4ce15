//! The virtual trajectory of the EE: a rest-to-rest quintic along the approach line, constant
//! orientation, and the dominant-direction frame A.

use crate::dynamics::spatial::Vec3Ops;
use crate::real::Real;
use nalgebra::{Matrix3, Vector3};

#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<S: Real = f64> {
    /// EE point at t = 0 [m].
    pub start: Vector3<S>,
    /// Approach direction k_a (unit).
    pub direction: Vector3<S>,
    /// Travel g + p [m].
    pub distance: S,
    /// Approach duration T [s].
    pub duration: S,
    /// Desired EE orientation R0 (the initial one).
    pub orientation: Matrix3<S>,
    /// Dominant-direction frame A: columns x_A, y_A, z_A = k_a, in I.
    pub frame: Matrix3<S>,
}

crate::impl_lanewise!(Trajectory {
    lanes: [start, direction, distance, duration, orientation, frame],
});

/// Position, velocity and acceleration of the virtual EE point.
#[derive(Clone, Copy, Debug)]
pub struct TrajectoryPoint<S: Real = f64> {
    pub position: Vector3<S>,
    pub velocity: Vector3<S>,
    pub acceleration: Vector3<S>,
}

impl Trajectory<f64> {
    pub fn new(
        start: Vector3<f64>,
        orientation: Matrix3<f64>,
        direction: Vector3<f64>,
        distance: f64,
        duration: f64,
    ) -> Self {
        Trajectory {
            start,
            direction,
            distance,
            duration,
            orientation,
            frame: dominant_frame(&direction),
        }
    }
}

impl<S: Real> Trajectory<S> {
    /// s(u) = 10u^3 - 15u^4 + 6u^5 and its derivatives in t (at rest at s = 1 from t = T on).
    #[inline(always)]
    pub fn at(&self, t: S) -> TrajectoryPoint<S> {
        let c = S::splat;
        let u = (t / self.duration).clamp_to(c(0.0), c(1.0));
        let after = t.ge(self.duration);
        let u2 = u * u;
        let s = S::select(
            after,
            c(1.0),
            u2 * u * (c(10.0) - c(15.0) * u + c(6.0) * u2),
        );
        let ds = S::select(
            after,
            c(0.0),
            c(30.0) * u2 * (c(1.0) - c(2.0) * u + u2) / self.duration,
        );
        let dds = S::select(
            after,
            c(0.0),
            c(60.0) * u * (c(1.0) - c(3.0) * u + c(2.0) * u2) / (self.duration * self.duration),
        );
        TrajectoryPoint {
            position: self.start + self.direction * (s * self.distance),
            velocity: self.direction * (ds * self.distance),
            acceleration: self.direction * (dds * self.distance),
        }
    }
}

/// Frame A: z_A = k_a; x_A = the normalised part of I's x axis normal to k_a (I's y axis where
/// that degenerates); y_A = z_A x x_A. Returned as the matrix with columns x_A, y_A, z_A.
pub fn dominant_frame(k: &Vector3<f64>) -> Matrix3<f64> {
    let z = k.normalize();
    let mut x = Vector3::x() - z * z.x;
    if x.norm() < 1e-6 {
        x = Vector3::y() - z * z.y;
    }
    let x = x.normalize();
    let y = z.cross3(&x);
    Matrix3::from_columns(&[x, y, z])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_is_rest_to_rest_and_derivatives_are_consistent() {
        let t = Trajectory::new(
            Vector3::zeros(),
            Matrix3::identity(),
            Vector3::z(),
            0.007,
            15.0,
        );
        assert!(t.at(0.0).position.norm() < 1e-15 && t.at(0.0).velocity.norm() < 1e-15);
        assert!(
            (t.at(15.0).position.z - 0.007).abs() < 1e-15 && t.at(15.0).velocity.norm() < 1e-15
        );
        assert!((t.at(7.5).velocity.z - 1.875 * 0.007 / 15.0).abs() < 1e-15);
        let h = 1e-5;
        for &time in &[1.0, 4.0, 9.0, 13.0] {
            let fd = (t.at(time + h).position.z - t.at(time - h).position.z) / (2.0 * h);
            assert!((fd - t.at(time).velocity.z).abs() < 1e-10);
            let fdd = (t.at(time + h).velocity.z - t.at(time - h).velocity.z) / (2.0 * h);
            assert!((fdd - t.at(time).acceleration.z).abs() < 1e-10);
        }
    }

    #[test]
    fn dominant_frame_is_right_handed_and_falls_back_to_y() {
        let f = dominant_frame(&Vector3::new(0.3, -0.4, 0.5).normalize());
        assert!((f.transpose() * f - Matrix3::identity()).norm() < 1e-14);
        assert!((f.determinant() - 1.0).abs() < 1e-14);
        let g = dominant_frame(&Vector3::x());
        assert!((g.column(0) - Vector3::y()).norm() < 1e-14);
    }
}
