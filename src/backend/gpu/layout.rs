//! Host twins of the kernel's buffer structs (shaders/common.wgsl), and their packing from a
//! resolved [`Simulation`]. Each `Gpu*` struct names its WGSL twin; tests/gpu_shaders.rs checks
//! with naga's layouter that sizes and field offsets agree. Everything is `#[repr(C)]` of
//! 4-byte fields, with 16-byte groups (`[f32; 4]`, [`GpuMat3`]) placed at multiples of 16 and
//! explicit padding, so that the C layout is the WGSL storage layout.

use crate::dynamics::{kinematics, Data};
use crate::model::{JointKind, RobotModel, MAX_DOF, MAX_JOINTS, MAX_REVOLUTE};
use crate::sim::metrics::{RunMetrics, Status};
use crate::sim::scenario::ControllerKind;
use crate::sim::Simulation;
use bytemuck::{Pod, Zeroable};
use nalgebra::{Matrix3, Matrix6, Rotation3, Unit, Vector3};

/// WGSL twin: `Mat3` (three columns, w unused).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMat3 {
    pub c0: [f32; 4],
    pub c1: [f32; 4],
    pub c2: [f32; 4],
}

impl GpuMat3 {
    pub fn from_matrix(m: &Matrix3<f64>) -> Self {
        let col = |c: usize| [m[(0, c)] as f32, m[(1, c)] as f32, m[(2, c)] as f32, 0.0];
        GpuMat3 {
            c0: col(0),
            c1: col(1),
            c2: col(2),
        }
    }
}

fn vec4(v: &Vector3<f64>, w: f64) -> [f32; 4] {
    [v.x as f32, v.y as f32, v.z as f32, w as f32]
}

/// The part of `x` that its f32 rounding misses (x = hi + lo to about 48 bits).
fn lo(x: f64) -> f32 {
    (x - (x as f32) as f64) as f32
}

fn vec4_lo(v: &Vector3<f64>) -> [f32; 4] {
    [lo(v.x), lo(v.y), lo(v.z), 0.0]
}

fn mat3_lo(m: &Matrix3<f64>) -> GpuMat3 {
    let col = |c: usize| [lo(m[(0, c)]), lo(m[(1, c)]), lo(m[(2, c)]), 0.0];
    GpuMat3 {
        c0: col(0),
        c1: col(1),
        c2: col(2),
    }
}

/// WGSL twin: `Params` (uniform).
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

/// WGSL twin: `Body`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuBody {
    pub com_mass: [f32; 4],
    pub inertia: GpuMat3,
}

impl GpuBody {
    pub fn from_body(b: &crate::model::Body) -> Self {
        GpuBody {
            com_mass: vec4(&b.com, b.mass),
            inertia: GpuMat3::from_matrix(&b.inertia_com),
        }
    }
}

/// WGSL twin: `Joint`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuJoint {
    pub rotation: GpuMat3,
    pub translation: [f32; 4],
    pub translation_lo: [f32; 4],
    pub axis: [f32; 4],
    pub axis_lo: [f32; 4],
    /// 0 revolute, 1 prismatic.
    pub kind: u32,
    pub _pad: [u32; 3],
}

/// WGSL twin: `Model`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuModel {
    pub base: GpuBody,
    pub bodies: [GpuBody; MAX_JOINTS],
    pub joints: [GpuJoint; MAX_JOINTS],
    /// EE point in the slider frame (xyz), EE radius (w).
    pub ee: [f32; 4],
    pub ee_lo: [f32; 4],
    pub n_revolute: u32,
    pub n_joints: u32,
    pub slider_lower: f32,
    pub slider_upper: f32,
}

