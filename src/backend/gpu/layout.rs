//! Host twins of the kernel's buffer structs (shaders/common.wgsl), and their packing from a
//! resolved [`Simulation`] and unpacking into the CPU's rows and traces. Each `Gpu*` struct names
//! its WGSL twin; tests/suite/gpu_shaders.rs checks with naga's layouter that sizes and field offsets
//! agree. [`GpuMetrics`] and its twin `Metrics` are both generated from one declaration,
//! `device_metrics!` in src/sim/metrics.rs, with the readback of every [`RunMetrics`] field.
//!
//! The twins use glam's types where one has the WGSL layout: [`Vec4`] for `vec4<f32>`, [`Vec3A`]
//! for a `vec3<f32>` member (16-byte aligned, its fourth lane padding) and [`Mat3A`] for
//! `mat3x3<f32>` (three 16-byte aligned columns), all `Pod` through glam's `bytemuck` feature
//! on the SIMD targets (x86_64 SSE2, aarch64 NEON). glam's scalar fallback (other targets, or its
//! `scalar-math` feature) makes `Vec3A` and `Mat3A` only `AnyBitPattern`, so these twins would not
//! compile there. Arrays of scalars (`array<f32, N>`) stay Rust arrays: glam has no type of that
//! layout.
//!
//! This file and [`Simulation::new`] are where the GPU backend reads the CPU path's internals
//! (the resolved instance, its model and initial state, the trace rows).

use super::shader::Features;
use crate::control::registry::Family;
use crate::control::schedule::{ScheduleParams, N_GAINS, SETPOINT};
use crate::dynamics::{kinematics, Data};
use crate::model::{JointKind, RobotModel, MAX_DOF, MAX_JOINTS, MAX_REVOLUTE};
use crate::sim::metrics::{RunMetrics, Status};
use crate::sim::scenario::{MAX_DELAY, MAX_PHASES};
use crate::sim::sensors::SensorParams;
use crate::sim::trace::{Trace, TraceRow};
use crate::sim::Simulation;
use bytemuck::{Pod, Zeroable};
use glam::{Mat3A, Vec3A, Vec4};
use nalgebra::{Matrix3, Matrix6, Quaternion, Rotation3, Unit, UnitQuaternion, Vector3};

fn mat3(m: &Matrix3<f64>) -> Mat3A {
    Mat3A::from_cols_array(&[
        m[(0, 0)] as f32,
        m[(1, 0)] as f32,
        m[(2, 0)] as f32,
        m[(0, 1)] as f32,
        m[(1, 1)] as f32,
        m[(2, 1)] as f32,
        m[(0, 2)] as f32,
        m[(1, 2)] as f32,
        m[(2, 2)] as f32,
    ])
}

fn vec3(v: &Vector3<f64>) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

fn vec4(v: &Vector3<f64>, w: f64) -> Vec4 {
    Vec4::new(v.x as f32, v.y as f32, v.z as f32, w as f32)
}

/// The part of `x` that its f32 rounding misses (x = hi + lo to about 48 bits).
fn lo(x: f64) -> f32 {
    (x - (x as f32) as f64) as f32
}

fn vec3_lo(v: &Vector3<f64>) -> Vec3A {
    Vec3A::new(lo(v.x), lo(v.y), lo(v.z))
}

fn mat3_lo(m: &Matrix3<f64>) -> Mat3A {
    mat3(&m.map(|x| x - (x as f32) as f64))
}

/// WGSL twin: `Params` (uniform). Four named u32 fields, not a glam `UVec4`, which has the
/// layout but not the names.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub n_instances: u32,
    /// Time steps per dispatch.
    pub steps: u32,
    /// A runtime 0 (the opaque-zero trick of the compensated sums).
    pub zero: u32,
    /// A runtime 2: the canary loop's trip count.
    pub canary: u32,
}

impl GpuParams {
    pub fn new(n_instances: u32, steps: u32) -> Self {
        GpuParams {
            n_instances,
            steps,
            zero: 0,
            canary: 2,
        }
    }
}

/// WGSL twin: `Body`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuBody {
    /// Centre of mass (xyz) [m], mass (w) [kg].
    pub com_mass: Vec4,
    /// Inertia about the centre of mass in body axes [kg m^2].
    pub inertia: Mat3A,
}

impl GpuBody {
    pub fn from_body(b: &crate::model::Body) -> Self {
        GpuBody {
            com_mass: vec4(&b.com, b.mass),
            inertia: mat3(&b.inertia_com),
        }
    }
}

/// WGSL twin: `Joint`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuJoint {
    pub rotation: Mat3A,
    pub translation: Vec3A,
    pub translation_lo: Vec3A,
    pub axis: Vec3A,
    pub axis_lo: Vec3A,
}

/// WGSL twin: `Model`: one robot model.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuModel {
    pub base: GpuBody,
    pub bodies: [GpuBody; MAX_JOINTS],
    pub joints: [GpuJoint; MAX_JOINTS],
    /// EE point in the slider frame (xyz), EE radius (w).
    pub ee: Vec4,
    pub ee_lo: Vec3A,
}

impl GpuModel {
    pub fn from_model(model: &RobotModel) -> Self {
        let mut m = GpuModel {
            base: GpuBody::from_body(&model.base),
            ee: vec4(&model.ee_offset, model.ee_radius),
            ee_lo: vec3_lo(&model.ee_offset),
            ..Default::default()
        };
        for (i, (joint, body)) in model.joints.iter().zip(&model.bodies).enumerate() {
            m.bodies[i] = GpuBody::from_body(body);
            m.joints[i] = GpuJoint {
                rotation: mat3(&joint.placement_rotation),
                translation: vec3(&joint.placement_translation),
                translation_lo: vec3_lo(&joint.placement_translation),
                axis: vec3(&joint.axis),
                axis_lo: vec3_lo(&joint.axis),
            };
        }
        m
    }
}

