// ffsweep GPU kernel, part 10 of 10: the step (src/sim/integrator.rs, SPEC section 7), the
// metrics (src/sim/metrics.rs) and the entry point.
//
// Semi-implicit Euler with the controllers' large velocity gains implicit:
// (M + dt C) a = f - C v, v+ = v + dt a, q+ = q (+) dt v+. The solve goes by blocks: the base
// block Mbb (6x6, straight-line Cholesky), X = Mbb^-1 Mb_q, then the Schur complement
// M_qq + dt C - M_qb X (padded to 10x10, straight-line). Integrated coordinates and velocities are
// Kahan pairs (value = hi - lo) summed with the opaque-zero trick of common.wgsl.

const RAD_TO_DEG: f32 = 57.29577951308232;
const NO_STEP: u32 = 0xffffffffu;

fn stop(status: u32, code: u32, value: f32, joint: u32) {
    st.flags |= FLAG_STOPPED;
    mt.status = status;
    mt.failure_code = code;
    mt.failure_step = st.step;
    mt.failure_value = value;
    mt.failure_joint = joint;
}

fn add_velocity(i: u32, x: f32) {
    let r = kahan(st.vel_hi[i], st.vel_lo[i], x);
    st.vel_hi[i] = r.x;
    st.vel_lo[i] = r.y;
}

fn add_joint(i: u32, x: f32) {
    let r = kahan(st.q_hi[i], st.q_lo[i], x);
    st.q_hi[i] = r.x;
    st.q_lo[i] = r.y;
}

fn add_cont(i: u32, x: f32) {
    let r = kahan(st.cont_hi[i], st.cont_lo[i], x);
    st.cont_hi[i] = r.x;
    st.cont_lo[i] = r.y;
}

fn add_cont3(i: u32, x: vec3<f32>) {
    add_cont(i, x.x);
    add_cont(i + 1u, x.y);
    add_cont(i + 2u, x.z);
}

// Base attitude q <- q (x) exp(omega dt), in the small form q (x) (1 - eps, u) = q + dq with
// dq = (-eps w - v.u, w u - eps v + v x u), then renormalised by a small correction, so that all
// of it goes through the compensated sums of (w - 1, x, y, z).
fn integrate_attitude(omega: vec3<f32>, dt: f32) {
    let b = C_BASE_QUAT;
    let wp = st.cont_hi[b];
    let w = 1.0 + wp;
    let v = vec3<f32>(st.cont_hi[b + 1u], st.cont_hi[b + 2u], st.cont_hi[b + 3u]);
    let phi = omega * dt;
    let angle = length(phi);
    var half_sinc = 0.5;
    if (angle > 1e-4) {
        half_sinc = sin(0.5 * angle) / angle;
    } else {
        half_sinc = 0.5 * (1.0 - angle * angle / 24.0);
    }
    let u = phi * half_sinc;
    let sq = sin(0.25 * angle);
    let eps = 2.0 * sq * sq;
    let dw = -eps * w - dot(v, u);
    let dv = w * u - eps * v + cross(v, u);
    add_cont(b, dw);
    add_cont3(b + 1u, dv);
    // Renormalise: eta = |q|^2 - 1 from small quantities; k = 1/sqrt(1 + eta) - 1.
    let wp2 = st.cont_hi[b];
    let v2 = vec3<f32>(st.cont_hi[b + 1u], st.cont_hi[b + 2u], st.cont_hi[b + 3u]);
    let eta = 2.0 * wp2 + wp2 * wp2 + dot(v2, v2);
    let root = sqrt(1.0 + eta);
    let k = -eta / (root * (1.0 + root));
    add_cont(b, (1.0 + wp2) * k);
    add_cont3(b + 1u, v2 * k);
}

fn observe_joint(j: u32, applied: ptr<function, array<f32, 10>>) {
    if (j >= N_REVOLUTE) {
        return;
    }
    mt.peak_joint_torque[j] = max(mt.peak_joint_torque[j], abs((*applied)[j]));
}

