// ffsweep GPU kernel, the step (src/sim/integrator.rs, Simulation::step): the stages in the
// order of the CPU algorithm, from kinematics to the divergence checks.

// What one step applied (the CPU's StepRecord).
struct StepRecord {
    // Joint forces over the step (implicit terms at the end-of-step velocity) [N m, N].
    applied: array<f32, N_JOINTS>,
    // Contact force magnitude [N] and the penetration at the step's start [m].
    contact_force: f32,
    penetration: f32,
}

// The constants of one instance the step reads, loaded once per dispatch (lavapipe makes every
// load from a storage buffer indexed by instance a gather; a GPU keeps them close).
struct StepParams {
    dt: f32,
    controller: u32,
    control_every: u32,
    condition_every: u32,
    max_joint_rate: f32,
    max_condition_number: f32,
    // Slider end stops: lower, upper [m], stiffness [N/m], damping [N s/m].
    stops: vec4<f32>,
    contact: ContactParams,
    target_body: TargetParams,
    pose: Pose,
    model_based: ModelBasedParams,
    prismatic: PrismaticParams,
    // The instance's index (the schedule, the sensors and the actuators read it there), and
    // the optional features' settings (in the kernels of those features only).
    instance: u32,
    // @if capture
    capture: CaptureParams,
    // @endif
    // @if schedule
    schedule: bool,
    // @endif
    // @if sensors
    sensing: bool,
    // @endif
    // @if actuators
    actuators: ActuatorParams,
    // @endif
}

// The step constants of instance `i` with robot model `m`.
fn step_params(i: u32, m: u32) -> StepParams {
    let ins = &instances[i];
    let enabled = (*ins).target_enabled != 0u;
    return StepParams(
        (*ins).timing.x, (*ins).controller, (*ins).control_every, (*ins).condition_every,
        (*ins).control.z, (*ins).control.w, (*ins).stops,
        ContactParams((*ins).target_sep, (*ins).target_props, (*ins).contact, models[m].ee, enabled),
        TargetParams((*ins).ee0 + ((*ins).ee0_lo + (*ins).target_sep.xyz), (*ins).target_props.x,
                     (*ins).target_props.z, enabled),
        Pose((*ins).ee_rot0, models[m].ee.xyz, TrajectoryParams((*ins).traj_dk, (*ins).timing.y, (*ins).timing.z)),
        ModelBasedParams((*ins).mb_inv_mass, (*ins).mb_damping, (*ins).mb_stiffness, (*ins).control.x,
                         (*ins).control.y, vec3<f32>(1.0)),
        PrismaticParams((*ins).prismatic, (*ins).control.y, (*ins).sensor_ratio, (*ins).has_sensor != 0u,
                        (*ins).feedforward != 0u, 0.0, 0.0),
        i
        // @if capture
        , capture_params(i)
        // @endif
        // @if schedule
        , (*ins).schedule_active != 0u
        // @endif
        // @if sensors
        , ((*ins).sensor_flags & SENSOR_ON) != 0u
        // @endif
        // @if actuators
        , actuator_params(i)
        // @endif
        );
}