/// WGSL twin: `Instance`: the constants of one instance.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuInstance {
    pub turn0: [Mat3A; MAX_JOINTS],
    pub turn0_lo: [Mat3A; MAX_JOINTS],
    pub ee_rot0: Mat3A,
    pub ee_rot0_lo: Mat3A,
    pub ee0: Vec3A,
    pub ee0_lo: Vec3A,
    pub traj_dk: Vec3A,
    pub traj_dk_lo: Vec3A,
    pub target_sep: Vec4,
    pub target_props: Vec4,
    pub contact: Vec4,
    pub stops: Vec4,
    pub mb_inv_mass: [Mat3A; 2],
    pub mb_damping: [Mat3A; 2],
    pub mb_stiffness: [Mat3A; 2],
    pub control: Vec4,
    pub prismatic: Vec4,
    pub timing: Vec4,
    pub sensor_ratio: f32,
    pub model: u32,
    pub controller: u32,
    pub total_steps: u32,
    pub control_every: u32,
    pub condition_every: u32,
    pub target_enabled: u32,
    pub feedforward: u32,
    pub has_sensor: u32,
    pub trace_every: u32,
    pub trace_offset: u32,
    /// Capture: `CAPTURE_*` bits, the closing time [steps], k_g [N/m], c_g [N s/m].
    pub capture_flags: u32,
    pub close_steps: u32,
    pub grasp_stiffness: f32,
    pub grasp_damping: f32,
    /// The impedance schedule: 1 where there is one; per phase its trigger (`TRIGGER_*`), its
    /// step (time: the first step at or past it; capture: steps after the capture), gap [m],
    /// ramp [s], the gains it names (bit g) and their values (phase k, gain g at
    /// k * N_GAINS + g); each gain's initial value.
    pub schedule_active: u32,
    pub phase_kind: [u32; MAX_PHASES],
    pub phase_step: [u32; MAX_PHASES],
    pub phase_gap: [f32; MAX_PHASES],
    pub phase_ramp: [f32; MAX_PHASES],
    pub phase_named: [u32; MAX_PHASES],
    pub phase_values: [f32; MAX_PHASES * N_GAINS],
    pub gain_initial: [f32; N_GAINS],
    /// Actuators: 1 where some joint has a limit; the computation delay [control periods];
    /// each joint's force limit [N m, N] (`NO_LIMIT`: none), the slider last.
    pub limited: u32,
    pub delay_periods: u32,
    pub force_limit: [f32; MAX_JOINTS],
    /// Sensors (the CPU's [`SensorParams`]): the noise seed's words, `SENSOR_*` bits, the
    /// encoders' noise [rad] and resolution [rad] (hi, lo), the same for the slider [m], the
    /// `noisy` rates' noise [rad/s, m/s], the rates' low-pass coefficient, the control period
    /// [s], F/T noise [N, N m], bias and low-pass coefficient, navigation noise [rad, rad/s],
    /// and each joint's initial angle (hi, lo) [rad] (the encoders round the angle).
    pub noise_seed_lo: u32,
    pub noise_seed_hi: u32,
    pub sensor_flags: u32,
    pub joint_noise: f32,
    pub joint_resolution: f32,
    pub joint_resolution_lo: f32,
    pub slider_noise: f32,
    pub slider_resolution: f32,
    pub slider_resolution_lo: f32,
    pub joint_rate_noise: f32,
    pub slider_rate_noise: f32,
    pub rate_filter: f32,
    pub control_period: f32,
    pub force_noise: f32,
    pub torque_noise: f32,
    pub force_bias: [f32; 6],
    pub force_filter: f32,
    pub attitude_noise: f32,
    pub base_rate_noise: f32,
    pub q0_hi: [f32; MAX_JOINTS],
    pub q0_lo: [f32; MAX_JOINTS],
}

const _: () = assert!(std::mem::size_of::<GpuInstance>().is_multiple_of(16));

/// WGSL twin: `State`: the evolving state of one instance ((hi, lo) Kahan pairs).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuState {
    pub vel_hi: [f32; MAX_DOF],
    pub vel_lo: [f32; MAX_DOF],
    pub q_hi: [f32; MAX_JOINTS],
    pub q_lo: [f32; MAX_JOINTS],
    pub cont_hi: [f32; 16],
    pub cont_lo: [f32; 16],
    pub cmd_explicit: [f32; MAX_JOINTS],
    pub cmd_damping: [f32; MAX_JOINTS],
    pub step: u32,
    pub flags: u32,
    pub trace_count: u32,
    /// Capture: the step the current hold began; the grasped point minus the target centre at
    /// the capture (in I) and the target's rotation since (w, x, y, z).
    pub held_since: u32,
    pub grasp_lever: [f32; 3],
    /// The contact's Delta (change of target centre minus EE point since t = 0) at capture.
    pub grasp_delta: [f32; 3],
    pub target_turn: [f32; 4],
    /// The schedule: the next phase that may fire; each gain's ramp.
    pub phase_next: u32,
    pub ramp_from: [f32; N_GAINS],
    pub ramp_to: [f32; N_GAINS],
    pub ramp_start: [u32; N_GAINS],
    pub ramp_duration: [f32; N_GAINS],
    /// The reference held in the base frame: 1 while held; at its trigger, x0 - x of the EE
    /// point and of W, the EE displacement and the stroke vector (hi, lo), the base position
    /// and attitude (hi, lo), x0 - p_b.
    pub frame_on: u32,
    pub frame_error_ee: [f32; 3],
    pub frame_error_w: [f32; 3],
    pub frame_ee_hi: [f32; 3],
    pub frame_ee_lo: [f32; 3],
    pub frame_stroke_hi: [f32; 3],
    pub frame_stroke_lo: [f32; 3],
    pub frame_base_hi: [f32; 7],
    pub frame_base_lo: [f32; 7],
    pub frame_lever: [f32; 3],
    /// Sensors: the measured joint changes at the last update (hi, lo), the low-passed
    /// difference rates, the low-passed wrench, 1 after the first update.
    pub sensed_previous_hi: [f32; MAX_JOINTS],
    pub sensed_previous_lo: [f32; MAX_JOINTS],
    pub sensed_rates: [f32; MAX_JOINTS],
    pub sensed_wrench: [f32; 6],
    pub sensed_started: u32,
    /// Controller model_based on the measured state: the measured joint positions' offsets from
    /// the true ones and the attitude's noise rotation at the last control update, for G.
    pub sensed_offset: [f32; MAX_JOINTS],
    pub sensed_tilt: [f32; 3],
    /// The GPU state of each controller that keeps one (the registry's `gpu_memory`), each in
    /// the kernels of its controller.
    pub controllers: crate::control::registry::GpuControllerMemory,
}

/// Slots of an instance's delay line.
pub const N_DELAY_SLOTS: usize = (MAX_DELAY + 1) * MAX_JOINTS;

/// WGSL twin: `DelayLine`: the actuators' computation delay of one instance, the commands of
/// the last MAX_DELAY + 1 control updates in a ring (push n in slot n % (MAX_DELAY + 1), joint
/// j of slot k at k * MAX_JOINTS + j) and the pushes so far. Not part of the state: its own
/// buffer, read only by the kernels with actuators, zero at the start of a run and never read
/// back (no row depends on it, and an instance runs to its end within its chunk).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuDelayLine {
    pub force: [f32; N_DELAY_SLOTS],
    pub damping: [f32; N_DELAY_SLOTS],
    pub pushes: u32,
}

