//! One scenario: everything that defines a run, as written in a TOML file. Every field has a
//! default (the paper's value where the paper gives one), so an empty file is the paper's case;
//! unknown keys are errors. Angles are in degrees here (the engine converts), everything else
//! SI.

pub use super::scenario_capture::{
    ActuatorsSection, CaptureSection, Phase, ReferenceFrame, SensorsSection, Setpoint, Trigger,
    VelocityMode, MAX_DELAY, MAX_PHASES,
};
use crate::error::{InputError, InputErrors};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Largest number of integration steps of one run.
pub const MAX_STEPS: u64 = 10_000_000_000;
/// Fewest integration steps of a run (a time step as long as the run is surely a typo).
pub const MIN_STEPS: u64 = 10;
/// Longest time step [s].
pub const MAX_DT: f64 = 0.01;

pub use crate::control::registry::ControllerKind;

impl ControllerKind {
    /// Its name in TOML files, tables and plots (declared in [`crate::control::registry`]).
    pub fn name(self) -> &'static str {
        crate::control::registry::spec(self).name
    }

    /// Every controller, in the registry's order.
    pub fn all() -> [ControllerKind; crate::control::registry::CONTROLLERS.len()] {
        crate::control::registry::CONTROLLERS.map(|c| c.kind)
    }
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub run: RunSection,
    pub robot: RobotSection,
    pub target: TargetSection,
    pub approach: ApproachSection,
    pub contact: ContactSection,
    pub slider: SliderSection,
    pub model_based: ModelBasedSection,
    pub tracking: TrackingSection,
    pub control: ControlSection,
    pub integrator: IntegratorSection,
    pub limits: LimitsSection,
    pub capture: CaptureSection,
    pub sensors: SensorsSection,
    pub actuators: ActuatorsSection,
    /// Phases of the impedance schedule, in the order they trigger.
    pub schedule: Vec<Phase>,
}

/// What `ffsweep run` does with the scenario.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// A name for the outputs (default: the file's stem).
    pub name: Option<String>,
    /// Controllers to run, each on the identical scenario.
    pub controllers: Vec<ControllerKind>,
    /// Trace output rate [Hz].
    pub trace_rate: f64,
}

impl Default for RunSection {
    fn default() -> Self {
        RunSection {
            name: None,
            controllers: vec![ControllerKind::ModelBased, ControllerKind::Prismatic],
            trace_rate: 100.0,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// URDF of the arm, relative to the scenario file.
    pub urdf: PathBuf,
    /// Initial revolute joint angles [deg].
    pub joint_angles_deg: Vec<f64>,
    /// Initial revolute joint rates [deg/s] (empty: at rest).
    pub joint_rates_deg_s: Vec<f64>,
    /// Initial base CoM velocity in I [m/s].
    pub base_velocity: [f64; 3],
    /// Initial base angular rate in I [deg/s].
    pub base_angular_rate_deg_s: [f64; 3],
    /// Replace the base twist by the one that makes the robot's total momentum zero.
    pub zero_momentum: bool,
    /// The base's mass properties where they differ from the URDF's.
    pub base: BaseSection,
    /// Where the arm is mounted on the base.
    pub mount: MountSection,
    /// The whole arm.
    pub arm: ArmSection,
    /// Changes to single links, keyed by the link's number: "1" is the body that revolute
    /// joint 1 moves, up to the last revolute link (the slider body is `slider.mass`).
    pub links: BTreeMap<String, LinkSection>,
}

impl Default for RobotSection {
    fn default() -> Self {
        RobotSection {
            urdf: PathBuf::from("paper_arm.urdf"),
            joint_angles_deg: vec![10.0, -57.0, -7.0, -72.0, 7.0, 65.0, 0.0],
            joint_rates_deg_s: Vec::new(),
            base_velocity: [0.0; 3],
            base_angular_rate_deg_s: [0.0; 3],
            zero_momentum: false,
            base: BaseSection::default(),
            mount: MountSection::default(),
            arm: ArmSection::default(),
            links: BTreeMap::new(),
        }
    }
}

/// The base (satellite) mass properties; each absent value is the URDF's.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BaseSection {
    /// Mass [kg].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Principal moments of inertia about the base's centre of mass, along the base axes
    /// [kg m^2] (any subset; the others are the URDF's, whose base inertia must then be
    /// diagonal).
    pub inertia: PrincipalInertia,
    /// A rotation of the principal axes away from the base axes (rotation vector) [deg]: with
    /// dispersed principal moments, a dispersion that stays physical by construction.
    pub inertia_tilt_deg: [f64; 3],
}

/// Three principal moments of inertia, each optional [kg m^2].
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PrincipalInertia {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z: Option<f64>,
}

/// The arm's mount on the base.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MountSection {
    /// Offset of the mount point (joint 1's origin) from the URDF's, in the base frame [m].
    pub offset: [f64; 3],
}

/// The whole arm.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ArmSection {
    /// Factor on the mass and the inertia of every revolute link (the same shapes, denser or
    /// lighter), applied after the single links' changes.
    pub mass_scale: f64,
}

impl Default for ArmSection {
    fn default() -> Self {
        ArmSection { mass_scale: 1.0 }
    }
}

/// One link's mass properties.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    /// Mass [kg]; absent: the URDF's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Factor on the inertia about the centre of mass.
    pub inertia_scale: f64,
    /// Offset of the centre of mass from the URDF's, in the link frame [m].
    pub com_offset: [f64; 3],
}

