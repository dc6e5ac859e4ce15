//! The registry of sweepable scenario parameters, addressed by dotted paths
//! (`slider.damping`, `target.velocity.x`). The config validator, the sampler, the column names
//! and the heatmap axes all use this one list.

use crate::sim::scenario::Scenario;

/// The values a parameter may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Domain {
    /// Any finite number.
    Finite,
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
}

impl Domain {
    pub fn contains(self, x: f64) -> bool {
        x.is_finite()
            && match self {
                Domain::Finite => true,
                Domain::Positive => x > 0.0,
                Domain::NonNegative => x >= 0.0,
            }
    }

    /// What the domain is, for error messages.
    pub fn describe(self) -> &'static str {
        match self {
            Domain::Finite => "a finite number",
            Domain::Positive => "a finite number > 0",
            Domain::NonNegative => "a finite number >= 0",
        }
    }
}

/// One sweepable scalar of a scenario.
pub struct Parameter {
    /// Dotted path, also the column name in `runs.parquet`.
    pub path: &'static str,
    /// Unit, written into the Parquet metadata and the plot labels.
    pub unit: &'static str,
    /// The values the parameter may take: axis values and dispersions are checked against it
    /// before a sweep runs.
    pub domain: Domain,
    pub get: fn(&Scenario) -> f64,
    pub set: fn(&mut Scenario, f64),
}

macro_rules! scalar {
    ($path:literal, $unit:literal, $domain:ident, $($field:ident).+) => {
        Parameter {
            path: $path,
            unit: $unit,
            domain: Domain::$domain,
            get: |s| s.$($field).+,
            set: |s, v| s.$($field).+ = v,
        }
    };
}

