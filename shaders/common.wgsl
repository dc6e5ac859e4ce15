// ffsweep GPU kernel, common part: the buffer structs and bindings, small helpers and the
// spatial algebra. The host (src/backend/gpu/shader.rs) prepends the size constants of the
// model and concatenates the stage files in the order of the CPU step:
//   reference, kinematics, crba, rnea, momentum, contact, capture, schedule, jacobian,
//   trajectory, model_based, prismatic, admittance, condition, solve, integrate, metrics, trace, noise, step,
//   main.
// Each stage is a function of explicit inputs returning its outputs (structs in, structs out);
// the only module-level variables are the buffer bindings below.
//
// One invocation simulates one instance, in f32. Every struct here that lives in a buffer has a
// host twin in src/backend/gpu/layout.rs named Gpu<Name>; a test (tests/suite/gpu_shaders.rs) checks
// with naga that sizes and field offsets agree, and that the header's constants (generated
// from the host's) equal the Rust ones.
//
// Conventions (as on the CPU path, src/dynamics): spatial vectors in the inertial frame I about
// I's origin, (linear, angular); generalized velocity = [base linear (base frame), base angular
// (base frame), joint rates]. Positions are kept as the f32 rounding of a double-f32 reference
// pose plus small f32 displacements (reference.wgsl, kinematics.wgsl).

// Controller kinds (GpuInstance.controller, CONTROLLER_*) and locks_slider(): generated into
// the header from src/control/registry.rs.

// The constants shared with the host (STATUS_*, FAIL_*, FLAG_*, CAPTURE_*, SENSOR_*,
// TRIGGER_*, PHASE_*, END_*, FAULT_*, NO_STEP, NEG_HUGE, and C_*: the indices into
// State.cont_hi / cont_lo) are generated into the header from src/backend/gpu/layout.rs
// (KERNEL_CONSTANTS), where each is declared with its meaning.

// Host twin: GpuParams (uniform, one per chunk).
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
    inertia: mat3x3<f32>,
}

// One joint. Host twin: GpuJoint.
struct Joint {
    // Rotation of the joint frame relative to the parent body frame.
    rotation: mat3x3<f32>,
    // Origin of the joint frame in the parent frame [m]; translation + translation_lo is the
    // f64 value.
    translation: vec3<f32>,
    translation_lo: vec3<f32>,
    // Unit axis in the joint frame (axis + axis_lo: the f64 value).
    axis: vec3<f32>,
    axis_lo: vec3<f32>,
}

// One robot model (an instance's, or one shared by a group of instances). Host twin: GpuModel.
struct Model {
    base: Body,
    // bodies[j] is the child of joints[j] (the slider body last, with the instance's mass).
    bodies: array<Body, MAX_JOINTS>,
    joints: array<Joint, MAX_JOINTS>,
    // xyz: EE point in the slider body frame [m]; w: EE sphere radius [m]; ee + ee_lo: f64.
    ee: vec4<f32>,
    ee_lo: vec3<f32>,
}

