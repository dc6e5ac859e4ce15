//! The WGSL kernel and its generator.
//!
//! The stage files of `shaders/` are WGSL templates, concatenated in the order of the CPU
//! algorithm ([`STAGES`], the controllers' stages from the registry, [`stages`]) and expanded for
//! one joint count ([`KernelShape`]):
//!
//! - a header of size constants for the model (`N_REVOLUTE`, `N_JOINTS`, `N_BODIES`, `NV`, ...)
//!   and the model maxima shared with the host (`MAX_REVOLUTE`, ..., from [`crate::model`]), so
//!   that every working array is sized for the model and the maximum is one Rust constant;
//! - loops over joints, bodies and matrix entries written once as loops and marked
//!   `// @unroll` at the end of their `for` line: the generator writes the loop body once per
//!   index, each copy in its own block with the loop variable replaced by the index
//!   (`for (var j = 0u; j < N_JOINTS; j++) { // @unroll`; bounds may use the size constants and
//!   enclosing loop variables; `<`, `<=`, `>`, `>=` with `++` or `--`). lavapipe counts every
//!   loop iteration against its silent per-dispatch cap (see [`super::budget`]) and lowers a
//!   runtime-indexed array to code whose cost grows with its size, so the kernel indexes its
//!   arrays with constants only;
//! - `@tri(r, c)`: the index of entry (r, c) of a symmetric matrix stored as its packed lower
//!   triangle (row by row), computed by the generator (either order of r and c);
//! - straight-line Cholesky factorisations and solves of sizes 6 and `N_JOINTS`
//!   ([`linear_algebra`]);
//! - the step's calls of the controllers ([`controller_dispatch`]) and the controllers' slider
//!   lock and Jacobian point, from the registry (src/control/registry.rs).
//!
//! The generated source of any supported model is inspectable: `ffsweep check CONFIG
//! --dump-shader FILE` writes it, and the shader tests write the kernel of every joint count
//! under `target/generated-shaders/`.

use crate::control::registry::GPU_MEMORY;
use crate::control::schedule::N_GAINS;
use crate::model::{MAX_DOF, MAX_JOINTS, MAX_REVOLUTE, MIN_REVOLUTE};
use crate::sim::scenario::{ControllerKind, MAX_DELAY, MAX_PHASES};
use std::collections::HashMap;

/// The stage files but the controllers', in the order they are concatenated (the order of the CPU
/// step). The controllers' stages ([`crate::control::registry::CONTROLLER_STAGES`]) and their
/// generated dispatch ([`controller_dispatch`]) follow [`CONTROLLERS_AFTER`]; [`stages`] lists
/// them all.
pub const STAGES: [(&str, &str); 24] = [
    ("common.wgsl", include_str!("../../../shaders/common.wgsl")),
    ("mathf.wgsl", include_str!("../../../shaders/mathf.wgsl")),
    ("df.wgsl", include_str!("../../../shaders/df.wgsl")),
    (
        "reference.wgsl",
        include_str!("../../../shaders/reference.wgsl"),
    ),
    (
        "kinematics.wgsl",
        include_str!("../../../shaders/kinematics.wgsl"),
    ),
    ("crba.wgsl", include_str!("../../../shaders/crba.wgsl")),
    ("rnea.wgsl", include_str!("../../../shaders/rnea.wgsl")),
    (
        "momentum.wgsl",
        include_str!("../../../shaders/momentum.wgsl"),
    ),
    (
        "contact.wgsl",
        include_str!("../../../shaders/contact.wgsl"),
    ),
    (
        "capture.wgsl",
        include_str!("../../../shaders/capture.wgsl"),
    ),
    (
        "schedule.wgsl",
        include_str!("../../../shaders/schedule.wgsl"),
    ),
    ("frame.wgsl", include_str!("../../../shaders/frame.wgsl")),
    (
        "jacobian.wgsl",
        include_str!("../../../shaders/jacobian.wgsl"),
    ),
    (
        "trajectory.wgsl",
        include_str!("../../../shaders/trajectory.wgsl"),
    ),
    (
        "condition.wgsl",
        include_str!("../../../shaders/condition.wgsl"),
    ),
    ("solve.wgsl", include_str!("../../../shaders/solve.wgsl")),
    (
        "integrate.wgsl",
        include_str!("../../../shaders/integrate.wgsl"),
    ),
    (
        "metrics.wgsl",
        include_str!("../../../shaders/metrics.wgsl"),
    ),
    ("trace.wgsl", include_str!("../../../shaders/trace.wgsl")),
    ("noise.wgsl", include_str!("../../../shaders/noise.wgsl")),
    (
        "sensors.wgsl",
        include_str!("../../../shaders/sensors.wgsl"),
    ),
    (
        "actuators.wgsl",
        include_str!("../../../shaders/actuators.wgsl"),
    ),
    ("step.wgsl", include_str!("../../../shaders/step.wgsl")),
    ("main.wgsl", include_str!("../../../shaders/main.wgsl")),
];

/// The stage after which the controllers' stages and their dispatch come.
pub const CONTROLLERS_AFTER: &str = "trajectory.wgsl";

/// Every stage file of the kernel, the controllers' from the registry, in the order they are
/// concatenated.
pub fn stages() -> Vec<(&'static str, &'static str)> {
    let mut out = Vec::new();
    for stage in STAGES {
        out.push(stage);
        if stage.0 == CONTROLLERS_AFTER {
            out.extend(crate::control::registry::CONTROLLER_STAGES.iter().flatten());
        }
    }
    out
}

/// Test entry points, one per stage (appended to the kernel for the stage tests only).
pub const STAGE_TESTS: (&str, &str) = (
    "stage_tests.wgsl",
    include_str!("../../../shaders/stage_tests.wgsl"),
);

