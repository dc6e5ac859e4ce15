//! The reference in `docs/`, generated from the code: every section and key of scenario, sweep,
//! optimisation and sensitivity files (`docs/config.md`), every column of the output tables
//! (`docs/tables.md`) and the runs table's metrics (`docs/metrics.md`, from
//! [`crate::sim::metric_catalogue`]). `ffsweep docs` writes them; a unit test keeps the
//! committed files equal to [`files`] and the schema below equal to the parsers.
//!
//! Where a key's default is a value of the code (a `Default` impl or a serde default), the
//! reference takes it from the code: the parser reads a minimal file ([`Section::probe`]) and
//! the parsed structure is written back as TOML. Only keys without a value of their own (an
//! optional key, a key whose default depends on the rest of the file) carry a default in
//! words here.

use crate::sim::scenario::Scenario;
use crate::sweep::params::{self, Domain};
use std::fmt::Write as _;

/// One key of a config section.
pub struct Key {
    /// The key as written in TOML.
    pub name: &'static str,
    /// Its TOML type, in words.
    pub ty: &'static str,
    /// Its unit (empty: none).
    pub unit: &'static str,
    /// The values it may take.
    pub range: &'static str,
    /// The default in words, only for a key the code gives no value of its own (absent: the
    /// code's value).
    pub default: Option<&'static str>,
    /// What it is.
    pub meaning: &'static str,
}

/// Which parser reads a section.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    Scenario,
    Sweep,
    Optimize,
    Sensitivity,
}

impl FileKind {
    /// Parse `text` with this kind's parser (serde only, no validation) and write the parsed
    /// structure back as TOML: every key the code gives a value, with that value.
    pub fn parse(self, text: &str) -> Result<toml::Value, String> {
        fn back<T: serde::de::DeserializeOwned + serde::Serialize>(
            text: &str,
        ) -> Result<toml::Value, String> {
            let parsed: T = toml::from_str(text).map_err(|e| e.message().to_string())?;
            toml::Value::try_from(parsed).map_err(|e| e.to_string())
        }
        match self {
            FileKind::Scenario => back::<Scenario>(text),
            FileKind::Sweep => back::<crate::sweep::config::SweepFile>(text),
            FileKind::Optimize => back::<crate::study::config::OptimizeFile>(text),
            FileKind::Sensitivity => back::<crate::study::config::SensitivityFile>(text),
        }
    }
}

/// One table of a config file.
pub struct Section {
    pub file: FileKind,
    /// Its TOML header, e.g. `[slider]` or `[[axes]]` (empty: the file's top level).
    pub header: &'static str,
    /// A minimal file whose text ends inside this table (a key written after it lands in the
    /// table): the parser's defaults are read from it.
    pub probe: &'static str,
    /// Where the table is in the parsed file (dotted; a number indexes an array).
    pub path: &'static str,
    /// What the section is.
    pub meaning: &'static str,
    pub keys: &'static [Key],
}

macro_rules! key {
    ($name:literal, $ty:literal, $unit:literal, $range:literal, $meaning:literal) => {
        Key {
            name: $name,
            ty: $ty,
            unit: $unit,
            range: $range,
            default: None,
            meaning: $meaning,
        }
    };
    ($name:literal, $ty:literal, $unit:literal, $range:literal, default $default:literal, $meaning:literal) => {
        Key {
            name: $name,
            ty: $ty,
            unit: $unit,
            range: $range,
            default: Some($default),
            meaning: $meaning,
        }
    };
}