/// The byte ranges of a buffer struct's groups of fields: the core, then one per optional
/// feature, in the struct's order. The kernel of a set of features declares the core and the
/// groups of those features only (State: shaders/common.wgsl, `// @if` blocks; Metrics: the
/// generated struct, [`metrics_wgsl`]), so the host writes and reads those groups.
pub struct FieldGroups {
    pub groups: Vec<(Features, std::ops::Range<usize>)>,
    pub size: usize,
}

impl FieldGroups {
    /// The size in bytes of the struct in the kernel of `features`.
    pub fn size_for(&self, features: Features) -> usize {
        self.ranges(features).map(|r| r.len()).sum()
    }

    fn ranges(&self, features: Features) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        self.groups
            .iter()
            .filter(move |(f, _)| features.contains(*f))
            .map(|(_, r)| r.clone())
    }

    /// The bytes of `items` as the kernel of `features` lays them out.
    pub fn pack<T: Pod>(&self, items: &[T], features: Features) -> Vec<u8> {
        let mut out = Vec::with_capacity(items.len() * self.size_for(features));
        for item in items {
            let bytes = bytemuck::bytes_of(item);
            for r in self.ranges(features) {
                out.extend_from_slice(&bytes[r]);
            }
        }
        out
    }

    /// `items` with the groups of `features` taken from `bytes` (laid out by the kernel of
    /// `features`); the other groups keep their values.
    pub fn unpack_into<T: Pod>(&self, bytes: &[u8], items: &mut [T], features: Features) {
        let stride = self.size_for(features);
        for (k, item) in items.iter_mut().enumerate() {
            let src = &bytes[k * stride..(k + 1) * stride];
            let dst = bytemuck::bytes_of_mut(item);
            let mut at = 0;
            for r in self.ranges(features) {
                let n = r.len();
                dst[r].copy_from_slice(&src[at..at + n]);
                at += n;
            }
        }
    }
}

macro_rules! field_groups {
    ($t:ty, [$(($feature:expr, $first:ident, $end:expr)),*]) => {{
        let mut groups = Vec::new();
        $(
            groups.push(($feature, std::mem::offset_of!($t, $first)..$end));
        )*
        FieldGroups { groups, size: std::mem::size_of::<$t>() }
    }};
}

/// [`GpuState`]'s groups (shaders/common.wgsl, State). The actuators have none: their delay
/// line is a buffer of its own ([`GpuDelayLine`]).
pub fn state_groups() -> FieldGroups {
    use std::mem::offset_of;
    let mut groups = field_groups!(
        GpuState,
        [
            (Features::NONE, vel_hi, offset_of!(GpuState, held_since)),
            (
                Features::CAPTURE,
                held_since,
                offset_of!(GpuState, phase_next)
            ),
            (
                Features::SCHEDULE,
                phase_next,
                offset_of!(GpuState, sensed_previous_hi)
            ),
            (
                Features::SENSORS,
                sensed_previous_hi,
                offset_of!(GpuState, controllers)
            )
        ]
    );
    // Each controller's GPU state, in the kernels of that controller.
    let base = offset_of!(GpuState, controllers);
    for (kind, range, _) in crate::control::registry::GPU_MEMORY {
        groups.groups.push((
            Features::controller(*kind),
            base + range.start..base + range.end,
        ));
    }
    groups
}

/// One field of [`GpuMetrics`], as its declaration (`device_metrics!` in
/// src/sim/metrics.rs) gives it.
#[derive(Clone, Copy, Debug)]
pub struct DeviceField {
    pub name: &'static str,
    /// Its WGSL type.
    pub wgsl: &'static str,
    /// The feature whose kernels hold it ([`Features::NONE`]: every kernel).
    pub feature: Features,
    /// Its byte offset in [`GpuMetrics`].
    pub offset: usize,
    /// Its doc lines.
    pub doc: &'static [&'static str],
}

/// The WGSL type of a field type of the declaration: `u32`, `f32`, `[T; N]`.
macro_rules! wgsl_type {
    (u32) => {
        "u32"
    };
    (f32) => {
        "f32"
    };
    ([$t:tt; $n:tt]) => {
        concat!("array<", wgsl_type!($t), ", ", stringify!($n), ">")
    };
}

/// The host side of the device metrics' declaration (`device_metrics!`, src/sim/metrics.rs):
/// the struct [`GpuMetrics`], its fields' table, its initial value and the readback.
macro_rules! gpu_metrics {
    (
        initial |$slider0:ident|;
        groups {
            $($feature:ident {
                $($(#[doc = $doc:literal])* $name:ident: $t:tt = $init:expr,)*
            })*
        }
        readback |$m:ident, $s:ident, $p:ident| {
            $($field:ident: $value:expr,)*
        }
    ) => {
        /// WGSL twin: `Metrics` (the kernel's generator writes it from the same declaration,
        /// [`metrics_wgsl`]): one instance's metrics as accumulated on the device.
        #[repr(C)]
        #[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
        pub struct GpuMetrics {
            $($($(#[doc = $doc])* pub $name: $t,)*)*
        }

        impl GpuMetrics {
            /// Every field, in order.
            pub const FIELDS: &'static [DeviceField] = &[$($(DeviceField {
                name: stringify!($name),
                wgsl: wgsl_type!($t),
                feature: Features::$feature,
                offset: std::mem::offset_of!(GpuMetrics, $name),
                doc: &[$($doc),*],
            },)*)*];

            /// The metrics before the first step, the slider at `slider0` [m].
            pub fn initial($slider0: f32) -> GpuMetrics {
                GpuMetrics {
                    $($($name: $init,)*)*
                }
            }
        }

        /// The row of an instance from its device metrics `m` and final state `s`.
        fn read_back($m: &GpuMetrics, $s: &GpuState, $p: &Packed) -> RunMetrics {
            RunMetrics {
                $($field: $value,)*
            }
        }
    };
}

crate::sim::metrics::device_metrics!(gpu_metrics);

/// [`GpuMetrics`]'s groups: each run of fields of one feature, up to the next run's first
/// field.
pub fn metrics_groups() -> FieldGroups {
    let fields = GpuMetrics::FIELDS;
    let size = std::mem::size_of::<GpuMetrics>();
    let mut groups: Vec<(Features, std::ops::Range<usize>)> = Vec::new();
    for (k, f) in fields.iter().enumerate() {
        if k == 0 || fields[k - 1].feature != f.feature {
            let end = fields[k..]
                .iter()
                .find(|g| g.feature != f.feature)
                .map_or(size, |g| g.offset);
            groups.push((f.feature, f.offset..end));
        }
    }
    FieldGroups { groups, size }
}

/// The WGSL struct `Metrics` of the kernel of `features`: the fields of [`GpuMetrics::FIELDS`]
/// its features hold, with their docs.
pub fn metrics_wgsl(features: Features) -> String {
    let mut s = String::from(
        "\n// The metrics of one instance, accumulated on the device; read back at the end. Host\n\
         // twin: GpuMetrics; both GENERATED from device_metrics! in src/sim/metrics.rs (the\n\
         // fields of the optional features this kernel leaves out are not here).\n\
         struct Metrics {\n",
    );
    for f in GpuMetrics::FIELDS
        .iter()
        .filter(|f| features.contains(f.feature))
    {
        for line in f.doc {
            s.push_str(&format!("    //{line}\n"));
        }
        s.push_str(&format!("    {}: {},\n", f.name, f.wgsl));
    }
    s.push_str("}\n");
    s
}

/// WGSL twin: `TraceSample`: the state after a traced step.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuTraceSample {
    pub step: u32,
    pub contact_force: f32,
    pub penetration: f32,
    pub vel: [f32; MAX_DOF],
    pub q_hi: [f32; MAX_JOINTS],
    pub q_lo: [f32; MAX_JOINTS],
    pub applied: [f32; MAX_JOINTS],
    pub cont_hi: [f32; 16],
    pub cont_lo: [f32; 16],
}

