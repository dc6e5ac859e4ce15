//! The robot model of one instance: the URDF's model with the scenario's changes to its mass
//! properties and mount (`[robot.base]`, `[robot.mount]`, `[robot.arm]`, `[robot.links.K]`)
//! applied, built once before the run and checked to stay physical. Mass properties are what
//! is least known before flight, and the base-to-arm mass ratio sets the base's recoil, so
//! they are sweep and Monte Carlo parameters like any other.

use super::scenario::{RobotSection, Scenario};
use super::SetupError;
use crate::model::{inertia_physical, RobotModel};
use nalgebra::{Matrix3, Rotation3, Vector3};

fn error(key: &str, message: String) -> SetupError {
    SetupError {
        key: key.to_string(),
        message,
    }
}

/// Whether the scenario changes the robot's mass properties or mount at all.
pub fn changes_robot(robot: &RobotSection) -> bool {
    let b = &robot.base;
    b.mass.is_some()
        || b.inertia.x.is_some()
        || b.inertia.y.is_some()
        || b.inertia.z.is_some()
        || b.inertia_tilt_deg != [0.0; 3]
        || robot.mount.offset != [0.0; 3]
        || robot.arm.mass_scale != 1.0
        || !robot.links.is_empty()
}

/// The model of an instance of `scenario` on `base`: the base's mass, principal moments and
/// their tilt; the mount offset; each link's mass, inertia factor and centre-of-mass offset;
/// then the whole arm's mass factor. An inertia that is not physical (not positive definite, or
/// principal moments breaking the triangle inequality) or a mass that is not positive is an
/// error naming the key, so that the instance is `invalid`, never silently fixed.
pub fn instance_model(base: &RobotModel, scenario: &Scenario) -> Result<RobotModel, SetupError> {
    let robot = &scenario.robot;
    let mut m = base.clone();
    if !changes_robot(robot) {
        return Ok(m);
    }
    let b = &robot.base;
    if let Some(mass) = b.mass {
        m.base.mass = mass;
    }
    let given = [b.inertia.x, b.inertia.y, b.inertia.z];
    if given.iter().any(Option::is_some) {
        let urdf = &base.base.inertia_com;
        let diagonal = (0..3).all(|r| (0..3).all(|c| r == c || urdf[(r, c)] == 0.0));
        if !diagonal && given.iter().any(Option::is_none) {
            return Err(error(
                "robot.base.inertia",
                "the URDF's base inertia is not diagonal in the base axes, so all three \
                 principal moments x, y, z must be given"
                    .into(),
            ));
        }
        let moments = Vector3::from_fn(|k, _| given[k].unwrap_or(urdf[(k, k)]));
        m.base.inertia_com = Matrix3::from_diagonal(&moments);
    }
    if b.inertia_tilt_deg != [0.0; 3] {
        let tilt = Vector3::from(b.inertia_tilt_deg).map(f64::to_radians);
        let r = Rotation3::from_scaled_axis(tilt).into_inner();
        m.base.inertia_com = r * m.base.inertia_com * r.transpose();
    }
    if robot.mount.offset != [0.0; 3] {
        m.joints[0].placement_translation += Vector3::from(robot.mount.offset);
    }
    for (key, link) in &robot.links {
        let index = key
            .parse::<usize>()
            .ok()
            .filter(|k| (1..=m.n_revolute).contains(k))
            .ok_or_else(|| {
                error(
                    &format!("robot.links.{key}"),
                    format!(
                        "the model has revolute links 1 to {}, so there is no link `{key}`",
                        m.n_revolute
                    ),
                )
            })?;
        let body = &mut m.bodies[index - 1];
        if let Some(mass) = link.mass {
            body.mass = mass;
        }
        body.inertia_com *= link.inertia_scale;
        body.com += Vector3::from(link.com_offset);
    }
    if robot.arm.mass_scale != 1.0 {
        for body in &mut m.bodies[..m.n_revolute] {
            body.mass *= robot.arm.mass_scale;
            body.inertia_com *= robot.arm.mass_scale;
        }
    }
    check_physical(&m)?;
    Ok(m)
}

/// Every body's mass positive and inertia physical.
fn check_physical(m: &RobotModel) -> Result<(), SetupError> {
    let bodies =
        std::iter::once(("robot.base", &m.base)).chain(m.bodies.iter().map(|b| ("robot.links", b)));
    for (k, (key, body)) in bodies.enumerate() {
        let which = if k == 0 {
            "the base".to_string()
        } else {
            format!("link {k} ('{}')", body.name)
        };
        if !(body.mass.is_finite() && body.mass > 0.0) {
            return Err(error(
                key,
                format!("the mass of {which} must be positive, got {}", body.mass),
            ));
        }
        if let Err([a, b, c]) = inertia_physical(&body.inertia_com) {
            return Err(error(
                key,
                format!(
                    "the inertia of {which} is not physical: principal moments {a:.6e}, {b:.6e}, {c:.6e} \
                     (each must be positive and at most the sum of the other two)"
                ),
            ));
        }
    }
    Ok(())
}

