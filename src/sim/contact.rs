//! Sphere-sphere contact between the EE sphere and the target: Hunt-Crossley normal force,
//! never pulling, and an optional regularised Coulomb friction.

use crate::dynamics::spatial::{norm3, select3, zero3, Vec3Ops};
use crate::real::{Mask, Real};
use nalgebra::Vector3;

/// Contact law parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLaw<S: Real = f64> {
    /// k [N/m^1.5].
    pub stiffness: S,
    /// alpha [s/m].
    pub damping: S,
    /// mu.
    pub friction: S,
    /// v_eps [m/s].
    pub friction_velocity: S,
}

crate::impl_lanewise!(ContactLaw {
    lanes: [stiffness, damping, friction, friction_velocity],
});

/// Kinematic state of one sphere.
#[derive(Clone, Copy, Debug)]
pub struct Sphere<S: Real = f64> {
    /// Centre [m].
    pub centre: Vector3<S>,
    /// Centre velocity [m/s].
    pub velocity: Vector3<S>,
    /// Angular velocity [rad/s].
    pub angular_velocity: Vector3<S>,
    /// Radius [m].
    pub radius: S,
}

/// The contact at one instant.
#[derive(Clone, Copy, Debug)]
pub struct Contact<S: Real = f64> {
    /// The spheres overlap (penetration > 0).
    pub active: S::Mask,
    /// Penetration delta [m] (negative: the gap).
    pub penetration: S,
    /// Unit normal from the EE toward the target.
    pub normal: Vector3<S>,
    /// Contact point [m] (middle of the overlap on the line of centres).
    pub point: Vector3<S>,
    /// Force on the target [N]; the EE gets its opposite at the same point.
    pub force_on_target: Vector3<S>,
    /// Normal force magnitude F_n [N].
    pub normal_force: S,
}

impl<S: Real> Contact<S> {
    /// No contact: `penetration` is minus infinity, no force.
    pub fn none() -> Self {
        Contact {
            active: S::Mask::splat(false),
            penetration: S::splat(f64::NEG_INFINITY),
            normal: zero3(),
            point: zero3(),
            force_on_target: zero3(),
            normal_force: S::zero(),
        }
    }
}

/// Evaluate the contact between the EE sphere `ee` and the target sphere `target`, in the lanes
/// of `enabled` (elsewhere: no contact).
#[inline(always)]
pub fn sphere_sphere<S: Real>(
    law: &ContactLaw<S>,
    ee: &Sphere<S>,
    target: &Sphere<S>,
    enabled: S::Mask,
) -> Contact<S> {
    let zero = S::zero();
    let d = target.centre - ee.centre;
    let distance = norm3(&d);
    let normal = d / distance;
    let penetration = ee.radius + target.radius - distance;
    let active = penetration.gt(zero).and(enabled);
    let approach_rate = -(target.velocity - ee.velocity).dot3(&normal);
    // delta^1.5 as delta sqrt(delta); the max also clears the lanes out of contact, where
    // sqrt of a negative delta is NaN.
    let depth = S::select(active, penetration, zero);
    let normal_force = S::select(
        active,
        (law.stiffness * (depth * depth.sqrt()) * (S::one() + law.damping * approach_rate))
            .max(zero),
        zero,
    );
    let point = ee.centre + normal * (ee.radius - S::splat(0.5) * penetration);
    let normal_part = normal * normal_force;
    // Friction where mu > 0 and the normal force is positive.
    let v_target = target.velocity + target.angular_velocity.cross3(&(point - target.centre));
    let v_ee = ee.velocity + ee.angular_velocity.cross3(&(point - ee.centre));
    let slip = v_target - v_ee;
    let tangential = slip - normal * slip.dot3(&normal);
    let gain = law.friction * normal_force / norm3(&tangential).max(law.friction_velocity);
    let rubbing = law.friction.gt(zero).and(normal_force.gt(zero));
    let with_friction = normal_part - tangential * gain;
    let force_on_target = select3(rubbing, &with_friction, &normal_part);
    Contact {
        active,
        penetration: S::select(enabled, penetration, S::splat(f64::NEG_INFINITY)),
        normal,
        point,
        force_on_target,
        normal_force,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(x: f64, vx: f64, r: f64) -> Sphere {
        Sphere {
            centre: Vector3::new(x, 0.0, 0.0),
            velocity: Vector3::new(vx, 0.0, 0.0),
            angular_velocity: Vector3::zeros(),
            radius: r,
        }
    }

    const LAW: ContactLaw = ContactLaw {
        stiffness: 1e6,
        damping: 0.3,
        friction: 0.0,
        friction_velocity: 1e-4,
    };

    #[test]
    fn hunt_crossley_force_pushes_the_target_away() {
        // 1 mm overlap, EE approaching at 0.1 m/s: F = k d^1.5 (1 + alpha 0.1).
        let c = sphere_sphere(
            &LAW,
            &sphere(0.0, 0.1, 0.05),
            &sphere(0.549, 0.0, 0.5),
            true,
        );
        let expected = 1e6 * 0.001f64.powf(1.5) * (1.0 + 0.3 * 0.1);
        assert!(c.active);
        assert!(
            !sphere_sphere(
                &LAW,
                &sphere(0.0, 0.1, 0.05),
                &sphere(0.549, 0.0, 0.5),
                false
            )
            .active
        );
        assert!((c.normal_force - expected).abs() < 1e-9 * expected);
        assert!((c.force_on_target.x - expected).abs() < 1e-9 * expected);
    }

    #[test]
    fn no_force_when_apart_and_never_pulling() {
        assert!(
            !sphere_sphere(&LAW, &sphere(0.0, 0.0, 0.05), &sphere(0.56, 0.0, 0.5), true).active
        );
        // Separating at 10 m/s: 1 + alpha * (-10) < 0, the force clamps to zero.
        let c = sphere_sphere(
            &LAW,
            &sphere(0.0, -10.0, 0.05),
            &sphere(0.549, 0.0, 0.5),
            true,
        );
        assert_eq!(c.normal_force, 0.0);
    }

    #[test]
    fn friction_opposes_the_slip_of_the_target() {
        let law = ContactLaw {
            friction: 0.5,
            ..LAW
        };
        let mut target = sphere(0.549, 0.0, 0.5);
        target.velocity.y = 0.01;
        let c = sphere_sphere(&law, &sphere(0.0, 0.0, 0.05), &target, true);
        assert!(c.force_on_target.y < 0.0);
        assert!((c.force_on_target.y.abs() - 0.5 * c.normal_force).abs() < 1e-9 * c.normal_force);
    }
}