// Constants the kernel shares with the host. They are declared here only: the generator writes
// them into the kernel's header ([`KERNEL_CONSTANTS`], src/backend/gpu/shader.rs).
/// Status codes (GpuMetrics.status), as crate::sim::metrics::Status.
pub const STATUS_OK: u32 = 0;
pub const STATUS_STROKE_LIMIT: u32 = 1;
pub const STATUS_DIVERGED: u32 = 2;
pub const STATUS_SINGULAR: u32 = 3;
/// Why a run stopped (GpuMetrics.failure_code); the host writes the message.
pub const FAIL_NOT_FINITE: u32 = 1;
pub const FAIL_PENETRATION: u32 = 2;
pub const FAIL_JOINT_RATE: u32 = 3;
pub const FAIL_SINGULAR: u32 = 4;
pub const FAIL_NOT_PD: u32 = 5;
/// GpuState.flags bits.
pub const FLAG_STOPPED: u32 = 1;
pub const FLAG_FINALIZED: u32 = 2;
/// A control update happened before (model_based's G is zero at the first, as on the CPU).
pub const FLAG_HAS_PREVIOUS_GJM: u32 = 4;
pub const FLAG_WAS_IN_CONTACT: u32 = 8;
/// The contact was held (normal force positive) at the last step; the target is captured.
pub const FLAG_WAS_HELD: u32 = 16;
pub const FLAG_CAPTURED: u32 = 32;
/// GpuInstance.capture_flags bits.
pub const CAPTURE_ENABLED: u32 = 1;
pub const CAPTURE_GRASP: u32 = 2;
/// GpuInstance.sensor_flags bits: sensors on, `noisy` rates, `difference` rates, the rates'
/// low-pass filters (a < 1), the F/T sensor's low-pass filters.
pub const SENSOR_ON: u32 = 1;
pub const SENSOR_NOISY_RATES: u32 = 2;
pub const SENSOR_DIFFERENCE_RATES: u32 = 4;
pub const SENSOR_RATE_FILTER: u32 = 8;
pub const SENSOR_FORCE_FILTER: u32 = 16;
/// GpuInstance.phase_kind: a phase's trigger (0: no such phase).
pub const TRIGGER_TIME: u32 = 1;
pub const TRIGGER_GAP: u32 = 2;
pub const TRIGGER_CAPTURE: u32 = 3;
/// GpuInstance.phase_named: the bit of a phase that sets the setpoint to the slider's position
/// at the trigger (above the gains' bits).
pub const PHASE_HOLD_SETPOINT: u32 = 1 << 8;
/// ... one that holds the controllers' reference in the base frame, one that returns it to I.
pub const PHASE_TO_BASE: u32 = 1 << 9;
pub const PHASE_TO_INERTIAL: u32 = 1 << 10;
/// The "none" of a float metric the kernel takes a maximum of.
pub const NEG_HUGE: f32 = -3.0e38;
/// GpuMetrics.end_flags bits.
pub const END_IN_CONTACT: u32 = 1;
pub const END_FINALIZED: u32 = 2;
/// GpuMetrics.fault bits: the kernel's own report that a dispatch went wrong.
pub const FAULT_SHORT_COUNT: u32 = 1;
pub const FAULT_LOOP_CAP: u32 = 2;
/// Step index of no step (GpuMetrics.first_contact_step).
pub const NO_STEP: u32 = u32::MAX;
/// Indices into `GpuState::cont_hi` / `cont_lo` (the continuous state besides joints and
/// velocity): base CoM position in I (3; it starts at the origin), base attitude (4: w - 1, x,
/// y, z; it starts at identity), target centre displacement from its initial position (3),
/// target velocity in I (3), target angular velocity in I (3).
pub const C_BASE_POS: usize = 0;
pub const C_BASE_QUAT: usize = 3;
pub const C_TARGET_POS: usize = 7;
pub const C_TARGET_VEL: usize = 10;
pub const C_TARGET_ANG: usize = 13;