// Everything constant of one instance, resolved on the host by sim::Simulation::new.
// Host twin: GpuInstance.
struct Instance {
    // Placement rotation times the joint's initial rotation, per joint: R0[j+1] = R0[j] turn0[j]
    // (turn0 + turn0_lo: the f64 value).
    turn0: array<mat3x3<f32>, MAX_JOINTS>,
    turn0_lo: array<mat3x3<f32>, MAX_JOINTS>,
    // The EE body's rotation at t = 0 (the desired orientation R0), hi and lo.
    ee_rot0: mat3x3<f32>,
    ee_rot0_lo: mat3x3<f32>,
    // EE point at t = 0 [m] (ee0 + ee0_lo: f64).
    ee0: vec3<f32>,
    ee0_lo: vec3<f32>,
    // The virtual trajectory's travel vector (g + p) k_a [m], hi and lo.
    traj_dk: vec3<f32>,
    traj_dk_lo: vec3<f32>,
    // xyz: c_t0 - c_e0, target centre minus EE point at t = 0 [m]; w: its norm.
    target_sep: vec4<f32>,
    // x: mass [kg]; y: radius [m]; z: inertia [kg m^2]; w: initial penetration r_e + R_t - |D0|.
    target_props: vec4<f32>,
    // Hunt-Crossley k, alpha; friction mu, v_eps.
    contact: vec4<f32>,
    // Slider end stops: lower, upper [m], stiffness [N/m], damping [N s/m].
    stops: vec4<f32>,
    // Controller model_based: Md^-1, D, E in I, linear block then angular block.
    mb_inv_mass: array<mat3x3<f32>, 2>,
    mb_damping: array<mat3x3<f32>, 2>,
    mb_stiffness: array<mat3x3<f32>, 2>,
    // x: K_n; y: lambda_dls; z: max joint rate [rad/s]; w: max GJM condition number.
    control: vec4<f32>,
    // Controller prismatic: G_thetad, G_ee, slider E, slider D.
    prismatic: vec4<f32>,
    // x: dt [s]; y: T, the approach duration [s]; z, w: dt / T, hi and lo.
    timing: vec4<f32>,
    // m_s / Md where an axial force sensor is used (has_sensor).
    sensor_ratio: f32,
    // Index of this instance's robot model in the models buffer.
    model: u32,
    controller: u32,
    total_steps: u32,
    control_every: u32,
    condition_every: u32,
    target_enabled: u32,
    feedforward: u32,
    has_sensor: u32,
    // Steps between trace samples (0: no trace), and the first sample's slot in the traces buffer.
    trace_every: u32,
    trace_offset: u32,
    // Capture (capture.wgsl): CAPTURE_* bits; the closing time in steps; the grasp's k_g [N/m]
    // and c_g [N s/m].
    capture_flags: u32,
    close_steps: u32,
    grasp_stiffness: f32,
    grasp_damping: f32,
    // The impedance schedule (schedule.wgsl): 1 where there is one; per phase its trigger
    // (TRIGGER_*), the trigger's step (time: the first step at or past it; capture: the steps
    // after the capture), its gap [m], its ramp [s], the parameters it names (bit g: gain g)
    // and their new values (phase k, gain g at k * N_GAINS + g); each gain's initial value.
    schedule_active: u32,
    phase_kind: array<u32, MAX_PHASES>,
    phase_step: array<u32, MAX_PHASES>,
    phase_gap: array<f32, MAX_PHASES>,
    phase_ramp: array<f32, MAX_PHASES>,
    phase_named: array<u32, MAX_PHASES>,
    phase_values: array<f32, N_PHASE_VALUES>,
    gain_initial: array<f32, N_GAINS>,
    // Actuators (actuators.wgsl): 1 where some joint has a limit; the computation delay
    // [control periods]; each joint's force limit [N m, N] (3e38: none), the slider last.
    limited: u32,
    delay_periods: u32,
    force_limit: array<f32, MAX_JOINTS>,
    // Sensors (sensors.wgsl): the instance's noise seed (lo, hi words); SENSOR_* bits; noise of
    // the revolute encoders [rad] and their resolution [rad] (hi, lo); the same for the slider [m];
    // `noisy` rate noise of the revolute joints [rad/s] and the slider [m/s]; the rates'
    // low-pass coefficient; the control period [s]; F/T noise [N], [N m], bias (force, torque
    // in I) and low-pass coefficient; navigation noise (attitude [rad], rate [rad/s]); each
    // joint's initial angle (hi, lo: the encoders quantise the angle, not its change).
    noise_seed_lo: u32,
    noise_seed_hi: u32,
    sensor_flags: u32,
    joint_noise: f32,
    joint_resolution: f32,
    joint_resolution_lo: f32,
    slider_noise: f32,
    slider_resolution: f32,
    slider_resolution_lo: f32,
    joint_rate_noise: f32,
    slider_rate_noise: f32,
    rate_filter: f32,
    control_period: f32,
    force_noise: f32,
    torque_noise: f32,
    force_bias: array<f32, 6>,
    force_filter: f32,
    attitude_noise: f32,
    base_rate_noise: f32,
    q0_hi: array<f32, MAX_JOINTS>,
    q0_lo: array<f32, MAX_JOINTS>,
}