// Record one step that started at step index `step` (observe_step).
fn observe_step(step: u32, applied: ptr<function, array<f32, 10>>, contact_force: f32, c: Contact,
                lambda_new: f32, base_rate_deg: f32) {
    observe_joint(0u, applied);
    observe_joint(1u, applied);
    observe_joint(2u, applied);
    observe_joint(3u, applied);
    observe_joint(4u, applied);
    observe_joint(5u, applied);
    observe_joint(6u, applied);
    observe_joint(7u, applied);
    observe_joint(8u, applied);
    mt.peak_slider_force = max(mt.peak_slider_force, abs((*applied)[N_REVOLUTE]));
    mt.peak_contact_force = max(mt.peak_contact_force, contact_force);
    if (c.in_contact) {
        mt.contact_steps += 1u;
        if ((st.flags & FLAG_WAS_IN_CONTACT) == 0u) {
            mt.contact_episodes += 1u;
            if (mt.first_contact_step == NO_STEP) {
                mt.first_contact_step = step;
            }
        }
        st.flags |= FLAG_WAS_IN_CONTACT;
    } else {
        st.flags &= ~FLAG_WAS_IN_CONTACT;
    }
    mt.max_penetration = max(mt.max_penetration, c.penetration);
    mt.slider_min = min(mt.slider_min, lambda_new);
    mt.slider_max = max(mt.slider_max, lambda_new);
    mt.peak_base_rate = max(mt.peak_base_rate, base_rate_deg);
    mt.steps += 1u;
}

// Row i of the Schur complement S = M_qq + dt C - M_qb X and of its right-hand side
// r_q - M_qb y_b, for joint i of the solve (i < nq); rows past nq stay the identity.
fn schur_entry(schur: ptr<function, array<f32, 100>>, i: u32, j: u32, nq: u32, dt: f32) {
    if (i >= N_JOINTS || j > i || i >= nq) {
        return;
    }
    let row = 6u + i;
    var s = mass[mi(row, 6u + j)]
        - (mass[mi(row, 0u)] * coupling[0][j] + mass[mi(row, 1u)] * coupling[1][j]
           + mass[mi(row, 2u)] * coupling[2][j] + mass[mi(row, 3u)] * coupling[3][j]
           + mass[mi(row, 4u)] * coupling[4][j] + mass[mi(row, 5u)] * coupling[5][j]);
    if (j == i) {
        s += dt * st.cmd_damping[i];
        (*schur)[i * SCHUR + i] = s;
    } else {
        (*schur)[i * SCHUR + j] = s;
        (*schur)[j * SCHUR + i] = s;
    }
}

fn schur_rhs(rhs_q: ptr<function, array<f32, 10>>, i: u32, nq: u32, y_b: ptr<function, array<f32, 6>>) {
    if (i >= N_JOINTS || i >= nq) {
        return;
    }
    let row = 6u + i;
    (*rhs_q)[i] = genf[row] - bias[row] + st.cmd_explicit[i] - st.cmd_damping[i] * st.vel_hi[row]
        - (mass[mi(row, 0u)] * (*y_b)[0] + mass[mi(row, 1u)] * (*y_b)[1] + mass[mi(row, 2u)] * (*y_b)[2]
           + mass[mi(row, 3u)] * (*y_b)[3] + mass[mi(row, 4u)] * (*y_b)[4] + mass[mi(row, 5u)] * (*y_b)[5]);
}

// a_b -= X[:, j] a_j.
fn base_back_substitute(accel: ptr<function, array<f32, 16>>, j: u32, a: f32) {
    if (j >= N_JOINTS) {
        return;
    }
    (*accel)[6u + j] = a;
    (*accel)[0] -= coupling[0][j] * a;
    (*accel)[1] -= coupling[1][j] * a;
    (*accel)[2] -= coupling[2][j] * a;
    (*accel)[3] -= coupling[3][j] * a;
    (*accel)[4] -= coupling[4][j] * a;
    (*accel)[5] -= coupling[5][j] * a;
}

fn integrate_joint(j: u32, dt: f32, accel: ptr<function, array<f32, 16>>) {
    if (j >= N_JOINTS) {
        return;
    }
    add_velocity(6u + j, dt * (*accel)[6u + j]);
}

fn applied_force(j: u32, applied: ptr<function, array<f32, 10>>) {
    if (j >= N_JOINTS) {
        return;
    }
    (*applied)[j] = st.cmd_explicit[j] - st.cmd_damping[j] * st.vel_hi[6u + j];
}

fn integrate_position(j: u32, dt: f32) {
    if (j >= N_JOINTS) {
        return;
    }
    add_joint(j, dt * st.vel_hi[6u + j]);
}

fn joint_finite(j: u32) -> bool {
    if (j >= N_JOINTS) {
        return true;
    }
    return finite(st.vel_hi[6u + j]) && finite(st.q_hi[j]);
}