/// Probes of the driver (compensated summation, the loop cap), appended to the kernel.
pub const PROBES: (&str, &str) = ("probe.wgsl", include_str!("../../../shaders/probe.wgsl"));

/// The simulation kernel's entry point.
pub const ENTRY_POINT: &str = "main";

/// The optional features a kernel is generated with: the code and the state of a feature no
/// instance of a batch uses are left out (template lines between `// @if NAME` and
/// `// @endif`, see [`expand`]), so that a batch with every option off runs the kernel of the
/// plain push.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Features(pub u8);

impl Features {
    /// No optional feature.
    pub const NONE: Features = Features(0);
    /// Capture: the hold, the capture and the grasp (shaders/capture.wgsl).
    pub const CAPTURE: Features = Features(1);
    /// The impedance schedule and the slider setpoint (shaders/schedule.wgsl).
    pub const SCHEDULE: Features = Features(2);
    /// Sensor models (shaders/sensors.wgsl).
    pub const SENSORS: Features = Features(4);
    /// Actuator models: torque and force limits, a computation delay (shaders/actuators.wgsl).
    pub const ACTUATORS: Features = Features(8);
    /// The first bit of the controllers with a GPU state (one each, in the order of
    /// [`GPU_MEMORY`]: [`Features::controller`]).
    const FIRST_CONTROLLER: u8 = 16;
    /// Every feature (the bits are a u8: at most four controllers with a GPU state).
    pub const ALL: Features = Features(Self::FIRST_CONTROLLER * (1 << GPU_MEMORY.len()) - 1);
    /// The names of the template conditions that are not a controller's, with their feature.
    const OPTIONS: [(&'static str, Features); 4] = [
        ("capture", Features::CAPTURE),
        ("schedule", Features::SCHEDULE),
        ("sensors", Features::SENSORS),
        ("actuators", Features::ACTUATORS),
    ];

    /// The feature of controller `kind`'s stage and GPU state where it keeps one (the
    /// registry's `gpu_memory`; its template condition is the controller's name), else none:
    /// a controller without a GPU state is in every kernel.
    pub fn controller(kind: ControllerKind) -> Features {
        GPU_MEMORY
            .iter()
            .position(|(k, _, _)| *k == kind)
            .map_or(Features::NONE, |i| Features(Self::FIRST_CONTROLLER << i))
    }

    /// The names of the template conditions (`// @if NAME`), with their feature.
    pub fn names() -> impl Iterator<Item = (&'static str, Features)> {
        Features::OPTIONS
            .into_iter()
            .chain(GPU_MEMORY.iter().map(|(k, _, _)| {
                (
                    crate::control::registry::spec(*k).name,
                    Features::controller(*k),
                )
            }))
    }

    pub fn contains(self, other: Features) -> bool {
        self.0 & other.0 == other.0
    }

    pub fn union(self, other: Features) -> Features {
        Features(self.0 | other.0)
    }

    /// Every combination of the features (for the tests that validate each variant).
    pub fn combinations() -> impl Iterator<Item = Features> {
        (0..=Features::ALL.0).map(Features)
    }
}

impl std::fmt::Display for Features {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = Features::names()
            .filter(|(_, x)| self.contains(*x))
            .map(|(n, _)| n)
            .collect();
        if names.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&names.join("+"))
        }
    }
}

/// The kernel a batch runs: `n_revolute` revolute joints and the slider, the optional
/// features of its instances, and how it reads the robot model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct KernelShape {
    pub n_revolute: usize,
    pub features: Features,
    pub model_reads: ModelReads,
}

/// How the kinematics reads the robot model (joint axes and origins, body inertias) at every
/// step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ModelReads {
    /// Where it lies, in the models' buffer: on a GPU the instances of a batch share few
    /// models, so the reads hit the caches, while a copy (816 bytes for 7 joints) would live
    /// in each thread's local memory.
    #[default]
    InPlace,
    /// Copied into the invocation once per dispatch (template condition `copied_model`): for a
    /// CPU driver (lavapipe), which makes each read of a buffer at a per-instance index a
    /// gather; in place the kernel runs 2 to 2.5 times slower there.
    Copied,
}

impl ModelReads {
    /// The reads for an adapter: copied on a CPU driver, in place on a GPU.
    pub fn for_adapter(real_gpu: bool) -> ModelReads {
        if real_gpu {
            ModelReads::InPlace
        } else {
            ModelReads::Copied
        }
    }
}

impl KernelShape {
    /// A shape within the supported range (MIN_REVOLUTE..=MAX_REVOLUTE), with every feature.
    pub fn new(n_revolute: usize) -> Result<KernelShape, ShaderError> {
        Self::with_features(n_revolute, Features::ALL)
    }

    /// A shape within the supported range with the optional features `features` only.
    pub fn with_features(
        n_revolute: usize,
        features: Features,
    ) -> Result<KernelShape, ShaderError> {
        if !(MIN_REVOLUTE..=MAX_REVOLUTE).contains(&n_revolute) {
            return Err(ShaderError(format!(
                "the GPU kernel supports {MIN_REVOLUTE} to {MAX_REVOLUTE} revolute joints, not {n_revolute}"
            )));
        }
        Ok(KernelShape {
            n_revolute,
            features,
            model_reads: ModelReads::default(),
        })
    }

    /// This shape with the model read as `model_reads`.
    pub fn reading_model(self, model_reads: ModelReads) -> KernelShape {
        KernelShape {
            model_reads,
            ..self
        }
    }

    pub fn n_joints(&self) -> usize {
        self.n_revolute + 1
    }

    pub fn n_bodies(&self) -> usize {
        self.n_revolute + 2
    }

    /// Generalized velocities (6 for the base, one per joint).
    pub fn nv(&self) -> usize {
        6 + self.n_joints()
    }

