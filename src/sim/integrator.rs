//! The step: semi-implicit (symplectic) Euler on the floating-base robot and the target, with
//! the controllers' large velocity gains integrated implicitly: (M + dt C) a = f - C v,
//! v+ = v + dt a, q+ = q (+) dt v+. Contact, end stops and every other force are explicit,
//! evaluated at the start of the step.
//!
//! Generic over the scalar: on lane vectors every branch of the reference is a mask, and a lane
//! that does not take the step (idle, or stopped by this step's checks) keeps its state. The
//! per-lane bookkeeping (clocks, statuses and their messages) is [`advance_clocks`].

use super::contact::{sphere_sphere, Contact, Sphere};
use super::metrics::{Accumulator, Status, StepValues};
use super::noise::SensorNormals;
use super::{capture, sensors, Clock, Scratch, SimModel, SimState};
use crate::control::schedule::{self, Gains};
use crate::control::{self, control_point, ControlInput, DampedPseudoInverse, Sensors};
use crate::dynamics::reduction::reduce_base;
use crate::dynamics::spatial::{mat_vec, norm3, select3, zero3, Force, Quat, Vec3Ops};
use crate::dynamics::{crba::crba, kinematics, linalg, rnea, Data};
use crate::model::{MAX_DOF, MAX_JOINTS};
use crate::real::Lanewise;
use crate::real::{to_degrees, Mask, Real};
use nalgebra::{Vector3, Vector6};

/// What one step applied.
#[derive(Clone, Copy, Debug)]
pub struct StepRecord<S: Real = f64> {
    /// Joint forces applied over the step (implicit terms at the end-of-step velocity) [N m, N].
    pub applied: [S; MAX_JOINTS],
    /// Contact force magnitude [N].
    pub contact_force: S,
    /// Penetration at the start of the step [m].
    pub penetration: S,
}

/// The lanes' clocks as the step reads them.
#[derive(Clone, Copy, Debug)]
pub struct StepLanes<S: Real> {
    /// Lanes that run this step (not finished, not idle).
    pub active: S::Mask,
    /// Start time of the step [s].
    pub time: S,
    /// Lanes whose control update is due.
    pub control_due: S::Mask,
    /// Lanes whose GJM condition check is due.
    pub condition_due: S::Mask,
    /// Per lane: the instance's noise seed, the step index and the steps per control update
    /// (the noise key is the seed and the control update's index; divided only where noise is
    /// drawn).
    pub noise_clocks: [(u64, u64, u64); MAX_LANES],
}

/// Most lanes of a group.
pub const MAX_LANES: usize = 8;

impl<S: Real> StepLanes<S> {
    /// From one clock per lane (time = step index x dt, as `f64` computes it).
    #[inline(always)]
    pub fn from_clocks(clocks: &[Clock], dt: S) -> Self {
        Self::from_clocks_with(clocks, dt, true)
    }

    /// As [`StepLanes::from_clocks`]; the noise clocks only with `noise` (the step compiled
    /// without the sensor models draws none).
    #[inline(always)]
    pub fn from_clocks_with(clocks: &[Clock], dt: S, noise: bool) -> Self {
        let mut noise_clocks = [(0, 0, 1); MAX_LANES];
        if noise {
            for (key, c) in noise_clocks.iter_mut().zip(clocks) {
                *key = (c.noise_seed, c.step_index, c.control_every);
            }
        }
        StepLanes {
            active: S::Mask::from_fn(|i| !clocks[i].finished()),
            time: S::from_fn(|i| clocks[i].step_index as f64 * dt.lane(i)),
            control_due: S::Mask::from_fn(|i| clocks[i].control_due()),
            condition_due: S::Mask::from_fn(|i| clocks[i].condition_due()),
            noise_clocks,
        }
    }

    /// Each lane's normals of the sensor channels at this step's control update, the groups
    /// of `groups` drawn at once (see [`SensorNormals::new`]).
    #[inline(always)]
    pub fn sensor_normals(&self, groups: u32) -> SensorNormals<S> {
        let seeds = self.noise_clocks.map(|(seed, _, _)| seed);
        let updates = self
            .noise_clocks
            .map(|(_, step, every)| step / every.max(1));
        SensorNormals::new(seeds, updates, groups)
    }
}