impl GpuModel {
    pub fn from_model(model: &RobotModel) -> Self {
        let mut m = GpuModel {
            base: GpuBody::from_body(&model.base),
            ee: vec4(&model.ee_offset, model.ee_radius),
            ee_lo: vec4_lo(&model.ee_offset),
            n_revolute: model.n_revolute as u32,
            n_joints: model.n_joints() as u32,
            slider_lower: model.slider_limits.0 as f32,
            slider_upper: model.slider_limits.1 as f32,
            ..Default::default()
        };
        for (i, (joint, body)) in model.joints.iter().zip(&model.bodies).enumerate() {
            m.bodies[i] = GpuBody::from_body(body);
            m.joints[i] = GpuJoint {
                rotation: GpuMat3::from_matrix(&joint.placement_rotation),
                translation: vec4(&joint.placement_translation, 0.0),
                translation_lo: vec4_lo(&joint.placement_translation),
                axis: vec4(&joint.axis, 0.0),
                axis_lo: vec4_lo(&joint.axis),
                kind: match joint.kind {
                    JointKind::Revolute => 0,
                    JointKind::Prismatic => 1,
                },
                _pad: [0; 3],
            };
        }
        m
    }
}

/// WGSL twin: `Instance`: the constants of one instance.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuInstance {
    pub turn0: [GpuMat3; MAX_JOINTS],
    pub turn0_lo: [GpuMat3; MAX_JOINTS],
    pub ee_rot0: [GpuMat3; 2],
    pub ee_body: GpuBody,
    pub trajectory: [f32; 4],
    pub timing: [f32; 4],
    pub target_sep: [f32; 4],
    pub target_props: [f32; 4],
    pub target_v: [f32; 4],
    pub target_w: [f32; 4],
    pub ee0: [f32; 4],
    pub ee0_lo: [f32; 4],
    pub traj_dk: [f32; 4],
    pub traj_dk_lo: [f32; 4],
    pub dt_over_t: [f32; 4],
    pub contact: [f32; 4],
    pub stops: [f32; 4],
    pub mb_inv_mass: [GpuMat3; 2],
    pub mb_damping: [GpuMat3; 2],
    pub mb_stiffness: [GpuMat3; 2],
    pub control: [f32; 4],
    pub prismatic: [f32; 4],
    pub sensor: [f32; 4],
    pub v0: [f32; MAX_DOF],
    pub controller: u32,
    pub total_steps: u32,
    pub control_every: u32,
    pub condition_every: u32,
    pub target_enabled: u32,
    pub feedforward: u32,
    pub has_sensor: u32,
    pub _pad0: u32,
}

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
    pub _pad: [u32; 2],
}

/// WGSL twin: `Metrics`: one instance's metrics as accumulated on the device.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMetrics {
    pub status: u32,
    pub steps: u32,
    pub contact_steps: u32,
    pub contact_episodes: u32,
    pub first_contact_step: u32,
    pub end_flags: u32,
    pub fault: u32,
    pub failure_code: u32,
    pub failure_step: u32,
    pub failure_joint: u32,
    pub dispatches: u32,
    pub failure_value: f32,
    pub peak_joint_torque: [f32; MAX_REVOLUTE],
    pub peak_slider_force: f32,
    pub peak_contact_force: f32,
    pub max_penetration: f32,
    pub slider_min: f32,
    pub slider_max: f32,
    pub peak_base_rate: f32,
    pub max_condition_number: f32,
    pub final_base_velocity: [f32; 3],
    pub final_base_rate: [f32; 3],
    pub final_target_velocity: [f32; 3],
}

// Constants shared with shaders/common.wgsl (tests/gpu_shaders.rs checks they agree).
pub const CONTROLLER_MODEL_BASED: u32 = 0;
pub const CONTROLLER_PRISMATIC: u32 = 1;
pub const CONTROLLER_PASSIVE: u32 = 2;
pub const STATUS_OK: u32 = 0;
pub const STATUS_STROKE_LIMIT: u32 = 1;
pub const STATUS_DIVERGED: u32 = 2;
pub const STATUS_SINGULAR: u32 = 3;
pub const FAIL_NOT_FINITE: u32 = 1;
pub const FAIL_PENETRATION: u32 = 2;
pub const FAIL_JOINT_RATE: u32 = 3;
pub const FAIL_SINGULAR: u32 = 4;
pub const FAIL_NOT_PD: u32 = 5;
pub const END_IN_CONTACT: u32 = 1;
pub const END_FINALIZED: u32 = 2;
pub const FAULT_SHORT_COUNT: u32 = 1;
pub const FAULT_LOOP_CAP: u32 = 2;
pub const NO_STEP: u32 = u32::MAX;
/// Index of the base attitude (w - 1, x, y, z) in `GpuState::cont_hi`.
pub const C_BASE_QUAT: usize = 3;
pub const C_TARGET_VEL: usize = 10;
pub const C_TARGET_ANG: usize = 13;