// One step with constants `*sp` from state `*s`, whose kinematics against reference `r` are
// `k`; the metrics accumulate into `*mt`. No loops but the condition check's.
fn step_once(sp: ptr<function, StepParams>, r: Reference, k: Kinematics,
             // @if sensors
             // The robot model as loaded once per dispatch (the measured state's kinematics).
             c_model: Chain,
             // @endif
             s: ptr<function, State>, mt: ptr<function, Metrics>) -> StepRecord {
    // The constants are read where they lie (main's); the schedule writes the gains in force
    // into them at every step, each from its initial value (schedule_params).
    let p = sp;
    let dt = (*p).dt;
    let step = (*s).step;
    let controller = (*p).controller;
    let locked = locks_slider(controller);
    var rec: StepRecord;

    let mm = crba(k);
    let bias = bias_forces(k, s);
    observe_momentum(mt, momentum(k, target_body((*p).target_body, s)), step == 0u);

    // Contact: equal and opposite forces at one point.
    let cp = (*p).contact;
    let c = contact(k, r, s, cp);
    rec.penetration = c.penetration;
    let d_ee = ee_change(k, cp.ee.xyz);
    let contact_on_ee = -c.force_on_target;
    var genf: array<f32, NV>;
    if (c.in_contact) {
        genf = ee_wrench_forces(k, force_at_point(contact_on_ee, r.ee_pos + d_ee + c.point_from_ee));
    }

    // Capture: the hold, the capture, and the grasp's spring-damper (internal: equal and
    // opposite at the EE point and the grasped target point).
    var force_on_ee = contact_on_ee;
    // @if capture
    var grasp = Grasp(false, vec3<f32>(0.0), vec3<f32>(0.0));
    if ((*p).capture.enabled) {
        capture_update((*p).capture, s, mt, c, step);
        grasp = grasp_force((*p).capture, s, c);
        if (grasp.on) {
            let g = ee_wrench_forces(k, force_at_point(grasp.force, r.ee_pos + d_ee));
            for (var j = 0u; j < NV; j++) { // @unroll
                genf[j] += g[j];
            }
            force_on_ee += grasp.force;
        }
    }
    // @endif

    // Slider end stops, beyond the stroke limits only.
    let lambda = (*s).q_hi[SLIDER];
    let lambda_rate = (*s).vel_hi[6u + SLIDER];
    let stops = (*p).stops;
    if (!locked) {
        var beyond = 0.0;
        if (lambda > stops.y) {
            beyond = lambda - stops.y;
        } else if (lambda < stops.x) {
            beyond = lambda - stops.x;
        }
        if (beyond != 0.0) {
            genf[6u + SLIDER] += -stops.z * beyond - stops.w * lambda_rate;
        }
    }

    // @if schedule
    // The schedule: phases due at this step's start, and the gains in force.
    if ((*p).schedule) {
        schedule_params(p, s, mt, step, -c.penetration, k, r);
    }
    // @endif

    // The base block and its coupling (for the Jacobians and the solve).
    let cpl = base_coupling(mm);

    // Control (zero-order hold over control_every steps) and the condition check.
    let condition_due = (step % (*p).condition_every) == 0u;
    let control_due = (step % (*p).control_every) == 0u;
    let passive_controller = !computes_command(controller);
    // The true GJM: for the condition check, for a controller that sees the true state, and
    // for model_based's G on a measured one (gjm_difference_times).
    var true_gjm = control_due && !passive_controller;
    // @if sensors
    if ((*p).sensing && !sensed_reads_true_gjm(controller)) {
        true_gjm = false;
    }
    // @endif
    var jd: Gjm;
    if (true_gjm || condition_due) {
        var point = d_ee;
        if (jacobian_at_w(controller)) {
            // W: the EE point minus the stroke axis * lambda.
            point = d_ee - (r.stroke.hi + stroke_change(k));
        }
        jd = generalized_jacobian(k, r, cpl, point, s);
    }
    if (control_due) {
        let wrench = Force(force_on_ee, cross(c.point_from_ee, contact_on_ee));
        var cmd = passive();
        // @if sensors
        if ((*p).sensing && !passive_controller) {
            // What the controllers see: the sensors' measurement of the state and the wrench,
            // with its own kinematics, mass matrix, bias and Jacobian (the condition check
            // above keeps the true one).
            var sm = *s;
            let sensed = sense((*p).instance, s, &sm, wrench, step / (*p).control_every);
            let km = kinematics(c_model, r, &sm);
            let mm_m = crba(km);
            let cpl_m = base_coupling(mm_m);
            // The CPU's control point for both controllers: W, the EE point with the slider at
            // its rest position (under model_based the true slider stays at lambda = 0, where W
            // is the EE point, but the measured one carries the slider sensor's noise).
            let point_m = ee_change(km, cp.ee.xyz) - (r.stroke.hi + stroke_change(km));
            let jd_m = generalized_jacobian(km, r, cpl_m, point_m, &sm);
            // The controller's command from the measurement (generated from the registry).
            cmd = controller_sensed_command(controller, k, cpl, d_ee, jd, s, km, r, mm_m, cpl_m, jd_m,
                                            sensed, &sm, p);
            cmd = measured_rates((*p).instance, cmd, s, &sm);
        } else {
        // @endif
        // The controller's command from the true state (generated from the registry: each
        // controller's NAME_command, passive() for the passive one).
        cmd = controller_command(controller, k, r, mm, bias, cpl, jd, wrench, s, p);
        // @if sensors
        }
        // @endif
        // @if actuators
        // The computation delay (the passive controller computes nothing).
        if ((*p).actuators.delay > 0u && !passive_controller) {
            cmd = delay_push((*p).instance, cmd, (*p).actuators.delay);
        }
        // @endif
        for (var j = 0u; j < N_JOINTS; j++) { // @unroll
            (*s).cmd_explicit[j] = cmd.force[j];
            (*s).cmd_damping[j] = cmd.damping[j];
        }
    }
    if (condition_due) {
        let cond = condition_number(jd);
        (*mt).max_condition_number = max((*mt).max_condition_number, cond);
        if (cond > (*p).max_condition_number || !finite(cond)) {
            stop(s, mt, STATUS_SINGULAR, FAIL_SINGULAR, cond, 0u);
            return rec;
        }
    }

    // @if !actuators
    let sol = implicit_solve(mm, bias, genf, s, cpl, dt, locked);
    // @endif
    // @if actuators
    // Limits: the joints held at their limit change the held command for this step only.
    var sol: Solve;
    var saturated = false;
    let held_explicit = (*s).cmd_explicit;
    let held_damping = (*s).cmd_damping;
    if ((*p).actuators.limited) {
        let ls = limited_solve((*p).instance, mm, bias, genf, s, cpl, dt, locked);
        sol = ls.sol;
        saturated = ls.saturated;
    } else {
        sol = implicit_solve(mm, bias, genf, s, cpl, dt, locked);
    }
    // @endif
    if (!sol.ok) {
        // @if actuators
        (*s).cmd_explicit = held_explicit;
        (*s).cmd_damping = held_damping;
        // @endif
        stop(s, mt, STATUS_DIVERGED, FAIL_NOT_PD, 0.0, 0u);
        return rec;
    }
    // @if capture
    if (grasp.on) {
        grasp_pull(s, grasp, (*p).target_body, dt);
    }
    // @endif
    integrate(s, sol.accel, k.rot0, c, (*p).target_body, dt, locked);
    // @if capture
    if (grasp.on) {
        turn_target(s, dt);
    }
    // @endif
    rec.applied = applied_forces(s);
    // @if actuators
    (*s).cmd_explicit = held_explicit;
    (*s).cmd_damping = held_damping;
    if (saturated) {
        (*mt).saturation_steps += 1u;
    }
    // @endif
    rec.contact_force = length(c.force_on_target);

    let lambda_new = (*s).q_hi[SLIDER];
    let v_lin = vec3<f32>((*s).vel_hi[0], (*s).vel_hi[1], (*s).vel_hi[2]);
    let omega = vec3<f32>((*s).vel_hi[3], (*s).vel_hi[4], (*s).vel_hi[5]);
    observe_step(mt, step, rec.applied, c, lambda_new, length(omega) * RAD_TO_DEG,
                 ((*s).flags & FLAG_WAS_IN_CONTACT) != 0u);
    // @if capture
    if ((*p).capture.enabled) {
        (*mt).peak_grasp_force = max((*mt).peak_grasp_force, length(grasp.force));
        if (((*s).flags & FLAG_CAPTURED) != 0u) {
            (*mt).peak_base_rate_after_capture = max((*mt).peak_base_rate_after_capture,
                                                     length(omega) * RAD_TO_DEG);
        }
    }
    // @endif
    if (c.in_contact) {
        (*s).flags |= FLAG_WAS_IN_CONTACT;
    } else {
        (*s).flags &= ~FLAG_WAS_IN_CONTACT;
    }

    // Divergence and stroke checks.
    var all_finite = finite3(v_lin) && finite3(omega);
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        all_finite = all_finite && finite((*s).vel_hi[6u + j]) && finite((*s).q_hi[j]);
    }
    if (!all_finite) {
        stop(s, mt, STATUS_DIVERGED, FAIL_NOT_FINITE, 0.0, 0u);
        return rec;
    }
    if (c.penetration > cp.ee.w) {
        stop(s, mt, STATUS_DIVERGED, FAIL_PENETRATION, c.penetration, 0u);
        return rec;
    }
    let max_rate = (*p).max_joint_rate;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        if ((*s).flags & FLAG_STOPPED) == 0u && abs((*s).vel_hi[6u + j]) > max_rate {
            stop(s, mt, STATUS_DIVERGED, FAIL_JOINT_RATE, (*s).vel_hi[6u + j], j);
        }
    }
    if (((*s).flags & FLAG_STOPPED) == 0u && (lambda_new > stops.y || lambda_new < stops.x)
        && (*mt).status == STATUS_OK) {
        (*mt).status = STATUS_STROKE_LIMIT;
    }
    return rec;
}