    /// The named integer constants of the header, as the generator evaluates them.
    pub fn constants(&self) -> Vec<(&'static str, i64)> {
        let tri = |n: usize| (n * (n + 1) / 2) as i64;
        vec![
            ("MAX_REVOLUTE", MAX_REVOLUTE as i64),
            ("MAX_JOINTS", MAX_JOINTS as i64),
            ("MAX_DOF", MAX_DOF as i64),
            ("N_REVOLUTE", self.n_revolute as i64),
            ("N_JOINTS", self.n_joints() as i64),
            ("N_BODIES", self.n_bodies() as i64),
            ("NV", self.nv() as i64),
            ("SLIDER", self.n_revolute as i64),
            ("N_TRI_V", tri(self.nv())),
            ("N_TRI_J", tri(self.n_joints())),
            ("MAX_PHASES", MAX_PHASES as i64),
            ("N_GAINS", N_GAINS as i64),
            ("N_PHASE_VALUES", (MAX_PHASES * N_GAINS) as i64),
            ("MAX_DELAY", MAX_DELAY as i64),
            ("N_DELAY_SLOTS", ((MAX_DELAY + 1) * MAX_JOINTS) as i64),
        ]
    }
}

/// A template that does not expand (a defect of the shader sources).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShaderError(pub String);

impl std::fmt::Display for ShaderError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