/// Why an instance cannot go to the GPU.
#[derive(Debug, Clone, PartialEq)]
pub struct PackError(pub String);

/// What the host keeps of an instance besides the buffers: enough to turn its metrics into a row.
#[derive(Clone, Debug)]
pub struct Packed {
    pub instance: GpuInstance,
    pub state: GpuState,
    pub metrics: GpuMetrics,
    pub dt: f64,
    pub total_steps: u64,
    pub max_condition_number: f64,
    pub max_joint_rate: f64,
}

fn block(m: &Matrix6<f64>, r: usize, c: usize) -> Matrix3<f64> {
    m.fixed_view::<3, 3>(r, c).into_owned()
}

/// The (linear, angular) diagonal blocks of a 6x6 matrix, which must be block-diagonal.
fn diagonal_blocks(m: &Matrix6<f64>, name: &str) -> Result<[GpuMat3; 2], PackError> {
    let off = block(m, 0, 3).abs().max() + block(m, 3, 0).abs().max();
    if off > 1e-12 * m.abs().max() {
        return Err(PackError(format!(
            "{name} is not block-diagonal (linear/angular coupling is not supported on the GPU)"
        )));
    }
    Ok([
        GpuMat3::from_matrix(&block(m, 0, 0)),
        GpuMat3::from_matrix(&block(m, 3, 3)),
    ])
}