/// What the step found, per lane.
#[derive(Clone, Copy, Debug)]
pub struct StepOutcome<S: Real> {
    pub record: StepRecord<S>,
    /// Lanes that completed the step.
    pub advanced: S::Mask,
    /// Lanes whose condition number was checked, the value, and those past the bound (these
    /// did not take the step).
    pub checked: S::Mask,
    pub condition_number: S,
    pub singular: S::Mask,
    /// Lanes whose system matrix was not positive definite (they did not take the step).
    pub not_positive_definite: S::Mask,
    /// Lanes that took the step and then failed a check: state not finite, penetration past the
    /// EE radius, a revolute joint rate past its bound, the slider past a stroke limit.
    pub not_finite: S::Mask,
    pub penetrated: S::Mask,
    pub joint_rate_exceeded: S::Mask,
    pub beyond_stroke: S::Mask,
}

/// The contact at the current kinematics (after forward kinematics and velocities).
#[inline(always)]
pub fn contact<S: Real>(model: &SimModel<S>, state: &SimState<S>, data: &Data<S>) -> Contact<S> {
    let mech = &model.mech;
    let ee = kinematics::ee_point(mech, data);
    let twist = data.twist[mech.n_joints];
    let target = &state.target;
    sphere_sphere(
        &model.contact,
        &Sphere {
            centre: ee,
            velocity: twist.point_velocity(&ee),
            angular_velocity: twist.ang,
            radius: mech.ee_radius,
        },
        &Sphere {
            centre: target.position,
            velocity: target.velocity,
            angular_velocity: target.angular_velocity,
            radius: model.target.radius,
        },
        model.target.enabled.gt(S::splat(0.5)),
    )
}

/// Record the momentum of robot + target at the current kinematics and mass matrix; the
/// momenta of the single bodies (the drift's scale) in the lanes of `bodies` (they change slowly, so they are sampled as the condition number is).
///
/// The robot's total momentum h comes from the base rows of M v, which are S_b^T h:
/// h_lin = R p_lin, h_ang = R p_ang + p_0 x h_lin (R, p_0 the base pose).
#[inline(always)]
pub fn observe_momentum<S: Real>(
    model: &SimModel<S>,
    state: &SimState<S>,
    data: &Data<S>,
    metrics: &mut Accumulator<S>,
    bodies: S::Mask,
) {
    let mech = &model.mech;
    let v = &state.robot.velocity;
    let n = 6 + mech.n_joints;
    let mut p = [S::zero(); 6];
    for r in 0..6 {
        let mut s = S::zero();
        for c in 0..n {
            s += data.mass_matrix[r][c] * v[c];
        }
        p[r] = s;
    }
    let rot = &data.rotation[0];
    let lin = mat_vec(rot, &Vector3::new(p[0], p[1], p[2]));
    let ang = mat_vec(rot, &Vector3::new(p[3], p[4], p[5])) + data.position[0].cross3(&lin);
    let t = &state.target;
    let body = &model.target;
    let pt = t.velocity * body.mass;
    let lt = t.position.cross3(&pt) + t.angular_velocity * body.inertia;
    let total = Force {
        lin: lin + pt,
        ang: ang + lt,
    };
    // The largest squared norms, then one square root each (sqrt is monotonic and correctly
    // rounded, so this is the largest norm to the bit).
    let mut largest_linear = S::zero();
    let mut largest_angular = S::zero();
    if bodies.any() {
        for b in 0..=mech.n_joints {
            let h = data.inertia[b].mul_motion(&data.twist[b]);
            largest_linear = h.lin.dot3(&h.lin).max(largest_linear);
            largest_angular = h.ang.dot3(&h.ang).max(largest_angular);
        }
        largest_linear = pt.dot3(&pt).max(largest_linear);
        largest_angular = lt.dot3(&lt).max(largest_angular);
    }
    metrics.observe_momentum(
        (&total.lin, &total.ang),
        largest_linear.sqrt(),
        largest_angular.sqrt(),
        bodies,
    );
}

