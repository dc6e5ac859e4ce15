// ffsweep GPU kernel, stage "model_based": the controller of the paper's eq. 40
// (src/control/model_based.rs), the slider locked at lambda = 0:
//   a_d = xdd0 + Md^-1 [E e + D (xd0 - xd) + F_int]
//   tau = Mm J+ (a_d - G) + c_m - J_D^T F_int - (I - J+ J_D) K_n thetad

// The controller's gains.
struct ModelBasedParams {
    // Md^-1, D, E in I: linear block, angular block.
    inv_mass: array<mat3x3<f32>, 2>,
    damping: array<mat3x3<f32>, 2>,
    stiffness: array<mat3x3<f32>, 2>,
    // K_n, lambda_dls.
    nullspace_damping: f32,
    dls_damping: f32,
    // The schedule's factors on Md^-1, D and E (1 without one).
    factors: vec3<f32>,
}

fn revolute_rates(s: ptr<function, State>) -> Row {
    var out: Row;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        out[j] = (*s).vel_hi[6u + j];
    }
    return out;
}

// X y over the revolute joints (6 entries).
fn coupling_times(c: Coupling, y: Row) -> array<f32, 6> {
    var out = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        for (var r = 0u; r < 6u; r++) { // @unroll
            out[r] += c.x[r][j] * y[j];
        }
    }
    return out;
}

// The command at state `s` (kinematics `k`, reference `r`, mass matrix `mm`, bias `bias`,
// coupling `c`, J_D `jd` at the EE point, the desired pose and the gains of the step's constants
// `*sp`), with the contact wrench `wrench` on the EE about the EE point. `has_previous`: a
// control update happened before (G is zero at the first, as the CPU's backward difference).
// On a measured state (`differenced`), G is `g_difference` (the CPU's backward difference of the
// measured J_D, gjm_difference_times) instead of the analytic rate along the measured motion.
fn model_based(k: Kinematics, r: Reference, mm: MassMatrix, bias: array<f32, NV>, c: Coupling,
               jd: Gjm, wrench: Force, s: ptr<function, State>, sp: ptr<function, StepParams>,
               has_previous: bool,
               // @if sensors
               differenced: bool, g_difference: Force,
               // @endif
               ) -> Command {
    // (Read where used, not copied: the gains are 352 bytes.)
    let pose = &(*sp).pose;
    let mb = &(*sp).model_based;
    let thetad = revolute_rates(s);
    let d_ee = ee_change(k, (*pose).ee);
    let virt = trajectory_at(r, (*pose).trajectory, (*s).step);
    // @if !schedule
    let e_lin = r.error_ee + virt.offset_change - d_ee;
    let e_ang = orientation_error(k, r, (*pose).ee_rot0);
    let rate_lin = virt.velocity - jd.xd.lin;
    let rate_ang = -jd.xd.ang;
    let accel = virt.acceleration;
    // @endif
    // @if schedule
    var e_lin = r.error_ee + virt.offset_change - d_ee;
    var e_ang = orientation_error(k, r, (*pose).ee_rot0);
    var rate_lin = virt.velocity - jd.xd.lin;
    var rate_ang = -jd.xd.ang;
    var accel = virt.acceleration;
    if ((*s).frame_on != 0u) {
        // The reference held in the base frame (frame.wgsl): xd0 its twist, xdd0 = 0.
        let fd = frame_desired(k, r, s, (*pose).ee, attitude_error(k, r, (*pose).ee_rot0));
        e_lin = fd.error_ee;
        e_ang = log_of_near_identity(fd.attitude);
        rate_lin = fd.velocity - jd.xd.lin;
        rate_ang = fd.rate - jd.xd.ang;
        accel = vec3<f32>(0.0);
    }
    // @endif
    let f = (*mb).factors;
    let a_lin = accel + (*mb).inv_mass[0] * (((*mb).stiffness[0] * e_lin) * f.z
        + ((*mb).damping[0] * rate_lin) * f.y + wrench.lin) * f.x;
    let a_ang = (*mb).inv_mass[1] * (((*mb).stiffness[1] * e_ang) * f.z
        + ((*mb).damping[1] * rate_ang) * f.y + wrench.ang) * f.x;

    // G = Jdot_D thetad (the CPU: a backward difference over one control period, zero at the
    // first update), analytically (jacobian.wgsl, gjm_rate_times); on a measured state, the
    // CPU's backward difference itself (gjm_difference_times).
    let u = coupling_times(c, thetad);
    var g = FORCE_ZERO;
    // @if sensors
    if (differenced) {
        g = g_difference;
    } else if (has_previous) {
    // @endif
    // @if !sensors
    if (has_previous) {
    // @endif
        g = gjm_rate_times(k, k.twist, r, c, thetad, u, d_ee);
    }

    let pinv = dls(jd, (*mb).dls_damping);
    let thetadd = dls_apply(pinv, jd, Force(a_lin - g.lin, a_ang - g.ang));
    let jt_f = arm_transpose_times(jd, wrench);
    var w: Row;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        w[j] = thetad[j] * (*mb).nullspace_damping;
    }
    let null_proj = dls_apply(pinv, jd, arm_times(jd, w));

    // Reduced mass matrix Mm = M_tt - M_tb Mbb^-1 M_bt applied to thetadd, and
    // c_m = b_t - M_tb Mbb^-1 b_b: tau_i = (M_tt thetadd)_i - M_tb[i] (X thetadd) + c_m_i - ...
    let ut = coupling_times(c, thetadd);
    var out: Command;
    for (var i = 0u; i < N_REVOLUTE; i++) { // @unroll
        var tau = 0.0;
        for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
            tau += mm.m[@tri(6u + i, 6u + j)] * thetadd[j];
        }
        tau -= mm.m[@tri(6u + i, 0u)] * ut[0] + mm.m[@tri(6u + i, 1u)] * ut[1] + mm.m[@tri(6u + i, 2u)] * ut[2]
             + mm.m[@tri(6u + i, 3u)] * ut[3] + mm.m[@tri(6u + i, 4u)] * ut[4] + mm.m[@tri(6u + i, 5u)] * ut[5];
        let c_m = bias[6u + i] - (c.x[0][i] * bias[0] + c.x[1][i] * bias[1] + c.x[2][i] * bias[2]
                                + c.x[3][i] * bias[3] + c.x[4][i] * bias[4] + c.x[5][i] * bias[5]);
        out.force[i] = tau + c_m - jt_f[i] - (w[i] - null_proj[i]);
    }
    return out;
}