/// Pack one resolved instance. `base` is the model the backend was given (its buffer); the
/// instance's own model may differ only in the slider body's mass properties.
pub fn pack(base: &RobotModel, sim: &Simulation) -> Result<Packed, PackError> {
    let model = &*sim.robot;
    if model.n_joints() != base.n_joints() || model.n_revolute != base.n_revolute {
        return Err(PackError(
            "the instance's robot model differs from the backend's".into(),
        ));
    }
    // The kernel reads one shared model buffer; an instance whose robot differs from it (other
    // than in the slider body's mass properties, which come per instance) runs on the CPU.
    let same_body = |a: &crate::model::Body, b: &crate::model::Body| {
        a.mass == b.mass && a.com == b.com && a.inertia_com == b.inertia_com
    };
    let slider_index = model.slider();
    let differs = !same_body(&model.base, &base.base)
        || model.joints.iter().zip(&base.joints).any(|(a, b)| {
            a.placement_translation != b.placement_translation
                || a.placement_rotation != b.placement_rotation
                || a.axis != b.axis
        })
        || model
            .bodies
            .iter()
            .zip(&base.bodies)
            .enumerate()
            .any(|(k, (a, b))| k != slider_index && !same_body(a, b));
    if differs {
        return Err(PackError(
            "its robot's mass properties or mount differ from the shared model's, which this kernel does not take per instance".into(),
        ));
    }
    if model.n_revolute > MAX_REVOLUTE || model.slider() + 1 != model.n_joints() {
        return Err(PackError(format!(
            "the GPU kernel supports up to {MAX_REVOLUTE} revolute joints and one slider"
        )));
    }
    if model.joints[..model.n_revolute]
        .iter()
        .any(|j| j.kind != JointKind::Revolute)
        || model.joints[model.slider()].kind != JointKind::Prismatic
    {
        return Err(PackError(
            "the GPU kernel expects revolute joints then one prismatic stage".into(),
        ));
    }
    let state = &sim.state.robot;
    let nj = model.n_joints();
    let slider = model.slider();
    if state.joint_positions[slider] != 0.0 {
        return Err(PackError("the slider must start at lambda = 0".into()));
    }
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

    let mut turn0 = [GpuMat3::default(); MAX_JOINTS];
    let mut turn0_lo = [GpuMat3::default(); MAX_JOINTS];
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
        turn0[j] = GpuMat3::from_matrix(&turn);
        turn0_lo[j] = mat3_lo(&turn);
    }
    let ee0 = kinematics::ee_point(&sim.model.mech, &data);
    let trajectory = &sim.model.trajectory;
    let dt = sim.model.dt;

    let mut instance = GpuInstance::zeroed();
    instance.turn0 = turn0;
    instance.turn0_lo = turn0_lo;
    instance.ee_rot0 = [
        GpuMat3::from_matrix(&data.rotation[nj]),
        mat3_lo(&data.rotation[nj]),
    ];
    instance.ee_body = GpuBody::from_body(&model.bodies[slider]);
    instance.trajectory = vec4(&trajectory.direction, trajectory.distance);
    instance.ee0 = vec4(&ee0, 0.0);
    instance.ee0_lo = vec4_lo(&ee0);
    let dk = trajectory.direction * trajectory.distance;
    instance.traj_dk = vec4(&dk, 0.0);
    instance.traj_dk_lo = vec4_lo(&dk);
    let dt_over_t = dt / trajectory.duration;
    instance.dt_over_t = [dt_over_t as f32, lo(dt_over_t), 0.0, 0.0];
    let law = &sim.model.contact;
    instance.contact = [
        law.stiffness as f32,
        law.damping as f32,
        law.friction as f32,
        law.friction_velocity as f32,
    ];
    let stops = &sim.model.stops;
    instance.stops = [
        stops.lower as f32,
        stops.upper as f32,
        stops.stiffness as f32,
        stops.damping as f32,
    ];
    let body = &sim.model.target;
    let target = &sim.state.target;
    if body.enabled > 0.5 {
        // The separation in f32 is the geometry the kernel simulates: the initial penetration
        // comes from the rounded vector, in f64, so that the gap is consistent with it.
        let sep = target.position - ee0;
        let sep32 = Vector3::new(sep.x as f32, sep.y as f32, sep.z as f32);
        let norm = sep32.cast::<f64>().norm();
        instance.target_sep = [sep32.x, sep32.y, sep32.z, norm as f32];
        instance.target_props = [
            body.mass as f32,
            body.radius as f32,
            body.inertia as f32,
            (model.ee_radius + body.radius - norm) as f32,
        ];
        instance.target_v = vec4(&target.velocity, 0.0);
        instance.target_w = vec4(&target.angular_velocity, 0.0);
        instance.target_enabled = 1;
    }
    let c = &sim.model.control;
    let period;
    instance.control[1] = c.dls_damping as f32;
    match sim.kind {
        ControllerKind::ModelBased => {
            instance.controller = CONTROLLER_MODEL_BASED;
            instance.mb_inv_mass = diagonal_blocks(&c.inverse_mass, "model_based Md^-1")?;
            instance.mb_damping = diagonal_blocks(&c.damping, "model_based D")?;
            instance.mb_stiffness = diagonal_blocks(&c.stiffness, "model_based E")?;
            instance.control[0] = c.nullspace_damping as f32;
            period = c.period;
        }
        ControllerKind::Prismatic => {
            instance.controller = CONTROLLER_PRISMATIC;
            instance.prismatic = [
                c.joint_gain as f32,
                c.pose_gain as f32,
                c.slider_stiffness as f32,
                c.slider_damping as f32,
            ];
            instance.feedforward = (c.velocity_feedforward > 0.5) as u32;
            if c.has_force_sensor > 0.5 {
                instance.has_sensor = 1;
                instance.sensor[0] = c.sensor_ratio as f32;
            }
            period = dt * sim.clock.control_every as f64;
        }
        ControllerKind::Passive => {
            instance.controller = CONTROLLER_PASSIVE;
            period = dt * sim.clock.control_every as f64;
        }
    }
    instance.control[2] = sim.model.limits.max_joint_rate as f32;
    instance.control[3] = sim.model.limits.max_condition_number as f32;
    instance.timing = [
        dt as f32,
        (1.0 / trajectory.duration) as f32,
        trajectory.duration as f32,
        period as f32,
    ];
    for k in 0..model.nv() {
        instance.v0[k] = state.velocity[k] as f32;
    }
    instance.total_steps = sim.clock.total_steps as u32;
    instance.control_every = sim.clock.control_every.max(1) as u32;
    instance.condition_every = sim.clock.condition_every.max(1) as u32;

    let mut gpu_state = GpuState::zeroed();
    for k in 0..model.nv() {
        gpu_state.vel_hi[k] = state.velocity[k] as f32;
    }
    // Joint displacements from the initial angles start at zero (q_hi = q_lo = 0); the base sits
    // at the origin with identity attitude (cont = 0, the quaternion stored as w - 1).
    if body.enabled > 0.5 {
        for k in 0..3 {
            gpu_state.cont_hi[C_TARGET_VEL + k] = target.velocity[k] as f32;
            gpu_state.cont_hi[C_TARGET_ANG + k] = target.angular_velocity[k] as f32;
        }
    }
    let mut metrics = GpuMetrics::zeroed();
    metrics.first_contact_step = NO_STEP;
    Ok(Packed {
        instance,
        state: gpu_state,
        metrics,
        dt,
        total_steps: sim.clock.total_steps,
        max_condition_number: sim.model.limits.max_condition_number,
        max_joint_rate: sim.model.limits.max_joint_rate,
    })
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

