//! The controllers, declared once: each one's name, what it is, whether it locks the slider,
//! and which scenario parameters it reads. The scenario's controller names, the sweeps' checks
//! of parameters that cannot affect a controller, the merge's row descriptions and the docs
//! follow from this table, and so do the kind enum, the CPU dispatch, and the GPU kernel's stage
//! list and controller dispatch; a new controller is an entry here, its law (a file under
//! `src/control/`), its WGSL stage (under `shaders/`, with its entry `NAME_command`), a test and
//! a doc section. A controller that remembers something between control updates declares it as
//! `Memory` in its law's module and names the module in its entry's `memory` (the field of
//! [`ControllerMemory`]); a GPU state, as `GpuMemory` there and `gpu_memory` here (the field of
//! [`GpuControllerMemory`], with its WGSL twin `NameMemory` in its stage, inside
//! `// @if NAME`: the kernel carries the stage and the state only for batches that run it).

use super::{Command, ControlInput, ControlParams};
use crate::real::{Mask, Real};

/// What the rest of the engine knows of a controller.
#[derive(Debug)]
pub struct ControllerSpec {
    pub kind: ControllerKind,
    /// Its name in TOML files, tables and plots.
    pub name: &'static str,
    /// One line on what it does.
    pub summary: &'static str,
    /// Whether the slider is locked at lambda = 0 under it (a rigid EE of the same mass).
    pub locks_slider: bool,
    /// The parameter families ([`FAMILIES`]) it reads.
    pub reads: &'static [Family],
    /// Whether its law reads the bias forces b(q, v) (the measured state's are computed only
    /// for the lanes of such controllers).
    pub reads_bias_forces: bool,
    /// Its GPU stage: the file under `shaders/` that defines its kernel entries
    /// `NAME_command` (from the true state) and, under `// @if sensors`, `NAME_sensed_command`
    /// (from the measured one), which the generated dispatch calls (see
    /// [`crate::backend::gpu::shader`]); `None` for a controller whose command is zero
    /// (`passive()`, the dispatch's default).
    pub wgsl: Option<&'static str>,
    /// Whether its GPU stage's command from a measured state also reads the true state's GJM
    /// (model_based: the rate of J_D along the measured motion, taken at the true state); the
    /// kernel computes that GJM under sensors only for such controllers.
    pub sensed_reads_true_gjm: bool,
}

/// A family of scenario parameters that only some controllers read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// The slider's impedance and setpoint (`slider.stiffness`, `damping`, `setpoint`, and a
    /// schedule phase's `setpoint`, `stiffness`, `damping`, `mass`).
    SliderImpedance,
    /// The Cartesian impedance's scale factors (`model_based.*_scale`, a phase's `*_scale`).
    CartesianImpedance,
    /// The null-space damping K_n (`model_based.nullspace_damping`).
    NullspaceDamping,
    /// The GJM velocity controller's gains (`tracking.*`).
    TrackingGains,
    /// The control period (`control.period`): every controller that computes a command.
    ControlPeriod,
}

/// Each family: what it is, in words (for the messages of parameters a controller ignores).
pub const FAMILIES: [(Family, &str); 5] = [
    (
        Family::SliderImpedance,
        "the slider's impedance and setpoint",
    ),
    (
        Family::CartesianImpedance,
        "the Cartesian impedance's scale factors (Md, D, E)",
    ),
    (Family::NullspaceDamping, "the null-space damping K_n"),
    (Family::TrackingGains, "the GJM velocity controller's gains"),
    (Family::ControlPeriod, "a control period"),
];