macro_rules! component {
    ($path:literal, $unit:literal, $domain:ident, $($field:ident).+ [$i:literal]) => {
        Parameter {
            path: $path,
            unit: $unit,
            domain: Domain::$domain,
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
            domain: Domain::Finite,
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

/// A base principal moment of inertia (NaN where the URDF's).
macro_rules! base_inertia {
    ($path:literal, $axis:ident) => {
        Parameter {
            path: $path,
            unit: "kg m^2",
            domain: Domain::Positive,
            get: |s| s.robot.base.inertia.$axis.unwrap_or(f64::NAN),
            set: |s, v| s.robot.base.inertia.$axis = Some(v),
        }
    };
}

/// The mass of link `$k` (NaN where the URDF's).
macro_rules! link_mass {
    ($k:literal, $path:literal) => {
        Parameter {
            path: $path,
            unit: "kg",
            domain: Domain::Positive,
            get: |s| {
                s.robot
                    .links
                    .get($k)
                    .and_then(|l| l.mass)
                    .unwrap_or(f64::NAN)
            },
            set: |s, v| s.robot.links.entry($k.into()).or_default().mass = Some(v),
        }
    };
}

/// The factor on link `$k`'s inertia.
macro_rules! link_inertia_scale {
    ($k:literal, $path:literal) => {
        Parameter {
            path: $path,
            unit: "",
            domain: Domain::Positive,
            get: |s| s.robot.links.get($k).map_or(1.0, |l| l.inertia_scale),
            set: |s, v| s.robot.links.entry($k.into()).or_default().inertia_scale = v,
        }
    };
}

/// One component of link `$k`'s centre-of-mass offset.
macro_rules! link_com {
    ($k:literal, $path:literal, $i:literal) => {
        Parameter {
            path: $path,
            unit: "m",
            domain: Domain::Finite,
            get: |s| s.robot.links.get($k).map_or(0.0, |l| l.com_offset[$i]),
            set: |s, v| s.robot.links.entry($k.into()).or_default().com_offset[$i] = v,
        }
    };
}

/// A value of phase `$k` of the impedance schedule (NaN where the phase does not name it, or
/// where the scenario has no such phase: a config that sweeps it is refused before it runs).
macro_rules! phase_value {
    ($k:literal, $path:expr, $unit:literal, $domain:ident, $field:ident) => {
        Parameter {
            path: $path,
            unit: $unit,
            domain: Domain::$domain,
            get: |s| {
                s.schedule
                    .get($k)
                    .and_then(|p| p.$field)
                    .unwrap_or(f64::NAN)
            },
            set: |s, v| {
                if let Some(p) = s.schedule.get_mut($k) {
                    p.$field = Some(v);
                }
            },
        }
    };
}

/// A duration of phase `$k` (its delay after capture, its ramp).
macro_rules! phase_duration {
    ($k:literal, $path:expr, $field:ident) => {
        Parameter {
            path: $path,
            unit: "s",
            domain: Domain::NonNegative,
            get: |s| s.schedule.get($k).map_or(f64::NAN, |p| p.$field),
            set: |s, v| {
                if let Some(p) = s.schedule.get_mut($k) {
                    p.$field = v;
                }
            },
        }
    };
}

/// Every parameter of phase `$k`.
macro_rules! phase {
    ($k:literal) => {
        [
            phase_value!($k, concat!("schedule[", $k, "].at"), "s", NonNegative, at),
            phase_value!($k, concat!("schedule[", $k, "].gap"), "m", Finite, gap),
            phase_duration!($k, concat!("schedule[", $k, "].delay"), delay),
            phase_duration!($k, concat!("schedule[", $k, "].ramp"), ramp),
            // A held setpoint has no value (NaN); setting one replaces the hold.
            Parameter {
                path: concat!("schedule[", $k, "].setpoint"),
                unit: "m",
                domain: Domain::Finite,
                get: |s| {
                    s.schedule
                        .get($k)
                        .and_then(|p| p.setpoint)
                        .and_then(crate::sim::scenario::Setpoint::value)
                        .unwrap_or(f64::NAN)
                },
                set: |s, v| {
                    if let Some(p) = s.schedule.get_mut($k) {
                        p.setpoint = Some(crate::sim::scenario::Setpoint::Value(v));
                    }
                },
            },
            phase_value!(
                $k,
                concat!("schedule[", $k, "].stiffness"),
                "N/m",
                NonNegative,
                stiffness
            ),
            phase_value!(
                $k,
                concat!("schedule[", $k, "].damping"),
                "N s/m",
                NonNegative,
                damping
            ),
            phase_value!($k, concat!("schedule[", $k, "].mass"), "kg", Positive, mass),
            phase_value!(
                $k,
                concat!("schedule[", $k, "].mass_scale"),
                "",
                Positive,
                mass_scale
            ),
            phase_value!(
                $k,
                concat!("schedule[", $k, "].damping_scale"),
                "",
                NonNegative,
                damping_scale
            ),
            phase_value!(
                $k,
                concat!("schedule[", $k, "].stiffness_scale"),
                "",
                NonNegative,
                stiffness_scale
            ),
        ]
    };
}

/// The parameters of the impedance schedule's phases.
pub static SCHEDULE_PARAMETERS: [[Parameter; 11]; crate::sim::scenario::MAX_PHASES] =
    [phase!(0), phase!(1), phase!(2), phase!(3)];

/// Every sweepable parameter. The controller kind is swept separately (`sweep.controllers`).
pub static PARAMETERS: &[Parameter] = &[
    scalar!("slider.stiffness", "N/m", NonNegative, slider.stiffness),
    scalar!("slider.damping", "N s/m", NonNegative, slider.damping),
    scalar!("slider.setpoint", "m", Finite, slider.setpoint),
    Parameter {
        path: "slider.mass",
        unit: "kg",
        domain: Domain::Positive,
        get: |s| s.slider.mass.unwrap_or(f64::NAN),
        set: |s, v| s.slider.mass = Some(v),
    },
    scalar!(
        "model_based.mass_scale",
        "",
        Positive,
        model_based.mass_scale
    ),
    scalar!(
        "model_based.damping_scale",
        "",
        NonNegative,
        model_based.damping_scale
    ),
    scalar!(
        "model_based.stiffness_scale",
        "",
        NonNegative,
        model_based.stiffness_scale
    ),
    scalar!(
        "model_based.nullspace_damping",
        "N m s/rad",
        NonNegative,
        model_based.nullspace_damping
    ),
    scalar!(
        "tracking.joint_gain",
        "N m s/rad",
        NonNegative,
        tracking.joint_gain
    ),
    scalar!("tracking.pose_gain", "1/s", NonNegative, tracking.pose_gain),
    scalar!("approach.speed", "m/s", Positive, approach.speed),
    scalar!("approach.gap", "m", NonNegative, approach.gap),
    scalar!("approach.overshoot", "m", Finite, approach.overshoot),
    scalar!("approach.hold_time", "s", NonNegative, approach.hold_time),
    scalar!("target.mass", "kg", Positive, target.mass),
    scalar!("target.radius", "m", Positive, target.radius),
    component!("target.velocity.x", "m/s", Finite, target.velocity[0]),
    component!("target.velocity.y", "m/s", Finite, target.velocity[1]),
    component!("target.velocity.z", "m/s", Finite, target.velocity[2]),
    component!(
        "target.angular_velocity.x",
        "deg/s",
        Finite,
        target.angular_velocity_deg_s[0]
    ),
    component!(
        "target.angular_velocity.y",
        "deg/s",
        Finite,
        target.angular_velocity_deg_s[1]
    ),
    component!(
        "target.angular_velocity.z",
        "deg/s",
        Finite,
        target.angular_velocity_deg_s[2]
    ),
    component!(
        "target.lateral_offset.x",
        "m",
        Finite,
        target.lateral_offset[0]
    ),
    // The initial velocity in frame A (absent: 0 where another of the three is given).
    Parameter {
        path: "target.closing_speed",
        unit: "m/s",
        domain: Domain::Finite,
        get: |s| s.target.closing_speed.unwrap_or(0.0),
        set: |s, v| s.target.closing_speed = Some(v),
    },
    Parameter {
        path: "target.lateral_speed_x",
        unit: "m/s",
        domain: Domain::Finite,
        get: |s| s.target.lateral_speed_x.unwrap_or(0.0),
        set: |s, v| s.target.lateral_speed_x = Some(v),
    },
    Parameter {
        path: "target.lateral_speed_y",
        unit: "m/s",
        domain: Domain::Finite,
        get: |s| s.target.lateral_speed_y.unwrap_or(0.0),
        set: |s, v| s.target.lateral_speed_y = Some(v),
    },
    component!(
        "target.lateral_offset.y",
        "m",
        Finite,
        target.lateral_offset[1]
    ),
    scalar!("contact.stiffness", "N/m^1.5", Positive, contact.stiffness),
    scalar!("contact.damping", "s/m", NonNegative, contact.damping),
    scalar!("contact.friction", "", NonNegative, contact.friction),
    scalar!("integrator.dt", "s", Positive, integrator.dt),
    Parameter {
        path: "control.period",
        unit: "s",
        domain: Domain::Positive,
        get: |s| s.control.period.unwrap_or(s.integrator.dt),
        set: |s, v| s.control.period = Some(v),
    },
    scalar!("capture.closing_time", "s", Positive, capture.closing_time),
    scalar!(
        "capture.grasp_stiffness",
        "N/m",
        NonNegative,
        capture.grasp_stiffness
    ),
    scalar!(
        "capture.grasp_damping",
        "N s/m",
        NonNegative,
        capture.grasp_damping
    ),
    scalar!(
        "sensors.joint_noise_deg",
        "deg",
        NonNegative,
        sensors.joint_noise_deg
    ),
    scalar!(
        "sensors.joint_resolution_deg",
        "deg",
        NonNegative,
        sensors.joint_resolution_deg
    ),
    scalar!(
        "sensors.slider_noise",
        "m",
        NonNegative,
        sensors.slider_noise
    ),
    scalar!(
        "sensors.slider_resolution",
        "m",
        NonNegative,
        sensors.slider_resolution
    ),
    scalar!(
        "sensors.joint_rate_noise_deg_s",
        "deg/s",
        NonNegative,
        sensors.joint_rate_noise_deg_s
    ),
    scalar!(
        "sensors.slider_rate_noise",
        "m/s",
        NonNegative,
        sensors.slider_rate_noise
    ),
    scalar!(
        "sensors.rate_cutoff_hz",
        "Hz",
        NonNegative,
        sensors.rate_cutoff_hz
    ),
    scalar!("sensors.force_noise", "N", NonNegative, sensors.force_noise),
    scalar!(
        "sensors.torque_noise",
        "N m",
        NonNegative,
        sensors.torque_noise
    ),
    component!("sensors.force_bias.x", "N", Finite, sensors.force_bias[0]),
    component!("sensors.force_bias.y", "N", Finite, sensors.force_bias[1]),
    component!("sensors.force_bias.z", "N", Finite, sensors.force_bias[2]),
    component!(
        "sensors.torque_bias.x",
        "N m",
        Finite,
        sensors.torque_bias[0]
    ),
    component!(
        "sensors.torque_bias.y",
        "N m",
        Finite,
        sensors.torque_bias[1]
    ),
    component!(
        "sensors.torque_bias.z",
        "N m",
        Finite,
        sensors.torque_bias[2]
    ),
    scalar!(
        "sensors.force_cutoff_hz",
        "Hz",
        NonNegative,
        sensors.force_cutoff_hz
    ),
    scalar!(
        "sensors.attitude_noise_deg",
        "deg",
        NonNegative,
        sensors.attitude_noise_deg
    ),
    scalar!(
        "sensors.rate_noise_deg_s",
        "deg/s",
        NonNegative,
        sensors.rate_noise_deg_s
    ),
    Parameter {
        path: "actuators.torque_limit",
        unit: "N m",
        domain: Domain::Positive,
        get: |s| s.actuators.torque_limit.unwrap_or(f64::NAN),
        set: |s, v| s.actuators.torque_limit = Some(v),
    },
    Parameter {
        path: "actuators.slider_force_limit",
        unit: "N",
        domain: Domain::Positive,
        get: |s| s.actuators.slider_force_limit.unwrap_or(f64::NAN),
        set: |s, v| s.actuators.slider_force_limit = Some(v),
    },
    Parameter {
        path: "actuators.delay_periods",
        unit: "",
        domain: Domain::NonNegative,
        get: |s| f64::from(s.actuators.delay_periods),
        // Whole control periods: a value between rounds to the nearest.
        set: |s, v| s.actuators.delay_periods = v.round().clamp(0.0, u32::MAX as f64) as u32,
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
    joint_angle!("robot.joint_angle.10", 9),
    joint_angle!("robot.joint_angle.11", 10),
    joint_angle!("robot.joint_angle.12", 11),
    Parameter {
        path: "robot.base.mass",
        unit: "kg",
        domain: Domain::Positive,
        get: |s| s.robot.base.mass.unwrap_or(f64::NAN),
        set: |s, v| s.robot.base.mass = Some(v),
    },
    base_inertia!("robot.base.inertia.x", x),
    base_inertia!("robot.base.inertia.y", y),
    base_inertia!("robot.base.inertia.z", z),
    component!(
        "robot.base.inertia_tilt.x",
        "deg",
        Finite,
        robot.base.inertia_tilt_deg[0]
    ),
    component!(
        "robot.base.inertia_tilt.y",
        "deg",
        Finite,
        robot.base.inertia_tilt_deg[1]
    ),
    component!(
        "robot.base.inertia_tilt.z",
        "deg",
        Finite,
        robot.base.inertia_tilt_deg[2]
    ),
    component!("robot.mount.x", "m", Finite, robot.mount.offset[0]),
    component!("robot.mount.y", "m", Finite, robot.mount.offset[1]),
    component!("robot.mount.z", "m", Finite, robot.mount.offset[2]),
    scalar!("robot.arm.mass_scale", "", Positive, robot.arm.mass_scale),
    link_mass!("1", "robot.link1.mass"),
    link_inertia_scale!("1", "robot.link1.inertia_scale"),
    link_com!("1", "robot.link1.com.x", 0),
    link_com!("1", "robot.link1.com.y", 1),
    link_com!("1", "robot.link1.com.z", 2),
    link_mass!("2", "robot.link2.mass"),
    link_inertia_scale!("2", "robot.link2.inertia_scale"),
    link_com!("2", "robot.link2.com.x", 0),
    link_com!("2", "robot.link2.com.y", 1),
    link_com!("2", "robot.link2.com.z", 2),
    link_mass!("3", "robot.link3.mass"),
    link_inertia_scale!("3", "robot.link3.inertia_scale"),
    link_com!("3", "robot.link3.com.x", 0),
    link_com!("3", "robot.link3.com.y", 1),
    link_com!("3", "robot.link3.com.z", 2),
    link_mass!("4", "robot.link4.mass"),
    link_inertia_scale!("4", "robot.link4.inertia_scale"),
    link_com!("4", "robot.link4.com.x", 0),
    link_com!("4", "robot.link4.com.y", 1),
    link_com!("4", "robot.link4.com.z", 2),
    link_mass!("5", "robot.link5.mass"),
    link_inertia_scale!("5", "robot.link5.inertia_scale"),
    link_com!("5", "robot.link5.com.x", 0),
    link_com!("5", "robot.link5.com.y", 1),
    link_com!("5", "robot.link5.com.z", 2),
    link_mass!("6", "robot.link6.mass"),
    link_inertia_scale!("6", "robot.link6.inertia_scale"),
    link_com!("6", "robot.link6.com.x", 0),
    link_com!("6", "robot.link6.com.y", 1),
    link_com!("6", "robot.link6.com.z", 2),
    link_mass!("7", "robot.link7.mass"),
    link_inertia_scale!("7", "robot.link7.inertia_scale"),
    link_com!("7", "robot.link7.com.x", 0),
    link_com!("7", "robot.link7.com.y", 1),
    link_com!("7", "robot.link7.com.z", 2),
    link_mass!("8", "robot.link8.mass"),
    link_inertia_scale!("8", "robot.link8.inertia_scale"),
    link_com!("8", "robot.link8.com.x", 0),
    link_com!("8", "robot.link8.com.y", 1),
    link_com!("8", "robot.link8.com.z", 2),
    link_mass!("9", "robot.link9.mass"),
    link_inertia_scale!("9", "robot.link9.inertia_scale"),
    link_com!("9", "robot.link9.com.x", 0),
    link_com!("9", "robot.link9.com.y", 1),
    link_com!("9", "robot.link9.com.z", 2),
    link_mass!("10", "robot.link10.mass"),
    link_inertia_scale!("10", "robot.link10.inertia_scale"),
    link_com!("10", "robot.link10.com.x", 0),
    link_com!("10", "robot.link10.com.y", 1),
    link_com!("10", "robot.link10.com.z", 2),
    link_mass!("11", "robot.link11.mass"),
    link_inertia_scale!("11", "robot.link11.inertia_scale"),
    link_com!("11", "robot.link11.com.x", 0),
    link_com!("11", "robot.link11.com.y", 1),
    link_com!("11", "robot.link11.com.z", 2),
    link_mass!("12", "robot.link12.mass"),
    link_inertia_scale!("12", "robot.link12.inertia_scale"),
    link_com!("12", "robot.link12.com.x", 0),
    link_com!("12", "robot.link12.com.y", 1),
    link_com!("12", "robot.link12.com.z", 2),
];

/// The parameter at `path`.
pub fn find(path: &str) -> Option<&'static Parameter> {
    all().find(|p| p.path == path)
}

/// Every parameter: the scenario's and those of the schedule's phases.
pub fn all() -> impl Iterator<Item = &'static Parameter> {
    PARAMETERS
        .iter()
        .chain(SCHEDULE_PARAMETERS.iter().flatten())
}

/// `path` with a phase named by its name (`schedule[soften].stiffness`) written by its index
/// in `base`'s schedule (`schedule[1].stiffness`); any other path as it is. None where no
/// phase of `base` has that name.
pub fn resolve_phase_name(path: &str, base: &Scenario) -> Option<String> {
    let Some(rest) = path.strip_prefix("schedule[") else {
        return Some(path.to_string());
    };
    let Some((inside, tail)) = rest.split_once(']') else {
        return Some(path.to_string());
    };
    if inside.parse::<usize>().is_ok() {
        return Some(path.to_string());
    }
    let k = base
        .schedule
        .iter()
        .position(|p| p.name.as_deref() == Some(inside))?;
    Some(format!("schedule[{k}]{tail}"))
}

/// Rewrite `path` in place where it names a phase of `base` by its name
/// ([`resolve_phase_name`]); an unknown name is left for the registry to refuse.
pub fn name_phases(path: &mut String, base: &Scenario) {
    if let Some(p) = resolve_phase_name(path, base) {
        *path = p;
    }
}

/// Whether `path` sets the target's initial velocity in frame A.
pub fn is_frame_a_velocity(path: &str) -> bool {
    matches!(
        path,
        "target.closing_speed" | "target.lateral_speed_x" | "target.lateral_speed_y"
    )
}

/// The index of the first of `paths` that would give the target's initial velocity in the
/// other form than `base` or an earlier path does (in I and in frame A at once), if any.
pub fn mixed_velocity_forms<'a>(
    paths: impl IntoIterator<Item = &'a str>,
    base: &Scenario,
) -> Option<usize> {
    let mut frame_a = base.target.velocity_in_frame_a();
    let mut inertial = base.target.velocity != [0.0; 3];
    for (i, p) in paths.into_iter().enumerate() {
        frame_a |= is_frame_a_velocity(p);
        inertial |= p.starts_with("target.velocity.");
        if frame_a && inertial && (is_frame_a_velocity(p) || p.starts_with("target.velocity.")) {
            return Some(i);
        }
    }
    None
}

/// The error message of [`mixed_velocity_forms`].
pub const MIXED_VELOCITY: &str = "the target's initial velocity is given both in I \
    (target.velocity) and in frame A (target.closing_speed, lateral_speed_x, lateral_speed_y): \
    sweep one form only";

/// The phase index of a `schedule[K].*` parameter.
pub fn phase_index(path: &str) -> Option<usize> {
    let rest = path.strip_prefix("schedule[")?;
    rest.split(']').next()?.parse().ok()
}

pub use crate::control::registry::inert_under;

/// The 1-based joint index of a `robot.joint_angle.K` or `robot.linkK.*` parameter (a link is
/// the body its revolute joint moves).
pub fn joint_index(path: &str) -> Option<usize> {
    if let Some(k) = path.strip_prefix("robot.joint_angle.") {
        return k.parse().ok();
    }
    let rest = path.strip_prefix("robot.link")?;
    rest.split('.').next()?.parse().ok()
}

/// Every path, for error messages.
pub fn all_paths() -> String {
    all().map(|p| p.path).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phase_named_by_name_is_addressed_by_its_index() {
        let mut s = Scenario::default();
        let mut p = crate::sim::scenario::Phase::new(crate::sim::scenario::Trigger::Time);
        s.schedule = vec![p.clone()];
        p.name = Some("soften".into());
        s.schedule.push(p);
        let r = |path: &str| resolve_phase_name(path, &s);
        assert_eq!(
            r("schedule[soften].stiffness").as_deref(),
            Some("schedule[1].stiffness")
        );
        assert_eq!(r("schedule[0].ramp").as_deref(), Some("schedule[0].ramp"));
        assert_eq!(r("slider.damping").as_deref(), Some("slider.damping"));
        assert_eq!(r("schedule[stiff].ramp"), None);
    }

    #[test]
    fn every_parameter_round_trips_through_its_setter() {
        for p in all() {
            let mut s = Scenario {
                schedule: vec![
                    crate::sim::scenario::Phase::new(crate::sim::scenario::Trigger::Time);
                    crate::sim::scenario::MAX_PHASES
                ],
                ..Scenario::default()
            };
            // Whole control periods for the delay.
            let v = if p.path == "actuators.delay_periods" {
                3.0
            } else {
                0.123
            };
            (p.set)(&mut s, v);
            assert_eq!((p.get)(&s), v, "{}", p.path);
            if let Some(k) = phase_index(p.path) {
                let mut without = Scenario::default();
                (p.set)(&mut without, v);
                assert!(
                    (p.get)(&without).is_nan(),
                    "{}: no phase {k}, no value",
                    p.path
                );
            }
        }
        let mut seen = std::collections::HashSet::new();
        assert!(all().all(|p| seen.insert(p.path)), "paths are unique");
    }

    #[test]
    fn every_joint_the_model_supports_is_addressable_and_no_other() {
        use crate::model::MAX_REVOLUTE;
        let per_link = ["mass", "inertia_scale", "com.x", "com.y", "com.z"];
        for k in 1..=MAX_REVOLUTE {
            let angle = format!("robot.joint_angle.{k}");
            let p = find(&angle).unwrap_or_else(|| panic!("no parameter {angle}"));
            assert_eq!(joint_index(p.path), Some(k));
            // The angle lands at the joint's place in the list (1-based label, 0-based index).
            let mut s = Scenario::default();
            (p.set)(&mut s, 4.5);
            assert_eq!(s.robot.joint_angles_deg[k - 1], 4.5, "{angle}");
            for field in per_link {
                let path = format!("robot.link{k}.{field}");
                let p = find(&path).unwrap_or_else(|| panic!("no parameter {path}"));
                assert_eq!(joint_index(p.path), Some(k));
                let mut s = Scenario::default();
                (p.set)(&mut s, 0.25);
                assert!(s.robot.links.contains_key(&k.to_string()), "{path}");
            }
        }
        let past = MAX_REVOLUTE + 1;
        assert!(find(&format!("robot.joint_angle.{past}")).is_none());
        assert!(find(&format!("robot.link{past}.mass")).is_none());
        assert!(find("robot.joint_angle.0").is_none() && find("robot.link0.mass").is_none());
        // Every joint-indexed parameter is one of these.
        let indexed = all().filter(|p| joint_index(p.path).is_some()).count();
        assert_eq!(indexed, MAX_REVOLUTE * (1 + per_link.len()));
    }
}