impl Default for LinkSection {
    fn default() -> Self {
        LinkSection {
            mass: None,
            inertia_scale: 1.0,
            com_offset: [0.0; 3],
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TargetSection {
    /// Without a target the run is a free-space tracking or drift run.
    pub enabled: bool,
    /// [kg]
    pub mass: f64,
    /// [m]
    pub radius: f64,
    /// Initial velocity in I [m/s].
    pub velocity: [f64; 3],
    /// Initial angular velocity in I [deg/s] (tumble).
    pub angular_velocity_deg_s: [f64; 3],
    /// Offset of the target centre from the approach line along x_A and y_A [m].
    pub lateral_offset: [f64; 2],
    /// Initial velocity in frame A instead of `velocity`: the closing speed along -z_A,
    /// towards the robot [m/s], and the lateral components along x_A and y_A [m/s]. Where any
    /// of the three is given, the absent ones are 0 and `velocity` must be left at zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closing_speed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lateral_speed_x: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lateral_speed_y: Option<f64>,
}

impl TargetSection {
    /// Whether the initial velocity is given in frame A.
    pub fn velocity_in_frame_a(&self) -> bool {
        self.closing_speed.is_some()
            || self.lateral_speed_x.is_some()
            || self.lateral_speed_y.is_some()
    }

    /// The initial velocity in I [m/s], with `frame` the matrix of frame A (columns x_A, y_A,
    /// z_A in I): `velocity` as given, or x_A vx + y_A vy - z_A v_closing.
    pub fn initial_velocity(&self, frame: &nalgebra::Matrix3<f64>) -> nalgebra::Vector3<f64> {
        if !self.velocity_in_frame_a() {
            return nalgebra::Vector3::from(self.velocity);
        }
        let a = nalgebra::Vector3::new(
            self.lateral_speed_x.unwrap_or(0.0),
            self.lateral_speed_y.unwrap_or(0.0),
            -self.closing_speed.unwrap_or(0.0),
        );
        frame * a
    }
}

impl Default for TargetSection {
    fn default() -> Self {
        TargetSection {
            enabled: true,
            mass: 1000.0,
            radius: 0.5,
            velocity: [0.0; 3],
            angular_velocity_deg_s: [0.0; 3],
            lateral_offset: [0.0; 2],
            closing_speed: None,
            lateral_speed_x: None,
            lateral_speed_y: None,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ApproachSection {
    /// Initial gap between the EE sphere and the target [m].
    pub gap: f64,
    /// How far the virtual trajectory goes into the target envelope [m].
    pub overshoot: f64,
    /// Mean approach speed v_a [m/s]; the approach lasts (gap + overshoot) / speed.
    pub speed: f64,
    /// Time after the approach ends [s].
    pub hold_time: f64,
}

impl Default for ApproachSection {
    fn default() -> Self {
        ApproachSection {
            gap: 0.005,
            overshoot: 0.002,
            speed: 0.007 / 15.0,
            hold_time: 5.0,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ContactSection {
    /// Hunt-Crossley stiffness k [N/m^1.5].
    pub stiffness: f64,
    /// Hunt-Crossley damping alpha [s/m].
    pub damping: f64,
    /// Coulomb friction coefficient (0: frictionless).
    pub friction: f64,
    /// Regularisation speed of the friction law [m/s].
    pub friction_velocity: f64,
}

impl Default for ContactSection {
    fn default() -> Self {
        ContactSection {
            stiffness: 1e6,
            damping: 0.3,
            friction: 0.0,
            friction_velocity: 1e-4,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SliderSection {
    /// Impedance stiffness E [N/m].
    pub stiffness: f64,
    /// Impedance damping D [N s/m].
    pub damping: f64,
    /// Impedance (virtual) mass Md [kg]. Without a force sensor this is the slider's moving mass
    /// (the EE body's mass is set to it); absent: the URDF's mass.
    pub mass: Option<f64>,
    /// Realise Md with an axial force sensor instead of changing the moving mass.
    pub force_sensor: bool,
    /// The setpoint lambda0 [m] (the slider starts there, at rest); positive extends it.
    pub setpoint: f64,
    /// End-stop spring beyond the stroke limits [N/m].
    pub end_stop_stiffness: f64,
    /// End-stop damper beyond the stroke limits [N s/m].
    pub end_stop_damping: f64,
}

impl Default for SliderSection {
    fn default() -> Self {
        SliderSection {
            stiffness: 40.0,
            damping: 500.0,
            mass: None,
            force_sensor: false,
            setpoint: 0.0,
            end_stop_stiffness: 1e5,
            end_stop_damping: 100.0,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelBasedSection {
    /// Desired inertia Md, diagonal in the dominant-direction frame A (3 linear [kg], 3 angular [kg m^2]).
    pub mass: [f64; 6],
    /// Desired damping D in A (linear [N s/m], angular [N m s/rad]).
    pub damping: [f64; 6],
    /// Desired stiffness E in A (linear [N/m], angular [N m/rad]).
    pub stiffness: [f64; 6],
    /// Scale factors on Md, D and E (sweep axes).
    pub mass_scale: f64,
    pub damping_scale: f64,
    pub stiffness_scale: f64,
    /// Self-motion damping K_n [N m s/rad].
    pub nullspace_damping: f64,
}

impl Default for ModelBasedSection {
    fn default() -> Self {
        ModelBasedSection {
            mass: [19.25, 19.25, 19.25, 10.0, 10.0, 10.0],
            damping: [500.0; 6],
            stiffness: [5000.0, 5000.0, 1000.0, 5000.0, 5000.0, 1000.0],
            mass_scale: 1.0,
            damping_scale: 1.0,
            stiffness_scale: 1.0,
            nullspace_damping: 1.0,
        }
    }
}

/// The GJM Cartesian velocity loop of controller "prismatic".
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingSection {
    /// G_thetad [N m s/rad].
    pub joint_gain: f64,
    /// G_ee [1/s].
    pub pose_gain: f64,
    /// Add J_W+ xd0 to the commanded joint rates.
    pub velocity_feedforward: bool,
}

impl Default for TrackingSection {
    fn default() -> Self {
        TrackingSection {
            joint_gain: 150.0,
            pose_gain: 100.0,
            velocity_feedforward: false,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSection {
    /// Damping of the pseudo-inverse lambda_dls.
    pub dls_damping: f64,
    /// Zero-order-hold control period [s]; absent: every step.
    pub period: Option<f64>,
}

impl ControlSection {
    /// Integration steps per control update at step `dt` [s]: the period rounded to whole
    /// steps, at least one.
    pub fn steps_per_update(&self, dt: f64) -> u64 {
        self.period.map_or(1, |p| ((p / dt).round() as u64).max(1))
    }
}

impl Default for ControlSection {
    fn default() -> Self {
        ControlSection {
            dls_damping: 1e-3,
            period: None,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorSection {
    /// Time step [s].
    pub dt: f64,
}

impl Default for IntegratorSection {
    fn default() -> Self {
        IntegratorSection { dt: 1e-4 }
    }
}

/// Bounds past which an instance is stopped as diverged or singular.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsSection {
    /// Largest joint rate [rad/s] (revolute) before the run counts as diverged.
    pub max_joint_rate: f64,
    /// Largest condition number of the 6 x n GJM before the run counts as singular.
    pub max_condition_number: f64,
}

impl Default for LimitsSection {
    fn default() -> Self {
        LimitsSection {
            max_joint_rate: 10.0,
            max_condition_number: 1000.0,
        }
    }
}

impl Scenario {
    /// Whether any capture-phase option is set: capture, an impedance schedule, sensor models or
    /// actuator models (each off by default). An instance without any runs on the step compiled
    /// without them.
    pub fn uses_options(&self) -> bool {
        self.capture.enabled
            || !self.schedule.is_empty()
            || self.sensors.any()
            || self.actuators != ActuatorsSection::default()
    }

    /// Approach duration T = (gap + overshoot) / speed [s].
    pub fn approach_duration(&self) -> f64 {
        (self.approach.gap + self.approach.overshoot) / self.approach.speed
    }

    /// Run duration T + t_hold [s].
    pub fn duration(&self) -> f64 {
        self.approach_duration() + self.approach.hold_time
    }

    /// Number of integration steps.
    pub fn steps(&self) -> u64 {
        (self.duration() / self.integrator.dt).round() as u64
    }

    /// Parse a scenario from TOML text; `file` names it in errors.
    /// Every problem of the file is reported at once: unknown keys, wrong types and
    /// unphysical values together.
    pub fn from_toml(text: &str, file: &str) -> Result<Scenario, InputErrors> {
        let parsed = crate::error::parse_toml::<Scenario>(text, file, None)?;
        let mut errors = parsed.errors;
        if let Some(scenario) = &parsed.value {
            errors.extend(scenario.validate(text, file));
            if errors.is_empty() {
                errors.extend(scenario.unintended(text, file));
            }
        }
        match parsed.value {
            Some(scenario) if errors.is_empty() => Ok(scenario),
            _ => Err(InputErrors(errors)),
        }
    }

    /// Load a scenario file; the URDF path is made relative to the file's folder.
    pub fn load(path: &Path) -> Result<Scenario, InputErrors> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            InputErrors(vec![InputError {
                file: file.clone(),
                line: None,
                column: None,
                key: None,
                message: format!("cannot read the scenario file: {e}"),
            }])
        })?;
        let mut scenario = Scenario::from_toml(&text, &file)?;
        scenario.resolve_paths(path.parent().unwrap_or(Path::new(".")));
        Ok(scenario)
    }

    /// Make the URDF path relative to `dir`, the scenario file's folder.
    pub fn resolve_paths(&mut self, dir: &Path) {
        if self.robot.urdf.is_relative() {
            self.robot.urdf = dir.join(&self.robot.urdf);
        }
    }

    /// What a scenario file as written surely did not mean, on top of [`Scenario::validate`]:
    /// a time step past [`MAX_DT`] or a run of fewer than [`MIN_STEPS`] steps, a gripper
    /// closing time or a phase trigger later than the run's end. Checked on files (a run's
    /// scenario, a sweep's or study's base) only: an instance of a sweep whose axis makes a
    /// phase late is a run where it does not fire, which is an answer.
    pub fn unintended(&self, text: &str, file: &str) -> Vec<InputError> {
        let mut errors = Vec::new();
        let mut check = |ok: bool, key: &str, message: String| {
            if !ok {
                errors.push(InputError::at_key(file, text, key, message));
            }
        };
        let dt = self.integrator.dt;
        if !(dt > 0.0 && self.approach.speed > 0.0) {
            return errors;
        }
        let duration = self.duration();
        let steps = duration / dt;
        check(
            dt <= MAX_DT,
            "integrator.dt",
            format!(
                "expected a time step of at most {MAX_DT} s (the default is {:e} s: the contact, the slider and the controllers need steps well below their time constants), got {dt}",
                IntegratorSection::default().dt
            ),
        );
        if dt <= MAX_DT && steps >= 0.5 {
            check(
                steps >= MIN_STEPS as f64,
                "integrator.dt",
                format!(
                    "the run would take {} steps ({duration:.3e} s at integrator.dt = {dt:e} s); expected at least {MIN_STEPS} (a smaller time step)",
                    steps.round()
                ),
            );
        }
        let c = &self.capture;
        check(
            !c.enabled || c.closing_time.is_nan() || c.closing_time < duration,
            "capture.closing_time",
            format!(
                "a closing time of {} s can never complete: the run lasts {duration:.4} s",
                c.closing_time
            ),
        );
        for (k, phase) in self.schedule.iter().enumerate() {
            let key = |f: &str| format!("schedule[{k}].{f}");
            if phase.trigger == Trigger::Time {
                check(
                    !phase.at.is_some_and(|t| t > duration),
                    &key("at"),
                    format!(
                        "a phase at {} s can never fire: the run lasts {duration:.4} s",
                        phase.at.unwrap_or(0.0)
                    ),
                );
            }
            if phase.trigger == Trigger::Capture {
                check(
                    phase.delay.is_nan() || phase.delay < duration,
                    &key("delay"),
                    format!(
                        "a phase {} s after the capture can never fire: the run lasts {duration:.4} s",
                        phase.delay
                    ),
                );
            }
        }
        errors
    }

    /// Every unphysical value, each with its key and, where the text holds it, its line.
    ///
    /// One function per section checks it; they run in this order, which is the order the
    /// errors are reported in (a few sections are checked in two parts, where a check of
    /// theirs was always reported after another section's).
    pub fn validate(&self, text: &str, file: &str) -> Vec<InputError> {
        let mut c = Checks::new(text, file);
        self.validate_run(&mut c);
        self.validate_initial_motion(&mut c);
        self.validate_controllers_unique(&mut c);
        self.validate_robot(&mut c);
        self.validate_links(&mut c);
        self.validate_target(&mut c);
        self.validate_approach(&mut c);
        self.validate_contact(&mut c);
        self.validate_slider(&mut c);
        self.validate_model_based(&mut c);
        self.validate_tracking(&mut c);
        self.validate_control(&mut c);
        self.validate_integrator(&mut c);
        self.validate_step_count(&mut c);
        self.validate_limits(&mut c);
        self.validate_slider_setpoint(&mut c);
        self.validate_capture(&mut c);
        self.validate_schedule(&mut c);
        self.validate_sensors(&mut c);
        self.validate_actuators(&mut c);
        c.errors
    }

    /// `[run]`: a positive trace rate and at least one controller.
    fn validate_run(&self, c: &mut Checks<'_>) {
        let r = &self.run;
        c.check(
            positive(r.trace_rate),
            "run.trace_rate",
            format!("expected a positive rate in Hz, got {}", r.trace_rate),
        );
        c.check(
            !r.controllers.is_empty(),
            "run.controllers",
            "expected at least one controller".into(),
        );
    }

    /// The initial state of robot and target (`[robot]`'s angles, rates and base velocities,
    /// `[target]`'s velocities and offset): finite numbers, and the target's initial velocity
    /// given in one form only.
    fn validate_initial_motion(&self, c: &mut Checks<'_>) {
        let (r, t) = (&self.robot, &self.target);
        c.check(
            all_finite(&r.joint_angles_deg),
            "robot.joint_angles_deg",
            "expected finite angles in degrees".into(),
        );
        for (key, values) in [
            ("robot.joint_rates_deg_s", &r.joint_rates_deg_s[..]),
            ("robot.base_velocity", &r.base_velocity[..]),
            (
                "robot.base_angular_rate_deg_s",
                &r.base_angular_rate_deg_s[..],
            ),
            ("target.velocity", &t.velocity[..]),
            (
                "target.angular_velocity_deg_s",
                &t.angular_velocity_deg_s[..],
            ),
            ("target.lateral_offset", &t.lateral_offset[..]),
            ("target.closing_speed", t.closing_speed.as_slice()),
            ("target.lateral_speed_x", t.lateral_speed_x.as_slice()),
            ("target.lateral_speed_y", t.lateral_speed_y.as_slice()),
        ] {
            c.check(
                all_finite(values),
                key,
                "expected finite numbers (no nan or inf)".into(),
            );
        }
        c.check(
            !t.velocity_in_frame_a() || t.velocity == [0.0; 3],
            "target.velocity",
            "give the target's initial velocity either in I (target.velocity) or in frame A \
             (target.closing_speed, lateral_speed_x, lateral_speed_y), not both"
                .into(),
        );
    }

    /// `run.controllers`: no controller listed twice.
    fn validate_controllers_unique(&self, c: &mut Checks<'_>) {
        let controllers = &self.run.controllers;
        for (i, k) in controllers.iter().enumerate() {
            c.check(
                !controllers[..i].contains(k),
                "run.controllers",
                format!("controller `{}` is listed twice", k.name()),
            );
        }
    }

    /// `[robot]` but its links: one rate per joint angle, a physical base (mass, principal
    /// moments, tilt), a finite mount offset and a positive arm mass factor.
    fn validate_robot(&self, c: &mut Checks<'_>) {
        let r = &self.robot;
        c.check(
            r.joint_rates_deg_s.is_empty() || r.joint_rates_deg_s.len() == r.joint_angles_deg.len(),
            "robot.joint_rates_deg_s",
            format!(
                "expected one rate per joint angle ({}), got {}",
                r.joint_angles_deg.len(),
                r.joint_rates_deg_s.len()
            ),
        );
        if let Some(m) = r.base.mass {
            c.check(
                positive(m),
                "robot.base.mass",
                format!("expected a positive mass in kg, got {m}"),
            );
        }
        let moments = [
            ("x", r.base.inertia.x),
            ("y", r.base.inertia.y),
            ("z", r.base.inertia.z),
        ];
        for (axis, value) in moments {
            if let Some(i) = value {
                c.check(
                    positive(i),
                    &format!("robot.base.inertia.{axis}"),
                    format!("expected a positive moment of inertia in kg m^2, got {i}"),
                );
            }
        }
        if let (Some(x), Some(y), Some(z)) = (r.base.inertia.x, r.base.inertia.y, r.base.inertia.z)
        {
            c.check(
                crate::model::principal_moments_physical([x, y, z]),
                "robot.base.inertia",
                format!(
                    "the principal moments {x}, {y}, {z} break the triangle inequality (each must be at most the sum of the other two)"
                ),
            );
        }
        c.check(
            all_finite(&r.base.inertia_tilt_deg),
            "robot.base.inertia_tilt_deg",
            "expected a finite rotation vector in degrees".into(),
        );
        c.check(
            all_finite(&r.mount.offset),
            "robot.mount.offset",
            "expected a finite offset in m".into(),
        );
        c.check(
            positive(r.arm.mass_scale),
            "robot.arm.mass_scale",
            format!("expected a positive factor, got {}", r.arm.mass_scale),
        );
    }

    /// `[robot.links.K]`: K a link number, a positive mass and inertia factor, a finite
    /// centre-of-mass offset.
    fn validate_links(&self, c: &mut Checks<'_>) {
        for (key, link) in &self.robot.links {
            let at = |field: &str| format!("robot.links.{key}.{field}");
            let number = key.parse::<usize>().ok();
            c.check(
                number.is_some_and(|k| (1..=crate::model::MAX_REVOLUTE).contains(&k)),
                &format!("robot.links.{key}"),
                format!(
                    "expected a link number from 1 to {}, got `{key}`",
                    crate::model::MAX_REVOLUTE
                ),
            );
            if let Some(m) = link.mass {
                c.check(
                    positive(m),
                    &at("mass"),
                    format!("expected a positive mass in kg, got {m}"),
                );
            }
            c.check(
                positive(link.inertia_scale),
                &at("inertia_scale"),
                format!("expected a positive factor, got {}", link.inertia_scale),
            );
            c.check(
                all_finite(&link.com_offset),
                &at("com_offset"),
                "expected a finite offset in m".into(),
            );
        }
    }

    /// `[target]` but its initial motion: a positive mass and radius.
    fn validate_target(&self, c: &mut Checks<'_>) {
        let t = &self.target;
        c.check(
            positive(t.mass),
            "target.mass",
            format!("expected a positive mass in kg, got {}", t.mass),
        );
        c.check(
            positive(t.radius),
            "target.radius",
            format!("expected a positive radius in m, got {}", t.radius),
        );
    }

    /// `[approach]`: a virtual trajectory that moves, at a positive speed, and a hold time
    /// >= 0.
    fn validate_approach(&self, c: &mut Checks<'_>) {
        let a = &self.approach;
        c.check(
            non_negative(a.gap),
            "approach.gap",
            format!("expected a gap >= 0 m, got {}", a.gap),
        );
        c.check(
            a.overshoot.is_finite(),
            "approach.overshoot",
            "expected a finite overshoot in m".into(),
        );
        c.check(
            a.gap + a.overshoot > 0.0,
            "approach.overshoot",
            "expected gap + overshoot > 0: the virtual trajectory must move".into(),
        );
        c.check(
            positive(a.speed),
            "approach.speed",
            format!("expected a positive speed in m/s, got {}", a.speed),
        );
        c.check(
            non_negative(a.hold_time),
            "approach.hold_time",
            format!("expected a hold time >= 0 s, got {}", a.hold_time),
        );
    }

    /// `[contact]`: a positive stiffness and friction velocity, damping and friction >= 0.
    fn validate_contact(&self, c: &mut Checks<'_>) {
        let k = &self.contact;
        c.check(
            positive(k.stiffness),
            "contact.stiffness",
            format!("expected a positive stiffness, got {}", k.stiffness),
        );
        c.check(
            non_negative(k.damping),
            "contact.damping",
            format!("expected damping >= 0, got {}", k.damping),
        );
        c.check(
            non_negative(k.friction),
            "contact.friction",
            format!("expected a friction coefficient >= 0, got {}", k.friction),
        );
        c.check(
            positive(k.friction_velocity),
            "contact.friction_velocity",
            "expected a positive speed in m/s".into(),
        );
    }

    /// `[slider]` but its setpoint ([`Scenario::validate_slider_setpoint`]): E, D and the end
    /// stop's stiffness and damping >= 0, a positive mass.
    fn validate_slider(&self, c: &mut Checks<'_>) {
        let sl = &self.slider;
        c.check(
            non_negative(sl.stiffness),
            "slider.stiffness",
            format!("expected E >= 0, got {}", sl.stiffness),
        );
        c.check(
            non_negative(sl.damping),
            "slider.damping",
            format!("expected D >= 0, got {}", sl.damping),
        );
        if let Some(m) = sl.mass {
            c.check(
                positive(m),
                "slider.mass",
                format!("expected a positive mass in kg, got {m}"),
            );
        }
        c.check(
            non_negative(sl.end_stop_stiffness),
            "slider.end_stop_stiffness",
            "expected a stiffness >= 0".into(),
        );
        c.check(
            non_negative(sl.end_stop_damping),
            "slider.end_stop_damping",
            "expected a damping >= 0".into(),
        );
    }

    /// `[model_based]`: a positive target inertia, damping and stiffness >= 0, each of the six
    /// entries and each factor.
    fn validate_model_based(&self, c: &mut Checks<'_>) {
        let mb = &self.model_based;
        c.check(
            mb.mass.iter().all(|&x| positive(x)),
            "model_based.mass",
            "expected six positive entries".into(),
        );
        c.check(
            mb.damping.iter().all(|&x| non_negative(x)),
            "model_based.damping",
            "expected six entries >= 0".into(),
        );
        c.check(
            mb.stiffness.iter().all(|&x| non_negative(x)),
            "model_based.stiffness",
            "expected six entries >= 0".into(),
        );
        c.check(
            positive(mb.mass_scale),
            "model_based.mass_scale",
            "expected a positive factor".into(),
        );
        c.check(
            non_negative(mb.damping_scale),
            "model_based.damping_scale",
            "expected a factor >= 0".into(),
        );
        c.check(
            non_negative(mb.stiffness_scale),
            "model_based.stiffness_scale",
            "expected a factor >= 0".into(),
        );
        c.check(
            non_negative(mb.nullspace_damping),
            "model_based.nullspace_damping",
            "expected K_n >= 0".into(),
        );
    }

    /// `[tracking]`: gains >= 0.
    fn validate_tracking(&self, c: &mut Checks<'_>) {
        c.check(
            non_negative(self.tracking.joint_gain),
            "tracking.joint_gain",
            "expected a gain >= 0".into(),
        );
        c.check(
            non_negative(self.tracking.pose_gain),
            "tracking.pose_gain",
            "expected a gain >= 0".into(),
        );
    }

    /// `[control]` but its period (checked with the time step,
    /// [`Scenario::validate_integrator`]): a positive damped-least-squares damping.
    fn validate_control(&self, c: &mut Checks<'_>) {
        c.check(
            positive(self.control.dls_damping),
            "control.dls_damping",
            "expected a positive damping".into(),
        );
    }

    /// `[integrator]`: a positive time step; and `control.period`, at least one step.
    fn validate_integrator(&self, c: &mut Checks<'_>) {
        let dt = self.integrator.dt;
        c.check(
            positive(dt),
            "integrator.dt",
            format!("expected a positive time step in s, got {dt}"),
        );
        if let Some(p) = self.control.period {
            c.check(
                positive(p) && p + 1e-12 >= dt,
                "control.period",
                format!("expected a period >= integrator.dt, got {p}"),
            );
        }
    }

    /// The number of steps: at least one, at most [`MAX_STEPS`] (blaming the time step where
    /// the duration itself is reasonable at the default step, else the duration's part).
    /// Nothing where the time step or the approach speed is itself wrong.
    fn validate_step_count(&self, c: &mut Checks<'_>) {
        let dt = self.integrator.dt;
        if !(positive(dt) && positive(self.approach.speed)) {
            return;
        }
        let duration = self.duration();
        let steps = duration / dt;
        let key = if duration / IntegratorSection::default().dt <= MAX_STEPS as f64 {
            "integrator.dt"
        } else if self.approach.hold_time >= self.approach_duration() {
            "approach.hold_time"
        } else {
            "approach.speed"
        };
        c.check(
            steps <= MAX_STEPS as f64,
            key,
            format!(
                "the run would take {steps:.3e} steps ({duration:.3e} s at integrator.dt = {dt:e} s); expected at most {MAX_STEPS:.0e} steps"
            ),
        );
        c.check(
            steps >= 0.5,
            "approach.hold_time",
            format!(
                "the run would take 0 steps ({duration:.3e} s at integrator.dt = {dt:e} s); expected at least 1"
            ),
        );
    }

    /// `[limits]`: a positive joint rate bound, a condition number bound > 1.
    fn validate_limits(&self, c: &mut Checks<'_>) {
        c.check(
            positive(self.limits.max_joint_rate),
            "limits.max_joint_rate",
            "expected a positive rate in rad/s".into(),
        );
        c.check(
            self.limits.max_condition_number > 1.0,
            "limits.max_condition_number",
            "expected a bound > 1".into(),
        );
    }

    /// `slider.setpoint`: finite.
    fn validate_slider_setpoint(&self, c: &mut Checks<'_>) {
        let x = self.slider.setpoint;
        c.check(
            x.is_finite(),
            "slider.setpoint",
            format!("expected a finite setpoint in m, got {x}"),
        );
    }

    /// `[capture]`: a positive closing time, grasp stiffness and damping >= 0, a grasp only
    /// with capture.
    fn validate_capture(&self, c: &mut Checks<'_>) {
        let cp = &self.capture;
        c.check(
            positive(cp.closing_time),
            "capture.closing_time",
            format!(
                "expected a positive closing time in s, got {}",
                cp.closing_time
            ),
        );
        c.check(
            non_negative(cp.grasp_stiffness),
            "capture.grasp_stiffness",
            format!(
                "expected a stiffness >= 0 in N/m, got {}",
                cp.grasp_stiffness
            ),
        );
        c.check(
            non_negative(cp.grasp_damping),
            "capture.grasp_damping",
            format!("expected a damping >= 0 in N s/m, got {}", cp.grasp_damping),
        );
        c.check(
            !cp.grasp || cp.enabled,
            "capture.grasp",
            "a grasp needs capture.enabled = true".into(),
        );
    }

    /// `[[schedule]]`: at most [`MAX_PHASES`] phases, each checked in turn (its trigger, its
    /// setpoint, its name, its impedance).
    fn validate_schedule(&self, c: &mut Checks<'_>) {
        c.check(
            self.schedule.len() <= MAX_PHASES,
            "schedule",
            format!(
                "expected at most {MAX_PHASES} phases, got {}",
                self.schedule.len()
            ),
        );
        for (k, phase) in self.schedule.iter().enumerate() {
            self.validate_phase_trigger(k, phase, c);
            validate_phase_setpoint(k, phase, c);
            self.validate_phase_name(k, phase, c);
            self.validate_phase_impedance(k, phase, c);
        }
    }

    /// Phase `k`'s trigger (the value it needs; a `capture` trigger needs capture), its delay
    /// and its ramp, >= 0.
    fn validate_phase_trigger(&self, k: usize, phase: &Phase, c: &mut Checks<'_>) {
        let key = |f: &str| phase_key(k, f);
        match phase.trigger {
            Trigger::Time => c.check(
                phase.at.is_some_and(non_negative),
                &key("at"),
                format!(
                    "a `time` trigger needs `at`, a time >= 0 in s, got {:?}",
                    phase.at
                ),
            ),
            Trigger::Gap => c.check(
                phase.gap.is_some_and(f64::is_finite),
                &key("gap"),
                format!(
                    "a `gap` trigger needs `gap`, a finite gap in m, got {:?}",
                    phase.gap
                ),
            ),
            Trigger::Capture => c.check(
                self.capture.enabled,
                &key("trigger"),
                "a `capture` trigger needs capture.enabled = true".into(),
            ),
        }
        c.check(
            non_negative(phase.delay),
            &key("delay"),
            format!("expected a delay >= 0 in s, got {}", phase.delay),
        );
        c.check(
            non_negative(phase.ramp),
            &key("ramp"),
            format!("expected a ramp duration >= 0 in s, got {}", phase.ramp),
        );
    }

    /// Phase `k`'s name: a valid one, not used by an earlier phase.
    fn validate_phase_name(&self, k: usize, phase: &Phase, c: &mut Checks<'_>) {
        let Some(name) = &phase.name else {
            return;
        };
        let valid = !name.is_empty()
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !name.chars().all(|c| c.is_ascii_digit());
        c.check(
            valid,
            &phase_key(k, "name"),
            format!("expected a name of letters, digits and `_`, not all digits, got `{name}`"),
        );
        c.check(
            !self.schedule[..k]
                .iter()
                .any(|p| p.name.as_ref() == Some(name)),
            &phase_key(k, "name"),
            format!("phase name `{name}` is used by an earlier phase"),
        );
    }

    /// Phase `k`'s impedance: stiffness, damping and their factors >= 0, a positive mass and
    /// mass factor; a scheduled factor needs a positive initial one, a scheduled slider mass
    /// the force sensor.
    fn validate_phase_impedance(&self, k: usize, phase: &Phase, c: &mut Checks<'_>) {
        let key = |f: &str| phase_key(k, f);
        for (name, value) in [
            ("stiffness", phase.stiffness),
            ("damping", phase.damping),
            ("damping_scale", phase.damping_scale),
            ("stiffness_scale", phase.stiffness_scale),
        ] {
            if let Some(x) = value {
                c.check(
                    non_negative(x),
                    &key(name),
                    format!("expected a value >= 0, got {x}"),
                );
            }
        }
        for (name, value) in [("mass", phase.mass), ("mass_scale", phase.mass_scale)] {
            if let Some(x) = value {
                c.check(
                    positive(x),
                    &key(name),
                    format!("expected a positive value, got {x}"),
                );
            }
        }
        for (name, value, initial) in [
            (
                "damping_scale",
                phase.damping_scale,
                self.model_based.damping_scale,
            ),
            (
                "stiffness_scale",
                phase.stiffness_scale,
                self.model_based.stiffness_scale,
            ),
        ] {
            if value.is_some() {
                c.check(
                    positive(initial),
                    &key(name),
                    format!(
                        "a scheduled {name} is relative to model_based.{name}, which must then be > 0 (got {initial})"
                    ),
                );
            }
        }
        if phase.mass.is_some() {
            c.check(
                self.slider.force_sensor,
                &key("mass"),
                "a scheduled slider mass Md needs slider.force_sensor = true (without it Md is the moving mass)".into(),
            );
        }
    }

    /// `[sensors]`: noises, resolutions and cut-off frequencies >= 0, finite biases.
    fn validate_sensors(&self, c: &mut Checks<'_>) {
        let sn = &self.sensors;
        for (name, value) in [
            ("sensors.joint_noise_deg", sn.joint_noise_deg),
            ("sensors.joint_resolution_deg", sn.joint_resolution_deg),
            ("sensors.slider_noise", sn.slider_noise),
            ("sensors.slider_resolution", sn.slider_resolution),
            ("sensors.joint_rate_noise_deg_s", sn.joint_rate_noise_deg_s),
            ("sensors.slider_rate_noise", sn.slider_rate_noise),
            ("sensors.rate_cutoff_hz", sn.rate_cutoff_hz),
            ("sensors.force_noise", sn.force_noise),
            ("sensors.torque_noise", sn.torque_noise),
            ("sensors.force_cutoff_hz", sn.force_cutoff_hz),
            ("sensors.attitude_noise_deg", sn.attitude_noise_deg),
            ("sensors.rate_noise_deg_s", sn.rate_noise_deg_s),
        ] {
            c.check(
                non_negative(value),
                name,
                format!("expected a value >= 0, got {value}"),
            );
        }
        c.check(
            sn.force_bias
                .iter()
                .chain(&sn.torque_bias)
                .all(|x| x.is_finite()),
            "sensors.force_bias",
            "expected finite biases in N and N m".into(),
        );
    }

    /// `[actuators]`: positive torque and force limits, given in one form, at most one per
    /// revolute joint; a delay of at most [`MAX_DELAY`] control periods.
    fn validate_actuators(&self, c: &mut Checks<'_>) {
        let a = &self.actuators;
        if let Some(x) = a.torque_limit {
            c.check(
                positive(x),
                "actuators.torque_limit",
                format!("expected a positive torque in N m, got {x}"),
            );
        }
        c.check(
            a.torque_limits.iter().all(|&x| positive(x)),
            "actuators.torque_limits",
            "expected positive torques in N m".into(),
        );
        c.check(
            a.torque_limit.is_none() || a.torque_limits.is_empty(),
            "actuators.torque_limits",
            "give either torque_limit (one limit for every revolute joint) or torque_limits (one per joint), not both".into(),
        );
        c.check(
            a.torque_limits.len() <= crate::model::MAX_REVOLUTE,
            "actuators.torque_limits",
            format!(
                "expected at most {} limits (one per revolute joint), got {}",
                crate::model::MAX_REVOLUTE,
                a.torque_limits.len()
            ),
        );
        if let Some(x) = a.slider_force_limit {
            c.check(
                positive(x),
                "actuators.slider_force_limit",
                format!("expected a positive force in N, got {x}"),
            );
        }
        c.check(
            a.delay_periods as usize <= MAX_DELAY,
            "actuators.delay_periods",
            format!(
                "expected at most {MAX_DELAY} control periods, got {}",
                a.delay_periods
            ),
        );
    }
}

/// Phase `k`'s slider setpoint: finite where it is a value.
fn validate_phase_setpoint(k: usize, phase: &Phase, c: &mut Checks<'_>) {
    if let Some(Setpoint::Value(x)) = phase.setpoint {
        c.check(
            x.is_finite(),
            &phase_key(k, "setpoint"),
            format!("expected a finite setpoint in m or \"hold\", got {x}"),
        );
    }
}

/// The key of field `field` of phase `k` of the schedule.
fn phase_key(k: usize, field: &str) -> String {
    format!("schedule[{k}].{field}")
}

/// A finite number > 0.
fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// A finite number >= 0.
fn non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

/// Whether every number of `values` is finite (true for none).
fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|x| x.is_finite())
}

/// The problems [`Scenario::validate`] has found so far, each at its key's line in the file's
/// text where the text holds the key.
struct Checks<'a> {
    text: &'a str,
    file: &'a str,
    errors: Vec<InputError>,
}

impl<'a> Checks<'a> {
    fn new(text: &'a str, file: &'a str) -> Self {
        Checks {
            text,
            file,
            errors: Vec::new(),
        }
    }

    /// Record a problem at `key`, `message` saying what was expected, unless `ok`.
    fn check(&mut self, ok: bool, key: &str, message: String) {
        if !ok {
            self.errors
                .push(InputError::at_key(self.file, self.text, key, message));
        }
    }
}

pub use crate::error::toml_error;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_spec_default() {
        let s = Scenario::from_toml("", "x.toml").unwrap();
        assert_eq!(s, Scenario::default());
        assert!((s.approach_duration() - 15.0).abs() < 1e-12);
        assert_eq!(s.steps(), 200_000);
    }

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let text = "[target]\nmass = 10.0\nmas = 3\n";
        let e = Scenario::from_toml(text, "x.toml").unwrap_err();
        let e = &e.0[0];
        assert_eq!(e.file, "x.toml");
        assert_eq!(e.line, Some(3));
        assert_eq!(e.key.as_deref(), Some("target.mas"));
    }

    #[test]
    fn all_unphysical_values_are_reported_together() {
        let text = "[target]\nmass = -1.0\nradius = 0.0\n[integrator]\ndt = 0.0\n";
        let e = Scenario::from_toml(text, "x.toml").unwrap_err();
        let keys: Vec<_> = e.0.iter().map(|e| e.key.clone().unwrap()).collect();
        assert_eq!(keys, ["target.mass", "target.radius", "integrator.dt"]);
        assert_eq!(e.0[0].line, Some(2));
        assert_eq!(e.0[2].line, Some(5));
    }

    #[test]
    fn errors_come_in_the_order_of_the_sections_checks() {
        let mut s = Scenario::default();
        s.run.trace_rate = 0.0;
        s.robot.joint_angles_deg[0] = f64::NAN;
        s.run.controllers = vec![ControllerKind::ModelBased, ControllerKind::ModelBased];
        s.robot.arm.mass_scale = 0.0;
        s.robot.links.insert(
            "1".into(),
            LinkSection {
                inertia_scale: 0.0,
                ..LinkSection::default()
            },
        );
        s.target.mass = 0.0;
        s.approach.hold_time = 1e9;
        s.contact.damping = -1.0;
        s.slider.damping = -1.0;
        s.model_based.mass_scale = 0.0;
        s.tracking.pose_gain = -1.0;
        s.control.dls_damping = 0.0;
        s.control.period = Some(s.integrator.dt / 10.0);
        s.limits.max_condition_number = 1.0;
        s.slider.setpoint = f64::NAN;
        s.capture.grasp = true;
        s.schedule = vec![Phase::new(Trigger::Time)];
        s.sensors.force_noise = -1.0;
        s.actuators.delay_periods = MAX_DELAY as u32 + 1;
        let keys: Vec<_> = s
            .validate("", "x.toml")
            .into_iter()
            .map(|e| e.key.unwrap())
            .collect();
        // The order of `validate`'s calls: `run.controllers`' duplicates after the initial
        // motion, `control.period` and the step count after `integrator.dt`, `slider.setpoint`
        // after `[limits]`.
        assert_eq!(
            keys,
            [
                "run.trace_rate",
                "robot.joint_angles_deg",
                "run.controllers",
                "robot.arm.mass_scale",
                "robot.links.1.inertia_scale",
                "target.mass",
                "contact.damping",
                "slider.damping",
                "model_based.mass_scale",
                "tracking.pose_gain",
                "control.dls_damping",
                "control.period",
                "approach.hold_time",
                "limits.max_condition_number",
                "slider.setpoint",
                "capture.grasp",
                "schedule[0].at",
                "sensors.force_noise",
                "actuators.delay_periods",
            ]
        );
    }
}