fn f(x: f32) -> f64 {
    if x >= 3.0e38 {
        f64::INFINITY
    } else {
        x as f64
    }
}

fn f3(x: &[f32; 3]) -> [f64; 3] {
    [x[0] as f64, x[1] as f64, x[2] as f64]
}

/// The row of an instance from its device metrics (the CPU's definitions; see
/// [`super::DEVIATIONS`] for what differs).
pub fn unpack(m: &GpuMetrics, packed: &Packed) -> RunMetrics {
    let dt = packed.dt;
    let mut row = RunMetrics::empty(0.0);
    row.status = match m.status {
        STATUS_OK => Status::Ok,
        STATUS_STROKE_LIMIT => Status::StrokeLimit,
        STATUS_DIVERGED => Status::Diverged,
        _ => Status::Singular,
    };
    let t = m.failure_step as f64 * dt;
    let value = m.failure_value as f64;
    row.failure = match m.failure_code {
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
            f(m.failure_value),
            packed.max_condition_number
        ),
        FAIL_NOT_PD => format!("mass matrix not positive definite at t = {t:.4} s"),
        _ => String::new(),
    };
    row.steps = m.steps as u64;
    row.simulated_time = m.steps as f64 * dt;
    for j in 0..MAX_REVOLUTE {
        row.peak_joint_torque[j] = m.peak_joint_torque[j] as f64;
    }
    row.peak_slider_force = m.peak_slider_force as f64;
    row.peak_contact_force = m.peak_contact_force as f64;
    row.contact_time = m.contact_steps as f64 * dt;
    row.contact_episodes = m.contact_episodes;
    row.first_contact_time = if m.first_contact_step == NO_STEP {
        f64::NAN
    } else {
        m.first_contact_step as f64 * dt
    };
    row.max_penetration = m.max_penetration as f64;
    row.slider_min = m.slider_min as f64;
    row.slider_max = m.slider_max as f64;
    row.final_base_velocity = f3(&m.final_base_velocity);
    row.final_base_rate = f3(&m.final_base_rate);
    row.peak_base_rate = m.peak_base_rate as f64;
    row.final_target_velocity = f3(&m.final_target_velocity);
    row.in_contact_at_end = m.end_flags & END_IN_CONTACT != 0;
    // Not computed on the device (see DEVIATIONS).
    row.linear_momentum_drift = f64::NAN;
    row.angular_momentum_drift = f64::NAN;
    row.max_condition_number = f(m.max_condition_number);
    row
}