/// The u32 constants of the kernel's header, with the host's values.
pub const KERNEL_CONSTANTS: &[(&str, u32)] = &[
    ("STATUS_OK", STATUS_OK),
    ("STATUS_STROKE_LIMIT", STATUS_STROKE_LIMIT),
    ("STATUS_DIVERGED", STATUS_DIVERGED),
    ("STATUS_SINGULAR", STATUS_SINGULAR),
    ("FAIL_NOT_FINITE", FAIL_NOT_FINITE),
    ("FAIL_PENETRATION", FAIL_PENETRATION),
    ("FAIL_JOINT_RATE", FAIL_JOINT_RATE),
    ("FAIL_SINGULAR", FAIL_SINGULAR),
    ("FAIL_NOT_PD", FAIL_NOT_PD),
    ("FLAG_STOPPED", FLAG_STOPPED),
    ("FLAG_FINALIZED", FLAG_FINALIZED),
    ("FLAG_HAS_PREVIOUS_GJM", FLAG_HAS_PREVIOUS_GJM),
    ("FLAG_WAS_IN_CONTACT", FLAG_WAS_IN_CONTACT),
    ("FLAG_WAS_HELD", FLAG_WAS_HELD),
    ("FLAG_CAPTURED", FLAG_CAPTURED),
    ("CAPTURE_ENABLED", CAPTURE_ENABLED),
    ("CAPTURE_GRASP", CAPTURE_GRASP),
    ("SENSOR_ON", SENSOR_ON),
    ("SENSOR_NOISY_RATES", SENSOR_NOISY_RATES),
    ("SENSOR_DIFFERENCE_RATES", SENSOR_DIFFERENCE_RATES),
    ("SENSOR_RATE_FILTER", SENSOR_RATE_FILTER),
    ("SENSOR_FORCE_FILTER", SENSOR_FORCE_FILTER),
    ("TRIGGER_TIME", TRIGGER_TIME),
    ("TRIGGER_GAP", TRIGGER_GAP),
    ("TRIGGER_CAPTURE", TRIGGER_CAPTURE),
    ("PHASE_HOLD_SETPOINT", PHASE_HOLD_SETPOINT),
    ("PHASE_TO_BASE", PHASE_TO_BASE),
    ("PHASE_TO_INERTIAL", PHASE_TO_INERTIAL),
    ("END_IN_CONTACT", END_IN_CONTACT),
    ("END_FINALIZED", END_FINALIZED),
    ("FAULT_SHORT_COUNT", FAULT_SHORT_COUNT),
    ("FAULT_LOOP_CAP", FAULT_LOOP_CAP),
    ("NO_STEP", NO_STEP),
    ("C_BASE_POS", C_BASE_POS as u32),
    ("C_BASE_QUAT", C_BASE_QUAT as u32),
    ("C_TARGET_POS", C_TARGET_POS as u32),
    ("C_TARGET_VEL", C_TARGET_VEL as u32),
    ("C_TARGET_ANG", C_TARGET_ANG as u32),
];

/// Why an instance cannot go to the GPU.
#[derive(Debug, Clone, PartialEq)]
pub struct PackError(pub String);

/// What the host keeps of an instance besides its buffers: enough to turn its metrics and trace
/// samples into the CPU's row and trace.
#[derive(Clone, Debug)]
pub struct Packed {
    /// The optional features the instance uses (its kernel must have them).
    pub features: Features,
    pub instance: GpuInstance,
    pub state: GpuState,
    pub metrics: GpuMetrics,
    /// The instance's robot model (the kernel reads it by `instance.model`).
    pub model: std::sync::Arc<RobotModel>,
    /// Revolute joints of the model: the kernel that runs it.
    pub n_revolute: usize,
    pub dt: f64,
    pub total_steps: u64,
    pub max_condition_number: f64,
    pub max_joint_rate: f64,
    /// Initial joint angles [rad] and target centre [m], the origins of the trace's samples.
    pub q0: [f64; MAX_JOINTS],
    pub target0: [f64; 3],
    /// The trace (its initial row) where the instance is traced.
    pub trace: Option<Trace>,
}

impl Packed {
    /// Trace samples the kernel may write: one per `every` steps and one at the end.
    pub fn trace_capacity(&self) -> usize {
        match &self.trace {
            Some(t) => (self.total_steps / t.every.max(1) + 2) as usize,
            None => 0,
        }
    }
}

fn block(m: &Matrix6<f64>, r: usize, c: usize) -> Matrix3<f64> {
    m.fixed_view::<3, 3>(r, c).into_owned()
}

/// The (linear, angular) diagonal blocks of a 6x6 matrix, which must be block-diagonal.
fn diagonal_blocks(
    m: &Matrix6<f64>,
    controller: &str,
    name: &str,
) -> Result<[Mat3A; 2], PackError> {
    let off = block(m, 0, 3).abs().max() + block(m, 3, 0).abs().max();
    if off > 1e-12 * m.abs().max() {
        return Err(PackError(format!(
            "{controller} {name} is not block-diagonal (linear/angular coupling is not supported \
             on the GPU)"
        )));
    }
    Ok([mat3(&block(m, 0, 0)), mat3(&block(m, 3, 3))])
}