/// The joints' implicit system (S + dt C) a_q = r_q - X^T r_b of one step, everything but the
/// command: the actuator limits solve it again with some joints' commands held.
struct JointSystem<'a, S: Real> {
    /// Generalised forces of contact, grasp and end stops [N, N m], base first.
    tau: &'a [S; MAX_DOF],
    /// Bias forces b [N, N m], base first.
    bias: &'a [S; MAX_DOF],
    /// Generalised velocity v at the step's start, base first.
    velocity: &'a [S; MAX_DOF],
    reduction: &'a crate::dynamics::reduction::BaseReduction<S>,
    /// r_b = tau_b - b_b.
    base_rhs: &'a [S; 6],
    /// Step [s].
    dt: S,
    nj: usize,
    slider: usize,
    /// Lanes whose slider is locked (controller model_based).
    locked: S::Mask,
}

impl<S: Real> JointSystem<'_, S> {
    /// The joint accelerations under the command (`explicit`, `damping`), and the lanes where
    /// S + dt C is positive definite; `system` keeps its Cholesky factor. Inlined: the step
    /// calls it from one place, and the lanes' step loses a tenth of its speed when it is not.
    #[inline(always)]
    fn solve(
        &self,
        explicit: &[S; MAX_JOINTS],
        damping: &[S; MAX_JOINTS],
        system: &mut [[S; MAX_JOINTS]; MAX_JOINTS],
    ) -> ([S; MAX_JOINTS], S::Mask) {
        let (tau, bias, v, red, r_base) = (
            self.tau,
            self.bias,
            self.velocity,
            self.reduction,
            self.base_rhs,
        );
        let (dt, nj, slider, locked) = (self.dt, self.nj, self.slider, self.locked);
        let zero = S::zero();
        let mut a_joint = [zero; MAX_JOINTS];
        for j in 0..nj {
            let c = damping[j];
            let mut r = tau[6 + j] - bias[6 + j];
            r += explicit[j] - c * v[6 + j];
            for k in 0..6 {
                r -= red.coupling[k][j] * r_base[k];
            }
            a_joint[j] = r;
            system[j][..=j].copy_from_slice(&red.schur[j][..=j]);
            system[j][j] += dt * c;
        }
        if locked.any() {
            for k in 0..slider {
                system[slider][k] = S::select(locked, zero, system[slider][k]);
            }
            for k in slider + 1..nj {
                system[k][slider] = S::select(locked, zero, system[k][slider]);
            }
            system[slider][slider] = S::select(locked, S::one(), system[slider][slider]);
            a_joint[slider] = S::select(locked, zero, a_joint[slider]);
        }
        let positive_definite = linalg::cholesky(system, nj);
        linalg::cholesky_solve(system, nj, &mut a_joint);
        (a_joint, positive_definite)
    }
}

