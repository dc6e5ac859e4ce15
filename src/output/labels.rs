//! Human names of the runs table's metric columns and of the sweepable parameters, for the
//! titles and axes of figures ("Peak base angular rate [deg/s]" rather than
//! `peak_base_rate_degps`). A name that is not known falls back to the column name or path
//! itself, so a new metric is never drawn without a label; a test checks that every column of
//! the one schema and every registered parameter has a name of its own. The metrics' names are
//! declared with the metrics, in [`crate::sim::metric_catalogue`].

/// The human name of metric column `column` (without its unit), e.g. "Peak base angular rate"
/// for `peak_base_rate_degps`; None for a name that is not a metric of the runs table.
pub fn metric_name(column: &str) -> Option<String> {
    crate::sim::metric_catalogue::find(column).map(|(_, label)| label)
}

/// The human name of the sweepable parameter at `path` (without its unit), e.g. "Slider
/// stiffness E" for `slider.stiffness`; None for a path that is not a parameter.
pub fn parameter_name(path: &str) -> Option<String> {
    let component = |prefix: &str| {
        path.strip_prefix(prefix)
            .filter(|a| ["x", "y", "z"].contains(a))
            .map(str::to_string)
    };
    if let Some(k) = path
        .strip_prefix("robot.joint_angle.")
        .filter(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
    {
        return Some(format!("Initial angle of joint {k}"));
    }
    if let Some(a) = component("target.velocity.") {
        return Some(format!("Target velocity, {a} in I"));
    }
    if let Some(a) = component("target.angular_velocity.") {
        return Some(format!("Target angular velocity, {a} in I"));
    }
    if let Some(a) = component("robot.base.inertia.") {
        return Some(format!("Base principal moment of inertia about {a}"));
    }
    if let Some(a) = component("robot.base.inertia_tilt.") {
        return Some(format!("Tilt of the base's principal axes about {a}"));
    }
    if let Some(a) = component("robot.mount.") {
        return Some(format!("Offset of joint 1's mount, {a} in the base frame"));
    }
    if let Some((k, what)) = path
        .strip_prefix("robot.link")
        .and_then(|r| r.split_once('.'))
        .filter(|(k, _)| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
    {
        let name = match what {
            "mass" => format!("Mass of link {k}"),
            "inertia_scale" => format!("Inertia factor of link {k}"),
            _ => {
                let a = what
                    .strip_prefix("com.")
                    .filter(|a| ["x", "y", "z"].contains(a))?;
                format!("Centre-of-mass offset of link {k}, {a} in its frame")
            }
        };
        return Some(name);
    }
    if let Some((k, what)) = path
        .strip_prefix("schedule[")
        .and_then(|r| r.split_once("]."))
        .filter(|(k, _)| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
    {
        let what = match what {
            "at" => "trigger time",
            "gap" => "trigger gap",
            "delay" => "delay after capture",
            "ramp" => "ramp duration",
            "setpoint" => "slider setpoint lambda0",
            "stiffness" => "slider stiffness E",
            "damping" => "slider damping D",
            "mass" => "slider virtual mass Md",
            "mass_scale" => "model-based Md factor",
            "damping_scale" => "model-based D factor",
            "stiffness_scale" => "model-based E factor",
            _ => return None,
        };
        return Some(format!("Phase {k} {what}"));
    }
    if let Some(a) = component("sensors.force_bias.") {
        return Some(format!("Force sensor bias, {a} in I"));
    }
    if let Some(a) = component("sensors.torque_bias.") {
        return Some(format!("Torque sensor bias, {a} in I"));
    }
    if let Some(a) = component("target.lateral_offset.").filter(|a| a != "z") {
        return Some(format!("Lateral offset of the target along {a}_A"));
    }
    let name = match path {
        "slider.stiffness" => "Slider stiffness E",
        "slider.damping" => "Slider damping D",
        "slider.mass" => "Slider mass Md",
        "slider.setpoint" => "Slider setpoint lambda0",
        "capture.closing_time" => "Gripper closing time",
        "capture.grasp_stiffness" => "Grasp stiffness",
        "capture.grasp_damping" => "Grasp damping",
        "sensors.joint_noise_deg" => "Encoder noise",
        "sensors.joint_resolution_deg" => "Encoder resolution",
        "sensors.slider_noise" => "Slider position noise",
        "sensors.slider_resolution" => "Slider position resolution",
        "sensors.joint_rate_noise_deg_s" => "Joint rate noise",
        "sensors.slider_rate_noise" => "Slider rate noise",
        "sensors.rate_cutoff_hz" => "Rate filter cut-off",
        "sensors.force_noise" => "Force sensor noise",
        "sensors.torque_noise" => "Torque sensor noise",
        "sensors.force_cutoff_hz" => "Force sensor filter cut-off",
        "sensors.attitude_noise_deg" => "Base attitude noise",
        "sensors.rate_noise_deg_s" => "Base rate noise",
        "actuators.torque_limit" => "Joint torque limit",
        "actuators.slider_force_limit" => "Slider force limit",
        "actuators.delay_periods" => "Computation delay (control periods)",
        "model_based.mass_scale" => "Model-based Md factor",
        "model_based.damping_scale" => "Model-based D factor",
        "model_based.stiffness_scale" => "Model-based E factor",
        "model_based.nullspace_damping" => "Null-space damping K_n",
        "tracking.joint_gain" => "Joint-rate gain G_thetad",
        "tracking.pose_gain" => "Pose gain G_ee",
        "approach.speed" => "Approach speed",
        "approach.gap" => "Initial gap",
        "approach.overshoot" => "Overshoot into the target",
        "approach.hold_time" => "Hold time",
        "target.mass" => "Target mass",
        "target.closing_speed" => "Target closing speed (along -z_A)",
        "target.lateral_speed_x" => "Target lateral speed along x_A",
        "target.lateral_speed_y" => "Target lateral speed along y_A",
        "target.radius" => "Target radius",
        "contact.stiffness" => "Contact stiffness",
        "contact.damping" => "Contact damping",
        "contact.friction" => "Friction coefficient",
        "robot.base.mass" => "Base mass",
        "robot.arm.mass_scale" => "Arm mass factor",
        "integrator.dt" => "Time step",
        "control.period" => "Control period",
        _ => return None,
    };
    Some(name.to_string())
}

/// `name [unit]`, or `name` where the unit is empty.
pub fn with_unit(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}

/// The label of a figure axis or colour bar for metric column or parameter `name` with
/// `unit`: its human name, the unit, and the name as the config and the table spell it, e.g.
/// "Slider stiffness E [N/m] (slider.stiffness)". A name without a human one is shown as it is.
pub fn axis_label(name: &str, unit: &str) -> String {
    match metric_name(name).or_else(|| parameter_name(name)) {
        Some(human) => format!("{} ({name})", with_unit(&human, unit)),
        None => with_unit(name, unit),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_and_parameter_has_a_human_name() {
        for n in [6, 7, 9] {
            for c in crate::sim::metrics::RunMetrics::empty(0.0).columns(n) {
                assert!(metric_name(&c.name).is_some(), "column {}", c.name);
            }
        }
        for p in crate::sweep::params::all() {
            assert!(parameter_name(p.path).is_some(), "parameter {}", p.path);
        }
        assert_eq!(
            metric_name("peak_base_rate_degps").unwrap(),
            "Peak base angular rate"
        );
        assert_eq!(
            metric_name("peak_torque_joint12_Nm").unwrap(),
            "Peak torque of joint 12"
        );
        assert_eq!(metric_name("peak_torque_jointx_Nm"), None);
        assert_eq!(metric_name("final_base_rate_w_degps"), None);
        assert_eq!(
            axis_label("slider.stiffness", "N/m"),
            "Slider stiffness E [N/m] (slider.stiffness)"
        );
        assert_eq!(axis_label("something_else", ""), "something_else");
        assert_eq!(
            parameter_name("robot.link3.com.y").unwrap(),
            "Centre-of-mass offset of link 3, y in its frame"
        );
        assert_eq!(parameter_name("robot.link3.com.w"), None);
        assert_eq!(parameter_name("robot.linkx.mass"), None);
    }
}