/// Pack one resolved instance: its constants, its initial state and its own robot model
/// (`sim.robot`, which carries the scenario's mass properties and mount). With `trace_rate` [Hz] the kernel also records its trace.
pub fn pack(sim: &Simulation, trace_rate: Option<f64>) -> Result<Packed, PackError> {
    let model = &*sim.robot;
    let nr = model.n_revolute;
    if crate::backend::gpu::shader::KernelShape::new(nr).is_err()
        || model.slider() + 1 != model.n_joints()
    {
        return Err(PackError(format!(
            "the GPU kernel supports {} to {MAX_REVOLUTE} revolute joints and one slider",
            crate::model::MIN_REVOLUTE
        )));
    }
    if model.joints[..nr]
        .iter()
        .any(|j| j.kind != JointKind::Revolute)
        || model.joints[model.slider()].kind != JointKind::Prismatic
    {
        return Err(PackError(
            "the GPU kernel expects revolute joints then one prismatic stage".into(),
        ));
    }
    let nj = model.n_joints();
    let slider = model.slider();
    // The slider starts at the setpoint in force at t = 0; the kernel's initial pose (the
    // trajectory's and the target's origin) is that of the nominal stage, lambda = 0.
    let lambda0 = sim.state.robot.joint_positions[slider];
    let mut nominal = sim.state.robot;
    nominal.joint_positions[slider] = 0.0;
    let state = &nominal;
    let q = &state.base_orientation;
    if (q.w, q.x, q.y, q.z) != (1.0, 0.0, 0.0, 0.0) || state.base_position != Vector3::zeros() {
        return Err(PackError(
            "the base must start at the origin, aligned with I".into(),
        ));
    }
    if sim.model.probe_force != Vector3::zeros() {
        return Err(PackError(
            "a probe force is not supported on the GPU".into(),
        ));
    }
    // Step indices go through f32 exactly up to 2^24 (the trajectory time).
    if sim.clock.total_steps >= 1 << 24 {
        return Err(PackError("too many steps for the GPU kernel".into()));
    }
    let mut data = Data::new();
    kinematics::forward_kinematics(&sim.model.mech, &mut data, state);

    let mut instance = GpuInstance::zeroed();
    for (j, joint) in model.joints.iter().enumerate() {
        let turn = match joint.kind {
            JointKind::Revolute => {
                joint.placement_rotation
                    * Rotation3::from_axis_angle(
                        &Unit::new_unchecked(joint.axis),
                        state.joint_positions[j],
                    )
                    .into_inner()
            }
            JointKind::Prismatic => joint.placement_rotation,
        };
        instance.turn0[j] = mat3(&turn);
        instance.turn0_lo[j] = mat3_lo(&turn);
    }
    let ee0 = kinematics::ee_point(&sim.model.mech, &data);
    let trajectory = &sim.model.trajectory;
    let dt = sim.model.dt;
    instance.ee_rot0 = mat3(&data.rotation[nj]);
    instance.ee_rot0_lo = mat3_lo(&data.rotation[nj]);
    instance.ee0 = vec3(&ee0);
    instance.ee0_lo = vec3_lo(&ee0);
    let dk = trajectory.direction * trajectory.distance;
    instance.traj_dk = vec3(&dk);
    instance.traj_dk_lo = vec3_lo(&dk);
    let dt_over_t = dt / trajectory.duration;
    instance.timing = Vec4::new(
        dt as f32,
        trajectory.duration as f32,
        dt_over_t as f32,
        lo(dt_over_t),
    );
    let law = &sim.model.contact;
    instance.contact = Vec4::new(
        law.stiffness as f32,
        law.damping as f32,
        law.friction as f32,
        law.friction_velocity as f32,
    );
    let stops = &sim.model.stops;
    instance.stops = Vec4::new(
        stops.lower as f32,
        stops.upper as f32,
        stops.stiffness as f32,
        stops.damping as f32,
    );
    let mut target0 = [0.0; 3];
    let body = &sim.model.target;
    let target = &sim.state.target;
    if body.enabled > 0.5 {
        // The kernel takes the gap as the initial one (f64) minus the change of |D| since t = 0,
        // computed from the f32 rounding of D0 and the displacements: the rounding of D0 (about
        // 3e-8 m) enters only through the direction, at |Delta| / |D0| of it.
        let sep = target.position - ee0;
        let sep32 = Vector3::new(sep.x as f32, sep.y as f32, sep.z as f32);
        let norm32 = sep32.cast::<f64>().norm();
        instance.target_sep = Vec4::new(sep32.x, sep32.y, sep32.z, norm32 as f32);
        instance.target_props = Vec4::new(
            body.mass as f32,
            body.radius as f32,
            body.inertia as f32,
            (model.ee_radius + body.radius - sep.norm()) as f32,
        );
        instance.target_enabled = 1;
        target0 = target.position.into();
    }
    let c = &sim.model.control;
    instance.control.y = c.dls_damping as f32;
    // The controller's code (the kernel's CONTROLLER_* constants come from the same registry).
    instance.controller = crate::control::registry::code(sim.kind);
    // The parameters of the families the controller reads (the registry's), the others zero.
    let spec = crate::control::registry::spec(sim.kind);
    let reads = |f: Family| spec.reads.contains(&f);
    if reads(Family::CartesianImpedance) {
        let name = spec.name;
        instance.mb_inv_mass = diagonal_blocks(&c.inverse_mass, name, "Md^-1")?;
        instance.mb_damping = diagonal_blocks(&c.damping, name, "D")?;
        instance.mb_stiffness = diagonal_blocks(&c.stiffness, name, "E")?;
    }
    if reads(Family::NullspaceDamping) {
        instance.control.x = c.nullspace_damping as f32;
    }
    if reads(Family::TrackingGains) {
        instance.prismatic.x = c.joint_gain as f32;
        instance.prismatic.y = c.pose_gain as f32;
        instance.feedforward = (c.velocity_feedforward > 0.5) as u32;
    }
    if reads(Family::SliderImpedance) {
        instance.prismatic.z = c.slider_stiffness as f32;
        instance.prismatic.w = c.slider_damping as f32;
        if c.has_force_sensor > 0.5 {
            instance.has_sensor = 1;
            instance.sensor_ratio = c.sensor_ratio as f32;
        }
    }
    let limits = &sim.model.limits;
    instance.control.z = limits.max_joint_rate as f32;
    instance.control.w = limits.max_condition_number as f32;
    let clock = &sim.clock;
    instance.total_steps = clock.total_steps as u32;
    instance.control_every = clock.control_every.max(1) as u32;
    instance.condition_every = clock.condition_every.max(1) as u32;

    pack_capture(sim, &mut instance)?;
    pack_sensors_and_actuators(sim, &state.joint_positions, &mut instance);

    let mut gpu_state = GpuState::zeroed();
    for k in 0..model.nv() {
        gpu_state.vel_hi[k] = state.velocity[k] as f32;
    }
    // The slider's lambda(0) (value = hi - lo).
    gpu_state.q_hi[slider] = lambda0 as f32;
    gpu_state.q_lo[slider] = -lo(lambda0);
    gpu_state.target_turn = [1.0, 0.0, 0.0, 0.0];
    let sched = &sim.model.schedule;
    for g in 0..N_GAINS {
        gpu_state.ramp_from[g] = sched.initial[g] as f32;
        gpu_state.ramp_to[g] = sched.initial[g] as f32;
    }
    // Joint displacements from the initial angles start at zero (q_hi = q_lo = 0); the base sits
    // at the origin with identity attitude (cont = 0, the quaternion stored as w - 1).
    if body.enabled > 0.5 {
        for k in 0..3 {
            gpu_state.cont_hi[C_TARGET_VEL + k] = target.velocity[k] as f32;
            gpu_state.cont_hi[C_TARGET_ANG + k] = target.angular_velocity[k] as f32;
        }
    }
    let metrics = GpuMetrics::initial(lambda0 as f32);
    let trace = trace_rate.map(|rate| {
        let mut t = Trace::new(rate, dt, nr);
        t.record_initial(sim);
        instance.trace_every = t.every.min(u32::MAX as u64) as u32;
        t
    });
    let mut q0 = [0.0; MAX_JOINTS];
    q0[..nj].copy_from_slice(&state.joint_positions[..nj]);
    let features = features_of(sim);
    Ok(Packed {
        features,
        instance,
        state: gpu_state,
        metrics,
        model: sim.robot.clone(),
        n_revolute: nr,
        dt,
        total_steps: clock.total_steps,
        max_condition_number: limits.max_condition_number,
        max_joint_rate: limits.max_joint_rate,
        q0,
        target0,
        trace,
    })
}

/// The first step index n >= 0 with n dt >= t (as the CPU's clock computes n dt).
fn first_step_at(t: f64, dt: f64) -> Result<u32, PackError> {
    let steps = t / dt;
    if steps.is_nan() || steps >= (1u64 << 24) as f64 {
        return Err(PackError(format!(
            "a schedule or capture time of {t} s is too far for the GPU kernel"
        )));
    }
    let mut n = (t / dt).ceil().max(0.0) as u64;
    while n > 0 && (n - 1) as f64 * dt >= t {
        n -= 1;
    }
    while (n as f64 * dt) < t {
        n += 1;
    }
    Ok(n as u32)
}