fn header(shape: &KernelShape) -> String {
    let mut s = format!(
        "// ffsweep GPU kernel for a model of {} revolute joints and one prismatic stage; optional\n\
         // features: {}.\n\
         // GENERATED by src/backend/gpu/shader.rs from the templates of shaders/; do not edit.\n\n\
         // Model maxima, equal to crate::model::{{MAX_REVOLUTE, MAX_JOINTS, MAX_DOF}}: the sizes of\n\
         // the buffer structs (their host twins in src/backend/gpu/layout.rs are sized by them).\n",
        shape.n_revolute, shape.features
    );
    let comments = [
        ("N_REVOLUTE", "// This model: revolute joints 0..N_REVOLUTE, then the slider (joint SLIDER);\n// bodies: 0 the base, j + 1 moved by joint j; NV generalized velocities; N_TRI_*: sizes of\n// packed lower triangles (NV x NV, N_JOINTS x N_JOINTS).\n"),
    ];
    for (name, value) in shape.constants() {
        if let Some((_, c)) = comments.iter().find(|(n, _)| *n == name) {
            s.push_str(c);
        }
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    s.push_str(&controller_constants());
    s.push_str(
        "\n// Constants shared with the host, from src/backend/gpu/layout.rs (KERNEL_CONSTANTS).\n",
    );
    for (name, value) in super::layout::KERNEL_CONSTANTS {
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    s.push_str(&format!(
        "const NEG_HUGE: f32 = {:e};\n",
        super::layout::NEG_HUGE
    ));
    s.push_str(&super::layout::metrics_wgsl(shape.features));
    s
}

/// The controllers' codes (GpuInstance.controller) and which of them lock the slider, from
/// the registry (src/control/registry.rs), so that a controller is declared in one place.
fn controller_constants() -> String {
    use crate::control::registry::{self, CONTROLLERS};
    let mut s = String::from(
        "\n// Controller kinds (GpuInstance.controller), from src/control/registry.rs.\n",
    );
    for c in &CONTROLLERS {
        s.push_str(&format!(
            "const {}: u32 = {}u;\n",
            registry::gpu_constant(c),
            registry::code(c.kind)
        ));
    }
    predicate(
        &mut s,
        "locks_slider",
        "Whether `controller` locks the slider at lambda = 0.",
        |c| c.locks_slider,
    );
    // (Written as the complement: not one of the controllers without a stage.)
    s.push_str(&format!(
        "// Whether `controller` computes a command (it has a stage; the passive one does not).\n\
         fn computes_command(controller: u32) -> bool {{\n    return !({});\n}}\n",
        matching(|c| c.wgsl.is_none())
    ));
    // A controller that computes a command (it has a stage) with the slider free reads J_D at
    // W; the others at the EE point (where W is with the slider locked at lambda = 0).
    predicate(
        &mut s,
        "jacobian_at_w",
        "Whether `controller` reads J_D at W (the EE point with the slider at rest) rather than at\n\
         // the EE point: it computes a command and leaves the slider free.",
        |c| !c.locks_slider && c.wgsl.is_some(),
    );
    predicate(
        &mut s,
        "sensed_reads_true_gjm",
        "Whether `controller`'s command from a measured state also reads the true state's GJM.",
        |c| c.sensed_reads_true_gjm,
    );
    s
}

/// Appends to `s` the WGSL function `name(controller: u32) -> bool`, true for the controllers
/// of the registry for which `holds` is, with the comment `doc`.
fn predicate(
    s: &mut String,
    name: &str,
    doc: &str,
    holds: fn(&crate::control::registry::ControllerSpec) -> bool,
) {
    s.push_str(&format!(
        "// {doc}\nfn {name}(controller: u32) -> bool {{\n    return {};\n}}\n",
        matching(holds)
    ));
}

/// The WGSL condition that `controller` is one of the registry's controllers for which
/// `holds` is (`false` where none is).
fn matching(holds: fn(&crate::control::registry::ControllerSpec) -> bool) -> String {
    use crate::control::registry::{self, CONTROLLERS};
    let cases: Vec<String> = CONTROLLERS
        .iter()
        .filter(|c| holds(c))
        .map(|c| format!("controller == {}", registry::gpu_constant(c)))
        .collect();
    if cases.is_empty() {
        "false".to_string()
    } else {
        cases.join(" || ")
    }
}

const _: () = assert!(
    GPU_MEMORY.len() <= 4,
    "Features holds at most four controllers with a GPU state"
);

/// The marker line of the State struct (shaders/common.wgsl) where the controllers' GPU states
/// go.
const CONTROLLER_MEMORY_MARKER: &str = "// @controller_memory";

/// `text` with the marker line [`CONTROLLER_MEMORY_MARKER`] replaced by a member of each
/// controller's GPU state, from the registry: `name: NameMemory` (the struct its stage
/// declares) inside `// @if name` (the layout of [`GpuControllerMemory`]).
///
/// [`GpuControllerMemory`]: crate::control::registry::GpuControllerMemory
fn controller_memory_members(text: &str) -> String {
    if !text.contains(CONTROLLER_MEMORY_MARKER) {
        return text.to_string();
    }
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        if line.trim() != CONTROLLER_MEMORY_MARKER {
            out.push_str(line);
            out.push('\n');
            continue;
        }
        let indent = &line[..line.len() - line.trim_start().len()];
        for (kind, _, field) in GPU_MEMORY {
            let name = crate::control::registry::spec(*kind).name;
            out.push_str(&format!(
                "{indent}// @if {name}\n{indent}{field}: {},\n{indent}// @endif\n",
                memory_struct(*kind)
            ));
        }
    }
    out
}

/// The WGSL struct of controller `kind`'s GPU state: its name in camel case and `Memory`
/// (`AdmittanceMemory`).
pub fn memory_struct(kind: ControllerKind) -> String {
    let name = crate::control::registry::spec(kind).name;
    let mut out = String::new();
    for part in name.split('_') {
        let mut chars = part.chars();
        if let Some(first) = chars.next() {
            out.extend(first.to_uppercase());
            out.push_str(chars.as_str());
        }
    }
    out + "Memory"
}

/// The simulation kernel for `shape`: header, stages, generated linear algebra.
pub fn kernel_source(shape: KernelShape) -> Result<String, ShaderError> {
    kernel_source_from(shape, &|_, text| text.to_string())
}

/// The kernel with the stage test entry points and the driver probes (for tests).
pub fn test_source(shape: KernelShape) -> Result<String, ShaderError> {
    test_source_from(shape, &|_, text| text.to_string())
}

/// A template file's text: the one compiled in, or another (a test of the tests reads a changed
/// copy of shaders/).
pub type Templates<'a> = dyn Fn(&str, &str) -> String + 'a;

/// [`kernel_source`] with the templates from `files` (name, compiled-in text -> text).
pub fn kernel_source_from(shape: KernelShape, files: &Templates) -> Result<String, ShaderError> {
    let mut s = header(&shape);
    s.push_str(&format!(
        "\n// ===== generated: linear algebra =====\n{}",
        linear_algebra(shape.n_joints())
    ));
    let stage = |name: &str, text: &str| -> Result<String, ShaderError> {
        let body = expand(&controller_memory_members(&files(name, text)), &shape)
            .map_err(|e| ShaderError(format!("shaders/{name}: {e}")))?;
        Ok(format!("\n// ===== shaders/{name} =====\n{body}"))
    };
    for (name, text) in STAGES {
        s.push_str(&stage(name, text)?);
        if name == CONTROLLERS_AFTER {
            use crate::control::registry::{CONTROLLERS, CONTROLLER_STAGES};
            let mut controllers = String::new();
            for (c, (name, text)) in CONTROLLERS
                .iter()
                .zip(CONTROLLER_STAGES)
                .filter_map(|(c, s)| Some((c, s?)))
            {
                let text = stage(name, text)?;
                // A stage with code in this kernel defines the controller's entry (else the
                // dispatch would leave it out and its lanes run the passive command).
                if text.contains("\nfn ") && !text.contains(&format!("\nfn {}_command(", c.name)) {
                    return Err(ShaderError(format!(
                        "shaders/{name}: no `fn {}_command(...)`, the controller's kernel entry",
                        c.name
                    )));
                }
                controllers.push_str(&text);
            }
            s.push_str(&controllers);
            s.push_str(&format!(
                "\n// ===== generated: the controller dispatch (src/control/registry.rs) =====\n{}",
                controller_dispatch(&controllers, shape.features)
            ));
        }
    }
    Ok(s)
}

/// The kernel's calls of the controllers, generated from the registry
/// (src/control/registry.rs) and the expanded text of their stages `stages`:
///
/// - `controller_command`, the command from the true state: each controller's
///   `NAME_command(k, r, mm, bias, cpl, jd, wrench, s, p)` (kinematics, reference, mass matrix,
///   bias forces, base coupling, J_D at the control point, the wrench on the EE about the EE
///   point, the state, the step's constants), `passive()` for a controller without a stage;
/// - with the sensors, `controller_sensed_command`, the command from the measured state `*sm`
///   (kinematics `km`, mass matrix `mm_m`, coupling `cpl_m`, J_D `jd_m`, wrench `sensed`) beside
///   the true one (`k`, `cpl`, `d_ee`, `jd`, `*s`): a stage's
///   `NAME_sensed_command(k, cpl, d_ee, jd, s, km, r, mm_m, cpl_m, jd_m, sensed, sm, p)`, or
///   where it has none, its `NAME_command` on the measured values (with the measured state's
///   bias forces where the registry says it reads them).
///
/// A controller whose entry its stage's text lacks (the stage's code left out of this kernel
/// with a feature no instance uses) is left out of the dispatch.
pub fn controller_dispatch(stages: &str, features: Features) -> String {
    use crate::control::registry::{self, CONTROLLERS};
    let defines = |f: &str| stages.contains(&format!("fn {f}("));
    let mut s = String::from(
        "// The command of controller `controller` from the true state `*s` (its NAME_command).\n\
         fn controller_command(controller: u32, k: Kinematics, r: Reference, mm: MassMatrix,\n\
         \x20                     bias: array<f32, NV>, cpl: Coupling, jd: Gjm, wrench: Force,\n\
         \x20                     s: ptr<function, State>, p: ptr<function, StepParams>) -> Command {\n",
    );
    for c in CONTROLLERS.iter().filter(|c| c.wgsl.is_some()) {
        let entry = format!("{}_command", c.name);
        if defines(&entry) {
            s.push_str(&format!(
                "    if (controller == {}) {{\n        return {entry}(k, r, mm, bias, cpl, jd, wrench, s, p);\n    }}\n",
                registry::gpu_constant(c)
            ));
        }
    }
    s.push_str("    return passive();\n}\n");
    if !features.contains(Features::SENSORS) {
        return s;
    }
    s.push_str(
        "\n// The command of controller `controller` from the measured state `*sm` (its\n\
         // NAME_sensed_command, or its NAME_command on the measured values).\n\
         fn controller_sensed_command(controller: u32, k: Kinematics, cpl: Coupling, d_ee: vec3<f32>,\n\
         \x20                            jd: Gjm, s: ptr<function, State>, km: Kinematics,\n\
         \x20                            r: Reference, mm_m: MassMatrix, cpl_m: Coupling, jd_m: Gjm,\n\
         \x20                            sensed: Force, sm: ptr<function, State>,\n\
         \x20                            p: ptr<function, StepParams>) -> Command {\n",
    );
    for c in CONTROLLERS.iter().filter(|c| c.wgsl.is_some()) {
        let sensed = format!("{}_sensed_command", c.name);
        let entry = format!("{}_command", c.name);
        let call = if defines(&sensed) {
            format!("{sensed}(k, cpl, d_ee, jd, s, km, r, mm_m, cpl_m, jd_m, sensed, sm, p)")
        } else if defines(&entry) {
            let bias = if c.reads_bias_forces {
                "bias_forces(km, sm)"
            } else {
                "array<f32, NV>()"
            };
            format!("{entry}(km, r, mm_m, {bias}, cpl_m, jd_m, sensed, sm, p)")
        } else {
            continue;
        };
        s.push_str(&format!(
            "    if (controller == {}) {{\n        return {call};\n    }}\n",
            registry::gpu_constant(c)
        ));
    }
    s.push_str("    return passive();\n}\n");
    s
}

/// [`test_source`] with the templates from `files`.
pub fn test_source_from(shape: KernelShape, files: &Templates) -> Result<String, ShaderError> {
    let mut s = kernel_source_from(shape, files)?;
    for (name, text) in [STAGE_TESTS, PROBES] {
        s.push_str(&format!("\n// ===== shaders/{name} =====\n"));
        s.push_str(
            &expand(&files(name, text), &shape)
                .map_err(|e| ShaderError(format!("shaders/{name}: {e}")))?,
        );
    }
    Ok(s)
}

// ---------------------------------------------------------------------------------------------
// Template expansion.

/// Keep the template lines of the features of `features`: a line `// @if NAME` (or
/// `// @if !NAME`, NAME one of [`Features::names`]) opens a block that is kept only where the
/// feature is on (off), `// @else` turns it over and `// @endif` closes it; blocks nest. The
/// directive lines themselves are dropped.
pub fn select_features(template: &str, features: Features) -> Result<Vec<&str>, String> {
    select_lines(template, features, ModelReads::default())
}

/// The template condition of [`ModelReads::Copied`].
const COPIED_MODEL: &str = "copied_model";

/// [`select_features`] for the features `features` and the model reads `model_reads` (the
/// condition `copied_model`).
fn select_lines(
    template: &str,
    features: Features,
    model_reads: ModelReads,
) -> Result<Vec<&str>, String> {
    let mut stack: Vec<(bool, bool)> = Vec::new(); // (this block kept, enclosing kept)
    let mut out = Vec::new();
    for (n, line) in template.lines().enumerate() {
        let t = line.trim();
        let kept = stack.last().is_none_or(|&(k, _)| k);
        if let Some(cond) = t.strip_prefix("// @if ") {
            let (negate, name) = match cond.trim().strip_prefix('!') {
                Some(rest) => (true, rest.trim()),
                None => (false, cond.trim()),
            };
            let set = if name == COPIED_MODEL {
                model_reads == ModelReads::Copied
            } else {
                let feature = Features::names()
                    .find(|(k, _)| *k == name)
                    .map(|(_, f)| f)
                    .ok_or_else(|| format!("line {}: unknown feature `{name}`", n + 1))?;
                features.contains(feature)
            };
            let on = set != negate;
            stack.push((kept && on, kept));
        } else if t == "// @else" {
            let (k, outer) = stack
                .pop()
                .ok_or_else(|| format!("line {}: @else without @if", n + 1))?;
            stack.push((outer && !k, outer));
        } else if t == "// @endif" {
            stack
                .pop()
                .ok_or_else(|| format!("line {}: @endif without @if", n + 1))?;
        } else if kept {
            out.push(line);
        }
    }
    if !stack.is_empty() {
        return Err("unclosed @if".into());
    }
    Ok(out)
}

/// Expand the feature blocks, `@unroll` loops and `@tri` indices of one template for `shape`.
pub fn expand(template: &str, shape: &KernelShape) -> Result<String, String> {
    let consts: HashMap<String, i64> = shape
        .constants()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    let lines: Vec<&str> = select_lines(template, shape.features, shape.model_reads)?;
    let mut out = String::with_capacity(template.len() * 4);
    expand_lines(&lines, &consts, &mut out)?;
    // `@tri` in code, not in comments.
    let mut result = String::with_capacity(out.len());
    for line in out.lines() {
        let (code, comment) = match line.find("//") {
            Some(at) => line.split_at(at),
            None => (line, ""),
        };
        result.push_str(&substitute_tri(code, &consts)?);
        result.push_str(comment);
        result.push('\n');
    }
    Ok(result)
}

struct UnrollLoop<'a> {
    indent: &'a str,
    var: String,
    first: String,
    cmp: &'a str,
    bound: String,
    step: i64,
}

