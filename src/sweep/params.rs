//! The registry of sweepable scenario parameters, addressed by dotted paths
//! (`slider.damping`, `target.velocity.x`). The config validator, the sampler, the column names
//! and the heatmap axes all use this one list.

use crate::sim::scenario::{ControllerKind, Scenario};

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

/// Every sweepable parameter. The controller kind is swept separately (`sweep.controllers`).
pub static PARAMETERS: &[Parameter] = &[
    scalar!("slider.stiffness", "N/m", NonNegative, slider.stiffness),
    scalar!("slider.damping", "N s/m", NonNegative, slider.damping),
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
    joint_angle!("robot.joint_angle.1", 0),
    joint_angle!("robot.joint_angle.2", 1),
    joint_angle!("robot.joint_angle.3", 2),
    joint_angle!("robot.joint_angle.4", 3),
    joint_angle!("robot.joint_angle.5", 4),
    joint_angle!("robot.joint_angle.6", 5),
    joint_angle!("robot.joint_angle.7", 6),
    joint_angle!("robot.joint_angle.8", 7),
    joint_angle!("robot.joint_angle.9", 8),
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
];

/// The parameter at `path`.
pub fn find(path: &str) -> Option<&'static Parameter> {
    PARAMETERS.iter().find(|p| p.path == path)
}

/// The controllers on which the parameter at `path` has no effect, and why: the slider
/// impedance only acts under `prismatic` (the model-based controller locks the slider, the
/// passive one applies no force), the model-based gains only under `model_based`, the
/// tracking gains only under `prismatic`, and the passive controller computes nothing.
pub fn inert_under(path: &str) -> (&'static [ControllerKind], &'static str) {
    use ControllerKind::*;
    match path {
        "slider.stiffness" | "slider.damping" => (
            &[ModelBased, Passive],
            "only the prismatic controller sets the slider force (model_based locks the slider, passive applies none)",
        ),
        p if p.starts_with("model_based.") => (
            &[Prismatic, Passive],
            "only the model_based controller uses its impedance",
        ),
        p if p.starts_with("tracking.") => (
            &[ModelBased, Passive],
            "only the prismatic controller tracks with these gains",
        ),
        "control.period" => (&[Passive], "the passive controller computes no command"),
        _ => (&[], ""),
    }
}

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
