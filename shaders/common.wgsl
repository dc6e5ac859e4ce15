// ffsweep GPU kernel, part 1 of 10: sizes, the buffer structs, the bindings, small helpers and
// the spatial algebra. The host concatenates the files in the order of
// `src/backend/gpu/shader.rs` (common, df, linalg_unrolled, kinematics, crba, rnea, jacobian,
// contact, control, step) into one module with one entry point, `main`, in step.wgsl.
//
// One invocation simulates one instance, in f32. Every struct here that lives in a buffer has a
// host twin in src/backend/gpu/layout.rs with the same name (`Gpu*`); a test
// (tests/gpu_shaders.rs) checks that sizes and field offsets agree, and that the constants below
// equal the Rust ones (crate::model::MAX_*).
//
// Conventions (as on the CPU path, src/dynamics): spatial vectors in the inertial frame I about
// I's origin, (linear, angular); generalized velocity = [base linear (base frame), base angular
// (base frame), joint rates]. Positions are kept as the f32 reference of the initial pose (host
// computed in f64) plus a small f32 displacement (SPEC section 9), re-based once per dispatch
// (kinematics.wgsl).

// Model maxima: equal to crate::model::{MAX_REVOLUTE, MAX_JOINTS, MAX_BODIES, MAX_DOF}.
const MAX_REVOLUTE: u32 = 9u;
const MAX_JOINTS: u32 = 10u;
const MAX_BODIES: u32 = 11u;
const MAX_DOF: u32 = 16u;
// Size of the padded Schur system of the implicit solve (= MAX_JOINTS).
const SCHUR: u32 = 10u;

// The model's joint counts, set by the host from the URDF model when it builds the pipeline
// (pipeline-overridable constants; the defaults are the maxima). The joints 0..N_REVOLUTE are
// revolute and joint N_REVOLUTE is the prismatic stage (src/model/urdf.rs enforces this chain).
// Every loop over joints is written out as calls with constant indices guarded by these, so
// that no array is indexed at run time: lavapipe lowers a dynamically indexed array to code
// whose cost grows with the array's size, and counts every loop iteration against its cap.
override N_JOINTS: u32 = 10u;
override N_REVOLUTE: u32 = 9u;
// Invocations per workgroup, set by the host per adapter (lavapipe: its SIMD width, so that
// small batches spread over the CPU cores; a GPU: 64).
override WORKGROUP_SIZE: u32 = 64u;

// Controller kinds (GpuInstance.controller).
const CONTROLLER_MODEL_BASED: u32 = 0u;
const CONTROLLER_PRISMATIC: u32 = 1u;
const CONTROLLER_PASSIVE: u32 = 2u;

// Joint kinds (GpuJoint.kind).
const JOINT_REVOLUTE: u32 = 0u;
const JOINT_PRISMATIC: u32 = 1u;

// Status codes (GpuMetrics.status), as crate::sim::metrics::Status.
const STATUS_OK: u32 = 0u;
const STATUS_STROKE_LIMIT: u32 = 1u;
const STATUS_DIVERGED: u32 = 2u;
const STATUS_SINGULAR: u32 = 3u;

// Why a run stopped (GpuMetrics.failure_code); the host writes the message.
const FAIL_NONE: u32 = 0u;
const FAIL_NOT_FINITE: u32 = 1u;
const FAIL_PENETRATION: u32 = 2u;
const FAIL_JOINT_RATE: u32 = 3u;
const FAIL_SINGULAR: u32 = 4u;
const FAIL_NOT_PD: u32 = 5u;

// GpuState.flags bits.
const FLAG_STOPPED: u32 = 1u;
const FLAG_FINALIZED: u32 = 2u;
// A control update happened before (model_based's G is zero at the first, as on the CPU).
const FLAG_HAS_PREVIOUS_GJM: u32 = 4u;
const FLAG_WAS_IN_CONTACT: u32 = 8u;