/// `for (var NAME = A; NAME CMP B; NAME++) { // @unroll`
fn parse_unroll(line: &str) -> Result<Option<UnrollLoop<'_>>, String> {
    let trimmed = line.trim_end();
    let Some(head) = trimmed.strip_suffix("// @unroll") else {
        return Ok(None);
    };
    let indent_len = line.len() - line.trim_start().len();
    let indent = &line[..indent_len];
    let bad = || format!("cannot read the @unroll loop `{}`", line.trim());
    let head = head.trim();
    let inner = head
        .strip_prefix("for (")
        .and_then(|h| h.strip_suffix(") {"))
        .ok_or_else(bad)?;
    let parts: Vec<&str> = inner.split(';').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let init = parts[0].strip_prefix("var ").ok_or_else(bad)?;
    let (var, first) = init.split_once('=').ok_or_else(bad)?;
    let var = var.trim().trim_end_matches(": u32").trim().to_string();
    let cond = parts[1];
    let (cmp, bound) = ["<=", ">=", "<", ">"]
        .iter()
        .find_map(|op| {
            cond.split_once(&format!(" {op} "))
                .filter(|(v, _)| v.trim() == var)
                .map(|(_, b)| (*op, b.trim().to_string()))
        })
        .ok_or_else(bad)?;
    let step = match parts[2].strip_prefix(var.as_str()) {
        Some("++") => 1,
        Some("--") => -1,
        _ => return Err(bad()),
    };
    Ok(Some(UnrollLoop {
        indent,
        var,
        first: first.trim().to_string(),
        cmp,
        bound,
        step,
    }))
}