/// Declares the controllers: from one list, the kind enum ([`ControllerKind`], whose variants
/// the TOML files name in snake case), the table [`CONTROLLERS`] and the CPU dispatch
/// ([`command_of_every_lane`]), and the list of the controllers' GPU stages
/// ([`CONTROLLER_STAGES`], which the kernel's generator splices into its stages). Each entry names
/// the module of its law under `src/control/`, which provides
/// `command(params, input, memory, lanes) -> Command`, and its WGSL stage under `shaders/`.
macro_rules! controllers {
    (@name None) => { None };
    (@name $file:literal) => { Some($file) };
    (@stage None) => { None };
    (@stage $file:literal) => {
        Some(($file, include_str!(concat!("../../shaders/", $file))))
    };
    ($(
        $(#[doc = $doc:literal])*
        $kind:ident => $module:ident {
            name: $name:literal,
            summary: $summary:expr,
            locks_slider: $locks:expr,
            reads_bias_forces: $bias:expr,
            reads: [$($family:ident),* $(,)?],
            wgsl: $wgsl:tt,
            sensed_reads_true_gjm: $true_gjm:expr,
            memory: [$($memory:ident)?],
            gpu_memory: [$($gpu:ident)?] $(,)?
        }
    ),+ $(,)?) => {
        /// The joint controller of an instance (declared in [`crate::control::registry`]).
        #[derive(
            Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord,
            serde::Deserialize, serde::Serialize,
        )]
        #[serde(rename_all = "snake_case")]
        pub enum ControllerKind {
            $($(#[doc = $doc])* $kind,)+
        }

        /// Every controller, in the order the engine lists them.
        pub const CONTROLLERS: [ControllerSpec; [$(ControllerKind::$kind),+].len()] = [$(
            ControllerSpec {
                kind: ControllerKind::$kind,
                name: $name,
                summary: $summary,
                locks_slider: $locks,
                reads_bias_forces: $bias,
                reads: &[$(Family::$family),*],
                wgsl: controllers!(@name $wgsl),
                sensed_reads_true_gjm: $true_gjm,
            },
        )+];

        /// What the controllers remember between control updates: the command held between
        /// them (zero-order hold), and the memory of each controller that has one (its law's
        /// `Memory`, a field named after its module).
        #[derive(Clone, Debug, PartialEq)]
        pub struct ControllerMemory<S: Real = f64> {
            /// The command held between control updates.
            pub command: Command<S>,
            $($(
                #[doc = concat!("Controller `", $name, "`'s memory.")]
                pub $memory: super::$memory::Memory<S>,
            )?)+
        }

        crate::impl_lanewise!(ControllerMemory {
            lanes: [command, $($($memory,)?)+],
        });

        impl<S: Real> Default for ControllerMemory<S> {
            fn default() -> Self {
                ControllerMemory {
                    command: Command::default(),
                    $($($memory: Default::default(),)?)+
                }
            }
        }

        /// The GPU state of the controllers that keep one, the tail of the kernel's State: each
        /// controller's `GpuMemory` (a field named after its module; WGSL twin: the struct
        /// `NameMemory` its stage declares), present in the kernels of that controller
        /// ([`crate::backend::gpu::shader::Features::controller`]).
        #[repr(C)]
        #[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct GpuControllerMemory {
            $($(
                #[doc = concat!("Controller `", $name, "`'s GPU state.")]
                pub $gpu: super::$gpu::GpuMemory,
            )?)+
        }

        /// The controllers with a GPU state, in the order of [`GpuControllerMemory`]: each
        /// one's kind, its byte range there, and the name of its field.
        pub const GPU_MEMORY: &[(ControllerKind, std::ops::Range<usize>, &str)] = &[$($(
            (
                ControllerKind::$kind,
                std::mem::offset_of!(GpuControllerMemory, $gpu)
                    ..std::mem::offset_of!(GpuControllerMemory, $gpu)
                        + std::mem::size_of::<super::$gpu::GpuMemory>(),
                stringify!($gpu),
            ),
        )?)+];

        /// The controllers' GPU stages (file name under `shaders/`, text), in the order of
        /// [`CONTROLLERS`] (`None` for a controller without one).
        pub const CONTROLLER_STAGES: [Option<(&str, &str)>; [$(ControllerKind::$kind),+].len()] =
            [$(controllers!(@stage $wgsl)),+];

        /// The command of every lane: each controller present among the lanes of `update`
        /// computed by its law, and kept in its own lanes.
        #[inline(always)]
        pub fn command_of_every_lane<S: Real>(
            params: &ControlParams<S>,
            input: &ControlInput<S>,
            memory: &mut ControllerMemory<S>,
            update: S::Mask,
        ) -> Command<S> {
            let mut out = Command::default();
            $(
                let lanes = params.lanes_of(ControllerKind::$kind).and(update);
                if lanes.any() {
                    let c = super::$module::command(params, input, memory, lanes);
                    out.set_lanes(lanes, &c);
                }
            )+
            out
        }
    };
}

controllers! {
    /// 6-DoF model-based Cartesian impedance through the GJM (the paper's eq. 40), slider locked.
    ModelBased => model_based {
        name: "model_based",
        summary: "6-DoF model-based Cartesian impedance through the GJM (the paper's eq. 40), \
                  slider locked",
        locks_slider: true,
        reads_bias_forces: true,
        reads: [CartesianImpedance, NullspaceDamping, ControlPeriod],
        wgsl: "model_based.wgsl",
        sensed_reads_true_gjm: true,
        memory: [model_based],
        gpu_memory: [],
    },
    /// Single-axis impedance on the slider, GJM Cartesian velocity control of the arm (eqs. 41,
    /// 43).
    Prismatic => prismatic {
        name: "prismatic",
        summary: "single-axis impedance on the slider, GJM Cartesian velocity control of the arm \
                  (the paper's eqs. 41, 43)",
        locks_slider: false,
        reads_bias_forces: false,
        reads: [SliderImpedance, TrackingGains, ControlPeriod],
        wgsl: "prismatic.wgsl",
        sensed_reads_true_gjm: false,
        memory: [],
        gpu_memory: [],
    },
    /// Zero joint torques and zero slider force: free drift.
    Passive => passive {
        name: "passive",
        summary: "zero joint torques and zero slider force: free drift",
        locks_slider: false,
        reads_bias_forces: false,
        reads: [],
        wgsl: None,
        sensed_reads_true_gjm: false,
        memory: [],
        gpu_memory: [],
    },
    /// model_based's target impedance realised by position: the measured wrench moves a
    /// reference frame that the arm tracks with the GJM velocity controller, slider locked.
    Admittance => admittance {
        name: "admittance",
        summary: "model_based's target impedance realised by position: the measured wrench moves \
                  a reference frame that the arm tracks with the GJM velocity controller, slider \
                  locked",
        locks_slider: true,
        reads_bias_forces: false,
        reads: [CartesianImpedance, TrackingGains, ControlPeriod],
        wgsl: "admittance.wgsl",
        sensed_reads_true_gjm: false,
        memory: [admittance],
        gpu_memory: [admittance],
    },
}

