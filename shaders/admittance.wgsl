// ffsweep GPU kernel, stage "admittance" (src/control/admittance.rs): model_based's target
// impedance realised by position, the slider locked at lambda = 0. The measured wrench moves a
// reference frame through the impedance, and the revolute joints track it:
//   a_r = xdd0 + Ma^-1 [F_int - Da (v_r - xd0) - Ea e_r0],  e_r0 = [p_r - x0 ; log(R_r R0^T)]
//   v_r += T_c a_r,  p_r += T_c v_r(lin),  R_r = exp(T_c v_r(ang)) R_r
//   tau_r = G_thetad (J_D+ (v_r + G_ee e_r) - thetad),  e_r = [p_r - x ; log(R_r R^T)]
// (the -G_thetad thetad part implicit). The reference is kept as small numbers: its offset
// p_r - x0(t) from the virtual trajectory's point at the update's time (a Kahan pair: value
// hi - lo; the CPU keeps p_r - x0(0) in f64: offsets of millimetres would cost the f32 path
// their rounding, 5e-10 m, times the tracking gains), the vector part of its turn R_r R0^T
// against the EE's initial rotation (the unit quaternion's w follows from it: the turn stays far
// below a half turn), and its twist v_r.

// @if admittance
// The reference's state (State.admittance; src/control/admittance.rs, GpuMemory): its offset from
// the virtual trajectory's point at the next control update (Kahan pair, value hi - lo), the
// vector part of its turn against the EE's initial rotation, and its twist (linear, angular).
struct AdmittanceMemory {
    offset_hi: array<f32, 3>,
    offset_lo: array<f32, 3>,
    turn: array<f32, 3>,
    velocity: array<f32, 6>,
}

// What the controller reads besides model_based's impedance: G_thetad, G_ee, T_c.
struct AdmittanceParams {
    joint_gain: f32,
    pose_gain: f32,
    period: f32,
}

// The instance's admittance constants: the tracking gains and the control period.
fn admittance_params(i: u32) -> AdmittanceParams {
    let ins = &instances[i];
    return AdmittanceParams((*ins).prismatic.x, (*ins).prismatic.y, (*ins).control_period);
}

// I + 2 w [v]x + 2 [v]x^2 - I, the rotation of the unit quaternion (w, v) less the identity
// (small entries kept exact).
fn turn_less_identity(v: vec3<f32>) -> mat3x3<f32> {
    let w = sqrt(max(1.0 - dot(v, v), 0.0));
    let vx = mat3x3<f32>(vec3<f32>(0.0, v.z, -v.y), vec3<f32>(-v.z, 0.0, v.x),
                         vec3<f32>(v.y, -v.x, 0.0));
    return 2.0 * w * vx + 2.0 * (vx * vx);
}