/// Every section of every config file, in the order of the reference.
pub static SECTIONS: &[Section] = &[
    Section {
        file: FileKind::Scenario,
        header: "",
        probe: "",
        path: "",
        meaning: "A scenario file: every key has a default, so an empty file is the paper's case.",
        keys: &[
            key!("run", "table", "", "", default "see `[run]`", "what `ffsweep run` does"),
            key!("robot", "table", "", "", default "see `[robot]`", "the arm, its initial state and mass properties"),
            key!("target", "table", "", "", default "see `[target]`", "the target sphere"),
            key!("approach", "table", "", "", default "see `[approach]`", "the virtual trajectory"),
            key!("contact", "table", "", "", default "see `[contact]`", "the contact law"),
            key!("slider", "table", "", "", default "see `[slider]`", "the compliant prismatic stage"),
            key!("model_based", "table", "", "", default "see `[model_based]`", "the Cartesian impedance of controllers `model_based` and `admittance`"),
            key!("tracking", "table", "", "", default "see `[tracking]`", "the GJM velocity loop of controller `prismatic`"),
            key!("control", "table", "", "", default "see `[control]`", "the pseudo-inverse and the control period"),
            key!("integrator", "table", "", "", default "see `[integrator]`", "the time step"),
            key!("limits", "table", "", "", default "see `[limits]`", "when a run stops as diverged or singular"),
            key!("capture", "table", "", "", default "see `[capture]`", "the gripper and the grasp"),
            key!("sensors", "table", "", "", default "see `[sensors]`", "what the controllers measure"),
            key!("actuators", "table", "", "", default "see `[actuators]`", "torque and force limits, computation delay"),
            key!("schedule", "array of tables", "", "at most 4 phases", "the variable-impedance schedule, `[[schedule]]`"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[run]",
        probe: "[run]\n",
        path: "run",
        meaning: "What `ffsweep run` does with the scenario.",
        keys: &[
            key!("name", "string", "", "one plain folder name (letters, digits, `-`, `_`, `.`)", default "the file's stem", "name of the outputs, `results/NAME/`"),
            key!("controllers", "list of controller names", "", "distinct names of the controllers below", "controllers to run, each on the identical scenario"),
            key!("trace_rate", "float", "Hz", "> 0", "sample rate of `traces.parquet`"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[robot]",
        probe: "[robot]\n",
        path: "robot",
        meaning: "The arm: its URDF, its initial state, and changes to its mass properties.",
        keys: &[
            key!("urdf", "string (path)", "", "a URDF of 6 to 12 revolute joints then one prismatic joint with a collision sphere", "the arm's URDF, relative to the scenario file; the default (or `\"builtin:paper_arm.urdf\"`) is the built-in arm, `sweeps/paper_arm.urdf` compiled in"),
            key!("joint_angles_deg", "list of floats", "deg", "one per revolute joint", "initial joint angles"),
            key!("joint_rates_deg_s", "list of floats", "deg/s", "empty, or one per revolute joint", "initial joint rates (empty: at rest)"),
            key!("base_velocity", "[float; 3]", "m/s", "finite", "initial velocity of the base's centre of mass, in I"),
            key!("base_angular_rate_deg_s", "[float; 3]", "deg/s", "finite", "initial angular rate of the base, in I"),
            key!("zero_momentum", "bool", "", "", "replace the base twist by the one that makes the robot's momentum zero"),
            key!("base", "table", "", "", default "see `[robot.base]`", "the satellite's mass properties"),
            key!("mount", "table", "", "", default "see `[robot.mount]`", "where the arm is mounted"),
            key!("arm", "table", "", "", default "see `[robot.arm]`", "the whole arm's mass"),
            key!("links", "table of tables", "", "keys `\"1\"` to the last revolute link", default "no change", "single links' mass properties, `[robot.links.K]`"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[robot.base]",
        probe: "[robot.base]\n",
        path: "robot.base",
        meaning: "The base (satellite) mass properties; each absent value is the URDF's.",
        keys: &[
            key!("mass", "float", "kg", "> 0", default "the URDF's", "the satellite's mass"),
            key!("inertia", "table", "", "", default "see `[robot.base.inertia]`", "principal moments of inertia"),
            key!("inertia_tilt_deg", "[float; 3]", "deg", "finite", "a rotation (rotation vector) of the principal axes away from the base axes"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[robot.base.inertia]",
        probe: "[robot.base.inertia]\n",
        path: "robot.base.inertia",
        meaning: "Principal moments of inertia about the base's centre of mass, along the base axes (any subset; the others are the URDF's, whose base inertia must then be diagonal). Each must be at most the sum of the other two.",
        keys: &[
            key!("x", "float", "kg m^2", "> 0", default "the URDF's", "moment about the base's x axis"),
            key!("y", "float", "kg m^2", "> 0", default "the URDF's", "moment about the base's y axis"),
            key!("z", "float", "kg m^2", "> 0", default "the URDF's", "moment about the base's z axis"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[robot.mount]",
        probe: "[robot.mount]\n",
        path: "robot.mount",
        meaning: "The arm's mount on the base.",
        keys: &[key!("offset", "[float; 3]", "m", "finite", "offset of the mount point (joint 1's origin) from the URDF's, in the base frame")],
    },
    Section {
        file: FileKind::Scenario,
        header: "[robot.arm]",
        probe: "[robot.arm]\n",
        path: "robot.arm",
        meaning: "The whole arm.",
        keys: &[key!("mass_scale", "float", "", "> 0", "factor on every revolute link's mass and inertia, applied after the single links' changes")],
    },
    Section {
        file: FileKind::Scenario,
        header: "[robot.links.K]",
        probe: "[robot.links.1]\n",
        path: "robot.links.1",
        meaning: "One link's mass properties; K is the link's number, 1 for the body revolute joint 1 moves, up to the last revolute link (the slider body is `slider.mass`).",
        keys: &[
            key!("mass", "float", "kg", "> 0", default "the URDF's", "the link's mass"),
            key!("inertia_scale", "float", "", "> 0", "factor on its inertia about its centre of mass"),
            key!("com_offset", "[float; 3]", "m", "finite", "offset of its centre of mass from the URDF's, in the link frame"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[target]",
        probe: "[target]\n",
        path: "target",
        meaning: "The target: a solid sphere on the approach line, free-floating.",
        keys: &[
            key!("enabled", "bool", "", "", "without a target the run is a free-space tracking or drift run"),
            key!("mass", "float", "kg", "> 0", "the target's mass"),
            key!("radius", "float", "m", "> 0", "the target's radius"),
            key!("velocity", "[float; 3]", "m/s", "finite", "initial velocity in I"),
            key!("angular_velocity_deg_s", "[float; 3]", "deg/s", "finite", "initial angular velocity (tumble) in I"),
            key!("lateral_offset", "[float; 2]", "m", "finite", "offset of the target's centre from the approach line, along x_A and y_A"),
            key!("closing_speed", "float", "m/s", "finite; not with `velocity`", default "0 where any frame-A speed is given, else `velocity`", "initial velocity along -z_A, towards the robot"),
            key!("lateral_speed_x", "float", "m/s", "finite; not with `velocity`", default "as `closing_speed`", "initial velocity along x_A"),
            key!("lateral_speed_y", "float", "m/s", "finite; not with `velocity`", default "as `closing_speed`", "initial velocity along y_A"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[approach]",
        probe: "[approach]\n",
        path: "approach",
        meaning: "The virtual trajectory: a rest-to-rest quintic along the slider axis, then a hold.",
        keys: &[
            key!("gap", "float", "m", ">= 0", "initial gap between the end-effector sphere and the target"),
            key!("overshoot", "float", "m", "finite", "how far the trajectory goes into the target"),
            key!("speed", "float", "m/s", "> 0", "mean approach speed; the approach lasts (gap + overshoot) / speed"),
            key!("hold_time", "float", "s", ">= 0", "time after the approach ends"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[contact]",
        probe: "[contact]\n",
        path: "contact",
        meaning: "Hunt-Crossley contact between the end-effector sphere and the target, F_n = k delta^1.5 (1 + alpha delta_dot), never pulling.",
        keys: &[
            key!("stiffness", "float", "N/m^1.5", "> 0", "k"),
            key!("damping", "float", "s/m", ">= 0", "alpha"),
            key!("friction", "float", "", ">= 0", "Coulomb friction coefficient (0: frictionless)"),
            key!("friction_velocity", "float", "m/s", "> 0", "regularisation speed of the friction law"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[slider]",
        probe: "[slider]\n",
        path: "slider",
        meaning: "The compliant prismatic stage: the impedance of controller `prismatic` and its end stops.",
        keys: &[
            key!("stiffness", "float", "N/m", ">= 0", "impedance stiffness E"),
            key!("damping", "float", "N s/m", ">= 0", "impedance damping D"),
            key!("mass", "float", "kg", "> 0", default "the URDF's slider mass", "impedance mass Md: the slider's moving mass, or with `force_sensor` a virtual mass"),
            key!("force_sensor", "bool", "", "", "realise Md with an axial force sensor instead of changing the moving mass"),
            key!("setpoint", "float", "m", "finite", "setpoint lambda0: where the slider starts, at rest, and what E pulls it to (negative: retracted)"),
            key!("end_stop_stiffness", "float", "N/m", ">= 0", "end-stop spring beyond the stroke limits"),
            key!("end_stop_damping", "float", "N s/m", ">= 0", "end-stop damper beyond the stroke limits"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[model_based]",
        probe: "[model_based]\n",
        path: "model_based",
        meaning: "The target impedance of controllers `model_based` and `admittance`, diagonal in the approach frame A (3 linear entries, then 3 angular).",
        keys: &[
            key!("mass", "[float; 6]", "kg, kg m^2", "> 0", "desired inertia Md"),
            key!("damping", "[float; 6]", "N s/m, N m s/rad", ">= 0", "desired damping D"),
            key!("stiffness", "[float; 6]", "N/m, N m/rad", ">= 0", "desired stiffness E"),
            key!("mass_scale", "float", "", "> 0", "factor on Md"),
            key!("damping_scale", "float", "", ">= 0", "factor on D"),
            key!("stiffness_scale", "float", "", ">= 0", "factor on E"),
            key!("nullspace_damping", "float", "N m s/rad", ">= 0", "self-motion damping K_n"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[tracking]",
        probe: "[tracking]\n",
        path: "tracking",
        meaning: "The GJM Cartesian velocity loop of controller `prismatic` (and of `admittance`'s tracking).",
        keys: &[
            key!("joint_gain", "float", "N m s/rad", ">= 0", "joint-rate gain G_thetad"),
            key!("pose_gain", "float", "1/s", ">= 0", "pose gain G_ee"),
            key!("velocity_feedforward", "bool", "", "", "add J_W+ xd0 to the commanded joint rates"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[control]",
        probe: "[control]\n",
        path: "control",
        meaning: "The pseudo-inverse and the control period.",
        keys: &[
            key!("dls_damping", "float", "", "> 0", "damping lambda_dls of the damped pseudo-inverse"),
            key!("period", "float", "s", ">= integrator.dt", default "every step", "zero-order-hold control period"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[integrator]",
        probe: "[integrator]\n",
        path: "integrator",
        meaning: "Semi-implicit Euler on the floating-base system and the target.",
        keys: &[key!("dt", "float", "s", "> 0, at most 0.01; 10 to 1e10 steps per run", "time step")],
    },
    Section {
        file: FileKind::Scenario,
        header: "[limits]",
        probe: "[limits]\n",
        path: "limits",
        meaning: "Bounds past which a run stops as `diverged` or `singular`.",
        keys: &[
            key!("max_joint_rate", "float", "rad/s", "> 0", "largest revolute joint rate before the run counts as diverged"),
            key!("max_condition_number", "float", "", "> 1", "largest condition number of the GJM before the run counts as singular"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[capture]",
        probe: "[capture]\n",
        path: "capture",
        meaning: "The gripper closing and the grasp (docs/capture.md).",
        keys: &[
            key!("enabled", "bool", "", "", "record a capture once the contact has been held without a break for `closing_time`"),
            key!("closing_time", "float", "s", "> 0, shorter than the run", "the gripper's closing time T_close"),
            key!("grasp", "bool", "", "", "after capture, hold the target with a spring-damper between the EE centre and the target point that coincided with it"),
            key!("grasp_stiffness", "float", "N/m", ">= 0", "k_g"),
            key!("grasp_damping", "float", "N s/m", ">= 0", "c_g"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[[schedule]]",
        probe: "[[schedule]]\ntrigger = \"time\"\n",
        path: "schedule.0",
        meaning: "One phase of the impedance schedule (at most 4, in the order they trigger): a trigger and new values, reached over `ramp` seconds along a quintic; values it does not name keep theirs (docs/capture.md).",
        keys: &[
            key!("name", "string", "", "letters, digits and `_`, not only digits, unique", default "none", "a name by which sweep and study keys may address the phase (`schedule[NAME].ramp`)"),
            key!("trigger", "string", "", "`time`, `gap` or `capture`", default "required", "what starts the phase"),
            key!("at", "float", "s", ">= 0", default "required by `time`", "time of a `time` trigger"),
            key!("gap", "float", "m", "finite (negative: a penetration)", default "required by `gap`", "gap of a `gap` trigger"),
            key!("delay", "float", "s", ">= 0", "delay of a `capture` trigger after the capture (needs `capture.enabled`)"),
            key!("ramp", "float", "s", ">= 0", "duration of the change (0: a step)"),
            key!("reference", "string", "", "`inertial` or `base`", default "the one in force (inertial before any phase sets `base`)", "the frame of the controllers' Cartesian reference from this phase on"),
            key!("setpoint", "float or \"hold\"", "m", "finite", default "unchanged", "`prismatic`: the slider's setpoint lambda0, or its position at the trigger"),
            key!("stiffness", "float", "N/m", ">= 0", default "unchanged", "`prismatic`: the slider's E"),
            key!("damping", "float", "N s/m", ">= 0", default "unchanged", "`prismatic`: the slider's D"),
            key!("mass", "float", "kg", "> 0", default "unchanged", "`prismatic` with `slider.force_sensor`: the virtual mass Md"),
            key!("mass_scale", "float", "", "> 0", default "unchanged", "`model_based`: factor on Md"),
            key!("damping_scale", "float", "", ">= 0", default "unchanged", "`model_based`: factor on D"),
            key!("stiffness_scale", "float", "", ">= 0", default "unchanged", "`model_based`: factor on E"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[sensors]",
        probe: "[sensors]\n",
        path: "sensors",
        meaning: "What the controllers measure (docs/capture.md); all ideal by default. Noises are standard deviations of white noise, drawn per control update.",
        keys: &[
            key!("joint_noise_deg", "float", "deg", ">= 0", "encoder noise"),
            key!("joint_resolution_deg", "float", "deg", ">= 0 (0: none)", "encoder resolution"),
            key!("slider_noise", "float", "m", ">= 0", "noise of the slider's position sensor"),
            key!("slider_resolution", "float", "m", ">= 0 (0: none)", "resolution of the slider's position sensor"),
            key!("velocity", "string", "", "`ideal`, `noisy` or `difference`", "how rates are measured: true, true plus noise, or a backward difference of the measured positions"),
            key!("joint_rate_noise_deg_s", "float", "deg/s", ">= 0", "`noisy` rates: noise on the joint rates"),
            key!("slider_rate_noise", "float", "m/s", ">= 0", "`noisy` rates: noise on the slider rate"),
            key!("rate_cutoff_hz", "float", "Hz", ">= 0 (0: no filter)", "`difference` rates: cut-off of their first-order low-pass"),
            key!("force_noise", "float", "N", ">= 0", "force/torque sensor: force noise per component"),
            key!("torque_noise", "float", "N m", ">= 0", "force/torque sensor: torque noise per component"),
            key!("force_bias", "[float; 3]", "N", "finite", "force/torque sensor: force bias per instance (in I); a sweep disperses it"),
            key!("torque_bias", "[float; 3]", "N m", "finite", "force/torque sensor: torque bias per instance (in I)"),
            key!("force_cutoff_hz", "float", "Hz", ">= 0 (0: no filter)", "force/torque sensor: cut-off of its low-pass"),
            key!("attitude_noise_deg", "float", "deg", ">= 0", "navigation filter: base attitude noise"),
            key!("rate_noise_deg_s", "float", "deg/s", ">= 0", "navigation filter: base rate noise"),
        ],
    },
    Section {
        file: FileKind::Scenario,
        header: "[actuators]",
        probe: "[actuators]\n",
        path: "actuators",
        meaning: "Actuator limits and the computation delay (docs/capture.md).",
        keys: &[
            key!("torque_limit", "float", "N m", "> 0", default "none", "torque limit of every revolute joint"),
            key!("torque_limits", "list of floats", "N m", "> 0, one per revolute joint", "per-joint torque limits, instead of `torque_limit`"),
            key!("slider_force_limit", "float", "N", "> 0", default "none", "the slider's force limit"),
            key!("delay_periods", "integer", "", "0 to 8", "in control periods: the command computed at control update k is applied from update k + delay_periods"),
        ],
    },
    // Sweep files.
    Section {
        file: FileKind::Sweep,
        header: "",
        probe: "[sweep]\n",
        path: "",
        meaning: "A sweep file: a `[sweep]` table and, as needed, the others.",
        keys: &[
            key!("sweep", "table", "", "", default "required", "see `[sweep]`"),
            key!("scenario", "table", "", "any scenario section and key", default "no override", "overrides of the base scenario, `[scenario.SECTION]`, with the keys of a scenario file"),
            key!("axes", "array of tables", "", "", "see `[[axes]]`"),
            key!("dispersions", "array of tables", "", "", "see `[[dispersions]]`"),
            key!("heatmaps", "array of tables", "", "", "see `[[heatmaps]]`"),
            key!("scatter", "array of tables", "", "", "see `[[scatter]]`"),
            key!("designs", "array of tables", "", "one per controller at most", "see `[[designs]]`"),
        ],
    },
    Section {
        file: FileKind::Sweep,
        header: "[sweep]",
        probe: "[sweep]\n",
        path: "sweep",
        meaning: "The design of the sweep.",
        keys: &[
            key!("name", "string", "", "one plain folder name", default "the file's stem", "output folder `results/NAME/`"),
            key!("base", "string (path)", "", "a scenario file", default "every default (the paper's case)", "base scenario, relative to the sweep file"),
            key!("controllers", "list of controller names", "", "distinct", default "the base's `run.controllers`", "the controller axis: each controller runs on identical instances"),
            key!("sampling", "string", "", "`grid`, `random`, `lhs` or `sobol`", "`grid`: the product of the axes; `random`: uniform (log-uniform on log axes); `lhs`: Latin hypercube; `sobol`: Joe-Kuo direction numbers with a random digital shift, up to 16 axes"),
            key!("samples", "integer", "", ">= 1", default "required unless `grid`", "design points of `random`, `lhs` and `sobol`"),
            key!("replicates", "integer", "", ">= 1", "Monte Carlo draws of the dispersions per design point"),
            key!("seed", "integer", "", "0 to 2^64 - 1", "seed of every draw (each instance has its own stream)"),
            key!("chunk_size", "integer", "instances", "1 to 1e6", "instances per chunk file (the unit of resuming)"),
            key!("replicate_design", "string", "", "`random` or `corners+random`", default "`random`", "`corners+random`: each design point's first replicates at the dispersions' extremes (every corner where 2^d fit, else each dispersion low and high in turn, the others at their centre), then random draws, as a study's replicates"),
            key!("corner_sigmas", "float", "standard deviations", "> 0", default "2", "where a normal dispersion without bounds has its extremes"),
        ],
    },
    Section {
        file: FileKind::Sweep,
        header: "[[axes]]",
        probe: "[sweep]\n[[axes]]\nparameter = \"slider.stiffness\"\n",
        path: "axes.0",
        meaning: "One axis of the design over a sweepable parameter: explicit `values`, or `min`, `max` (and `count` for a grid).",
        keys: &[
            key!("parameter", "string", "", "a sweepable parameter (below)", default "required", "the parameter's dotted path"),
            key!("values", "list of floats", "the parameter's", "in its domain, distinct", default "none", "explicit values (instead of `min`, `max`, `count`)"),
            key!("min", "float", "the parameter's", "in its domain", default "none", "lower end of the axis"),
            key!("max", "float", "the parameter's", "> min", default "none", "upper end of the axis"),
            key!("count", "integer", "", ">= 1", default "none (required by a grid with `min`, `max`)", "grid values between `min` and `max`"),
            key!("spacing", "string", "", "`linear` or `log`", "grid values, log-uniform draws and heatmap cells; explicit geometric `values` without `spacing` are taken as `log`, with a warning"),
        ],
    },
    Section {
        file: FileKind::Sweep,
        header: "[[dispersions]]",
        probe: "[sweep]\n[[dispersions]]\nparameter = \"approach.speed\"\ndistribution = \"normal\"\n",
        path: "dispersions.0",
        meaning: "A Monte Carlo draw per replicate, added to the nominal value (or relative to it). Optimisation files take the same table.",
        keys: &[
            key!("parameter", "string", "", "a sweepable parameter", default "required", "the parameter's dotted path"),
            key!("distribution", "string", "", "`normal` or `uniform`", default "required", "the draw's distribution"),
            key!("mean", "float", "the parameter's", "finite", "mean of a normal draw"),
            key!("std", "float", "the parameter's", ">= 0", default "required by `normal`", "standard deviation of a normal draw"),
            key!("min", "float", "the parameter's", "finite", default "required by `uniform`", "lower end of a uniform draw"),
            key!("max", "float", "the parameter's", "> min", default "required by `uniform`", "upper end of a uniform draw"),
            key!("bounds", "[float; 2]", "the parameter's", "lo < hi", default "none", "the dispersed value stays inside (redrawn, then clamped)"),
            key!("relative", "bool", "", "", "the draw is a fraction of the nominal value (`std = 0.1`: 10 %)"),
        ],
    },
    Section {
        file: FileKind::Sweep,
        header: "[[designs]]",
        probe: "[sweep]\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {}\n",
        path: "designs.0",
        meaning: "One controller's own parameter values (e.g. its tuned design from `ffsweep optimize`), set on each of its instances before the axes and dispersions, so that each controller runs the sweep with its own design; they become parameter columns of the runs table.",
        keys: &[
            key!("controller", "string", "", "one of the sweep's controllers, once", default "required", "the controller the values belong to"),
            key!("values", "table", "the parameters'", "sweepable parameters (a phase by index or name) not swept by an axis, in their domains", default "required", "parameter path = value, e.g. `{ \"slider.stiffness\" = 10.3, \"schedule[soften].gap\" = 0.0036 }`"),
        ],
    },
    Section {
        file: FileKind::Sweep,
        header: "[[heatmaps]]",
        probe: "[sweep]\n[[heatmaps]]\nx = \"a\"\ny = \"b\"\nmetric = \"c\"\n",
        path: "heatmaps.0",
        meaning: "A metric over two parameters, aggregated over the other dimensions and the replicates: `heatmaps/*.png` and `.svg`.",
        keys: &[
            key!("x", "string", "", "a swept or dispersed parameter", default "required", "parameter of the x axis"),
            key!("y", "string", "", "a swept or dispersed parameter", default "required", "parameter of the y axis"),
            key!("metric", "string", "", "a column of the runs table (docs/metrics.md)", default "required", "what the colours show"),
            key!("aggregate", "string", "", "`mean`, `max`, `p95` or `share`", "over the runs of a cell; `share`: the fraction where the metric is true (e.g. `captured`)"),
            key!("bins", "integer", "", "1 to 1000", default "16", "cells per axis where the sampling is not a grid"),
            key!("compare", "string", "", "`difference` or `ratio`", default "none", "one panel: the second controller against the first"),
            key!("controllers", "list of controller names", "", "two of the sweep's", default "the sweep's first two", "the controllers `compare` compares"),
            key!("facet", "string", "", "a parameter", default "none", "a row of panels per value (grid axis) or per bin"),
            key!("facet_bins", "integer", "", ">= 1", default "4", "panels of a facet that is not a grid axis"),
            key!("slice", "table", "", "grid axes and their values", default "none", "only the rows where grid axes take these values, e.g. `{ \"target.mass\" = 500.0 }`"),
            key!("scale", "string", "", "`auto`, `linear` or `log`", "colour scale (`auto`: log past two decades)"),
            key!("cell_values", "bool", "", "", default "up to 12 x 12 cells", "print each cell's value"),
            key!("where", "string", "", "`captured`, `not captured`, or `COLUMN OP NUMBER` with OP one of `<`, `<=`, `>`, `>=`, `==`, `!=`", default "none", "only the rows that meet it"),
            key!("facet_scale", "string", "", "`shared` or `per_facet`", "one colour scale for every panel, or one per row of panels"),
        ],
    },
    Section {
        file: FileKind::Sweep,
        header: "[[scatter]]",
        probe: "[sweep]\n[[scatter]]\nx = \"a\"\ny = \"b\"\n",
        path: "scatter.0",
        meaning: "One metric against another over every instance: `figures/*.png` and `.svg`.",
        keys: &[
            key!("x", "string", "", "a metric or parameter", default "required", "the x axis"),
            key!("y", "string", "", "a metric or parameter", default "required", "the y axis"),
            key!("color", "string", "", "`controller`, a parameter or a metric", default "`controller`", "what colours the points"),
            key!("pareto", "bool", "", "", "ring the Pareto-efficient instances (both axes minimised)"),
            key!("x_log", "bool", "", "", "log x axis"),
            key!("y_log", "bool", "", "", "log y axis"),
            key!("where", "string", "", "as for heatmaps", default "none", "only the instances that meet it"),
        ],
    },
    // Optimisation files.
    Section {
        file: FileKind::Optimize,
        header: "",
        probe: "[optimize]\n",
        path: "",
        meaning: "An optimisation file (`ffsweep optimize`).",
        keys: &[
            key!("optimize", "table", "", "", default "required", "see `[optimize]`"),
            key!("scenario", "table", "", "any scenario section and key", default "no override", "overrides of the base scenario, as in a sweep"),
            key!("variables", "array of tables", "", "at least one", "see `[[variables]]`"),
            key!("objectives", "array of tables", "", "one, or two with `nsga2`", "see `[[objectives]]`"),
            key!("constraints", "array of tables", "", "", "see `[[constraints]]`"),
            key!("dispersions", "array of tables", "", "", "the replicates' draws, as a sweep's `[[dispersions]]`"),
        ],
    },
    Section {
        file: FileKind::Optimize,
        header: "[optimize]",
        probe: "[optimize]\n",
        path: "optimize",
        meaning: "The optimiser and its budget; each controller is optimised on its own.",
        keys: &[
            key!("name", "string", "", "one plain folder name", default "the file's stem", "output folder `results/NAME/`"),
            key!("base", "string (path)", "", "a scenario file", default "every default", "base scenario, relative to the file"),
            key!("controllers", "list of controller names", "", "distinct", default "the base's `run.controllers`", "the controllers to optimise"),
            key!("replicates", "integer", "", ">= 1", "every candidate runs on the same replicates (common random numbers)"),
            key!("seed", "integer", "", "0 to 2^64 - 1", "seed of the optimiser and the draws"),
            key!("budget", "integer", "evaluations", ">= 1", "candidate evaluations per controller (`--budget` overrides)"),
            key!("algorithm", "string", "", "`cmaes` or `nsga2`", default "`cmaes` for one objective, `nsga2` for two", "the optimiser"),
            key!("restarts", "string", "", "`ipop`, `bipop` or `none`", "CMA-ES restarts"),
            key!("population", "integer", "", ">= 0 (0: the algorithm's default)", "population per generation"),
            key!("sigma0", "float", "unit box", "> 0", "CMA-ES initial step, in units of the normalised box"),
            key!("tol_x", "float", "unit box", "> 0", "a CMA-ES run ends when its steps are this small"),
            key!("tol_fun", "float", "objective's", "> 0", "a CMA-ES run ends when its objective changes less"),
            key!("replicate_design", "string", "", "`random` or `corners+random`", default "`random`", "`corners+random`: the dispersions' extremes first"),
            key!("corner_sigmas", "float", "standard deviations", "> 0", default "2", "where a normal dispersion without bounds has its extremes"),
        ],
    },
    Section {
        file: FileKind::Optimize,
        header: "[[variables]]",
        probe: "[optimize]\n[[variables]]\nparameter = \"slider.stiffness\"\nmin = 1.0\nmax = 2.0\n",
        path: "variables.0",
        meaning: "A decision variable on a box, linear or log.",
        keys: &[
            key!("parameter", "string", "", "a sweepable parameter", default "required", "the parameter's dotted path"),
            key!("min", "float", "the parameter's", "in its domain", default "required", "lower end of the box"),
            key!("max", "float", "the parameter's", "> min", default "required", "upper end of the box"),
            key!("spacing", "string", "", "`linear` or `log`", "the coordinate the optimiser works in"),
            key!("controllers", "list of controller names", "", "of the file's", default "all", "the controllers whose optimisation it belongs to"),
            key!("start", "float", "the parameter's", "inside the box", default "the box centre", "the first run's start"),
        ],
    },
    Section {
        file: FileKind::Optimize,
        header: "[[objectives]]",
        probe: "[optimize]\n[[objectives]]\nmetric = \"m\"\n",
        path: "objectives.0",
        meaning: "A metric to minimise, aggregated over the replicates.",
        keys: &[
            key!("metric", "string", "", "a numeric or boolean column of the runs table", default "required", "what is minimised"),
            key!("aggregate", "string", "", "`mean`, `median`, `p95`, `max` or `min`", "over the replicates"),
        ],
    },
    Section {
        file: FileKind::Optimize,
        header: "[[constraints]]",
        probe: "[optimize]\n[[constraints]]\nmetric = \"m\"\n",
        path: "constraints.0",
        meaning: "A limit on an aggregate, or per replicate on a fraction of them; exactly one of `at_most`, `at_least`, `equals`. Deb's feasibility rules decide.",
        keys: &[
            key!("metric", "string", "", "a numeric or boolean column of the runs table", default "required", "what is limited"),
            key!("aggregate", "string", "", "as for objectives", default "none: per replicate", "the aggregate the limit applies to"),
            key!("at_most", "float or bool", "the metric's", "", default "none", "upper limit"),
            key!("at_least", "float or bool", "the metric's", "", default "none", "lower limit"),
            key!("equals", "float or bool", "the metric's", "", default "none", "required value (a boolean reads as 0 or 1)"),
            key!("fraction", "float", "", "0 to 1", default "1", "per replicate: the fraction of replicates that must satisfy it"),
        ],
    },
    // Sensitivity files.
    Section {
        file: FileKind::Sensitivity,
        header: "",
        probe: "[sensitivity]\nsamples = 8\nmetrics = []\n",
        path: "",
        meaning: "A sensitivity file (`ffsweep sensitivity`).",
        keys: &[
            key!("sensitivity", "table", "", "", default "required", "see `[sensitivity]`"),
            key!("scenario", "table", "", "any scenario section and key", default "no override", "overrides of the base scenario, as in a sweep"),
            key!("factors", "array of tables", "", "at least one", "see `[[factors]]`"),
            key!("designs", "array of tables", "", "one per controller at most; no factor's parameter", "each controller's own parameter values, as a sweep's `[[designs]]`: the indices are of that design"),
        ],
    },
    Section {
        file: FileKind::Sensitivity,
        header: "[sensitivity]",
        probe: "[sensitivity]\nsamples = 8\nmetrics = []\n",
        path: "sensitivity",
        meaning: "The design and the estimators.",
        keys: &[
            key!("name", "string", "", "one plain folder name", default "the file's stem", "output folder `results/NAME/`"),
            key!("base", "string (path)", "", "a scenario file", default "every default", "base scenario, relative to the file"),
            key!("controllers", "list of controller names", "", "distinct", default "the base's `run.controllers`", "the controllers, each analysed on its own"),
            key!("method", "string", "", "`sobol` or `morris`", "Sobol indices from a Saltelli design, or Morris screening"),
            key!("samples", "integer", "", "sobol: >= 8; morris: >= 2", default "required", "sobol: base samples N, N (d + 2) runs per controller; morris: trajectories, d + 1 runs each"),
            key!("levels", "integer", "", ">= 2", "Morris grid levels"),
            key!("seed", "integer", "", "0 to 2^64 - 1", "seed of the design and the bootstrap"),
            key!("resamples", "integer", "", ">= 10", "bootstrap resamples of the intervals"),
            key!("confidence", "float", "", "between 0 and 1", "confidence level of the intervals"),
            key!("chunk_size", "integer", "instances", "1 to 1e6", "instances per chunk file"),
            key!("metrics", "list of strings", "", "numeric columns of the runs table", default "required", "the metrics analysed"),
            key!("transform", "string", "", "`none`, `rank` or `log`", "what the indices are computed on: the metric, its ranks or its logarithm"),
        ],
    },
    Section {
        file: FileKind::Sensitivity,
        header: "[[factors]]",
        probe: "[sensitivity]\nsamples = 8\nmetrics = []\n[[factors]]\nparameter = \"p\"\nmin = 1.0\nmax = 2.0\n",
        path: "factors.0",
        meaning: "A factor, uniform (or log-uniform) on its range.",
        keys: &[
            key!("parameter", "string", "", "a sweepable parameter", default "required", "the parameter's dotted path"),
            key!("min", "float", "the parameter's", "in its domain", default "required", "lower end of the range"),
            key!("max", "float", "the parameter's", "> min", default "required", "upper end of the range"),
            key!("spacing", "string", "", "`linear` or `log`", "uniform or log-uniform"),
        ],
    },
];

/// The table at a dotted `path` of `value` (a number indexes an array).
fn table_at<'a>(value: &'a toml::Value, path: &str) -> Option<&'a toml::Table> {
    let mut v = value;
    for part in path.split('.').filter(|p| !p.is_empty()) {
        v = match v {
            toml::Value::Table(t) => t.get(part)?,
            toml::Value::Array(a) => a.get(part.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    v.as_table()
}

impl Section {
    /// The parser's own values of this section's keys (those it gives one).
    pub fn defaults(&self) -> Result<toml::Table, String> {
        let parsed = self.file.parse(self.probe)?;
        table_at(&parsed, self.path)
            .cloned()
            .ok_or_else(|| format!("`{}`: no table at `{}`", self.header, self.path))
    }

    /// The keys the parser accepts here, from its message on an unknown key.
    pub fn parser_keys(&self) -> Result<Vec<String>, String> {
        let text = if self.header.is_empty() {
            format!("ffsweep_no_such_key = 1\n{}", self.probe)
        } else {
            format!("{}ffsweep_no_such_key = 1\n", self.probe)
        };
        let Err(message) = self.file.parse(&text) else {
            return Err(format!("`{}` took an unknown key", self.header));
        };
        let expected = message
            .split_once("expected")
            .map(|(_, rest)| rest)
            .ok_or_else(|| format!("`{}`: {message}", self.header))?;
        Ok(expected
            .split('`')
            .skip(1)
            .step_by(2)
            .map(String::from)
            .collect())
    }
}

fn file_title(kind: FileKind) -> &'static str {
    match kind {
        FileKind::Scenario => "Scenario files",
        FileKind::Sweep => "Sweep files",
        FileKind::Optimize => "Optimisation files",
        FileKind::Sensitivity => "Sensitivity files",
    }
}

fn cell(text: &str) -> String {
    if text.is_empty() {
        "-".into()
    } else {
        text.replace('|', "\\|")
    }
}

fn shown_default(value: &toml::Value) -> String {
    match value {
        toml::Value::Table(_) => "-".into(),
        toml::Value::Array(a) if a.is_empty() => "empty".into(),
        other => format!("`{other}`"),
    }
}

fn domain_text(d: Domain) -> &'static str {
    match d {
        Domain::Finite => "finite",
        Domain::Positive => "> 0",
        Domain::NonNegative => ">= 0",
    }
}

/// The sweepable parameters, with runs of numbered paths (joints, links, phases) written once
/// with `{k}`: (path, unit, domain, default in the paper's case).
fn sweepable_rows() -> Vec<(String, &'static str, Domain, String)> {
    let base = Scenario::default();
    let mut rows: Vec<(String, &'static str, Domain, Vec<f64>)> = Vec::new();
    for p in params::all() {
        let path = numbered(p.path);
        let value = (p.get)(&base);
        match rows.iter_mut().find(|r| r.0 == path) {
            Some(r) => r.3.push(value),
            None => rows.push((path, p.unit, p.domain, vec![value])),
        }
    }
    rows.into_iter()
        .map(|(path, unit, domain, values)| {
            let first = values[0];
            let default = if values.iter().any(|v| v.to_bits() != first.to_bits()) {
                "per index, see `ffsweep show`".to_string()
            } else if first.is_nan() {
                if path.starts_with("schedule") {
                    "the phase's".to_string()
                } else {
                    "the URDF's".to_string()
                }
            } else {
                format!("`{first}`")
            };
            (path, unit, domain, default)
        })
        .collect()
}

/// `path` with its joint, link or phase number written `{k}`.
fn numbered(path: &str) -> String {
    for (prefix, close) in [
        ("robot.joint_angle.", ""),
        ("robot.link", "."),
        ("schedule[", "]"),
    ] {
        if let Some(rest) = path.strip_prefix(prefix) {
            let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
            if digits > 0 && rest[digits..].starts_with(close) {
                return format!("{prefix}{{k}}{}", &rest[digits..]);
            }
        }
    }
    path.to_string()
}

/// `docs/config.md`: every section and key of every config file, and the sweepable parameters.
pub fn config_markdown() -> String {
    let mut s = String::from(
        "# Configuration reference\n\n\
         Generated from the code (`src/docs.rs`, the parsers' defaults and the parameter \
         registry `src/sweep/params.rs`) by `ffsweep docs`; a test keeps this file equal to it. \
         Every file is TOML; unknown keys are errors, and every problem of a file is reported at \
         once with its line and key (exit code 2). Angles are in degrees, everything else SI. \
         A default in backticks is the parser's own value.\n\n\
         Controllers (`run.controllers`, `controllers = [...]`):\n\n",
    );
    for c in crate::control::registry::CONTROLLERS {
        let _ = writeln!(s, "- `{}`: {}", c.name, c.summary);
    }
    let mut current = None;
    for section in SECTIONS {
        if current != Some(section.file) {
            current = Some(section.file);
            let _ = write!(s, "\n## {}\n", file_title(section.file));
        }
        let defaults = section.defaults().unwrap_or_default();
        let title = if section.header.is_empty() {
            "Top level".to_string()
        } else {
            format!("`{}`", section.header)
        };
        let _ = write!(
            s,
            "\n### {title}\n\n{}\n\n| key | type | unit | default | allowed | meaning |\n|---|---|---|---|---|---|\n",
            section.meaning
        );
        for k in section.keys {
            let default = match (defaults.get(k.name), k.default) {
                (_, Some(text)) => text.to_string(),
                (Some(v), None) => shown_default(v),
                (None, None) => "none".into(),
            };
            let _ = writeln!(
                s,
                "| `{}` | {} | {} | {} | {} | {} |",
                k.name,
                k.ty,
                cell(k.unit),
                cell(&default),
                cell(k.range),
                cell(k.meaning)
            );
        }
        if section.header == "[actuators]" {
            s.push_str(&sweepable_markdown());
        }
    }
    s
}

fn sweepable_markdown() -> String {
    let mut s = String::from(
        "\n### Sweepable parameters\n\n\
         The dotted paths that `[[axes]]`, `[[dispersions]]`, `[[variables]]` and `[[factors]]` \
         name, also the column names of the runs table. `{k}` is a revolute joint or link \
         number (1 to 12) or a schedule phase's index (0 to 3, or the phase's `name`). The \
         default is the paper's case's value (an empty scenario's).\n\n\
         | path | unit | allowed | default |\n|---|---|---|---|\n",
    );
    for (path, unit, domain, default) in sweepable_rows() {
        let _ = writeln!(
            s,
            "| `{path}` | {} | {} | {default} |",
            cell(unit),
            domain_text(domain)
        );
    }
    s
}

/// One column of an output table.
pub struct TableColumn {
    /// The name; `{}` stands for a joint number, an axis or an index.
    pub name: &'static str,
    pub unit: &'static str,
    pub meaning: &'static str,
}

macro_rules! col {
    ($name:literal, $unit:literal, $meaning:literal) => {
        TableColumn {
            name: $name,
            unit: $unit,
            meaning: $meaning,
        }
    };
}

/// One output table.
pub struct OutputTable {
    /// The file, e.g. `traces.parquet`.
    pub file: &'static str,
    /// Which command writes it, and what a row is.
    pub meaning: &'static str,
    pub columns: &'static [TableColumn],
}

/// The columns of `traces.parquet` after `controller`, in order ({} a joint number or an axis).
pub static TRACE_COLUMNS: &[TableColumn] = &[
    col!("time_s", "s", "simulated time"),
    col!("joint{}_angle_deg", "deg", "revolute joint angle"),
    col!("joint{}_rate_degps", "deg/s", "revolute joint rate"),
    col!(
        "joint{}_torque_Nm",
        "N m",
        "revolute joint torque as the integrator applied it over the step"
    ),
    col!("slider_position_m", "m", "slider position lambda"),
    col!("slider_rate_mps", "m/s", "slider rate"),
    col!("slider_force_N", "N", "the slider actuator's force"),
    col!("contact_force_N", "N", "contact force magnitude"),
    col!(
        "penetration_m",
        "m",
        "penetration of the end-effector sphere into the target (0 out of contact)"
    ),
    col!("base_position_{}_m", "m", "the base's centre of mass, in I"),
    col!(
        "base_attitude_{}",
        "",
        "the base's attitude quaternion (w, x, y, z)"
    ),
    col!(
        "base_velocity_{}_mps",
        "m/s",
        "the base's centre-of-mass velocity, in I"
    ),
    col!(
        "base_rate_{}_degps",
        "deg/s",
        "the base's angular rate, in I"
    ),
    col!("target_position_{}_m", "m", "the target's centre, in I"),
    col!(
        "target_velocity_{}_mps",
        "m/s",
        "the target's velocity, in I"
    ),
];

/// Every output table but the runs table's metrics (docs/metrics.md).
pub static TABLES: &[OutputTable] = &[
    OutputTable {
        file: "runs.parquet",
        meaning: "One row per instance: `ffsweep run`, one per controller; a sweep, one per instance; a study, one per run. The columns before the metrics of docs/metrics.md depend on what wrote it: `ffsweep run` of a scenario writes `controller` alone; a sweep (and `ffsweep run SWEEP --trace ID,...`) `instance_id`, `seed`, `sample`, `replicate`, `controller`, then the parameters; an optimisation `instance_id`, `generation`, `controller`, `evaluation`, `run`, `candidate`, `replicate`, `seed`, then the variables and dispersed parameters; a sensitivity study `instance_id`, `row`, `design`, `controller`, then the factors.",
        columns: &[
            col!("instance_id", "", "the row's id: a sweep's sample x controllers + the controller's index in the sweep's list; an optimisation's evaluation x replicates + replicate (unique per controller)"),
            col!("seed", "", "the instance's full 64-bit seed (UInt64): its dispersion draws and sensor noise"),
            col!("sample", "", "the design point and replicate together, point x replicates + replicate (the same for every controller); not the design point alone"),
            col!("replicate", "", "the Monte Carlo draw of the design point or candidate (0 to replicates - 1)"),
            col!("controller", "", "the controller's name"),
            col!("PARAMETER", "the parameter's", "each swept, dispersed, optimised or analysed parameter under its dotted path (docs/config.md); the value the instance ran with"),
            col!("PARAMETER_nominal", "the parameter's", "a sweep axis that is also dispersed: its design value (the parameter's own column holds the dispersed one)"),
            col!("generation, evaluation, run, candidate", "", "an optimisation: the candidate that ran, as in history.parquet"),
            col!("row, design", "", "a sensitivity study: the row of the design and its place in it (`A`, `B`, `AB1`, `AB2`, ..., or `trajectory T point P`)"),
        ],
    },
    OutputTable {
        file: "traces.parquet",
        meaning: "Time histories at `run.trace_rate` (`ffsweep run`, or `--trace ID,...`): one row per sample. With `--trace`, an integer `instance_id` comes first. Then `controller`, then:",
        columns: TRACE_COLUMNS,
    },
    OutputTable {
        file: "history.parquet",
        meaning: "`ffsweep optimize`: one row per candidate evaluation.",
        columns: &[
            col!("controller", "", "the controller optimised"),
            col!("generation", "", "the generation, from 0"),
            col!("evaluation", "", "the evaluation's number within the controller's budget"),
            col!("run", "", "the optimiser run (restart), from 0"),
            col!("candidate", "", "the candidate's index in its generation"),
            col!("PARAMETER", "the parameter's", "each decision variable's value"),
            col!("AGGREGATE_METRIC", "the metric's", "each objective's aggregate over the replicates, e.g. `p95_peak_base_rate_degps`"),
            col!("c{}_AGGREGATE_METRIC or c{}_fraction_METRIC", "the metric's, or -", "constraint {}'s value: its aggregate, or the fraction of replicates satisfying it"),
            col!("c{}_margin", "as the value", "how far inside its limit constraint {} is (negative: violated)"),
            col!("violation", "", "the total violation (0: feasible)"),
            col!("feasible", "", "whether every constraint holds and every replicate ran to the end"),
            col!("failed_replicates", "", "replicates that stopped early"),
            col!("best_so_far", "the objective's", "one objective: the best feasible objective up to this evaluation"),
        ],
    },
    OutputTable {
        file: "pareto.parquet",
        meaning: "`ffsweep optimize` with two objectives: the Pareto-efficient feasible evaluations, per controller, sorted by the first objective.",
        columns: &[
            col!("controller", "", "the controller"),
            col!("evaluation", "", "as in history.parquet"),
            col!("generation", "", "as in history.parquet"),
            col!("PARAMETER", "the parameter's", "each decision variable's value"),
            col!("AGGREGATE_METRIC", "the metric's", "each objective's aggregate"),
            col!("c{}_margin", "", "each constraint's margin"),
        ],
    },
    OutputTable {
        file: "sensitivity.parquet",
        meaning: "`ffsweep sensitivity`: one row per controller, metric and factor.",
        columns: &[
            col!("controller", "", "the controller"),
            col!("metric", "", "the metric analysed"),
            col!("factor", "", "the factor's dotted path"),
            col!("S1, S1_conf", "", "`sobol`: first-order index and its interval's half-width"),
            col!("ST, ST_conf", "", "`sobol`: total index and its interval's half-width"),
            col!("mu, sigma, mu_star, mu_star_conf", "the metric's", "`morris`: mean, standard deviation and mean of the absolute elementary effects, and mu_star's interval"),
            col!("base_samples or effects", "", "the base samples (`sobol`) or elementary effects (`morris`) the estimate used"),
            col!("left_out", "", "those left out because a run stopped early (it gives no value)"),
        ],
    },
];

/// One piece of a documented column name.
enum Piece<'a> {
    Text(&'a str),
    /// `{}`: a number or an axis.
    Index,
    /// `PARAMETER`: a sweepable parameter's path; `METRIC`: a runs-table column; `AGGREGATE`:
    /// an aggregate's name.
    Word(&'a str),
}

fn pieces(pattern: &str) -> Vec<Piece<'_>> {
    let mut out = Vec::new();
    let mut rest = pattern;
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("{}") {
            out.push(Piece::Index);
            rest = r;
            continue;
        }
        if let Some(word) = ["PARAMETER", "AGGREGATE", "METRIC"]
            .into_iter()
            .find(|w| rest.starts_with(w))
        {
            out.push(Piece::Word(word));
            rest = &rest[word.len()..];
            continue;
        }
        let end = ["{}", "PARAMETER", "AGGREGATE", "METRIC"]
            .iter()
            .filter_map(|m| rest.find(m))
            .min()
            .unwrap_or(rest.len());
        out.push(Piece::Text(&rest[..end]));
        rest = &rest[end..];
    }
    out
}

fn piece_matches(piece: &Piece<'_>, text: &str) -> bool {
    match piece {
        Piece::Text(t) => *t == text,
        Piece::Index => {
            ["w", "x", "y", "z"].contains(&text)
                || (!text.is_empty() && text.bytes().all(|b| b.is_ascii_digit()))
        }
        Piece::Word("PARAMETER") => params::find(text).is_some(),
        Piece::Word("METRIC") => crate::sim::metric_catalogue::find(text).is_some(),
        Piece::Word(_) => ["mean", "median", "p95", "max", "min"].contains(&text),
    }
}

fn matches_pieces(pieces: &[Piece<'_>], text: &str) -> bool {
    let Some((first, rest)) = pieces.split_first() else {
        return text.is_empty();
    };
    if let Piece::Text(t) = first {
        return text
            .strip_prefix(t)
            .is_some_and(|r| matches_pieces(rest, r));
    }
    (1..=text.len())
        .filter(|&k| text.is_char_boundary(k))
        .any(|k| piece_matches(first, &text[..k]) && matches_pieces(rest, &text[k..]))
}

/// Whether `column` of the output table `file` (e.g. `history.parquet`) is documented: it
/// matches a name of [`TABLES`] (alternatives separated by `, ` or ` or `; `{}` an index,
/// `PARAMETER` a sweepable parameter, `METRIC` a metric column, `AGGREGATE` an aggregate), or is
/// a metric of `runs.parquet` ([`crate::sim::metric_catalogue`]).
pub fn documents_column(file: &str, column: &str) -> bool {
    let Some(table) = TABLES.iter().find(|t| t.file == file) else {
        return false;
    };
    if file == "runs.parquet" && crate::sim::metric_catalogue::find(column).is_some() {
        return true;
    }
    if file == "traces.parquet" && ["instance_id", "controller"].contains(&column) {
        return true;
    }
    table.columns.iter().any(|c| {
        c.name
            .split(", ")
            .flat_map(|a| a.split(" or "))
            .any(|alternative| matches_pieces(&pieces(alternative), column))
    })
}

/// `docs/tables.md`: every output table's columns.
pub fn tables_markdown() -> String {
    let mut s = String::from(
        "# Output tables\n\n\
         Generated from the code (`src/docs.rs`) by `ffsweep docs`; a test keeps this file equal \
         to it and the trace columns equal to what `traces.parquet` holds. Every table is \
         Parquet; each column's unit is in the file's metadata (`ffsweep.unit.<column>`, in the \
         key-value metadata and the Arrow schema) and in its name's suffix (`_Nm` N m, `_N` N, \
         `_s` s, `_m` m, `_mps` m/s, `_degps` deg/s, `_deg` deg). `{}` stands for a revolute \
         joint's number, an axis (x, y, z) or an index. The metric columns of `runs.parquet` are \
         in [metrics.md](metrics.md).\n",
    );
    for t in TABLES {
        let _ = write!(
            s,
            "\n## `{}`\n\n{}\n\n| column | unit | meaning |\n|---|---|---|\n",
            t.file, t.meaning
        );
        for c in t.columns {
            let _ = writeln!(
                s,
                "| `{}` | {} | {} |",
                c.name,
                cell(c.unit),
                cell(c.meaning)
            );
        }
    }
    s
}

/// Every generated file of `docs/`: (file name, content).
pub fn files() -> Vec<(&'static str, String)> {
    vec![
        ("config.md", config_markdown()),
        ("tables.md", tables_markdown()),
        ("metrics.md", crate::sim::metric_catalogue::markdown()),
    ]
}

/// Write [`files`] into `dir` (created if needed); the paths written.
pub fn write(dir: &std::path::Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    for (name, text) in files() {
        let path = dir.join(name);
        std::fs::write(&path, text)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_in_docs_is_the_code() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
        if std::env::var_os("FFSWEEP_WRITE_DOCS").is_some() {
            write(&dir).unwrap();
            return;
        }
        for (name, text) in files() {
            let written = std::fs::read_to_string(dir.join(name)).unwrap_or_default();
            assert!(
                written == text,
                "docs/{name} differs from the code: run `cargo run --release -- docs` (or the \
                 unit tests with FFSWEEP_WRITE_DOCS=1) to regenerate it"
            );
        }
    }

    #[test]
    fn every_section_documents_exactly_the_keys_its_parser_takes() {
        for section in SECTIONS {
            let mut parser = section.parser_keys().unwrap();
            let mut documented: Vec<String> =
                section.keys.iter().map(|k| k.name.to_string()).collect();
            parser.sort();
            documented.sort();
            assert_eq!(
                documented, parser,
                "{:?} `{}`: documented keys (left) against the parser's (right)",
                section.file, section.header
            );
        }
    }

    #[test]
    fn defaults_come_from_the_code_where_it_has_them() {
        for section in SECTIONS {
            let defaults = section.defaults().unwrap();
            for k in section.keys {
                let value = defaults.get(k.name);
                let table = matches!(value, Some(toml::Value::Table(_)));
                if k.default == Some("required") && !table {
                    // Required: the probe names it, and the parser refuses the probe without it.
                    let line = format!("{} = ", k.name);
                    let without: String = section
                        .probe
                        .lines()
                        .filter(|l| !l.starts_with(&line))
                        .map(|l| format!("{l}\n"))
                        .collect();
                    assert_ne!(without, section.probe, "`{} {}`", section.header, k.name);
                    assert!(
                        section.file.parse(&without).is_err(),
                        "`{} {}` is documented as required, but the parser takes a file without it",
                        section.header,
                        k.name
                    );
                    continue;
                }
                match (value, k.default) {
                    (Some(v), Some(text)) if !table => panic!(
                        "`{} {}`: the code's default is {v}, documented in words as `{text}`",
                        section.header, k.name
                    ),
                    (None, None) => panic!(
                        "`{} {}`: the code gives no default; document it in words",
                        section.header, k.name
                    ),
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn defaults_in_words_are_the_code_s_constants() {
        use crate::sweep::config::{CELL_VALUES_UP_TO, DEFAULT_BINS, DEFAULT_FACET_BINS};
        let text = |header: &str, name: &str| {
            SECTIONS
                .iter()
                .find(|s| s.header == header)
                .and_then(|s| s.keys.iter().find(|k| k.name == name))
                .and_then(|k| k.default)
                .unwrap()
        };
        assert_eq!(text("[[heatmaps]]", "bins"), DEFAULT_BINS.to_string());
        assert_eq!(
            text("[[heatmaps]]", "facet_bins"),
            DEFAULT_FACET_BINS.to_string()
        );
        let cells = format!("up to {CELL_VALUES_UP_TO} x {CELL_VALUES_UP_TO} cells");
        assert_eq!(text("[[heatmaps]]", "cell_values"), cells);
        let optimize: crate::study::config::OptimizeFile = toml::from_str("[optimize]\n").unwrap();
        let sigmas = text("[optimize]", "corner_sigmas").parse::<f64>().unwrap();
        assert_eq!(optimize.optimize.corner_sigmas, sigmas);
        assert!(optimize.optimize.replicate_design.is_random());
        assert_eq!(text("[optimize]", "replicate_design"), "`random`");
    }

    #[test]
    fn documented_columns_match_as_written() {
        let yes = |f: &str, c: &str| assert!(documents_column(f, c), "{f} {c}");
        let no = |f: &str, c: &str| assert!(!documents_column(f, c), "{f} {c}");
        yes("runs.parquet", "sample");
        yes("runs.parquet", "slider.stiffness");
        yes("runs.parquet", "approach.speed_nominal");
        yes("runs.parquet", "peak_torque_joint3_Nm");
        no("runs.parquet", "slider.stiff");
        yes("history.parquet", "p95_peak_base_rate_degps");
        yes("history.parquet", "c0_max_peak_contact_force_N");
        yes("history.parquet", "c12_fraction_contact_episodes");
        yes("history.parquet", "c1_margin");
        no("history.parquet", "c_margin");
        no("history.parquet", "p96_peak_base_rate_degps");
        yes("sensitivity.parquet", "ST_conf");
        yes("sensitivity.parquet", "effects");
        no("sensitivity.parquet", "SX");
        yes("traces.parquet", "base_attitude_w");
        yes("traces.parquet", "joint12_torque_Nm");
        no("traces.parquet", "joint_torque_Nm");
        no("nothing.parquet", "x");
    }

    #[test]
    fn scenario_keys_that_are_parameters_have_the_registry_unit() {
        let mut checked = 0;
        let mut wrong = Vec::new();
        for section in SECTIONS.iter().filter(|s| s.file == FileKind::Scenario) {
            let name = section.header.trim_matches(['[', ']']);
            for k in section.keys {
                if let Some(p) = params::find(&format!("{name}.{}", k.name)) {
                    if p.unit != k.unit {
                        wrong.push(format!(
                            "{name}.{}: `{}` against `{}`",
                            k.name, k.unit, p.unit
                        ));
                    }
                    checked += 1;
                }
            }
        }
        assert!(
            wrong.is_empty(),
            "documented unit against the registry's: {wrong:?}"
        );
        assert!(checked > 20, "{checked}");
    }

    #[test]
    fn the_trace_columns_are_those_traces_parquet_holds() {
        let dir = std::env::temp_dir().join(format!("ffsweep-docs-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("traces.parquet");
        let n = 2;
        let trace = crate::sim::trace::Trace::new(100.0, 1e-4, n);
        crate::output::parquet::write_traces(&path, &[("passive", &trace)]).unwrap();
        let df = crate::output::parquet::read_table(&path).unwrap();
        let units = crate::output::parquet::read_units(&path).unwrap();
        let mut expected = vec![("controller".to_string(), "")];
        for c in TRACE_COLUMNS {
            let indices: Vec<String> = if !c.name.contains("{}") {
                vec![String::new()]
            } else if c.name.starts_with("joint") {
                (1..=n).map(|k| k.to_string()).collect()
            } else if c.name.starts_with("base_attitude") {
                ["w", "x", "y", "z"].map(String::from).to_vec()
            } else {
                ["x", "y", "z"].map(String::from).to_vec()
            };
            for i in indices {
                expected.push((c.name.replacen("{}", &i, 1), c.unit));
            }
        }
        let actual: Vec<(String, &str)> = df
            .get_column_names()
            .iter()
            .map(|name| {
                let unit = units.get(name.as_str()).map_or("", String::as_str);
                (name.to_string(), unit)
            })
            .collect();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(actual, expected);
    }
}