/// Advance every lane of `lanes` by one step of its `dt`.
///
/// `OPTIONS`: whether the capture-phase options (capture and grasp, the impedance schedule,
/// sensor and actuator models) are compiled in. With `false` their code is left out of the
/// step altogether, which keeps the plain step's instructions within the instruction cache;
/// it must then be called only for lanes that use none of them ([`SimModel::uses_options`]),
/// and gives those lanes the same bits as `true` (every option's code is skipped at run time
/// where it is off).
#[inline(always)]
pub fn step<S: Real, const OPTIONS: bool>(
    model: &SimModel<S>,
    state: &mut SimState<S>,
    scratch: &mut Scratch<S>,
    metrics: &mut Accumulator<S>,
    lanes: &StepLanes<S>,
) -> StepOutcome<S> {
    let mech = &model.mech;
    let dt = model.dt;
    let t = lanes.time;
    let active = lanes.active;
    let nj = mech.n_joints;
    let nr = mech.n_revolute;
    let slider = mech.slider();
    let ee_body = nj;
    let zero = S::zero();
    let no = S::Mask::splat(false);

    let data = &mut scratch.data;
    S::mark("kinematics");
    kinematics::forward_kinematics(mech, data, &state.robot);
    kinematics::velocities(mech, data, &state.robot);
    S::mark("mass matrix");
    crba(mech, data);
    reduce_base(mech, data, &mut scratch.reduction);
    S::mark("bias forces");
    rnea::bias_forces(mech, data, &state.robot.velocity);
    S::mark("momentum");
    observe_momentum(model, state, data, metrics, lanes.condition_due);

    // Contact: equal and opposite forces at one point.
    S::mark("contact and end stops");
    let contact = contact(model, state, data);
    let mut tau = [zero; MAX_DOF];
    let ee = kinematics::ee_point(mech, data);
    let ee_twist = data.twist[ee_body];
    let ee_velocity = ee_twist.point_velocity(&ee);
    let contact_on_ee = select3(contact.active, &-contact.force_on_target, &zero3());
    if contact.active.any() {
        rnea::add_wrench(
            data,
            ee_body,
            &Force::at_point(&contact_on_ee, &contact.point),
            &mut tau,
        );
    }
    let probe = model.probe_force;
    if !(probe.x.is_zero() && probe.y.is_zero() && probe.z.is_zero()) {
        rnea::add_wrench(data, ee_body, &Force::at_point(&probe, &ee), &mut tau);
    }
    let mut force_on_ee = contact_on_ee + probe;

    // Capture: the hold, the capture, and the grasp's spring-damper (internal: equal and
    // opposite at the EE centre and the grasped target point).
    let capture_on = model.capture.enabled.gt(S::splat(0.5));
    let mut grasp = zero3();
    let mut grasp_point = ee;
    if OPTIONS && capture_on.any() {
        let target = &state.target;
        let relative = target.velocity - ee_velocity;
        let events = capture::update(
            &model.capture,
            &mut state.capture,
            t,
            &contact,
            &ee,
            target,
            &relative,
            active.and(capture_on),
        );
        metrics.observe_separation(events.broke, events.normal_speed);
        let (force, point, on) =
            capture::grasp_force(&model.capture, &state.capture, &ee, &ee_velocity, target);
        if on.any() {
            rnea::add_wrench(data, ee_body, &Force::at_point(&force, &ee), &mut tau);
            force_on_ee += force;
            grasp = force;
            grasp_point = point;
        }
    }

    // Slider end stops, beyond the stroke limits only (the locked slider has none).
    let locked = model.control.locked_slider_mask();
    let robot = &state.robot;
    let lambda = robot.joint_positions[slider];
    let lambda_rate = robot.velocity[6 + slider];
    let stops = &model.stops;
    let above = lambda.gt(stops.upper);
    let below = lambda.lt(stops.lower);
    let beyond = S::select(
        above,
        lambda - stops.upper,
        S::select(below, lambda - stops.lower, zero),
    );
    let stop_force = -stops.stiffness * beyond - stops.damping * lambda_rate;
    let stopping = above.or(below).and(locked.not());
    tau[6 + slider] = S::select(stopping, tau[6 + slider] + stop_force, tau[6 + slider]);

    // The schedule: phases due at this step's start, and the parameters in force.
    let sched = &model.schedule;
    if OPTIONS && sched.active.gt(S::splat(0.5)).any() {
        // What a phase may freeze: the reference now and the base's pose (the true state).
        let now = control::desired(&model.trajectory, &state.schedule, data, t, OPTIONS);
        let frame = schedule::FrameAtTrigger {
            position: now.position,
            orientation: now.orientation,
            base_position: data.position[0],
            base_rotation: data.rotation[0],
        };
        schedule::advance(
            sched,
            &mut state.schedule,
            t,
            -contact.penetration,
            state.capture.captured.gt(S::splat(0.5)),
            state.capture.time,
            lambda,
            &frame,
            active,
        );
    }
    let gains: Gains<S> = if OPTIONS {
        schedule::gains_at(sched, &state.schedule, t)
    } else {
        schedule::Gains::initial(sched)
    };

    // Control (zero-order hold over each lane's control period).
    let passive = model.control.passive_mask();
    let control_update = lanes.control_due.and(active);
    let check = lanes.condition_due.and(active);
    let controlled = control_update.and(passive.not());
    let sensing = if OPTIONS {
        model.sensors.on.gt(S::splat(0.5)).and(controlled)
    } else {
        no
    };
    S::mark("jacobians");
    // The true GJM for the condition check, and for the controllers where they see the true
    // state; where they see a measured one, its own kinematics below.
    if check.or(controlled.and(sensing.not())).any() {
        let point = control_point(mech, data, robot);
        scratch
            .jacobians
            .compute(mech, data, &scratch.reduction, &point);
    }
    S::mark("controller");
    if controlled.any() {
        let moment = (contact.point - ee).cross3(&contact_on_ee);
        let true_wrench = Vector6::new(
            force_on_ee.x,
            force_on_ee.y,
            force_on_ee.z,
            moment.x,
            moment.y,
            moment.z,
        );
        // What the controllers see: the true state, or the sensors' measurement of it with
        // its own kinematics, mass matrix and bias.
        let mut wrench = true_wrench;
        // The measured state, where the sensors are on (the true one is read in place).
        let mut measured_state: Option<crate::dynamics::RobotState<S>> = None;
        if OPTIONS && sensing.any() {
            let mut normals =
                lanes.sensor_normals(sensors::noise_groups(&model.sensors, nj, slider));
            let m = sensors::measure(
                &model.sensors,
                &mut state.sensors,
                robot,
                &true_wrench,
                nj,
                slider,
                sensing,
                &mut |channel| normals.get(channel),
            );
            let on = model.sensors.on.gt(S::splat(0.5));
            let seen = measured_state.insert(m.state);
            for c in 0..6 {
                wrench[c] = S::select(on, m.wrench[c], true_wrench[c]);
            }
            let md = &mut scratch.measured;
            kinematics::forward_kinematics(mech, md, seen);
            crba(mech, md);
            reduce_base(mech, md, &mut scratch.measured_reduction);
            // The body twists for every law (the base-frame reference reads the base's twist
            // in `control::desired`); the bias forces only where a law reads them.
            kinematics::velocities(mech, md, seen);
            if model.control.bias_forces_mask().and(controlled).any() {
                rnea::bias_forces(mech, md, &seen.velocity);
            }
            let point = control_point(mech, md, seen);
            scratch
                .measured_jacobians
                .compute(mech, md, &scratch.measured_reduction, &point);
        }
        let (cdata, creduction, cjacobians) = if OPTIONS && sensing.any() {
            (
                &scratch.measured,
                &scratch.measured_reduction,
                &scratch.measured_jacobians,
            )
        } else {
            (&scratch.data, &scratch.reduction, &scratch.jacobians)
        };
        let force = Vector3::new(wrench[0], wrench[1], wrench[2]);
        let sensed = Sensors {
            time: t,
            ee_wrench: wrench,
            slider_axial_force: force.dot3(&cdata.joint_axis[slider]),
        };
        let pinv = DampedPseudoInverse::new(&cjacobians.gjm, nr, model.control.dls_damping);
        // The reference, with the base pose the controllers see.
        let desired = control::desired(&model.trajectory, &state.schedule, cdata, t, OPTIONS);
        let input = ControlInput {
            model: mech,
            data: cdata,
            state: measured_state.as_ref().unwrap_or(robot),
            sensors: sensed,
            jacobians: cjacobians,
            reduction: creduction,
            pinv: &pinv,
            gains: &gains,
            desired: &desired,
            trajectory: &model.trajectory,
            scheduled: OPTIONS,
        };
        let memory = &mut state.controller;
        let mut fresh = control::command(&model.control, &input, memory, controlled);
        // Measured rates: the noise of `noisy` rates enters explicitly (the true part stays
        // implicit); `difference` rates are explicit altogether.
        if let Some(seen) = measured_state.as_ref().filter(|_| OPTIONS) {
            let half = S::splat(0.5);
            let noisy = model.sensors.noisy_rates.gt(half);
            let difference = model.sensors.difference_rates.gt(half);
            for j in 0..nj {
                let c = fresh.damping[j];
                let measured = seen.velocity[6 + j];
                let noise = measured - robot.velocity[6 + j];
                fresh.explicit[j] = S::select(
                    difference,
                    fresh.explicit[j] - c * measured,
                    S::select(noisy, fresh.explicit[j] - c * noise, fresh.explicit[j]),
                );
                fresh.damping[j] = S::select(difference, zero, c);
            }
        }
        // The computation delay.
        if OPTIONS && model.actuators.delay.gt(zero).any() {
            fresh = state.delay.push(&fresh, controlled, model.actuators.delay);
        }
        memory.command.set_lanes(controlled, &fresh);
    }
    S::mark("condition number");
    let mut condition_number = zero;
    let mut singular = no;
    if check.any() {
        condition_number = scratch.jacobians.condition_number(nr);
        metrics.observe_condition(condition_number, check);
        let bad = condition_number
            .gt(model.limits.max_condition_number)
            .or(condition_number.eq_mask(condition_number).not());
        singular = check.and(bad);
    }
    let proceed = active.and(singular.not());

    S::mark("implicit solve");
    // Implicit solve: (M + dt C) a = tau_ext + u_explicit - b - C v, through the reduction of
    // M onto the joints: (S + dt C) a_q = r_q - X^T r_b, a_b = Mbb^-1 r_b - X a_q. A locked
    // slider's row and column of S + dt C are those of the identity with a zero right-hand
    // side, which gives exactly the solution of the system without it.
    // The velocity and the command are read in place, not copied: on eight lanes each is over
    // a kilobyte, and every copy of that size is a call to memcpy.
    let data = &scratch.data;
    let v = &state.robot.velocity;
    let red = &scratch.reduction;
    let command = &state.controller.command;
    let mut r_base = [zero; 6];
    for k in 0..6 {
        r_base[k] = tau[k] - data.bias[k];
    }
    let joints = JointSystem {
        tau: &tau,
        bias: &data.bias,
        velocity: v,
        reduction: red,
        base_rhs: &r_base,
        dt,
        nj,
        slider,
        locked,
    };
    // Actuator limits: a joint whose torque in the implicit form passes its limit is held at
    // the limit with its implicit term dropped, and the system solved again, until none does
    // (at most one round per joint). One call site, so that the solve stays inlined in the
    // step: without limits it runs once, as before the limits existed.
    // The command with some joints held at their limits is a copy, made only where limits are
    // on.
    let limited = OPTIONS && model.actuators.limited.gt(S::splat(0.5)).any();
    let mut held = if limited { Some(*command) } else { None };
    let limit = &model.actuators.limit;
    let mut clamped = [no; MAX_JOINTS];
    let mut rounds = 0;
    let (a_joint, positive_definite) = loop {
        let current = held.as_ref().unwrap_or(command);
        let (a_joint, positive_definite) =
            joints.solve(&current.explicit, &current.damping, &mut scratch.system);
        if rounds == nj {
            break (a_joint, positive_definite);
        }
        let Some(held) = held.as_mut() else {
            break (a_joint, positive_definite);
        };
        let (explicit, damping) = (&mut held.explicit, &mut held.damping);
        rounds += 1;
        let mut newly = no;
        for j in 0..nj {
            let applied = explicit[j] - damping[j] * (v[6 + j] + dt * a_joint[j]);
            let over = applied
                .abs()
                .gt(limit[j])
                .and(clamped[j].not())
                .and(locked.not().or(S::Mask::splat(j != slider)));
            if !over.any() {
                continue;
            }
            let held = S::select(applied.lt(zero), -limit[j], limit[j]);
            explicit[j] = S::select(over, held, explicit[j]);
            damping[j] = S::select(over, zero, damping[j]);
            clamped[j] = clamped[j].or(over);
            newly = newly.or(over);
        }
        if !newly.any() {
            break (a_joint, positive_definite);
        }
    };
    let mut saturated = no;
    for c in clamped.iter().take(nj) {
        saturated = saturated.or(*c);
    }
    let positive_definite = positive_definite.and(red.base_positive_definite);
    let not_positive_definite = proceed.and(positive_definite.not());
    let proceed = proceed.and(positive_definite);
    red.solve_base(&mut r_base);
    let command = held.as_ref().unwrap_or(command);
    let (explicit, damping) = (&command.explicit, &command.damping);
    // Lanes that run this step but stop before integrating (singular, not positive definite)
    // keep their state and metrics as they were: saved here, put back after the updates, which
    // are unconditional (idle lanes have dt = 0 and stay as they are).
    let skipped = active.and(proceed.not());
    let saved: Vec<(usize, SimState, Accumulator)> = if skipped.any() {
        (0..S::LANES)
            .filter(|&i| skipped.lane(i))
            .map(|i| (i, state.get_lane(i), metrics.get_lane(i)))
            .collect()
    } else {
        Vec::new()
    };
    // v+ = v + dt a, in place: a_b = Mbb^-1 r_b - X a_q, then the joints' a_q.
    let v_new = &mut state.robot.velocity;
    for k in 0..6 {
        let mut a = r_base[k];
        for j in 0..nj {
            a -= red.coupling[k][j] * a_joint[j];
        }
        v_new[k] += dt * a;
    }
    for j in 0..nj {
        v_new[6 + j] += dt * a_joint[j];
    }
    v_new[6 + slider] = S::select(locked, zero, v_new[6 + slider]);
    let v_new = &state.robot.velocity;
    let mut applied = [zero; MAX_JOINTS];
    for j in 0..nj {
        applied[j] = explicit[j] - damping[j] * v_new[6 + j];
    }
    applied[slider] = S::select(locked, zero, applied[slider]);

    S::mark("integration");
    // Target: a free rigid sphere (isotropic inertia: no gyroscopic term), pushed by the
    // contact and pulled by the grasp.
    let target = &mut state.target;
    let body = &model.target;
    let pushed = contact.active;
    let moment = (contact.point - target.position).cross3(&contact.force_on_target);
    let mut tv = select3(
        pushed,
        &(target.velocity + contact.force_on_target * (dt / body.mass)),
        &target.velocity,
    );
    let mut tw = select3(
        pushed,
        &(target.angular_velocity + moment * (dt / body.inertia)),
        &target.angular_velocity,
    );
    if OPTIONS && capture_on.any() {
        let held = state
            .capture
            .captured
            .gt(S::splat(0.5))
            .and(model.capture.grasp.gt(S::splat(0.5)));
        if held.any() {
            let pull = -grasp;
            let twist = (grasp_point - target.position).cross3(&pull);
            tv = select3(held, &(tv + pull * (dt / body.mass)), &tv);
            tw = select3(held, &(tw + twist * (dt / body.inertia)), &tw);
        }
    }
    target.velocity = tv;
    target.angular_velocity = tw;
    target.position += tv * dt;
    target.orientation = Quat::from_scaled_axis(&(tw * dt))
        .mul(&target.orientation)
        .normalized();

    // Positions from the end-of-step velocity.
    let robot = &mut state.robot;
    let v_new = &robot.velocity;
    let r = data.rotation[0];
    let base_lin = Vector3::new(v_new[0], v_new[1], v_new[2]);
    let base_ang = Vector3::new(v_new[3], v_new[4], v_new[5]);
    robot.base_position += mat_vec(&r, &base_lin) * dt;
    robot.base_orientation = robot
        .base_orientation
        .mul(&Quat::from_scaled_axis(&(base_ang * dt)))
        .normalized();
    for j in 0..nj {
        robot.joint_positions[j] += dt * robot.velocity[6 + j];
    }

    S::mark("metrics and checks");
    let base_rate = to_degrees(norm3(&base_ang));
    let contact_force = norm3(&contact.force_on_target);
    let lambda_new = robot.joint_positions[slider];
    metrics.observe_step(&StepValues {
        time: t,
        dt,
        applied_torque: &applied[..nr],
        slider_force: applied[slider],
        contact_force,
        in_contact: contact.active,
        penetration: contact.penetration,
        slider_position: lambda_new,
        base_rate_deg: base_rate,
    });
    if OPTIONS && capture_on.any() {
        metrics.observe_capture(
            norm3(&grasp),
            base_rate,
            state.capture.captured.gt(S::splat(0.5)),
        );
    }
    if OPTIONS && saturated.any() {
        metrics.observe_saturation(dt, saturated);
    }

    for (i, kept, metrics_kept) in &saved {
        state.set_lane(*i, kept);
        metrics.set_lane(*i, metrics_kept);
    }

    // Divergence and stroke checks.
    let robot = &state.robot;
    let mut finite = S::Mask::splat(true);
    for i in 0..6 + nj {
        finite = finite.and(robot.velocity[i].is_finite());
    }
    for j in 0..nj {
        finite = finite.and(robot.joint_positions[j].is_finite());
    }
    let not_finite = proceed.and(finite.not());
    let penetrated = proceed
        .and(finite)
        .and(contact.penetration.gt(mech.ee_radius));
    let mut fast = no;
    for k in 0..nr {
        fast = fast.or(robot.velocity[6 + k].abs().gt(model.limits.max_joint_rate));
    }
    let joint_rate_exceeded = proceed.and(finite).and(penetrated.not()).and(fast);
    let beyond_stroke = proceed.and(lambda_new.gt(stops.upper).or(lambda_new.lt(stops.lower)));

    S::mark("end");
    StepOutcome {
        record: StepRecord {
            applied,
            contact_force,
            penetration: contact.penetration,
        },
        advanced: proceed,
        checked: check,
        condition_number,
        singular,
        not_positive_definite,
        not_finite,
        penetrated,
        joint_rate_exceeded,
        beyond_stroke,
    }
}