// Joint rate past its bound: stop (the first such joint, as on the CPU).
fn check_rate(k: u32, max_rate: f32) -> bool {
    if (k >= N_REVOLUTE || (st.flags & FLAG_STOPPED) != 0u) {
        return false;
    }
    let rate = st.vel_hi[6u + k];
    if (abs(rate) > max_rate) {
        stop(STATUS_DIVERGED, FAIL_JOINT_RATE, rate, k);
        return true;
    }
    return false;
}

// One step after forward_kinematics (Simulation::step). No loops but the condition check's;
// Mesa turns the early returns below into a one-iteration loop (src/backend/gpu/budget.rs).
fn step_once() {
    let slider = N_REVOLUTE;
    let inst = &ins;
    let dt = (*inst).timing.x;
    let step = st.step;
    let controller = (*inst).controller;
    let locked = controller == CONTROLLER_MODEL_BASED;

    crba();
    bias_forces();

    // Contact: equal and opposite forces at one point.
    genf[0] = 0.0;
    genf[1] = 0.0;
    genf[2] = 0.0;
    genf[3] = 0.0;
    genf[4] = 0.0;
    genf[5] = 0.0;
    genf[6] = 0.0;
    genf[7] = 0.0;
    genf[8] = 0.0;
    genf[9] = 0.0;
    genf[10] = 0.0;
    genf[11] = 0.0;
    genf[12] = 0.0;
    genf[13] = 0.0;
    genf[14] = 0.0;
    genf[15] = 0.0;
    let c = contact();
    let d_ee = ee_change();
    let ee = ee_position();
    let contact_on_ee = -c.force_on_target;
    if (c.in_contact) {
        add_ee_wrench(force_at_point(contact_on_ee, ee + c.point_from_ee));
    }

    // Slider end stops, beyond the stroke limits only.
    let lambda = st.q_hi[slider];
    let lambda_rate = st.vel_hi[6u + slider];
    if (!locked) {
        let stops = (*inst).stops;
        var beyond = 0.0;
        if (lambda > stops.y) {
            beyond = lambda - stops.y;
        } else if (lambda < stops.x) {
            beyond = lambda - stops.x;
        }
        if (beyond != 0.0) {
            genf[6u + slider] += -stops.z * beyond - stops.w * lambda_rate;
        }
    }

    // The base block and its coupling (for the Jacobians and the solve).
    let nq = select(N_JOINTS, N_REVOLUTE, locked);
    var lbb: array<f32, 36>;
    let base_ok = base_block_factor(&lbb);
    base_coupling(&lbb);

    // Control (zero-order hold over control_every steps) and the condition check.
    let condition_due = (step % (*inst).condition_every) == 0u;
    let control_due = (step % (*inst).control_every) == 0u;
    let passive = controller == CONTROLLER_PASSIVE;
    var jd = Arm(ROW9_ZERO, ROW9_ZERO, ROW9_ZERO, ROW9_ZERO, ROW9_ZERO, ROW9_ZERO);
    if ((control_due && !passive) || condition_due) {
        var point = d_ee;
        if (controller == CONTROLLER_PRISMATIC) {
            // W: the EE point minus the stroke axis * lambda.
            point = d_ee - (stroke_ref.hi + stroke_change());
        }
        point_jacobian(point);
        generalized_jacobian();
        jd = arm_from_gjm();
    }
    if (control_due) {
        clear_command();
        let wrench = Force(contact_on_ee, cross(c.point_from_ee, contact_on_ee));
        if (controller == CONTROLLER_MODEL_BASED) {
            model_based(jd, wrench, &lbb);
        } else if (controller == CONTROLLER_PRISMATIC) {
            prismatic(jd, dot(contact_on_ee, jaxis[slider]));
        }
    }
    if (condition_due) {
        let cond = condition_number(jd);
        mt.max_condition_number = max(mt.max_condition_number, cond);
        if (cond > (*inst).control.w || !finite(cond)) {
            stop(STATUS_SINGULAR, FAIL_SINGULAR, cond, 0u);
            return;
        }
    }

    // Implicit solve: (M + dt C) a = genf + u_explicit - b - C v, by blocks.
    var y_b = array<f32, 6>(genf[0] - bias[0], genf[1] - bias[1], genf[2] - bias[2],
                            genf[3] - bias[3], genf[4] - bias[4], genf[5] - bias[5]);
    chol6_solve(&lbb, &y_b);
    var schur: array<f32, 100>;
    schur[0] = 1.0;
    schur[11] = 1.0;
    schur[22] = 1.0;
    schur[33] = 1.0;
    schur[44] = 1.0;
    schur[55] = 1.0;
    schur[66] = 1.0;
    schur[77] = 1.0;
    schur[88] = 1.0;
    schur[99] = 1.0;
    schur_entry(&schur, 0u, 0u, nq, dt);
    schur_entry(&schur, 1u, 0u, nq, dt);
    schur_entry(&schur, 1u, 1u, nq, dt);
    schur_entry(&schur, 2u, 0u, nq, dt);
    schur_entry(&schur, 2u, 1u, nq, dt);
    schur_entry(&schur, 2u, 2u, nq, dt);
    schur_entry(&schur, 3u, 0u, nq, dt);
    schur_entry(&schur, 3u, 1u, nq, dt);
    schur_entry(&schur, 3u, 2u, nq, dt);
    schur_entry(&schur, 3u, 3u, nq, dt);
    schur_entry(&schur, 4u, 0u, nq, dt);
    schur_entry(&schur, 4u, 1u, nq, dt);
    schur_entry(&schur, 4u, 2u, nq, dt);
    schur_entry(&schur, 4u, 3u, nq, dt);
    schur_entry(&schur, 4u, 4u, nq, dt);
    schur_entry(&schur, 5u, 0u, nq, dt);
    schur_entry(&schur, 5u, 1u, nq, dt);
    schur_entry(&schur, 5u, 2u, nq, dt);
    schur_entry(&schur, 5u, 3u, nq, dt);
    schur_entry(&schur, 5u, 4u, nq, dt);
    schur_entry(&schur, 5u, 5u, nq, dt);
    schur_entry(&schur, 6u, 0u, nq, dt);
    schur_entry(&schur, 6u, 1u, nq, dt);
    schur_entry(&schur, 6u, 2u, nq, dt);
    schur_entry(&schur, 6u, 3u, nq, dt);
    schur_entry(&schur, 6u, 4u, nq, dt);
    schur_entry(&schur, 6u, 5u, nq, dt);
    schur_entry(&schur, 6u, 6u, nq, dt);
    schur_entry(&schur, 7u, 0u, nq, dt);
    schur_entry(&schur, 7u, 1u, nq, dt);
    schur_entry(&schur, 7u, 2u, nq, dt);
    schur_entry(&schur, 7u, 3u, nq, dt);
    schur_entry(&schur, 7u, 4u, nq, dt);
    schur_entry(&schur, 7u, 5u, nq, dt);
    schur_entry(&schur, 7u, 6u, nq, dt);
    schur_entry(&schur, 7u, 7u, nq, dt);
    schur_entry(&schur, 8u, 0u, nq, dt);
    schur_entry(&schur, 8u, 1u, nq, dt);
    schur_entry(&schur, 8u, 2u, nq, dt);
    schur_entry(&schur, 8u, 3u, nq, dt);
    schur_entry(&schur, 8u, 4u, nq, dt);
    schur_entry(&schur, 8u, 5u, nq, dt);
    schur_entry(&schur, 8u, 6u, nq, dt);
    schur_entry(&schur, 8u, 7u, nq, dt);
    schur_entry(&schur, 8u, 8u, nq, dt);
    schur_entry(&schur, 9u, 0u, nq, dt);
    schur_entry(&schur, 9u, 1u, nq, dt);
    schur_entry(&schur, 9u, 2u, nq, dt);
    schur_entry(&schur, 9u, 3u, nq, dt);
    schur_entry(&schur, 9u, 4u, nq, dt);
    schur_entry(&schur, 9u, 5u, nq, dt);
    schur_entry(&schur, 9u, 6u, nq, dt);
    schur_entry(&schur, 9u, 7u, nq, dt);
    schur_entry(&schur, 9u, 8u, nq, dt);
    schur_entry(&schur, 9u, 9u, nq, dt);
    var rhs_q: array<f32, 10>;
    schur_rhs(&rhs_q, 0u, nq, &y_b);
    schur_rhs(&rhs_q, 1u, nq, &y_b);
    schur_rhs(&rhs_q, 2u, nq, &y_b);
    schur_rhs(&rhs_q, 3u, nq, &y_b);
    schur_rhs(&rhs_q, 4u, nq, &y_b);
    schur_rhs(&rhs_q, 5u, nq, &y_b);
    schur_rhs(&rhs_q, 6u, nq, &y_b);
    schur_rhs(&rhs_q, 7u, nq, &y_b);
    schur_rhs(&rhs_q, 8u, nq, &y_b);
    schur_rhs(&rhs_q, 9u, nq, &y_b);
    if (!base_ok || !chol10(&schur)) {
        stop(STATUS_DIVERGED, FAIL_NOT_PD, 0.0, 0u);
        return;
    }
    chol10_solve(&schur, &rhs_q);
    // Rows past nq solve to exactly zero (identity rows, zero right-hand side).
    var accel: array<f32, 16>;
    accel[0] = y_b[0];
    accel[1] = y_b[1];
    accel[2] = y_b[2];
    accel[3] = y_b[3];
    accel[4] = y_b[4];
    accel[5] = y_b[5];
    base_back_substitute(&accel, 0u, rhs_q[0]);
    base_back_substitute(&accel, 1u, rhs_q[1]);
    base_back_substitute(&accel, 2u, rhs_q[2]);
    base_back_substitute(&accel, 3u, rhs_q[3]);
    base_back_substitute(&accel, 4u, rhs_q[4]);
    base_back_substitute(&accel, 5u, rhs_q[5]);
    base_back_substitute(&accel, 6u, rhs_q[6]);
    base_back_substitute(&accel, 7u, rhs_q[7]);
    base_back_substitute(&accel, 8u, rhs_q[8]);
    base_back_substitute(&accel, 9u, rhs_q[9]);
    var applied: array<f32, 10>;
    add_velocity(0u, dt * accel[0]);
    add_velocity(1u, dt * accel[1]);
    add_velocity(2u, dt * accel[2]);
    add_velocity(3u, dt * accel[3]);
    add_velocity(4u, dt * accel[4]);
    add_velocity(5u, dt * accel[5]);
    integrate_joint(0u, dt, &accel);
    integrate_joint(1u, dt, &accel);
    integrate_joint(2u, dt, &accel);
    integrate_joint(3u, dt, &accel);
    integrate_joint(4u, dt, &accel);
    integrate_joint(5u, dt, &accel);
    integrate_joint(6u, dt, &accel);
    integrate_joint(7u, dt, &accel);
    integrate_joint(8u, dt, &accel);
    integrate_joint(9u, dt, &accel);
    if (locked) {
        st.vel_hi[6u + slider] = 0.0;
        st.vel_lo[6u + slider] = 0.0;
    }
    applied_force(0u, &applied);
    applied_force(1u, &applied);
    applied_force(2u, &applied);
    applied_force(3u, &applied);
    applied_force(4u, &applied);
    applied_force(5u, &applied);
    applied_force(6u, &applied);
    applied_force(7u, &applied);
    applied_force(8u, &applied);
    applied_force(9u, &applied);

    // Target: a free rigid sphere (isotropic inertia: no gyroscopic term). Its attitude is not
    // integrated: nothing depends on it.
    if ((*inst).target_enabled != 0u) {
        if (c.in_contact) {
            let tgt = (*inst).target_props;
            add_cont3(C_TARGET_VEL, c.force_on_target * (dt / tgt.x));
            add_cont3(C_TARGET_ANG, cross(c.point_from_target, c.force_on_target) * (dt / tgt.z));
        }
        add_cont3(C_TARGET_POS, target_velocity() * dt);
    }

    // Positions from the end-of-step velocity.
    let v_lin = vec3<f32>(st.vel_hi[0], st.vel_hi[1], st.vel_hi[2]);
    let omega = vec3<f32>(st.vel_hi[3], st.vel_hi[4], st.vel_hi[5]);
    add_cont3(C_BASE_POS, rot[0] * v_lin * dt);
    integrate_attitude(omega, dt);
    integrate_position(0u, dt);
    integrate_position(1u, dt);
    integrate_position(2u, dt);
    integrate_position(3u, dt);
    integrate_position(4u, dt);
    integrate_position(5u, dt);
    integrate_position(6u, dt);
    integrate_position(7u, dt);
    integrate_position(8u, dt);
    integrate_position(9u, dt);
    st.step += 1u;

    let lambda_new = st.q_hi[slider];
    observe_step(step, &applied, length(c.force_on_target), c, lambda_new, length(omega) * RAD_TO_DEG);

    // Divergence and stroke checks.
    let all_finite = finite3(v_lin) && finite3(omega)
        && joint_finite(0u)
        && joint_finite(1u)
        && joint_finite(2u)
        && joint_finite(3u)
        && joint_finite(4u)
        && joint_finite(5u)
        && joint_finite(6u)
        && joint_finite(7u)
        && joint_finite(8u)
        && joint_finite(9u);
    if (!all_finite) {
        stop(STATUS_DIVERGED, FAIL_NOT_FINITE, 0.0, 0u);
        return;
    }
    if (c.penetration > model.ee.w) {
        stop(STATUS_DIVERGED, FAIL_PENETRATION, c.penetration, 0u);
        return;
    }
    let max_rate = (*inst).control.z;
    var rate_stop = false;
    rate_stop = rate_stop || check_rate(0u, max_rate);
    rate_stop = rate_stop || check_rate(1u, max_rate);
    rate_stop = rate_stop || check_rate(2u, max_rate);
    rate_stop = rate_stop || check_rate(3u, max_rate);
    rate_stop = rate_stop || check_rate(4u, max_rate);
    rate_stop = rate_stop || check_rate(5u, max_rate);
    rate_stop = rate_stop || check_rate(6u, max_rate);
    rate_stop = rate_stop || check_rate(7u, max_rate);
    rate_stop = rate_stop || check_rate(8u, max_rate);
    if (rate_stop) {
        return;
    }
    if ((lambda_new > (*inst).stops.y || lambda_new < (*inst).stops.x) && mt.status == STATUS_OK) {
        mt.status = STATUS_STROKE_LIMIT;
    }
}