// The controller's kernel entry (the generated dispatch, controller_command, calls it): the
// command from the true state `*s` with the step's constants `*p`; G is zero at the first update.
fn model_based_command(k: Kinematics, r: Reference, mm: MassMatrix, bias: array<f32, NV>,
                       cpl: Coupling, jd: Gjm, wrench: Force, s: ptr<function, State>,
                       p: ptr<function, StepParams>) -> Command {
    let cmd = model_based(k, r, mm, bias, cpl, jd, wrench, s, p,
                          ((*s).flags & FLAG_HAS_PREVIOUS_GJM) != 0u,
                          // @if sensors
                          false, FORCE_ZERO,
                          // @endif
                          );
    (*s).flags |= FLAG_HAS_PREVIOUS_GJM;
    return cmd;
}

// @if sensors
// The kernel entry on the measured state `*sm` (controller_sensed_command calls it; the true
// state `*s`, its kinematics `k`, coupling `cpl`, EE point `d_ee` and J_D `jd` beside it): G as
// the CPU's backward difference of the measured J_D (the true J_D `jd` is computed at every
// control update), the bias forces of the measured state.
fn model_based_sensed_command(k: Kinematics, cpl: Coupling, d_ee: vec3<f32>, jd: Gjm,
                              s: ptr<function, State>, km: Kinematics, r: Reference,
                              mm_m: MassMatrix, cpl_m: Coupling, jd_m: Gjm, sensed: Force,
                              sm: ptr<function, State>, p: ptr<function, StepParams>) -> Command {
    let has_previous = ((*s).flags & FLAG_HAS_PREVIOUS_GJM) != 0u;
    let i = (*p).instance;
    let g = gjm_difference_times(i, (*s).step / (*p).control_every, k, r, cpl, d_ee, jd, s, sm,
                                 instances[i].control_period, has_previous);
    let bias_m = bias_forces(km, sm);
    let cmd = model_based(km, r, mm_m, bias_m, cpl_m, jd_m, sensed, sm, p, has_previous, true, g);
    (*s).flags |= FLAG_HAS_PREVIOUS_GJM;
    return cmd;
}
// @endif