/// Apply a step's outcome to each lane's clock: count the step, note a condition check, and
/// stop the lanes that failed a check with the reason (from the lane's values).
pub fn advance_clocks<S: Real>(
    clocks: &mut [Clock],
    outcome: &StepOutcome<S>,
    model: &SimModel<S>,
    state: &SimState<S>,
    lanes: &StepLanes<S>,
) {
    for (i, clock) in clocks.iter_mut().enumerate() {
        if clock.finished() {
            continue;
        }
        let t = lanes.time.lane(i);
        if outcome.checked.lane(i) {
            clock.last_condition_check = Some(clock.step_index);
        }
        if outcome.singular.lane(i) {
            let bound = model.limits.max_condition_number.lane(i);
            let cond = outcome.condition_number.lane(i);
            clock.stop(
                Status::Singular,
                format!("GJM condition number {cond:.3e} passed {bound:.3e} at t = {t:.4} s"),
            );
            continue;
        }
        if outcome.not_positive_definite.lane(i) {
            clock.stop(
                Status::Diverged,
                format!("mass matrix not positive definite at t = {t:.4} s"),
            );
            continue;
        }
        if !outcome.advanced.lane(i) {
            continue;
        }
        clock.step_index += 1;
        if outcome.not_finite.lane(i) {
            clock.stop(
                Status::Diverged,
                format!("state not finite at t = {t:.4} s"),
            );
        } else if outcome.penetrated.lane(i) {
            let p = outcome.record.penetration.lane(i);
            clock.stop(
                Status::Diverged,
                format!("penetration {p:.4} m passed the EE radius at t = {t:.4} s"),
            );
        } else if outcome.joint_rate_exceeded.lane(i) {
            let bound = model.limits.max_joint_rate.lane(i);
            let nr = model.mech.n_revolute;
            let v = &state.robot.velocity;
            if let Some(k) = (0..nr).find(|&k| v[6 + k].lane(i).abs() > bound) {
                clock.stop(
                    Status::Diverged,
                    format!(
                        "joint {} rate {:.3} rad/s passed {} rad/s at t = {t:.4} s",
                        k + 1,
                        v[6 + k].lane(i),
                        bound
                    ),
                );
            }
        } else if outcome.beyond_stroke.lane(i) && clock.status == Status::Ok {
            clock.status = Status::StrokeLimit;
        }
    }
}

impl super::Simulation {
    /// Advance one step of `dt`.
    pub fn step(&mut self) -> StepRecord {
        let clocks = std::slice::from_mut(&mut self.clock);
        let lanes = StepLanes::from_clocks(clocks, self.model.dt);
        let (model, state, scratch, metrics) = (
            &self.model,
            &mut self.state,
            &mut self.scratch,
            &mut self.metrics,
        );
        let outcome = if model.uses_options() {
            step::<f64, true>(model, state, scratch, metrics, &lanes)
        } else {
            step::<f64, false>(model, state, scratch, metrics, &lanes)
        };
        advance_clocks(clocks, &outcome, &self.model, &self.state, &lanes);
        if !outcome.advanced {
            // A run stopped before integrating reports no applied force for that step.
            return StepRecord {
                applied: [0.0; MAX_JOINTS],
                contact_force: 0.0,
                penetration: outcome.record.penetration,
            };
        }
        outcome.record
    }
}
