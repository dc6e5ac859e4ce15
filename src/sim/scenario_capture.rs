//! The scenario sections of the capture physics, the sensors and the actuators: `[capture]`,
//! `[[schedule]]`, `[sensors]` and `[actuators]`. Every option is off by default, so that a
//! scenario without them runs as before, to the bit.

use serde::{Deserialize, Serialize};

/// Most phases a schedule may have.
pub const MAX_PHASES: usize = 4;
/// Longest computation delay, in control periods.
pub const MAX_DELAY: usize = 8;

/// Gripper closing and grasp.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureSection {
    /// Record a capture once the contact has been held without a break for `closing_time`.
    pub enabled: bool,
    /// The gripper's closing time T_close [s].
    pub closing_time: f64,
    /// After capture, the closed gripper holds the target with a spring-damper between the EE
    /// centre and the target point that coincided with it at capture.
    pub grasp: bool,
    /// k_g [N/m].
    pub grasp_stiffness: f64,
    /// c_g [N s/m].
    pub grasp_damping: f64,
}

impl Default for CaptureSection {
    fn default() -> Self {
        CaptureSection {
            enabled: false,
            closing_time: 0.5,
            grasp: false,
            grasp_stiffness: 1e4,
            grasp_damping: 200.0,
        }
    }
}

/// What starts a phase of the schedule.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// At time `at` [s].
    Time,
    /// The first time the gap between EE and target is at most `gap` [m].
    Gap,
    /// `delay` seconds after the capture.
    Capture,
}

/// The frame the controllers' Cartesian reference is held in from a phase on.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceFrame {
    /// The virtual trajectory in I (section 4 of SPEC).
    Inertial,
    /// Frozen in the base frame at the trigger, moving with the base from then on.
    Base,
}

/// A phase's new slider setpoint: a value [m], or `"hold"` (the slider's position at the
/// trigger).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Setpoint {
    /// lambda0 [m].
    Value(f64),
    /// lambda0 = lambda at the trigger.
    Hold,
}

impl Setpoint {
    /// The value [m], None for `hold`.
    pub fn value(self) -> Option<f64> {
        match self {
            Setpoint::Value(v) => Some(v),
            Setpoint::Hold => None,
        }
    }
}

impl Serialize for Setpoint {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Setpoint::Value(v) => s.serialize_f64(*v),
            Setpoint::Hold => s.serialize_str("hold"),
        }
    }
}