/// Fill the mass properties the scenario leaves to the URDF with the URDF's values (the base's
/// mass and, where its inertia is diagonal, its principal moments; each revolute link's mass),
/// so that a sweep's nominal values, relative dispersions and resolved scenario show them.
/// The model built from the filled scenario is the same to the bit.
pub fn fill_from_model(robot: &mut RobotSection, model: &RobotModel) {
    let b = &mut robot.base;
    b.mass.get_or_insert(model.base.mass);
    let i = &model.base.inertia_com;
    let diagonal = (0..3).all(|r| (0..3).all(|c| r == c || i[(r, c)] == 0.0));
    if diagonal {
        b.inertia.x.get_or_insert(i[(0, 0)]);
        b.inertia.y.get_or_insert(i[(1, 1)]);
        b.inertia.z.get_or_insert(i[(2, 2)]);
    }
    for k in 1..=model.n_revolute {
        let link = robot.links.entry(k.to_string()).or_default();
        link.mass.get_or_insert(model.bodies[k - 1].mass);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> RobotModel {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        crate::model::urdf::load(&root.join("sweeps/paper_arm.urdf")).unwrap()
    }

    #[test]
    fn filling_from_the_model_changes_nothing() {
        let base = model();
        let mut s = Scenario::default();
        fill_from_model(&mut s.robot, &base);
        assert_eq!(s.robot.base.mass, Some(100.0));
        assert_eq!(s.robot.links["3"].mass, Some(base.bodies[2].mass));
        let m = instance_model(&base, &s).unwrap();
        assert_eq!(m.base.mass.to_bits(), base.base.mass.to_bits());
        assert_eq!(m.base.inertia_com, base.base.inertia_com);
        for (a, b) in m.bodies.iter().zip(&base.bodies) {
            assert_eq!(
                (a.mass, a.com, a.inertia_com),
                (b.mass, b.com, b.inertia_com)
            );
        }
    }

    #[test]
    fn changes_are_applied_and_unphysical_ones_refused() {
        let base = model();
        let mut s = Scenario::default();
        s.robot.base.mass = Some(20.0);
        s.robot.mount.offset = [0.01, 0.0, 0.0];
        s.robot.links.insert(
            "2".into(),
            crate::sim::scenario::LinkSection {
                mass: Some(5.0),
                inertia_scale: 2.0,
                com_offset: [0.0, 0.0, 0.01],
            },
        );
        s.robot.arm.mass_scale = 1.5;
        let m = instance_model(&base, &s).unwrap();
        assert_eq!(m.base.mass, 20.0);
        assert_eq!(
            m.joints[0].placement_translation,
            base.joints[0].placement_translation + Vector3::new(0.01, 0.0, 0.0)
        );
        assert_eq!(m.bodies[1].mass, 7.5);
        assert_eq!(m.bodies[1].inertia_com, base.bodies[1].inertia_com * 3.0);
        assert_eq!(
            m.bodies[1].com,
            base.bodies[1].com + Vector3::new(0.0, 0.0, 0.01)
        );
        assert_eq!(m.bodies[0].mass, base.bodies[0].mass * 1.5);
        // A tilt keeps the principal moments.
        s.robot.base.inertia_tilt_deg = [3.0, -2.0, 1.0];
        let m = instance_model(&base, &s).unwrap();
        let e = m.base.inertia_com.symmetric_eigenvalues();
        let mut e: Vec<f64> = e.iter().copied().collect();
        e.sort_by(f64::total_cmp);
        assert!((e[0] - 2.8).abs() < 1e-12 && (e[2] - 7.4).abs() < 1e-12);
        // Principal moments breaking the triangle inequality: refused, naming the base.
        s.robot.base.inertia.z = Some(9.0);
        let err = instance_model(&base, &s).unwrap_err();
        assert_eq!(err.key, "robot.base");
        assert!(
            err.message.contains("triangle") || err.message.contains("sum"),
            "{}",
            err.message
        );
        // A link number past the arm.
        let mut s = Scenario::default();
        s.robot.links.insert("8".into(), Default::default());
        assert_eq!(instance_model(&base, &s).unwrap_err().key, "robot.links.8");
    }
}