/// Braces opened minus closed on a line, ignoring a trailing `//` comment.
fn brace_balance(line: &str) -> i64 {
    let code = line.split("//").next().unwrap_or("");
    code.matches('{').count() as i64 - code.matches('}').count() as i64
}

fn expand_lines(
    lines: &[&str],
    consts: &HashMap<String, i64>,
    out: &mut String,
) -> Result<(), String> {
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let Some(lp) = parse_unroll(line)? else {
            out.push_str(line);
            out.push('\n');
            i += 1;
            continue;
        };
        // The body: up to the line that closes the loop's brace.
        let mut depth = 1;
        let mut end = None;
        for (k, l) in lines.iter().enumerate().skip(i + 1) {
            depth += brace_balance(l);
            if depth == 0 {
                end = Some(k);
                break;
            }
        }
        let end = end.ok_or_else(|| format!("unclosed @unroll loop `{}`", line.trim()))?;
        if lines[end].trim() != "}" {
            return Err(format!(
                "the @unroll loop `{}` must end with a line holding only `}}`",
                line.trim()
            ));
        }
        let body = &lines[i + 1..end];
        let first = eval(&lp.first, consts)?;
        let bound = eval(&lp.bound, consts)?;
        let mut v = first;
        let holds = |v: i64| match lp.cmp {
            "<" => v < bound,
            "<=" => v <= bound,
            ">" => v > bound,
            _ => v >= bound,
        };
        let mut count = 0;
        while holds(v) {
            count += 1;
            if count > 4096 {
                return Err(format!("the @unroll loop `{}` does not end", line.trim()));
            }
            let substituted: Vec<String> = body
                .iter()
                .map(|l| substitute_word(l, &lp.var, &format!("{v}u")))
                .collect();
            let refs: Vec<&str> = substituted.iter().map(String::as_str).collect();
            out.push_str(&format!("{}{{\n", lp.indent));
            expand_lines(&refs, consts, out)?;
            out.push_str(&format!("{}}}\n", lp.indent));
            v += lp.step;
        }
        i = end + 1;
    }
    Ok(())
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Replace the identifier `word` (not a member after `.`) by `with`.
fn substitute_word(line: &str, word: &str, with: &str) -> String {
    let mut out = String::with_capacity(line.len() + 8);
    let chars: Vec<char> = line.chars().collect();
    let w: Vec<char> = word.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let starts = chars[i..].starts_with(&w)
            && (i == 0 || !(is_ident(chars[i - 1]) || chars[i - 1] == '.'))
            && chars.get(i + w.len()).is_none_or(|&c| !is_ident(c));
        if starts {
            out.push_str(with);
            i += w.len();
        } else {
            out.push(chars[i]);
            i += 1;
        }
    }
    out
}

