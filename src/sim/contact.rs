//! Sphere-sphere contact between the EE sphere and the target (SPEC section 3): Hunt-Crossley
//! normal force, never pulling, and an optional regularised Coulomb friction.

use nalgebra::Vector3;

/// Contact law parameters.
#[derive(Clone, Copy, Debug)]
pub struct ContactLaw {
    /// k [N/m^1.5].
    pub stiffness: f64,
    /// alpha [s/m].
    pub damping: f64,
    /// mu.
    pub friction: f64,
    /// v_eps [m/s].
    pub friction_velocity: f64,
}

/// Kinematic state of one sphere.
#[derive(Clone, Copy, Debug)]
pub struct Sphere {
    /// Centre [m].
    pub centre: Vector3<f64>,
    /// Centre velocity [m/s].
    pub velocity: Vector3<f64>,
    /// Angular velocity [rad/s].
    pub angular_velocity: Vector3<f64>,
    /// Radius [m].
    pub radius: f64,
}

/// The contact at one instant.
#[derive(Clone, Copy, Debug, Default)]
pub struct Contact {
    /// The spheres overlap (penetration > 0).
    pub active: bool,
    /// Penetration delta [m] (negative: the gap).
    pub penetration: f64,
    /// Unit normal from the EE toward the target.
    pub normal: Vector3<f64>,
    /// Contact point [m] (middle of the overlap on the line of centres).
    pub point: Vector3<f64>,
    /// Force on the target [N]; the EE gets its opposite at the same point.
    pub force_on_target: Vector3<f64>,
    /// Normal force magnitude F_n [N].
    pub normal_force: f64,
}

/// Evaluate the contact between the EE sphere `ee` and the target sphere `target`.
pub fn sphere_sphere(law: &ContactLaw, ee: &Sphere, target: &Sphere) -> Contact {
    let d = target.centre - ee.centre;
    let distance = d.norm();
    let normal = d / distance;
    let penetration = ee.radius + target.radius - distance;
    if penetration <= 0.0 {
        return Contact {
            penetration,
            normal,
            ..Contact::default()
        };
    }
    let approach_rate = -(target.velocity - ee.velocity).dot(&normal);
    let normal_force =
        (law.stiffness * penetration.powf(1.5) * (1.0 + law.damping * approach_rate)).max(0.0);
    let point = ee.centre + normal * (ee.radius - 0.5 * penetration);
    let mut force_on_target = normal * normal_force;
    if law.friction > 0.0 && normal_force > 0.0 {
        let v_target = target.velocity + target.angular_velocity.cross(&(point - target.centre));
        let v_ee = ee.velocity + ee.angular_velocity.cross(&(point - ee.centre));
        let slip = v_target - v_ee;
        let tangential = slip - normal * slip.dot(&normal);
        force_on_target -= tangential
            * (law.friction * normal_force / tangential.norm().max(law.friction_velocity));
    }
    Contact {
        active: true,
        penetration,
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
        let c = sphere_sphere(&LAW, &sphere(0.0, 0.1, 0.05), &sphere(0.549, 0.0, 0.5));
        let expected = 1e6 * 0.001f64.powf(1.5) * (1.0 + 0.3 * 0.1);
        assert!(c.active);
        assert!((c.normal_force - expected).abs() < 1e-9 * expected);
        assert!((c.force_on_target.x - expected).abs() < 1e-9 * expected);
    }

    #[test]
    fn no_force_when_apart_and_never_pulling() {
        assert!(!sphere_sphere(&LAW, &sphere(0.0, 0.0, 0.05), &sphere(0.56, 0.0, 0.5)).active);
        // Separating at 10 m/s: 1 + alpha * (-10) < 0, the force clamps to zero.
        let c = sphere_sphere(&LAW, &sphere(0.0, -10.0, 0.05), &sphere(0.549, 0.0, 0.5));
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
        let c = sphere_sphere(&law, &sphere(0.0, 0.0, 0.05), &target);
        assert!(c.force_on_target.y < 0.0);
        assert!((c.force_on_target.y.abs() - 0.5 * c.normal_force).abs() < 1e-9 * c.normal_force);
    }
}
