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
// coupling `c`, J_D `jd` at the EE point, desired pose `pose`), with the contact wrench `wrench`
// on the EE about the EE point. `has_previous`: a control update happened before (G is zero at the first, as the
// CPU's backward difference).
fn model_based(k: Kinematics, r: Reference, mm: MassMatrix, bias: array<f32, NV>, c: Coupling,
               jd: Gjm, wrench: Force, s: ptr<function, State>, pose: Pose, p: ModelBasedParams,
               has_previous: bool) -> Command {
    let thetad = revolute_rates(s);
    let d_ee = ee_change(k, pose.ee);
    let virt = trajectory_at(r, pose.trajectory, (*s).step);
    let e_lin = r.error_ee + virt.offset_change - d_ee;
    let e_ang = orientation_error(k, r, pose.ee_rot0);
    let f = p.factors;
    let a_lin = virt.acceleration + p.inv_mass[0] * ((p.stiffness[0] * e_lin) * f.z
        + (p.damping[0] * (virt.velocity - jd.xd.lin)) * f.y + wrench.lin) * f.x;
    let a_ang = p.inv_mass[1] * ((p.stiffness[1] * e_ang) * f.z + (p.damping[1] * (-jd.xd.ang)) * f.y
        + wrench.ang) * f.x;

    // G = Jdot_D thetad (the CPU: a backward difference over one control period, zero at the
    // first update), analytically (jacobian.wgsl, gjm_rate_times).
    let u = coupling_times(c, thetad);
    var g = FORCE_ZERO;
    if (has_previous) {
        g = gjm_rate_times(k, r, c, thetad, u, d_ee);
    }

    let pinv = dls(jd, p.dls_damping);
    let thetadd = dls_apply(pinv, jd, Force(a_lin - g.lin, a_ang - g.ang));
    let jt_f = arm_transpose_times(jd, wrench);
    var w: Row;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        w[j] = thetad[j] * p.nullspace_damping;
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
