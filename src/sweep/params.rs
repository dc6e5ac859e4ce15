//! The registry of sweepable scenario parameters, addressed by dotted paths
//! (`slider.damping`, `target.velocity.x`). The config validator, the sampler, the column names
//! and the heatmap axes all use this one list.

use crate::sim::scenario::Scenario;

/// One sweepable scalar of a scenario.
pub struct Parameter {
    /// Dotted path, also the column name in `runs.parquet`.
    pub path: &'static str,
    /// Unit, written into the Parquet metadata and the plot labels.
    pub unit: &'static str,
    pub description: &'static str,
    pub get: fn(&Scenario) -> f64,
    pub set: fn(&mut Scenario, f64),
}

macro_rules! scalar {
    ($path:literal, $unit:literal, $desc:literal, $($field:ident).+) => {
        Parameter {
            path: $path,
            unit: $unit,
            description: $desc,
            get: |s| s.$($field).+,
            set: |s, v| s.$($field).+ = v,
        }
    };
}

macro_rules! component {
    ($path:literal, $unit:literal, $desc:literal, $($field:ident).+ [$i:literal]) => {
        Parameter {
            path: $path,
            unit: $unit,
            description: $desc,
            get: |s| s.$($field).+[$i],
            set: |s, v| s.$($field).+[$i] = v,
        }
    };
}

macro_rules! joint_angle {
    ($path:literal, $i:literal) => {
        Parameter {
            path: $path,
            unit: "deg",
            description: "initial angle of one revolute joint (1-based)",
            get: |s| {
                s.robot
                    .joint_angles_deg
                    .get($i)
                    .copied()
                    .unwrap_or(f64::NAN)
            },
            // Past the end of the list the list grows (with zeros): a model with fewer joints
            // then refuses the instance as invalid, naming robot.joint_angles_deg.
            set: |s, v| {
                if s.robot.joint_angles_deg.len() <= $i {
                    s.robot.joint_angles_deg.resize($i + 1, 0.0);
                }
                s.robot.joint_angles_deg[$i] = v;
            },
        }
    };
}

/// Every sweepable parameter. The controller kind is swept separately (`sweep.controllers`).
pub static PARAMETERS: &[Parameter] = &[
    scalar!(
        "slider.stiffness",
        "N/m",
        "slider impedance stiffness E",
        slider.stiffness
    ),
    scalar!(
        "slider.damping",
        "N s/m",
        "slider impedance damping D",
        slider.damping
    ),
    Parameter {
        path: "slider.mass",
        unit: "kg",
        description: "slider impedance mass Md (the moving mass, unless slider.force_sensor)",
        get: |s| s.slider.mass.unwrap_or(f64::NAN),
        set: |s, v| s.slider.mass = Some(v),
    },
    scalar!(
        "model_based.mass_scale",
        "",
        "factor on the model-based Md",
        model_based.mass_scale
    ),
    scalar!(
        "model_based.damping_scale",
        "",
        "factor on the model-based D",
        model_based.damping_scale
    ),
    scalar!(
        "model_based.stiffness_scale",
        "",
        "factor on the model-based E",
        model_based.stiffness_scale
    ),
    scalar!(
        "model_based.nullspace_damping",
        "N m s/rad",
        "self-motion damping K_n",
        model_based.nullspace_damping
    ),
    scalar!(
        "tracking.joint_gain",
        "N m s/rad",
        "G_thetad of the prismatic controller",
        tracking.joint_gain
    ),
    scalar!(
        "tracking.pose_gain",
        "1/s",
        "G_ee of the prismatic controller",
        tracking.pose_gain
    ),
    scalar!(
        "approach.speed",
        "m/s",
        "mean approach speed v_a",
        approach.speed
    ),
    scalar!(
        "approach.gap",
        "m",
        "initial gap to the target",
        approach.gap
    ),
    scalar!(
        "approach.overshoot",
        "m",
        "virtual trajectory depth into the target",
        approach.overshoot
    ),
    scalar!(
        "approach.hold_time",
        "s",
        "time after the approach",
        approach.hold_time
    ),
    scalar!("target.mass", "kg", "target mass", target.mass),
    scalar!("target.radius", "m", "target radius", target.radius),
    component!(
        "target.velocity.x",
        "m/s",
        "target initial velocity, x of I",
        target.velocity[0]
    ),
    component!(
        "target.velocity.y",
        "m/s",
        "target initial velocity, y of I",
        target.velocity[1]
    ),
    component!(
        "target.velocity.z",
        "m/s",
        "target initial velocity, z of I",
        target.velocity[2]
    ),
    component!(
        "target.angular_velocity.x",
        "deg/s",
        "target tumble rate, x of I",
        target.angular_velocity_deg_s[0]
    ),
    component!(
        "target.angular_velocity.y",
        "deg/s",
        "target tumble rate, y of I",
        target.angular_velocity_deg_s[1]
    ),
    component!(
        "target.angular_velocity.z",
        "deg/s",
        "target tumble rate, z of I",
        target.angular_velocity_deg_s[2]
    ),
    component!(
        "target.lateral_offset.x",
        "m",
        "target misalignment from the approach line along x_A",
        target.lateral_offset[0]
    ),
    component!(
        "target.lateral_offset.y",
        "m",
        "target misalignment from the approach line along y_A",
        target.lateral_offset[1]
    ),
    scalar!(
        "contact.stiffness",
        "N/m^1.5",
        "Hunt-Crossley stiffness k",
        contact.stiffness
    ),
    scalar!(
        "contact.damping",
        "s/m",
        "Hunt-Crossley damping alpha",
        contact.damping
    ),
    scalar!(
        "contact.friction",
        "",
        "Coulomb friction coefficient",
        contact.friction
    ),
    scalar!("integrator.dt", "s", "time step", integrator.dt),
    Parameter {
        path: "control.period",
        unit: "s",
        description: "zero-order-hold control period",
        get: |s| s.control.period.unwrap_or(s.integrator.dt),
        set: |s, v| s.control.period = Some(v),
    },
    joint_angle!("robot.joint_angle.1", 0),
    joint_angle!("robot.joint_angle.2", 1),
    joint_angle!("robot.joint_angle.3", 2),
    joint_angle!("robot.joint_angle.4", 3),
    joint_angle!("robot.joint_angle.5", 4),
    joint_angle!("robot.joint_angle.6", 5),
    joint_angle!("robot.joint_angle.7", 6),
    joint_angle!("robot.joint_angle.8", 7),
    joint_angle!("robot.joint_angle.9", 8),
];

/// The parameter at `path`.
pub fn find(path: &str) -> Option<&'static Parameter> {
    PARAMETERS.iter().find(|p| p.path == path)
}

/// Every path, for error messages.
pub fn all_paths() -> String {
    PARAMETERS
        .iter()
        .map(|p| p.path)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_round_trips_through_its_setter() {
        for p in PARAMETERS {
            let mut s = Scenario::default();
            (p.set)(&mut s, 0.123);
            assert_eq!((p.get)(&s), 0.123, "{}", p.path);
        }
        let mut seen = std::collections::HashSet::new();
        assert!(
            PARAMETERS.iter().all(|p| seen.insert(p.path)),
            "paths are unique"
        );
    }
}