// GpuMetrics.end_flags bits.
const END_IN_CONTACT: u32 = 1u;
const END_FINALIZED: u32 = 2u;

// GpuMetrics.fault bits: the kernel's own report that a dispatch went wrong.
const FAULT_SHORT_COUNT: u32 = 1u;
const FAULT_LOOP_CAP: u32 = 2u;

// Indices into GpuState.cont_hi / cont_lo (the continuous state besides joints and velocity).
const C_BASE_POS: u32 = 0u;      // 3: base CoM position in I (it starts at the origin)
const C_BASE_QUAT: u32 = 3u;     // 4: base attitude (w - 1, x, y, z); it starts at identity
const C_TARGET_POS: u32 = 7u;    // 3: target centre displacement from its initial position
const C_TARGET_VEL: u32 = 10u;   // 3: target velocity in I
const C_TARGET_ANG: u32 = 13u;   // 3: target angular velocity in I

const NEG_HUGE: f32 = -3.0e38;

// A 3x3 matrix in a buffer: three columns, w unused. Host twin: GpuMat3.
struct Mat3 {
    c0: vec4<f32>,
    c1: vec4<f32>,
    c2: vec4<f32>,
}

// Host twin: GpuParams (uniform, one per dispatch batch).
struct Params {
    n_instances: u32,
    // Time steps per dispatch (per invocation).
    steps: u32,
    // A runtime 0, XOR-ed into bit patterns to make values opaque to the optimiser.
    zero: u32,
    // A runtime 2: the trip count of the canary loop that detects lavapipe's loop cap.
    canary: u32,
}

// Mass properties of one body in its own frame. Host twin: GpuBody.
struct Body {
    // xyz: centre of mass [m]; w: mass [kg].
    com_mass: vec4<f32>,
    // Inertia about the centre of mass, body axes [kg m^2].
    inertia: Mat3,
}