/// Replace every `@tri(r, c)` by the literal packed lower-triangle index.
fn substitute_tri(text: &str, consts: &HashMap<String, i64>) -> Result<String, String> {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find("@tri(") {
        out.push_str(&rest[..at]);
        let args_start = at + "@tri(".len();
        let mut depth = 1;
        let mut comma = None;
        let mut close = None;
        for (k, ch) in rest[args_start..].char_indices() {
            match ch {
                '(' => depth += 1,
                ')' => {
                    depth -= 1;
                    if depth == 0 {
                        close = Some(args_start + k);
                        break;
                    }
                }
                ',' if depth == 1 => comma = Some(args_start + k),
                _ => {}
            }
        }
        let (Some(comma), Some(close)) = (comma, close) else {
            return Err(format!(
                "cannot read `{}`",
                &rest[at..(at + 40).min(rest.len())]
            ));
        };
        let r = eval(&rest[args_start..comma], consts)?;
        let c = eval(&rest[comma + 1..close], consts)?;
        let (r, c) = if r >= c { (r, c) } else { (c, r) };
        if c < 0 {
            return Err(format!("negative index in `{}`", &rest[at..=close]));
        }
        out.push_str(&format!("{}u", r * (r + 1) / 2 + c));
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Evaluate an integer expression of literals (`3`, `3u`), the size constants, `+ - * /` and
/// parentheses.
fn eval(expr: &str, consts: &HashMap<String, i64>) -> Result<i64, String> {
    let tokens = tokenize(expr)?;
    let mut pos = 0;
    let v = parse_sum(&tokens, &mut pos, consts)?;
    if pos != tokens.len() {
        return Err(format!("cannot evaluate `{expr}`"));
    }
    Ok(v)
}

#[derive(Clone, Debug, PartialEq)]
enum Token {
    Num(i64),
    Name(String),
    Op(char),
}

fn tokenize(expr: &str) -> Result<Vec<Token>, String> {
    let mut out = Vec::new();
    let chars: Vec<char> = expr.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() {
            let start = i;
            while i < chars.len() && chars[i].is_ascii_digit() {
                i += 1;
            }
            let n: String = chars[start..i].iter().collect();
            out.push(Token::Num(
                n.parse().map_err(|_| format!("bad number in `{expr}`"))?,
            ));
            if i < chars.len() && (chars[i] == 'u' || chars[i] == 'i') {
                i += 1;
            }
        } else if is_ident(c) {
            let start = i;
            while i < chars.len() && is_ident(chars[i]) {
                i += 1;
            }
            out.push(Token::Name(chars[start..i].iter().collect()));
        } else if "+-*/()".contains(c) {
            out.push(Token::Op(c));
            i += 1;
        } else {
            return Err(format!("cannot evaluate `{expr}` at `{c}`"));
        }
    }
    Ok(out)
}

fn parse_sum(t: &[Token], pos: &mut usize, c: &HashMap<String, i64>) -> Result<i64, String> {
    let mut v = parse_product(t, pos, c)?;
    while let Some(Token::Op(op @ ('+' | '-'))) = t.get(*pos) {
        *pos += 1;
        let r = parse_product(t, pos, c)?;
        v = if *op == '+' { v + r } else { v - r };
    }
    Ok(v)
}

fn parse_product(t: &[Token], pos: &mut usize, c: &HashMap<String, i64>) -> Result<i64, String> {
    let mut v = parse_atom(t, pos, c)?;
    while let Some(Token::Op(op @ ('*' | '/'))) = t.get(*pos) {
        *pos += 1;
        let r = parse_atom(t, pos, c)?;
        v = if *op == '*' {
            v * r
        } else {
            v.checked_div(r).ok_or("division by zero")?
        };
    }
    Ok(v)
}

fn parse_atom(t: &[Token], pos: &mut usize, c: &HashMap<String, i64>) -> Result<i64, String> {
    match t.get(*pos) {
        Some(Token::Num(n)) => {
            *pos += 1;
            Ok(*n)
        }
        Some(Token::Name(name)) => {
            *pos += 1;
            c.get(name)
                .copied()
                .ok_or_else(|| format!("`{name}` is not a size constant"))
        }
        Some(Token::Op('(')) => {
            *pos += 1;
            let v = parse_sum(t, pos, c)?;
            if t.get(*pos) != Some(&Token::Op(')')) {
                return Err("unbalanced parentheses".into());
            }
            *pos += 1;
            Ok(v)
        }
        Some(Token::Op('-')) => {
            *pos += 1;
            Ok(-parse_atom(t, pos, c)?)
        }
        _ => Err("incomplete expression".into()),
    }
}

// ---------------------------------------------------------------------------------------------
// Straight-line linear algebra.

/// Cholesky factorisations and solves of sizes 6 (`chol_6`, the base block and the damped
/// least-squares systems) and `n_joints` (`chol_j`, the joints' Schur complement), on packed
/// lower triangles (row by row), mirroring src/dynamics/linalg.rs. The factor keeps 1 / L_jj on
/// its diagonal (the solves multiply).
pub fn linear_algebra(n_joints: usize) -> String {
    let mut s = String::new();
    for (name, n) in [("6", 6usize), ("j", n_joints)] {
        s.push_str(&cholesky(name, n));
        s.push_str(&cholesky_solve(name, n));
    }
    s
}

fn tri(r: usize, c: usize) -> usize {
    let (r, c) = if r >= c { (r, c) } else { (c, r) };
    r * (r + 1) / 2 + c
}

fn cholesky(name: &str, n: usize) -> String {
    let a = |i: usize, j: usize| format!("(*a)[{}]", tri(i, j));
    let mut s = format!(
        "\n// In-place Cholesky A = L L^T of a {n}x{n} SPD matrix (packed lower triangle), the diagonal\n\
         // holding 1 / L_jj; false where A is not positive definite.\n\
         fn chol_{name}(a: ptr<function, array<f32, {}>>) -> bool {{\n    var d: f32;\n    var inv: f32;\n",
        n * (n + 1) / 2
    );
    for j in 0..n {
        let mut d = a(j, j);
        for k in 0..j {
            d = format!("{d} - {} * {}", a(j, k), a(j, k));
        }
        s.push_str(&format!("    d = {d};\n"));
        s.push_str("    if (d <= 0.0 || !finite(d)) { return false; }\n");
        s.push_str(&format!(
            "    inv = 1.0 / sqrt(d);\n    {} = inv;\n",
            a(j, j)
        ));
        for i in j + 1..n {
            let mut e = a(i, j);
            for k in 0..j {
                e = format!("{e} - {} * {}", a(i, k), a(j, k));
            }
            s.push_str(&format!("    {} = ({e}) * inv;\n", a(i, j)));
        }
    }
    s.push_str("    return true;\n}\n");
    s
}

fn cholesky_solve(name: &str, n: usize) -> String {
    let l = |i: usize, j: usize| format!("(*l)[{}]", tri(i, j));
    let b = |i: usize| format!("(*b)[{i}]");
    let mut s = format!(
        "\n// Solve L L^T x = b in place, L from chol_{name}.\n\
         fn chol_{name}_solve(l: ptr<function, array<f32, {}>>, b: ptr<function, array<f32, {n}>>) {{\n",
        n * (n + 1) / 2
    );
    for i in 0..n {
        let mut e = b(i);
        for k in 0..i {
            e = format!("{e} - {} * {}", l(i, k), b(k));
        }
        s.push_str(&format!("    {} = ({e}) * {};\n", b(i), l(i, i)));
    }
    for i in (0..n).rev() {
        let mut e = b(i);
        for k in i + 1..n {
            e = format!("{e} - {} * {}", l(k, i), b(k));
        }
        s.push_str(&format!("    {} = ({e}) * {};\n", b(i), l(i, i)));
    }
    s.push_str("}\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(n: usize) -> KernelShape {
        KernelShape::new(n).unwrap()
    }

    #[test]
    fn unroll_writes_the_body_once_per_index_in_its_own_block() {
        let t = "fn f() {\n    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll\n        a[j] = b[j + 1u] + x.j;\n    }\n}\n";
        let out = expand(t, &shape(6)).unwrap();
        assert_eq!(out.matches("a[").count(), 6);
        assert!(out.contains("        a[5u] = b[5u + 1u] + x.j;\n"));
        assert!(out.contains("    {\n        a[0u]"));
        assert!(!out.contains("@unroll"));
    }

    #[test]
    fn nested_and_descending_loops_use_the_outer_index() {
        let t = "    for (var j = N_JOINTS - 1u; j >= 0u; j--) { // @unroll\n        for (var k = 0u; k <= j; k++) { // @unroll\n            m[@tri(j, k)] = 1.0;\n        }\n    }\n";
        let out = expand(t, &shape(6)).unwrap();
        // 7 joints: 7 + 6 + ... + 1 entries, each index of the packed triangle once.
        let mut idx: Vec<u32> = out
            .lines()
            .filter_map(|l| l.trim().strip_prefix("m["))
            .map(|l| l.split('u').next().unwrap().parse().unwrap())
            .collect();
        idx.sort();
        assert_eq!(idx, (0..28).collect::<Vec<_>>());
        assert!(out.find("m[27u]").unwrap() < out.find("m[0u]").unwrap());
    }

    #[test]
    fn tri_is_symmetric_and_bad_templates_are_refused() {
        let c: HashMap<String, i64> = HashMap::new();
        assert_eq!(substitute_tri("x[@tri(2, 5)]", &c).unwrap(), "x[17u]");
        assert_eq!(substitute_tri("x[@tri((1 + 4), 2)]", &c).unwrap(), "x[17u]");
        assert!(expand(
            "for (var j = 0u; j < NOPE; j++) { // @unroll\n}\n",
            &shape(6)
        )
        .is_err());
        assert!(expand("for (var j = 0u; j < 3u; j++) { // @unroll\n", &shape(6)).is_err());
        assert!(KernelShape::new(MIN_REVOLUTE - 1).is_err());
        assert!(KernelShape::new(MAX_REVOLUTE + 1).is_err());
    }

    #[test]
    fn feature_blocks_keep_the_lines_of_the_features_on() {
        let t = "a\n// @if capture\nb\n  // @if !sensors\n  c\n  // @else\n  d\n  // @endif\n// @endif\ne\n";
        let keep = |f: Features| select_features(t, f).unwrap().join("|");
        assert_eq!(keep(Features::NONE), "a|e");
        assert_eq!(keep(Features::CAPTURE), "a|b|  c|e");
        assert_eq!(keep(Features::ALL), "a|b|  d|e");
        assert_eq!(keep(Features::SENSORS), "a|e");
        assert!(select_features("// @if nope\n// @endif\n", Features::ALL).is_err());
        assert!(select_features("// @if capture\n", Features::ALL).is_err());
        assert!(select_features("// @endif\n", Features::ALL).is_err());
        assert_eq!(
            Features::CAPTURE.union(Features::ACTUATORS).to_string(),
            "capture+actuators"
        );
    }

    #[test]
    fn every_controller_with_a_stage_is_dispatched_in_the_kernel_of_every_feature() {
        use crate::control::registry::{gpu_constant, CONTROLLERS};
        let src = kernel_source(shape(7)).unwrap();
        for c in CONTROLLERS.iter().filter(|c| c.wgsl.is_some()) {
            let call = format!(
                "if (controller == {}) {{\n        return {}_",
                gpu_constant(c),
                c.name
            );
            assert_eq!(
                src.matches(&call).count(),
                2,
                "{} in both dispatches",
                c.name
            );
        }
        // Without the sensors, no measured-state dispatch; without admittance, no call of its
        // stage's entry (its code is left out).
        let plain = kernel_source(KernelShape::with_features(7, Features::NONE).unwrap()).unwrap();
        assert!(!plain.contains("fn controller_sensed_command("));
        assert!(!plain.contains("admittance_command("));
        assert!(plain.contains("return model_based_command("));
        // A stage without its entry is refused.
        let renamed = |name: &str, text: &str| {
            if name == "prismatic.wgsl" {
                text.replace("fn prismatic_command(", "fn prismatic_cmd(")
            } else {
                text.to_string()
            }
        };
        let err = kernel_source_from(shape(7), &renamed).unwrap_err();
        assert!(err.0.contains("prismatic_command"), "{err}");
    }

    #[test]
    fn substitution_spares_members_and_longer_names() {
        assert_eq!(
            substitute_word("jd[j] + v.j + j2 + (j)", "j", "4u"),
            "jd[4u] + v.j + j2 + (4u)"
        );
    }
}