/// The code of `kind`: its index in [`CONTROLLERS`] (the lanes' and the GPU kernel's
/// `CONTROLLER_*` constants, generated into its header from this table).
pub fn code(kind: ControllerKind) -> u32 {
    CONTROLLERS
        .iter()
        .position(|c| c.kind == kind)
        .expect("every controller kind is declared in CONTROLLERS") as u32
}

/// The name of the GPU kernel's constant of `spec`: `CONTROLLER_` and the name in capitals.
pub fn gpu_constant(spec: &ControllerSpec) -> String {
    format!("CONTROLLER_{}", spec.name.to_uppercase())
}

/// The declaration of `kind`.
pub fn spec(kind: ControllerKind) -> &'static ControllerSpec {
    CONTROLLERS
        .iter()
        .find(|c| c.kind == kind)
        .expect("every controller kind is declared in CONTROLLERS")
}

/// The family of the parameter at `path`, where only some controllers read it.
pub fn family_of(path: &str) -> Option<Family> {
    let phase = crate::sweep::params::phase_index(path).is_some();
    let ends = |suffixes: &[&str]| suffixes.iter().any(|f| path.ends_with(f));
    match path {
        "slider.stiffness" | "slider.damping" | "slider.setpoint" => Some(Family::SliderImpedance),
        "model_based.nullspace_damping" => Some(Family::NullspaceDamping),
        "control.period" => Some(Family::ControlPeriod),
        p if phase && p.ends_with("_scale") => Some(Family::CartesianImpedance),
        _ if phase && ends(&[".setpoint", ".stiffness", ".damping", ".mass"]) => {
            Some(Family::SliderImpedance)
        }
        p if p.starts_with("model_based.") => Some(Family::CartesianImpedance),
        p if p.starts_with("tracking.") => Some(Family::TrackingGains),
        _ => None,
    }
}

/// The controllers on which the parameter at `path` has no effect, and why.
pub fn inert_under(path: &str) -> (Vec<ControllerKind>, String) {
    let Some(family) = family_of(path) else {
        return (Vec::new(), String::new());
    };
    let (readers, blind): (Vec<&ControllerSpec>, Vec<&ControllerSpec>) =
        CONTROLLERS.iter().partition(|c| c.reads.contains(&family));
    let what = FAMILIES
        .iter()
        .find(|(f, _)| *f == family)
        .map_or("", |(_, w)| *w);
    let names: Vec<&str> = readers.iter().map(|c| c.name).collect();
    let why = match names.as_slice() {
        [] => format!("no controller reads {what}"),
        [one] => format!("only the {one} controller reads {what}"),
        [rest @ .., last] => format!(
            "only the {} and {last} controllers read {what}",
            rest.join(", ")
        ),
    };
    (blind.iter().map(|c| c.kind).collect(), why)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_declared_once_under_its_own_name() {
        for kind in ControllerKind::all() {
            let n = CONTROLLERS.iter().filter(|c| c.kind == kind).count();
            assert_eq!(n, 1, "{kind:?}");
            assert_eq!(spec(kind).name, kind.name());
        }
    }

    /// The parameter at `path` reaches the controllers `readers` and not those in `blind`
    /// (the others, added later, are not named here).
    fn assert_reach(path: &str, readers: &[ControllerKind], blind: &[ControllerKind]) {
        let (inert, _) = inert_under(path);
        for kind in readers {
            assert!(!inert.contains(kind), "{path} reaches {kind:?}");
        }
        for kind in blind {
            assert!(inert.contains(kind), "{path} does not reach {kind:?}");
        }
    }

    #[test]
    fn the_impedance_scales_reach_both_cartesian_controllers_and_the_slider_only_prismatic() {
        use ControllerKind::{Admittance, ModelBased, Passive, Prismatic};
        assert_reach(
            "model_based.stiffness_scale",
            &[ModelBased, Admittance],
            &[Prismatic, Passive],
        );
        let (_, why) = inert_under("model_based.stiffness_scale");
        assert!(why.contains("model_based and admittance"), "{why}");
        assert_reach(
            "schedule[1].stiffness_scale",
            &[ModelBased, Admittance],
            &[Prismatic, Passive],
        );
        assert_reach(
            "slider.stiffness",
            &[Prismatic],
            &[ModelBased, Passive, Admittance],
        );
        assert_reach(
            "tracking.pose_gain",
            &[Prismatic, Admittance],
            &[ModelBased, Passive],
        );
        assert_reach(
            "model_based.nullspace_damping",
            &[ModelBased],
            &[Prismatic, Passive, Admittance],
        );
        assert!(inert_under("target.mass").0.is_empty());
    }
}