// One joint. Host twin: GpuJoint.
struct Joint {
    // Rotation of the joint frame relative to the parent body frame.
    rotation: Mat3,
    // xyz: origin of the joint frame in the parent frame [m]; translation + translation_lo is
    // the f64 value.
    translation: vec4<f32>,
    translation_lo: vec4<f32>,
    // xyz: unit axis in the joint frame (axis + axis_lo: the f64 value).
    axis: vec4<f32>,
    axis_lo: vec4<f32>,
    kind: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// The robot model, from the URDF. Host twin: GpuModel.
struct Model {
    base: Body,
    // bodies[i] is the child of joints[i]; the slider body's mass properties come per instance.
    bodies: array<Body, 10>,
    joints: array<Joint, 10>,
    // xyz: EE point in the slider body frame [m]; w: EE sphere radius [m]; ee + ee_lo: f64.
    ee: vec4<f32>,
    ee_lo: vec4<f32>,
    n_revolute: u32,
    n_joints: u32,
    slider_lower: f32,
    slider_upper: f32,
}

// Everything constant of one instance, resolved on the host by sim::Simulation::new.
// Host twin: GpuInstance.
struct Instance {
    // Placement rotation times the joint's initial rotation, per joint: R0[j+1] = R0[j] turn0[j]
    // (turn0 + turn0_lo: the f64 value).
    turn0: array<Mat3, 10>,
    turn0_lo: array<Mat3, 10>,
    // The EE body's rotation at t = 0 (the desired orientation R0), hi and lo.
    ee_rot0: array<Mat3, 2>,
    // Mass properties of the slider (EE) body of this instance (slider.mass may change them).
    ee_body: Body,
    // xyz: approach direction k_a; w: travel g + p [m].
    trajectory: vec4<f32>,
    // x: dt [s]; y: 1 / T; z: T [s]; w: control period [s].
    timing: vec4<f32>,
    // xyz: c_t0 - c_e0, target centre minus EE point at t = 0 [m]; w: its norm.
    target_sep: vec4<f32>,
    // x: mass [kg]; y: radius [m]; z: inertia [kg m^2]; w: initial penetration r_e + R_t - |D0|.
    target_props: vec4<f32>,
    // xyz: initial target velocity [m/s] and angular velocity [rad/s] in I.
    target_v: vec4<f32>,
    target_w: vec4<f32>,
    // xyz: EE point at t = 0 [m] (ee0 + ee0_lo: f64).
    ee0: vec4<f32>,
    ee0_lo: vec4<f32>,
    // xyz: the virtual trajectory's travel vector (g + p) k_a [m], hi and lo.
    traj_dk: vec4<f32>,
    traj_dk_lo: vec4<f32>,
    // x, y: dt / T, hi and lo.
    dt_over_t: vec4<f32>,
    // Hunt-Crossley k, alpha; friction mu, v_eps.
    contact: vec4<f32>,
    // Slider end stops: lower, upper [m], stiffness [N/m], damping [N s/m].
    stops: vec4<f32>,
    // Controller model_based: Md^-1, D, E in I, linear block then angular block.
    mb_inv_mass: array<Mat3, 2>,
    mb_damping: array<Mat3, 2>,
    mb_stiffness: array<Mat3, 2>,
    // x: K_n; y: lambda_dls; z: max joint rate [rad/s]; w: max GJM condition number.
    control: vec4<f32>,
    // Controller prismatic: G_thetad, G_ee, slider E, slider D.
    prismatic: vec4<f32>,
    // x: m_s / Md where an axial force sensor is used.
    sensor: vec4<f32>,
    // Initial generalized velocity.
    v0: array<f32, 16>,
    controller: u32,
    total_steps: u32,
    control_every: u32,
    condition_every: u32,
    target_enabled: u32,
    feedforward: u32,
    has_sensor: u32,
    _pad0: u32,
}

// The evolving state of one instance between dispatches. Host twin: GpuState.
// Integrated quantities are (hi, lo) Kahan pairs: value = hi - lo.
struct State {
    vel_hi: array<f32, 16>,
    vel_lo: array<f32, 16>,
    // Joint displacements from the initial angles (revolute [rad]; the slider's lambda [m]).
    q_hi: array<f32, 10>,
    q_lo: array<f32, 10>,
    // See C_* above.
    cont_hi: array<f32, 16>,
    cont_lo: array<f32, 16>,
    // The held command (zero-order hold between control updates).
    cmd_explicit: array<f32, 10>,
    cmd_damping: array<f32, 10>,
    step: u32,
    flags: u32,
    _pad0: u32,
    _pad1: u32,
}

// The metrics of one instance, accumulated on the device; the only buffer read back.
// Host twin: GpuMetrics.
struct Metrics {
    status: u32,
    // Steps completed (observe_step calls).
    steps: u32,
    contact_steps: u32,
    contact_episodes: u32,
    // Step index of the first contact; 0xffffffff: none.
    first_contact_step: u32,
    // END_IN_CONTACT | END_FINALIZED.
    end_flags: u32,
    fault: u32,
    failure_code: u32,
    failure_step: u32,
    failure_joint: u32,
    // Dispatches that ran this instance (diagnostic).
    dispatches: u32,
    failure_value: f32,
    peak_joint_torque: array<f32, 9>,
    peak_slider_force: f32,
    peak_contact_force: f32,
    max_penetration: f32,
    slider_min: f32,
    slider_max: f32,
    // [deg/s]
    peak_base_rate: f32,
    max_condition_number: f32,
    final_base_velocity: array<f32, 3>,
    // [deg/s]
    final_base_rate: array<f32, 3>,
    final_target_velocity: array<f32, 3>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> model: Model;
@group(0) @binding(2) var<storage, read> instances: array<Instance>;
@group(0) @binding(3) var<storage, read_write> states: array<State>;
@group(0) @binding(4) var<storage, read_write> metrics: array<Metrics>;

// ---------------------------------------------------------------------------------------------
// Helpers.

fn m3(m: Mat3) -> mat3x3<f32> {
    return mat3x3<f32>(m.c0.xyz, m.c1.xyz, m.c2.xyz);
}

const IDENTITY3: mat3x3<f32> = mat3x3<f32>(
    vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));

// The skew-symmetric matrix of v: skew(v) * w == cross(v, w).
fn skew(v: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(vec3<f32>(0.0, v.z, -v.y), vec3<f32>(-v.z, 0.0, v.x), vec3<f32>(v.y, -v.x, 0.0));
}

fn outer(a: vec3<f32>, b: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(a * b.x, a * b.y, a * b.z);
}

// x, hidden from the optimiser (params.zero is a runtime 0): WGSL allows reassociation, which
// turns a plain Kahan sum back into the naive one (TECH-NOTES.md).
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ params.zero);
}