// Final values at the current state (Simulation::finish), after forward_kinematics.
fn finalize() {
    let r = rot[0];
    let lin = r * vec3<f32>(st.vel_hi[0], st.vel_hi[1], st.vel_hi[2]);
    let ang = r * vec3<f32>(st.vel_hi[3], st.vel_hi[4], st.vel_hi[5]) * RAD_TO_DEG;
    mt.final_base_velocity = array<f32, 3>(lin.x, lin.y, lin.z);
    mt.final_base_rate = array<f32, 3>(ang.x, ang.y, ang.z);
    if (ins.target_enabled != 0u) {
        let v = target_velocity();
        mt.final_target_velocity = array<f32, 3>(v.x, v.y, v.z);
    }
    mt.end_flags = select(0u, END_IN_CONTACT, contact().in_contact) | END_FINALIZED;
}

// One invocation per instance: up to params.steps steps, then the state goes back to its
// buffer for the next dispatch. The count of steps done is checked here against the count due
// (FAULT_SHORT_COUNT), and a canary loop after the step loop detects lavapipe's silent loop cap
// (FAULT_LOOP_CAP): once the cap is hit every loop stops after one iteration.
// Loops: the step loop (params.steps + 1 passes at most), one more per step for step_once's
// early returns, JACOBI_SWEEPS per condition check, the canary loop (params.canary); counted in
// src/backend/gpu/budget.rs.
@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) global_id: vec3<u32>) {
    gid = global_id.x;
    if (gid >= params.n_instances) {
        return;
    }
    st = states[gid];
    mt = metrics[gid];
    if ((st.flags & FLAG_FINALIZED) != 0u) {
        return;
    }
    ins = instances[gid];
    rebase();
    mt.dispatches += 1u;
    let total = ins.total_steps;
    let stopped_at_entry = (st.flags & FLAG_STOPPED) != 0u;
    var expected = 0u;
    if (!stopped_at_entry && st.step < total) {
        expected = min(params.steps, total - st.step);
    }
    var done = 0u;
    for (var k = 0u; k <= params.steps; k++) {
        forward_kinematics();
        if ((st.flags & FLAG_STOPPED) != 0u || st.step >= total) {
            finalize();
            st.flags |= FLAG_FINALIZED;
            break;
        }
        if (k == params.steps) {
            break;
        }
        step_once();
        done += 1u;
    }
    var canary = 0u;
    for (var i = 0u; i < params.canary; i++) {
        canary += 1u;
    }
    if (canary != params.canary) {
        mt.fault |= FAULT_LOOP_CAP;
    }
    let stopped_now = !stopped_at_entry && (st.flags & FLAG_STOPPED) != 0u;
    if (done != expected && !stopped_now) {
        mt.fault |= FAULT_SHORT_COUNT;
    }
    states[gid] = st;
    metrics[gid] = mt;
}
