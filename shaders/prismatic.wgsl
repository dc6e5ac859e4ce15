// ffsweep GPU kernel, stage "prismatic": the controller of the paper's eqs. 41 and 43
// (src/control/prismatic.rs): the revolute joints track the virtual trajectory with the GJM
// Cartesian velocity controller at W (the EE point with the slider at rest), the slider alone
// provides the impedance along the approach:
//   tau_r = G_thetad (J_W+ G_ee e_W - thetad)       (the -G_thetad thetad part implicit)
//   u     = -E (lambda - lambda0) - D (lambdad - lambdad0)   (the -D lambdad part implicit)

// The controller's gains.
struct PrismaticParams {
    // G_thetad, G_ee, slider E, slider D.
    gains: vec4<f32>,
    dls_damping: f32,
    // m_s / Md with the axial force sensor (has_sensor), else unused.
    sensor_ratio: f32,
    has_sensor: bool,
    feedforward: bool,
    // The setpoint lambda0 [m] and its rate [m/s] (the schedule's; 0 without one).
    setpoint: f32,
    setpoint_rate: f32,
}

// The command at state `s` (kinematics `k`, reference `r`, J_W `jw` at W, desired pose `pose`),
// with `axial` the contact force on the EE along the slider axis.
fn prismatic(k: Kinematics, r: Reference, jw: Gjm, axial: f32, s: ptr<function, State>, pose: Pose,
             p: PrismaticParams) -> Command {
    let virt = trajectory_at(r, pose.trajectory, (*s).step);
    let lambda = (*s).q_hi[SLIDER];
    // @if !schedule
    let e_w = r.error_w + virt.offset_change - (ee_change(k, pose.ee) - stroke_change(k));
    let e_ang = orientation_error(k, r, pose.ee_rot0);
    let velocity = virt.velocity;
    // @endif
    // @if schedule
    var e_w = r.error_w + virt.offset_change - (ee_change(k, pose.ee) - stroke_change(k));
    var e_ang = orientation_error(k, r, pose.ee_rot0);
    var velocity = virt.velocity;
    var rate = vec3<f32>(0.0);
    if ((*s).frame_on != 0u) {
        // The reference held in the base frame (frame.wgsl), with its twist as feed-forward.
        let fd = frame_desired(k, r, s, pose.ee, attitude_error(k, r, pose.ee_rot0));
        e_w = fd.error_w;
        e_ang = log_of_near_identity(fd.attitude);
        velocity = fd.velocity;
        rate = fd.rate;
    }
    // @endif
    var desired = Force(e_w * p.gains.y, e_ang * p.gains.y);
    if (p.feedforward) {
        desired.lin += velocity;
        // @if schedule
        desired.ang += rate;
        // @endif
    }
    let thetad_cmd = dls_apply(dls(jw, p.dls_damping), jw, desired);
    var out: Command;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        out.force[j] = p.gains.x * thetad_cmd[j];
        out.damping[j] = p.gains.x;
    }
    let position_only = -p.gains.z * (lambda - p.setpoint) + p.gains.w * p.setpoint_rate;
    if (!p.has_sensor) {
        out.force[SLIDER] = position_only;
        out.damping[SLIDER] = p.gains.w;
    } else {
        out.force[SLIDER] = p.sensor_ratio * (position_only + axial) - axial;
        out.damping[SLIDER] = p.sensor_ratio * p.gains.w;
    }
    return out;
}

// The controller's kernel entry (the generated dispatch, controller_command, calls it): the
// command from state `*s` with the step's constants `*p`, the axial force from the wrench on the
// EE. Without a prismatic_sensed_command the dispatch on the measured state calls this one with
// the measured kinematics, mass matrix, Jacobian, wrench and state.
fn prismatic_command(k: Kinematics, r: Reference, mm: MassMatrix, bias: array<f32, NV>,
                     cpl: Coupling, jd: Gjm, wrench: Force, s: ptr<function, State>,
                     p: ptr<function, StepParams>) -> Command {
    return prismatic(k, r, jd, dot(wrench.lin, k.sub[SLIDER].lin), s, (*p).pose, (*p).prismatic);
}