/// The capture and schedule constants of the instance (the CPU's [`crate::sim::capture`] and
/// [`crate::control::schedule`] parameters; times as step counts).
fn pack_capture(sim: &Simulation, instance: &mut GpuInstance) -> Result<(), PackError> {
    let dt = sim.model.dt;
    let cap = &sim.model.capture;
    if cap.enabled > 0.5 {
        instance.capture_flags = CAPTURE_ENABLED;
        if cap.grasp > 0.5 {
            instance.capture_flags |= CAPTURE_GRASP;
        }
        // The CPU's hold test: t - t_hold >= T_close (1 - 1e-9).
        instance.close_steps = first_step_at(cap.closing_time * (1.0 - 1e-9), dt)?;
        instance.grasp_stiffness = cap.stiffness as f32;
        instance.grasp_damping = cap.damping as f32;
    }
    let sched: &ScheduleParams = &sim.model.schedule;
    if sched.active > 0.5 {
        instance.schedule_active = 1;
        for k in 0..MAX_PHASES {
            if sched.on_time[k] > 0.5 {
                instance.phase_kind[k] = TRIGGER_TIME;
                instance.phase_step[k] = first_step_at(sched.at[k], dt)?;
            } else if sched.on_gap[k] > 0.5 {
                instance.phase_kind[k] = TRIGGER_GAP;
                instance.phase_gap[k] = sched.gap[k] as f32;
            } else if sched.on_capture[k] > 0.5 {
                instance.phase_kind[k] = TRIGGER_CAPTURE;
                instance.phase_step[k] = first_step_at(sched.delay[k], dt)?;
            }
            instance.phase_ramp[k] = sched.ramp[k] as f32;
            if sched.to_base[k] > 0.5 {
                instance.phase_named[k] |= PHASE_TO_BASE;
            }
            if sched.to_inertial[k] > 0.5 {
                instance.phase_named[k] |= PHASE_TO_INERTIAL;
            }
            if sched.hold[k] > 0.5 {
                instance.phase_named[k] |= (1 << SETPOINT) | PHASE_HOLD_SETPOINT;
            }
            for g in 0..N_GAINS {
                let v = sched.values[k][g];
                if !v.is_nan() {
                    instance.phase_named[k] |= 1 << g;
                    instance.phase_values[k * N_GAINS + g] = v as f32;
                }
            }
        }
    }
    for g in 0..N_GAINS {
        instance.gain_initial[g] = sched.initial[g] as f32;
    }
    Ok(())
}

/// The optional kernel features an instance uses.
pub fn features_of(sim: &Simulation) -> Features {
    let m = &sim.model;
    let mut f = Features::NONE;
    if m.capture.enabled > 0.5 {
        f = f.union(Features::CAPTURE);
    }
    if m.schedule.active > 0.5 {
        f = f.union(Features::SCHEDULE);
    }
    if m.sensors.on > 0.5 {
        f = f.union(Features::SENSORS);
    }
    if m.actuators.limited > 0.5 || m.actuators.delay > 0.0 {
        f = f.union(Features::ACTUATORS);
    }
    f = f.union(Features::controller(sim.kind));
    f
}

/// A force limit that is no limit (the CPU's infinity).
pub const NO_LIMIT: f32 = f32::MAX;

/// The sensor and actuator constants of the instance (the CPU's [`SensorParams`] and
/// [`crate::sim::actuators::ActuatorParams`]); `q0` its initial joint positions (the nominal
/// stage, lambda = 0).
fn pack_sensors_and_actuators(
    sim: &Simulation,
    q0: &[f64; MAX_JOINTS],
    instance: &mut GpuInstance,
) {
    let a = &sim.model.actuators;
    instance.limited = (a.limited > 0.5) as u32;
    instance.delay_periods = a.delay as u32;
    for (l, x) in instance.force_limit.iter_mut().zip(&a.limit) {
        *l = if x.is_finite() { *x as f32 } else { NO_LIMIT };
    }
    let p: &SensorParams = &sim.model.sensors;
    let seed = sim.clock.noise_seed;
    instance.noise_seed_lo = seed as u32;
    instance.noise_seed_hi = (seed >> 32) as u32;
    let bit = |on: bool, b: u32| if on { b } else { 0 };
    instance.sensor_flags = bit(p.on > 0.5, SENSOR_ON)
        | bit(p.noisy_rates > 0.5, SENSOR_NOISY_RATES)
        | bit(p.difference_rates > 0.5, SENSOR_DIFFERENCE_RATES)
        | bit(p.rate_filter != 1.0, SENSOR_RATE_FILTER)
        | bit(p.force_filter < 1.0, SENSOR_FORCE_FILTER);
    instance.joint_noise = p.joint_noise as f32;
    instance.joint_resolution = p.joint_resolution as f32;
    instance.joint_resolution_lo = lo(p.joint_resolution);
    instance.slider_noise = p.slider_noise as f32;
    instance.slider_resolution = p.slider_resolution as f32;
    instance.slider_resolution_lo = lo(p.slider_resolution);
    instance.joint_rate_noise = p.joint_rate_noise as f32;
    instance.slider_rate_noise = p.slider_rate_noise as f32;
    instance.rate_filter = p.rate_filter as f32;
    instance.control_period = p.period as f32;
    instance.force_noise = p.force_noise as f32;
    instance.torque_noise = p.torque_noise as f32;
    for (b, x) in instance.force_bias.iter_mut().zip(&p.bias) {
        *b = *x as f32;
    }
    instance.force_filter = p.force_filter as f32;
    instance.attitude_noise = p.attitude_noise as f32;
    instance.base_rate_noise = p.rate_noise as f32;
    for j in 0..MAX_JOINTS {
        instance.q0_hi[j] = q0[j] as f32;
        instance.q0_lo[j] = lo(q0[j]);
    }
}

/// Whether the kernel finished this instance properly (finalized, no fault, steps consistent
/// with its status); the reason where not.
pub fn check_metrics(m: &GpuMetrics, packed: &Packed) -> Result<(), String> {
    if m.fault & FAULT_LOOP_CAP != 0 {
        return Err(
            "the kernel hit the driver's loop-iteration cap (canary loop cut short)".into(),
        );
    }
    if m.fault & FAULT_SHORT_COUNT != 0 {
        return Err("a dispatch completed fewer steps than due".into());
    }
    if m.end_flags & END_FINALIZED == 0 {
        return Err(format!(
            "the run did not finish ({} of {} steps)",
            m.steps, packed.total_steps
        ));
    }
    let steps = m.steps as u64;
    match m.status {
        STATUS_OK | STATUS_STROKE_LIMIT if steps != packed.total_steps => Err(format!(
            "completed {steps} steps, expected {}",
            packed.total_steps
        )),
        STATUS_DIVERGED | STATUS_SINGULAR if steps > packed.total_steps => Err(format!(
            "completed {steps} steps, more than {}",
            packed.total_steps
        )),
        STATUS_OK | STATUS_STROKE_LIMIT | STATUS_DIVERGED | STATUS_SINGULAR => Ok(()),
        s => Err(format!("unknown status code {s}")),
    }
}