// The evolving state of one instance between dispatches. Host twin: GpuState.
// Integrated quantities are (hi, lo) Kahan pairs: value = hi - lo.
struct State {
    vel_hi: array<f32, MAX_DOF>,
    vel_lo: array<f32, MAX_DOF>,
    // Joint displacements from the initial angles (revolute [rad]; the slider's lambda [m]).
    q_hi: array<f32, MAX_JOINTS>,
    q_lo: array<f32, MAX_JOINTS>,
    // See C_* above.
    cont_hi: array<f32, 16>,
    cont_lo: array<f32, 16>,
    // The held command (zero-order hold between control updates).
    cmd_explicit: array<f32, MAX_JOINTS>,
    cmd_damping: array<f32, MAX_JOINTS>,
    step: u32,
    flags: u32,
    // Trace samples written so far.
    trace_count: u32,
    // The fields of each optional feature follow, in this order, each group present only in
    // the kernels of that feature (the host writes and reads the groups of the kernel's
    // features: src/backend/gpu/layout.rs, StateGroups).
    // @if capture
    // Capture: the step the current hold began; the grasped target point minus the target
    // centre at the capture (in I), and the target's rotation since (unit quaternion w, x, y, z).
    // The change Delta of the contact's d at the capture (so that p_P - c_e is computed from
    // differences of small displacements).
    held_since: u32,
    grasp_lever: array<f32, 3>,
    grasp_delta: array<f32, 3>,
    target_turn: array<f32, 4>,
    // @endif
    // @if schedule
    // The schedule: the next phase that may fire; each gain's ramp (from, to, first step,
    // duration [s]; 0: a step).
    phase_next: u32,
    ramp_from: array<f32, N_GAINS>,
    ramp_to: array<f32, N_GAINS>,
    ramp_start: array<u32, N_GAINS>,
    ramp_duration: array<f32, N_GAINS>,
    // The reference held in the base frame (frame.wgsl): 1 when held; at its trigger, x0 - x
    // of the EE point and of W, the EE point's displacement from its initial position and the
    // stroke vector (df: hi, lo), the base position and attitude (w - 1, x, y, z; df), and
    // x0 - p_b.
    frame_on: u32,
    frame_error_ee: array<f32, 3>,
    frame_error_w: array<f32, 3>,
    frame_ee_hi: array<f32, 3>,
    frame_ee_lo: array<f32, 3>,
    frame_stroke_hi: array<f32, 3>,
    frame_stroke_lo: array<f32, 3>,
    frame_base_hi: array<f32, 7>,
    frame_base_lo: array<f32, 7>,
    frame_lever: array<f32, 3>,
    // @endif
    // @if sensors
    // The sensors' memory: the measured joint positions at the last update (changes from the
    // initial angles, as (hi, lo) pairs), the low-passed difference rates, the low-passed wrench, and
    // whether an update happened.
    sensed_previous_hi: array<f32, MAX_JOINTS>,
    sensed_previous_lo: array<f32, MAX_JOINTS>,
    sensed_rates: array<f32, MAX_JOINTS>,
    sensed_wrench: array<f32, 6>,
    sensed_started: u32,
    // Controller model_based on the measured state: the measured joint positions' offsets from
    // the true ones and the attitude's noise rotation at the last control update, for G
    // (model_based.wgsl, gjm_difference_times).
    sensed_offset: array<f32, MAX_JOINTS>,
    sensed_tilt: array<f32, 3>,
    // @endif
    // The GPU state of each controller that keeps one (its stage declares the struct),
    // generated from src/control/registry.rs.
    // @controller_memory
}

// @if actuators
// The actuators' computation delay of one instance: the commands of the last MAX_DELAY + 1
// control updates in a ring (the command of push n in slot n % (MAX_DELAY + 1), joint j of
// slot k at k * MAX_JOINTS + j), and the pushes so far. Its own buffer, not a State field:
// delay_push reads and writes it in place at control updates, so that the invocation's
// copies of the State (main's, the sensors' measured one) do not hold it. Host twin:
// GpuDelayLine.
struct DelayLine {
    force: array<f32, N_DELAY_SLOTS>,
    damping: array<f32, N_DELAY_SLOTS>,
    pushes: u32,
}
// @endif

// struct Metrics, the metrics of one instance accumulated on the device, is generated into
// the header from its declaration with its host twin (device_metrics! in src/sim/metrics.rs).