// @if sensors
// G = Jdot_D thetad on the measured state, as the CPU takes it there: the backward difference of
// J_D of consecutive measurements m over one control period T_c, (J_D(m_k) - J_D(m_(k-1))) / T_c,
// times the measured revolute rates, zero at the first update (`has_previous` false). In f32 that
// difference drowns in the rounding of J_D (along the motion J_D changes by about 1e-8 per step,
// and a slider or encoder noise of 1e-6 changes it by about as little), so the kernel takes the
// rate of J_D along the motion the measurements make instead: m = s + delta (the true state plus
// the measurement's offsets: encoder and slider noise and rounding, the attitude's noise
// rotation), so m_k - m_(k-1) = (s_k - s_(k-1)) + (delta_k - delta_(k-1)), the first part the true
// motion over the period (its rates, as without sensors), the second the offsets' change over
// it. Both agree with the CPU's difference to first order in the period and in the offsets. The
// point is W (the CPU's control point: it does not move with the measured slider), and J_D's
// rate is taken at the true state (`k`, `c`, its J_D `jd`, the EE point `d_ee`). The offsets are
// kept in `*s` for the next update; `m` is the measurement of update `update` of instance `i`.
fn gjm_difference_times(i: u32, update: u32, k: Kinematics, r: Reference, c: Coupling,
                        d_ee: vec3<f32>, jd: Gjm, s: ptr<function, State>,
                        m: ptr<function, State>, period: f32, has_previous: bool) -> Force {
    let inverse_period = 1.0 / period;
    // The joint rates of the measured positions' motion.
    var rates: array<f32, N_JOINTS>;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        let offset = ((*m).q_hi[j] - (*s).q_hi[j]) - ((*m).q_lo[j] - (*s).q_lo[j]);
        rates[j] = (*s).vel_hi[6u + j] + (offset - (*s).sensed_offset[j]) * inverse_period;
        (*s).sensed_offset[j] = offset;
    }
    // The attitude's noise rotation (the base frame's; as sense draws it) and its change.
    let att_sigma = instances[i].attitude_noise;
    let tilt = select(vec3<f32>(0.0),
                      sensor_group(i, CHANNEL_ATTITUDE / 4u, update, att_sigma > 0.0).xyz * att_sigma,
                      att_sigma > 0.0);
    let prev_tilt = vec3<f32>((*s).sensed_tilt[0], (*s).sensed_tilt[1], (*s).sensed_tilt[2]);
    (*s).sensed_tilt = array<f32, 3>(tilt.x, tilt.y, tilt.z);
    if (!has_previous) {
        return FORCE_ZERO;
    }
    // The body twists of that motion on the true kinematics (as kinematics.wgsl builds them).
    var twist: array<Motion, N_BODIES>;
    let v_lin = k.rot0 * vec3<f32>((*s).vel_hi[0], (*s).vel_hi[1], (*s).vel_hi[2]);
    let v_ang = k.rot0 * (vec3<f32>((*s).vel_hi[3], (*s).vel_hi[4], (*s).vel_hi[5])
                          + (tilt - prev_tilt) * inverse_period);
    twist[0] = Motion(v_lin + cross(k.pos0, v_ang), v_ang);
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        twist[j + 1u] = motion_add(twist[j], motion_scale(k.sub[j], rates[j]));
    }
    let thetad = revolute_rates(m);
    let g = gjm_rate_times(k, twist, r, c, thetad, coupling_times(c, thetad), d_ee);
    // gjm_rate_times moves the point with the EE body; W does not move with the slider: less
    // omega_D x (axis lambda_rate), omega_D = J_D's angular rows times thetad.
    var omega = vec3<f32>(0.0);
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        omega += vec3<f32>(jd.j[3][j], jd.j[4][j], jd.j[5][j]) * thetad[j];
    }
    return Force(g.lin - cross(omega, k.sub[SLIDER].lin * rates[SLIDER]), g.ang);
}
// @endif