impl<'de> Deserialize<'de> for Setpoint {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Setpoint;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a slider setpoint in m or \"hold\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Setpoint, E> {
                Ok(Setpoint::Value(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Setpoint, E> {
                Ok(Setpoint::Value(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Setpoint, E> {
                Ok(Setpoint::Value(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Setpoint, E> {
                if v == "hold" {
                    Ok(Setpoint::Hold)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// One phase of the impedance schedule: a trigger and new values, reached over `ramp` seconds
/// along the quintic rest-to-rest profile (a step for ramp = 0). Values it does not name keep
/// theirs.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    /// A name, by which sweep and study keys may address the phase (`schedule[NAME].ramp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub trigger: Trigger,
    /// Time of a `time` trigger [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<f64>,
    /// Gap of a `gap` trigger [m] (negative: a penetration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap: Option<f64>,
    /// Delay of a `capture` trigger after the capture [s].
    #[serde(default)]
    pub delay: f64,
    /// Duration of the change [s].
    #[serde(default)]
    pub ramp: f64,
    /// The frame of every controller's Cartesian reference from this phase on (absent: the
    /// one in force stays; inertial before any phase sets `base`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceFrame>,
    /// Controller `prismatic`: the slider's setpoint lambda0 [m], or `"hold"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setpoint: Option<Setpoint>,
    /// Controller `prismatic`: the slider's E [N/m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<f64>,
    /// Controller `prismatic`: the slider's D [N s/m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    /// Controller `prismatic` with `slider.force_sensor`: the virtual mass Md [kg].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Controller `model_based`: the scale factors on Md, D and E.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_scale: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_scale: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_scale: Option<f64>,
}

impl Phase {
    /// A phase of `trigger` that changes nothing (yet).
    pub fn new(trigger: Trigger) -> Phase {
        Phase {
            name: None,
            trigger,
            at: None,
            gap: None,
            delay: 0.0,
            ramp: 0.0,
            reference: None,
            setpoint: None,
            stiffness: None,
            damping: None,
            mass: None,
            mass_scale: None,
            damping_scale: None,
            stiffness_scale: None,
        }
    }

    /// The values it names, in the order of [`crate::control::schedule::Gain`] (a held
    /// setpoint has none: it is read at the trigger).
    pub fn values(&self) -> [Option<f64>; 7] {
        [
            self.setpoint.and_then(Setpoint::value),
            self.stiffness,
            self.damping,
            self.mass,
            self.mass_scale,
            self.damping_scale,
            self.stiffness_scale,
        ]
    }

    /// Whether the phase holds the slider where it is at the trigger.
    pub fn holds_setpoint(&self) -> bool {
        self.setpoint == Some(Setpoint::Hold)
    }
}

/// How the controllers read joint and slider rates.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum VelocityMode {
    /// The true rates (the velocity gains stay implicit).
    #[default]
    Ideal,
    /// The true rates plus white noise (the true part implicit, the noise explicit).
    Noisy,
    /// A backward difference of the measured positions over one control period, through a
    /// first-order low-pass (explicit).
    Difference,
}

/// What the controllers measure.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsSection {
    /// Joint encoders: white noise [deg] (standard deviation) and resolution [deg] (0: none).
    pub joint_noise_deg: f64,
    pub joint_resolution_deg: f64,
    /// The slider's position sensor: noise [m] and resolution [m].
    pub slider_noise: f64,
    pub slider_resolution: f64,
    /// How rates are measured.
    pub velocity: VelocityMode,
    /// `noisy` rates: white noise on the joint rates [deg/s] and the slider's [m/s].
    pub joint_rate_noise_deg_s: f64,
    pub slider_rate_noise: f64,
    /// `difference` rates: cut-off of their low-pass [Hz] (0: no filter).
    pub rate_cutoff_hz: f64,
    /// Force/torque sensor at the EE: white noise per component [N], [N m], a bias fixed per
    /// instance [N], [N m] (in I), and the cut-off of its low-pass [Hz] (0: no filter).
    pub force_noise: f64,
    pub torque_noise: f64,
    pub force_bias: [f64; 3],
    pub torque_bias: [f64; 3],
    pub force_cutoff_hz: f64,
    /// The navigation filter's base attitude and rate: white noise [deg], [deg/s].
    pub attitude_noise_deg: f64,
    pub rate_noise_deg_s: f64,
}

impl Default for SensorsSection {
    fn default() -> Self {
        SensorsSection {
            joint_noise_deg: 0.0,
            joint_resolution_deg: 0.0,
            slider_noise: 0.0,
            slider_resolution: 0.0,
            velocity: VelocityMode::Ideal,
            joint_rate_noise_deg_s: 0.0,
            slider_rate_noise: 0.0,
            rate_cutoff_hz: 0.0,
            force_noise: 0.0,
            torque_noise: 0.0,
            force_bias: [0.0; 3],
            torque_bias: [0.0; 3],
            force_cutoff_hz: 0.0,
            attitude_noise_deg: 0.0,
            rate_noise_deg_s: 0.0,
        }
    }
}

impl SensorsSection {
    /// Whether the controllers see anything but the true state.
    pub fn any(&self) -> bool {
        *self != SensorsSection::default()
    }
}

/// Actuator limits and the computation delay.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorsSection {
    /// Torque limit of every revolute joint [N m] (absent: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_limit: Option<f64>,
    /// Per-joint torque limits [N m], one per revolute joint (instead of `torque_limit`).
    pub torque_limits: Vec<f64>,
    /// The slider's force limit [N] (absent: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slider_force_limit: Option<f64>,
    /// The command computed at control update k is applied from update k + delay_periods.
    pub delay_periods: u32,
}

impl ActuatorsSection {
    /// The limit of revolute joint `j` (0-based) [N m], if any.
    pub fn joint_limit(&self, j: usize) -> Option<f64> {
        self.torque_limits.get(j).copied().or(self.torque_limit)
    }
}