// The command at state `s` (kinematics `k`, reference `r`, J_D `jd` at the EE point, the desired
// pose and model_based's impedance with the schedule's factors of the step's constants `*sp`),
// with the wrench `wrench` on the EE about the EE point; moves the reference by one control
// period.
fn admittance(k: Kinematics, r: Reference, jd: Gjm, wrench: Force, s: ptr<function, State>,
              sp: ptr<function, StepParams>, p: AdmittanceParams) -> Command {
    // (Read where used, not copied: the impedance is 352 bytes.)
    let pose = &(*sp).pose;
    let mb = &(*sp).model_based;
    let d_ee = ee_change(k, (*pose).ee);
    let virt = trajectory_at(r, (*pose).trajectory, (*s).step);
    // x0 - x of the virtual trajectory (whichever reference is in force), R0_ee R^T - I.
    let e_traj = r.error_ee + virt.offset_change - d_ee;
    let turn_ee = attitude_error(k, r, (*pose).ee_rot0);
    // x0 - x and R0 R^T - I of the desired pose against the EE, its twist and acceleration.
    // @if !schedule
    let e_lin = e_traj;
    let attitude = turn_ee;
    let rate_lin = virt.velocity;
    let rate_ang = vec3<f32>(0.0);
    let accel = virt.acceleration;
    // @endif
    // @if schedule
    var e_lin = e_traj;
    var attitude = turn_ee;
    var rate_lin = virt.velocity;
    var rate_ang = vec3<f32>(0.0);
    var accel = virt.acceleration;
    if ((*s).frame_on != 0u) {
        // The reference held in the base frame (frame.wgsl): xd0 its twist, xdd0 = 0.
        let fd = frame_desired(k, r, s, (*pose).ee, attitude);
        e_lin = fd.error_ee;
        attitude = fd.attitude;
        rate_lin = fd.velocity;
        rate_ang = fd.rate;
        accel = vec3<f32>(0.0);
    }
    // @endif
    // The reference against the EE (p_r - x, R_r R^T - I) and against the desired pose.
    let delta = vec3<f32>((*s).admittance.offset_hi[0], (*s).admittance.offset_hi[1], (*s).admittance.offset_hi[2])
        - vec3<f32>((*s).admittance.offset_lo[0], (*s).admittance.offset_lo[1], (*s).admittance.offset_lo[2]);
    let tv = vec3<f32>((*s).admittance.turn[0], (*s).admittance.turn[1], (*s).admittance.turn[2]);
    let turn = turn_less_identity(tv);
    let c = turn + turn_ee + turn * turn_ee;
    let e0_lin = delta + (e_traj - e_lin);
    let e0_ang = log_of_near_identity(c + transpose(attitude) + c * transpose(attitude));

    let v_lin = vec3<f32>((*s).admittance.velocity[0], (*s).admittance.velocity[1], (*s).admittance.velocity[2]);
    let v_ang = vec3<f32>((*s).admittance.velocity[3], (*s).admittance.velocity[4], (*s).admittance.velocity[5]);
    let f = (*mb).factors;
    let a_lin = accel + (*mb).inv_mass[0] * (wrench.lin
        - ((*mb).damping[0] * (v_lin - rate_lin)) * f.y - ((*mb).stiffness[0] * e0_lin) * f.z) * f.x;
    let a_ang = (*mb).inv_mass[1] * (wrench.ang - ((*mb).damping[1] * (v_ang - rate_ang)) * f.y
        - ((*mb).stiffness[1] * e0_ang) * f.z) * f.x;

    // Semi-implicit Euler over one control period.
    let tc = p.period;
    let vn_lin = v_lin + a_lin * tc;
    let vn_ang = v_ang + a_ang * tc;
    (*s).admittance.velocity = array<f32, 6>(vn_lin.x, vn_lin.y, vn_lin.z, vn_ang.x, vn_ang.y, vn_ang.z);
    // p_r moves by T_c v_r, the trajectory's point by T_c (xd0 + T_c xdd0 / 2) (to third order
    // in T_c) until the next update.
    let step_lin = vn_lin * tc;
    let traj_step = tc * (virt.velocity + (0.5 * tc) * virt.acceleration);
    let to_ee_next = delta + step_lin + e_traj;
    for (var q = 0u; q < 3u; q++) { // @unroll
        let sum = kahan((*s).admittance.offset_hi[q], (*s).admittance.offset_lo[q], step_lin[q] - traj_step[q]);
        (*s).admittance.offset_hi[q] = sum.x;
        (*s).admittance.offset_lo[q] = sum.y;
    }
    // exp(T_c omega) (w, v): (dw w - dv.v, dw v + w dv + dv x v).
    let half = 0.5 * tc * length(vn_ang);
    var dv = 0.5 * tc * vn_ang;
    var dw = 1.0;
    if (half > 0.0) {
        let sc = mf_sincos(half);
        dv = vn_ang * (sc.x / length(vn_ang));
        dw = sc.y;
    }
    let tw = sqrt(max(1.0 - dot(tv, tv), 0.0));
    let nv = dw * tv + tw * dv + cross(dv, tv);
    (*s).admittance.turn = array<f32, 3>(nv.x, nv.y, nv.z);

    // Tracking of the moved reference, its twist fed forward.
    let turn_next = turn_less_identity(nv);
    let e_ang = log_of_near_identity(turn_next + turn_ee + turn_next * turn_ee);
    let twist = Force(vn_lin + to_ee_next * p.pose_gain, vn_ang + e_ang * p.pose_gain);
    let thetad_cmd = dls_apply(dls(jd, (*mb).dls_damping), jd, twist);
    var out: Command;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        out.force[j] = p.joint_gain * thetad_cmd[j];
        out.damping[j] = p.joint_gain;
    }
    return out;
}

// The controller's kernel entry (the generated dispatch, controller_command, calls it): the
// command from the true state `*s` with the step's constants `*p`.
fn admittance_command(k: Kinematics, r: Reference, mm: MassMatrix, bias: array<f32, NV>,
                      cpl: Coupling, jd: Gjm, wrench: Force, s: ptr<function, State>,
                      p: ptr<function, StepParams>) -> Command {
    return admittance(k, r, jd, wrench, s, p, admittance_params((*p).instance));
}

// @if sensors
// The kernel entry on the measured state `*sm` (controller_sensed_command calls it): the
// reference lives in the true state `*s`, of which `*sm` is a copy.
fn admittance_sensed_command(k: Kinematics, cpl: Coupling, d_ee: vec3<f32>, jd: Gjm,
                             s: ptr<function, State>, km: Kinematics, r: Reference,
                             mm_m: MassMatrix, cpl_m: Coupling, jd_m: Gjm, sensed: Force,
                             sm: ptr<function, State>, p: ptr<function, StepParams>) -> Command {
    let cmd = admittance(km, r, jd_m, sensed, sm, p, admittance_params((*p).instance));
    (*s).admittance = (*sm).admittance;
    return cmd;
}
// @endif
// @endif