// One step of Kahan summation of `x` into the pair (s, c) (value = s - c); returns the new pair.
fn kahan(s: f32, c: f32, x: f32) -> vec2<f32> {
    let y = opaque(x - c);
    let t = s + y;
    let c_new = (opaque(t) - s) - y;
    return vec2<f32>(t, c_new);
}

// WGSL has no isnan/isinf; the exponent bits tell.
fn finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn finite3(v: vec3<f32>) -> bool {
    return finite(v.x) && finite(v.y) && finite(v.z);
}

// ---------------------------------------------------------------------------------------------
// Spatial algebra (src/dynamics/spatial.rs): all in I about I's origin.

struct Motion {
    lin: vec3<f32>,
    ang: vec3<f32>,
}

struct Force {
    lin: vec3<f32>,
    ang: vec3<f32>,
}

struct Inertia {
    mass: f32,
    // First moment m c.
    h: vec3<f32>,
    // Rotational inertia about I's origin.
    rot: mat3x3<f32>,
}

const MOTION_ZERO: Motion = Motion(vec3<f32>(0.0), vec3<f32>(0.0));
const FORCE_ZERO: Force = Force(vec3<f32>(0.0), vec3<f32>(0.0));

fn motion_add(a: Motion, b: Motion) -> Motion {
    return Motion(a.lin + b.lin, a.ang + b.ang);
}

fn motion_scale(a: Motion, s: f32) -> Motion {
    return Motion(a.lin * s, a.ang * s);
}

fn force_add(a: Force, b: Force) -> Force {
    return Force(a.lin + b.lin, a.ang + b.ang);
}

// v x m (crm).
fn cross_motion(v: Motion, m: Motion) -> Motion {
    return Motion(cross(v.ang, m.lin) + cross(v.lin, m.ang), cross(v.ang, m.ang));
}

// v x* f (crf).
fn cross_force(v: Motion, f: Force) -> Force {
    return Force(cross(v.ang, f.lin), cross(v.ang, f.ang) + cross(v.lin, f.lin));
}

fn power(m: Motion, f: Force) -> f32 {
    return dot(m.lin, f.lin) + dot(m.ang, f.ang);
}

fn inertia_mul(i: Inertia, m: Motion) -> Force {
    return Force(m.lin * i.mass + cross(m.ang, i.h), cross(i.h, m.lin) + i.rot * m.ang);
}

fn inertia_add(a: Inertia, b: Inertia) -> Inertia {
    return Inertia(a.mass + b.mass, a.h + b.h, a.rot + b.rot);
}

// A body of mass `mass`, centre of mass `com` (in I), inertia `icom` about it in I's axes.
fn inertia_from_body(mass: f32, com: vec3<f32>, icom: mat3x3<f32>) -> Inertia {
    let parallel = IDENTITY3 * dot(com, com) - outer(com, com);
    return Inertia(mass, com * mass, icom + parallel * mass);
}

// The wrench of force f acting at point p.
fn force_at_point(f: vec3<f32>, p: vec3<f32>) -> Force {
    return Force(f, cross(p, f));
}