// One sample of a trace: the state after a step and what the step applied. Host twin:
// GpuTraceSample (the host turns it into the CPU's trace row).
struct TraceSample {
    step: u32,
    contact_force: f32,
    penetration: f32,
    vel: array<f32, MAX_DOF>,
    q_hi: array<f32, MAX_JOINTS>,
    q_lo: array<f32, MAX_JOINTS>,
    applied: array<f32, MAX_JOINTS>,
    cont_hi: array<f32, 16>,
    cont_lo: array<f32, 16>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> models: array<Model>;
@group(0) @binding(2) var<storage, read> instances: array<Instance>;
@group(0) @binding(3) var<storage, read_write> states: array<State>;
@group(0) @binding(4) var<storage, read_write> metrics: array<Metrics>;
@group(0) @binding(5) var<storage, read_write> traces: array<TraceSample>;
// @if actuators
@group(0) @binding(8) var<storage, read_write> delays: array<DelayLine>;
// @endif

// ---------------------------------------------------------------------------------------------
// Helpers.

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
// turns a plain Kahan sum back into the naive one (measured on lavapipe).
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

// Value (hi + lo) of the Kahan pair (s, c) of the state (value s - c).
fn pair_df(s: f32, c: f32) -> vec2<f32> {
    return vec2<f32>(s, -c);
}

// Change of a Kahan pair since its df reference, in f32 (precise: both are close).
fn pair_delta(s: f32, c: f32, reference: vec2<f32>) -> f32 {
    return (s - reference.x) - (c + reference.y);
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
    // First moment m c.
    h: vec3<f32>,
    mass: f32,
    // Rotational inertia about I's origin (symmetric): its diagonal and (xy, xz, yz).
    diag: vec3<f32>,
    off: vec3<f32>,
}

// A symmetric matrix from its diagonal and (xy, xz, yz), and back (the upper triangle).
fn sym_mat(diag: vec3<f32>, off: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(vec3<f32>(diag.x, off.x, off.y), vec3<f32>(off.x, diag.y, off.z),
                       vec3<f32>(off.y, off.z, diag.z));
}

fn sym_diag(m: mat3x3<f32>) -> vec3<f32> {
    return vec3<f32>(m[0][0], m[1][1], m[2][2]);
}

fn sym_off(m: mat3x3<f32>) -> vec3<f32> {
    return vec3<f32>(m[1][0], m[2][0], m[2][1]);
}

// The rotational inertia of `i` times w.
fn sym_mul(i: Inertia, w: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(i.diag.x * w.x + i.off.x * w.y + i.off.y * w.z,
                     i.off.x * w.x + i.diag.y * w.y + i.off.z * w.z,
                     i.off.y * w.x + i.off.z * w.y + i.diag.z * w.z);
}

const MOTION_ZERO: Motion = Motion(vec3<f32>(0.0), vec3<f32>(0.0));
const FORCE_ZERO: Force = Force(vec3<f32>(0.0), vec3<f32>(0.0));
const INERTIA_ZERO: Inertia = Inertia(vec3<f32>(0.0), 0.0, vec3<f32>(0.0), vec3<f32>(0.0));

fn motion_add(a: Motion, b: Motion) -> Motion {
    return Motion(a.lin + b.lin, a.ang + b.ang);
}

fn motion_scale(a: Motion, s: f32) -> Motion {
    return Motion(a.lin * s, a.ang * s);
}

fn force_add(a: Force, b: Force) -> Force {
    return Force(a.lin + b.lin, a.ang + b.ang);
}

fn force_scale(a: Force, s: f32) -> Force {
    return Force(a.lin * s, a.ang * s);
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
    return Force(m.lin * i.mass + cross(m.ang, i.h), cross(i.h, m.lin) + sym_mul(i, m.ang));
}

fn inertia_add(a: Inertia, b: Inertia) -> Inertia {
    return Inertia(a.h + b.h, a.mass + b.mass, a.diag + b.diag, a.off + b.off);
}

// A body of mass `mass`, centre of mass `com` (in I), inertia `icom` about it in I's axes.
fn inertia_from_body(mass: f32, com: vec3<f32>, icom: mat3x3<f32>) -> Inertia {
    let parallel = IDENTITY3 * dot(com, com) - outer(com, com);
    let rot = icom + parallel * mass;
    return Inertia(com * mass, mass, sym_diag(rot), sym_off(rot));
}

// Mass properties of one body as the kinematics holds them: centre of mass (xyz) and mass
// (w), and the inertia about the centre of mass in body axes (symmetric).
struct BodyInertia {
    com_mass: vec4<f32>,
    diag: vec3<f32>,
    off: vec3<f32>,
}

fn body_of(b: Body) -> BodyInertia {
    return BodyInertia(b.com_mass, sym_diag(b.inertia), sym_off(b.inertia));
}

// The spatial inertia in I of body `b` at rotation r and origin p.
fn body_inertia(b: BodyInertia, r: mat3x3<f32>, p: vec3<f32>) -> Inertia {
    let com = p + r * b.com_mass.xyz;
    let icom = r * sym_mat(b.diag, b.off) * transpose(r);
    return inertia_from_body(b.com_mass.w, com, icom);
}

// The wrench of force f acting at point p.
fn force_at_point(f: vec3<f32>, p: vec3<f32>) -> Force {
    return Force(f, cross(p, f));
}

// S_base^T f: the generalized base force of wrench f, (linear, angular) in base axes, for the
// base at rotation rot0 and origin pos0.
fn base_force(rot0: mat3x3<f32>, pos0: vec3<f32>, f: Force) -> Force {
    let rt = transpose(rot0);
    return Force(rt * f.lin, rt * (f.ang - cross(pos0, f.lin)));
}

// A base motion-subspace column: base linear velocity along `axis` (a column of the base
// rotation), or with `angular` base angular velocity about it.
fn base_subspace(axis: vec3<f32>, pos0: vec3<f32>, angular: bool) -> Motion {
    if (!angular) {
        return Motion(axis, vec3<f32>(0.0));
    }
    return Motion(cross(pos0, axis), axis);
}