/// The row of an instance from its device metrics and final state (the CPU's definitions; see
/// [`super::DEVIATIONS`] for what differs), as `device_metrics!` (src/sim/metrics.rs) reads
/// back every field of [`RunMetrics`].
pub fn unpack(m: &GpuMetrics, state: &GpuState, packed: &Packed) -> RunMetrics {
    read_back(m, state, packed)
}

fn status_of(code: u32) -> Status {
    match code {
        STATUS_OK => Status::Ok,
        STATUS_STROKE_LIMIT => Status::StrokeLimit,
        STATUS_DIVERGED => Status::Diverged,
        _ => Status::Singular,
    }
}

/// Why the run stopped (empty where it did not), as the CPU writes it.
fn failure_message(m: &GpuMetrics, packed: &Packed) -> String {
    let t = m.failure_step as f64 * packed.dt;
    let value = m.failure_value as f64;
    match m.failure_code {
        FAIL_NOT_FINITE => format!("state not finite at t = {t:.4} s"),
        FAIL_PENETRATION => {
            format!("penetration {value:.4} m passed the EE radius at t = {t:.4} s")
        }
        FAIL_JOINT_RATE => format!(
            "joint {} rate {value:.3} rad/s passed {} rad/s at t = {t:.4} s",
            m.failure_joint + 1,
            packed.max_joint_rate
        ),
        FAIL_SINGULAR => format!(
            "GJM condition number {:.3e} passed {:.3e} at t = {t:.4} s",
            or_infinity(m.failure_value),
            packed.max_condition_number
        ),
        FAIL_NOT_PD => format!("mass matrix not positive definite at t = {t:.4} s"),
        _ => String::new(),
    }
}

/// `x`, infinity where it is at least 3e38 (the kernel's saturated maximum).
fn or_infinity(x: f32) -> f64 {
    if x >= 3.0e38 {
        f64::INFINITY
    } else {
        x as f64
    }
}

/// The time [s] of step `step` of length `dt` [s] (NaN: `NO_STEP`).
fn at_step(step: u32, dt: f64) -> f64 {
    if step == NO_STEP {
        f64::NAN
    } else {
        step as f64 * dt
    }
}

/// `x`, NaN where it is still `NEG_HUGE` (none).
fn or_nan(x: f32) -> f64 {
    if x <= NEG_HUGE {
        f64::NAN
    } else {
        x as f64
    }
}

/// A relative momentum drift, 0 where no body had momentum.
fn drift(d: f32, largest: f32) -> f64 {
    if largest > 0.0 {
        d as f64
    } else {
        0.0
    }
}

/// The RMS sqrt(sum / n) of the values whose squares the compensated pair (hi, lo) sums (value
/// hi - lo) over `n` steps (NaN: none).
fn compensated_rms(hi: f32, lo: f32, n: u32) -> f64 {
    if n == 0 {
        return f64::NAN;
    }
    let sum = hi as f64 - lo as f64;
    (sum / n as f64).sqrt()
}

/// The base attitude (w, x, y, z) of the final state `s` of a finished run (NaN where the run
/// did not finish), from its compensated pairs (w - 1, x, y, z) and normalised as the CPU's is
/// after every step.
fn final_base_attitude(m: &GpuMetrics, s: &GpuState) -> [f64; 4] {
    if m.end_flags & END_FINALIZED == 0 {
        return [f64::NAN; 4];
    }
    let c = |k: usize| s.cont_hi[C_BASE_QUAT + k] as f64 - s.cont_lo[C_BASE_QUAT + k] as f64;
    let q = [1.0 + c(0), c(1), c(2), c(3)];
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.map(|x| x / n)
}

/// The trace of a traced instance: its initial row (from the host) and the rows of the kernel's
/// samples, with the CPU's definitions (src/sim/trace.rs).
pub fn unpack_trace(samples: &[GpuTraceSample], packed: &Packed) -> Option<Trace> {
    let mut trace = packed.trace.clone()?;
    let nr = packed.n_revolute;
    let slider = nr;
    let pair = |hi: f32, lo: f32| hi as f64 - lo as f64;
    for s in samples {
        let cont = |k: usize| pair(s.cont_hi[k], s.cont_lo[k]);
        let attitude = UnitQuaternion::from_quaternion(Quaternion::new(
            1.0 + cont(C_BASE_QUAT),
            cont(C_BASE_QUAT + 1),
            cont(C_BASE_QUAT + 2),
            cont(C_BASE_QUAT + 3),
        ));
        let r = attitude.to_rotation_matrix();
        let v = |k: usize| s.vel[k] as f64;
        let mut row = TraceRow {
            time: s.step as f64 * packed.dt,
            slider_position: pair(s.q_hi[slider], s.q_lo[slider]),
            slider_rate: v(6 + slider),
            slider_force: s.applied[slider] as f64,
            contact_force: s.contact_force as f64,
            penetration: if s.penetration <= -3.0e38 {
                f64::NEG_INFINITY
            } else {
                s.penetration as f64
            },
            base_position: [cont(C_BASE_POS), cont(C_BASE_POS + 1), cont(C_BASE_POS + 2)],
            base_attitude: [attitude.w, attitude.i, attitude.j, attitude.k],
            base_velocity: (r * Vector3::new(v(0), v(1), v(2))).into(),
            base_rate_deg_s: (r * Vector3::new(v(3), v(4), v(5)))
                .map(f64::to_degrees)
                .into(),
            ..TraceRow::default()
        };
        for k in 0..nr {
            row.joint_angle_deg[k] = (packed.q0[k] + pair(s.q_hi[k], s.q_lo[k])).to_degrees();
            row.joint_rate_deg_s[k] = v(6 + k).to_degrees();
            row.joint_torque[k] = s.applied[k] as f64;
        }
        if packed.instance.target_enabled != 0 {
            for k in 0..3 {
                row.target_position[k] = packed.target0[k] + cont(C_TARGET_POS + k);
                row.target_velocity[k] = cont(C_TARGET_VEL + k);
            }
        }
        trace.rows.push(row);
    }
    Some(trace)
}
