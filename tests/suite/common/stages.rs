//! The CPU side of the GPU stage tests: random states of an arm as a CPU `Simulation` and the
//! packed GPU twin of the very same state, and the f64 reference of each stage there.
//!
//! Every call the GPU tests make into the CPU path's internals is in this file (besides
//! `ffsweep::backend::gpu::layout::pack`), so that a change of those internals is adapted here.
#![allow(clippy::needless_range_loop)]

use ffsweep::backend::gpu::layout::{
    self, Packed, C_BASE_POS, C_BASE_QUAT, C_TARGET_ANG, C_TARGET_POS, C_TARGET_VEL,
};
use ffsweep::control::{
    self, ArmJacobians, Command, ControlInput, ControllerMemory, DampedPseudoInverse, Sensors,
};
use ffsweep::dynamics::reduction::{reduce_base, BaseReduction};
use ffsweep::dynamics::spatial::{Force, Quat};
use ffsweep::dynamics::{crba::crba, forward, kinematics, linalg, rnea, Data};
use ffsweep::model::{RobotModel, MAX_DOF};
use ffsweep::sim::contact::Contact;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sim::Simulation;
use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector6};
use std::sync::Arc;

pub use crate::common::Rng;

/// One random state: the CPU simulation there and its packed GPU twin.
pub struct Case {
    pub sim: Simulation,
    pub packed: Packed,
    pub scenario: Scenario,
    pub kind: ControllerKind,
    /// The EE point at t = 0 [m].
    pub ee0: Vector3<f64>,
}

/// A random instance of `paper` under `kind` on `model`, moved to a random state: joint angles
/// around the paper's pose (initial angles, then displacements of up to 0.05 rad, as a dispatch
/// reaches), a displaced and turned base, random rates, the slider moved (unless locked), the
/// target placed within `-1..2 mm` of contact along the approach (when `near_contact`, else
/// 5 to 20 mm away), a random step of the approach, a random held command.
pub fn random_case(
    model: &Arc<RobotModel>,
    paper: &Scenario,
    rng: &mut Rng,
    kind: ControllerKind,
    near_contact: bool,
) -> Case {
    let nr = model.n_revolute;
    let nj = model.n_joints();
    let mut s = paper.clone();
    let pose: Vec<f64> = paper
        .robot
        .joint_angles_deg
        .iter()
        .copied()
        .chain(std::iter::repeat(15.0))
        .take(nr)
        .collect();
    s.robot.joint_angles_deg = pose.iter().map(|a| a + rng.range(-15.0, 15.0)).collect();
    s.contact.friction = if rng.next() < 0.5 { 0.3 } else { 0.0 };
    s.target.mass = rng.range(100.0, 3000.0);
    s.approach.hold_time = 0.5;
    let sim0 = Simulation::new(model, &s, kind).expect("the instance builds");
    let mut packed = layout::pack(&sim0, None).expect("the instance packs");
    let mut sim = Simulation::new(model, &s, kind).unwrap();
    let ee0 = {
        let mut d = Data::new();
        kinematics::forward_kinematics(&sim.model.mech, &mut d, &sim.state.robot);
        kinematics::ee_point(&sim.model.mech, &d)
    };
    let locked = ffsweep::control::registry::spec(kind).locks_slider;
    let g = &mut packed.state;
    // Joint displacements (f32 values, the same numbers on both sides).
    for j in 0..nj {
        let dq = if j < nr {
            rng.f32_range(-0.05, 0.05)
        } else if locked {
            0.0
        } else {
            rng.f32_range(-0.02, 0.02)
        };
        g.q_hi[j] = dq;
        g.q_lo[j] = 0.0;
        sim.state.robot.joint_positions[j] += dq as f64;
    }
    // The base: displaced, turned by up to 0.02 rad (a unit quaternion in f32 as (w - 1, x, y, z)).
    for k in 0..3 {
        let x = rng.f32_range(-0.01, 0.01);
        g.cont_hi[C_BASE_POS + k] = x;
        sim.state.robot.base_position[k] = x as f64;
    }
    let v: [f32; 3] = [
        rng.f32_range(-0.01, 0.01),
        rng.f32_range(-0.01, 0.01),
        rng.f32_range(-0.01, 0.01),
    ];
    let vv = v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>();
    let wm1 = (-vv / (1.0 + (1.0 - vv).sqrt())) as f32;
    g.cont_hi[C_BASE_QUAT] = wm1;
    for k in 0..3 {
        g.cont_hi[C_BASE_QUAT + 1 + k] = v[k];
    }
    sim.state.robot.base_orientation = Quat {
        w: 1.0 + wm1 as f64,
        x: v[0] as f64,
        y: v[1] as f64,
        z: v[2] as f64,
    }
    .normalized();
    // Rates: base [m/s, rad/s] in B, joints [rad/s, m/s].
    for k in 0..6 + nj {
        let x = if k < 3 {
            rng.f32_range(-0.01, 0.01)
        } else if k < 6 {
            rng.f32_range(-0.02, 0.02)
        } else if k < 6 + nr {
            rng.f32_range(-0.3, 0.3)
        } else if locked {
            0.0
        } else {
            rng.f32_range(-0.01, 0.01)
        };
        g.vel_hi[k] = x;
        g.vel_lo[k] = 0.0;
        sim.state.robot.velocity[k] = x as f64;
    }
    // The target near the EE at this state, along the initial separation.
    let mut data = Data::new();
    kinematics::forward_kinematics(&sim.model.mech, &mut data, &sim.state.robot);
    let ee = kinematics::ee_point(&sim.model.mech, &data);
    if sim.model.target.enabled > 0.5 {
        let body = &sim.model.target;
        let target = &mut sim.state.target;
        let n = (target.position - ee0).normalize();
        let delta = if near_contact {
            rng.range(-1e-3, 2e-3)
        } else {
            -rng.range(5e-3, 2e-2)
        };
        let want = ee + n * (model.ee_radius + body.radius - delta);
        for k in 0..3 {
            let d = (want[k] - target.position[k]) as f32;
            g.cont_hi[C_TARGET_POS + k] = d;
            target.position[k] += d as f64;
            let vt = rng.f32_range(-1e-3, 1e-3);
            g.cont_hi[C_TARGET_VEL + k] = vt;
            target.velocity[k] = vt as f64;
            let wt = rng.f32_range(-0.05, 0.05);
            g.cont_hi[C_TARGET_ANG + k] = wt;
            target.angular_velocity[k] = wt as f64;
        }
    }
    // A step of the approach where control and the condition check are due on both paths.
    let every = sim.clock.condition_every.max(1);
    let step = (rng.range(0.0, sim.clock.total_steps as f64 * 0.9) as u64 / every) * every;
    g.step = step as u32;
    sim.clock.step_index = step;
    // A held command (the solve's input where control is not due).
    for j in 0..nj {
        g.cmd_explicit[j] = rng.f32_range(-0.5, 0.5);
        g.cmd_damping[j] = rng.f32_range(0.0, 200.0);
    }
    // Controller admittance's reference: up to 1 mm off the virtual trajectory's point at this
    // step, turned by up to 5 mrad against R0, moving at up to 1 mm/s and 10 mrad/s (f32 values,
    // the same numbers on both sides: the kernel keeps the offset from x0(t), the CPU from x0(0)).
    if kind == ControllerKind::Admittance {
        let t = sim.clock.step_index as f64 * sim.model.dt;
        let on_trajectory = sim.model.trajectory.at(t).position - sim.model.trajectory.start;
        let memory = &mut sim.state.controller;
        let turn: [f32; 3] = std::array::from_fn(|_| rng.f32_range(-2.5e-3, 2.5e-3));
        for k in 0..3 {
            let offset = rng.f32_range(-1e-3, 1e-3);
            g.controllers.admittance.offset_hi[k] = offset;
            g.controllers.admittance.offset_lo[k] = 0.0;
            memory.admittance.reference_offset[k] = on_trajectory[k] + offset as f64;
            g.controllers.admittance.turn[k] = turn[k];
        }
        let tt = turn.iter().map(|x| (*x as f64).powi(2)).sum::<f64>();
        memory.admittance.reference_turn = Quat {
            w: (1.0 - tt).sqrt(),
            x: turn[0] as f64,
            y: turn[1] as f64,
            z: turn[2] as f64,
        };
        for k in 0..6 {
            let v = if k < 3 {
                rng.f32_range(-1e-3, 1e-3)
            } else {
                rng.f32_range(-1e-2, 1e-2)
            };
            g.controllers.admittance.velocity[k] = v;
            memory.admittance.reference_velocity[k] = v as f64;
        }
    }
    Case {
        sim,
        packed,
        scenario: s,
        kind,
        ee0,
    }
}

/// The f64 scratch at the case's state after kinematics, velocities, mass matrix and bias.
pub fn data(case: &Case) -> Data {
    let mech = &case.sim.model.mech;
    let state = &case.sim.state.robot;
    let mut d = Data::new();
    kinematics::forward_kinematics(mech, &mut d, state);
    kinematics::velocities(mech, &mut d, state);
    crba(mech, &mut d);
    rnea::bias_forces(mech, &mut d, &state.velocity);
    d
}

/// The reduction of the mass matrix in `d` by its base block (the CPU's base coupling).
pub fn reduction(case: &Case, d: &Data) -> BaseReduction {
    let mut red = BaseReduction::default();
    reduce_base(&case.sim.model.mech, d, &mut red);
    red
}

pub fn ee_point(case: &Case, d: &Data) -> Vector3<f64> {
    kinematics::ee_point(&case.sim.model.mech, d)
}

/// The generalized force of wrench `w` (in I about the origin) on the EE body.
pub fn ee_wrench_forces(case: &Case, d: &Data, w: &Force) -> Vec<f64> {
    let mut tau = [0.0; MAX_DOF];
    let mech = &case.sim.model.mech;
    rnea::add_wrench(d, mech.n_joints, w, &mut tau);
    tau[..mech.nv()].to_vec()
}

/// Largest |body force| of the bias recursion (the scale of the sums that make the bias).
pub fn bias_scale(case: &Case, d: &Data) -> f64 {
    (0..=case.sim.model.mech.n_joints)
        .map(|b| d.force[b].lin.norm().max(d.force[b].ang.norm()))
        .fold(0.0, f64::max)
}

/// Total momentum (linear, angular about the origin) of robot and target, and the largest body
/// momenta (Simulation's observation).
pub fn momentum(case: &Case, d: &Data) -> ([f64; 6], f64, f64) {
    let mech = &case.sim.model.mech;
    let mut total = forward::robot_momentum(mech, d);
    let (mut lin, mut ang) = (0.0f64, 0.0f64);
    for b in 0..=mech.n_joints {
        let h = d.inertia[b].mul_motion(&d.twist[b]);
        lin = lin.max(h.lin.norm());
        ang = ang.max(h.ang.norm());
    }
    if case.sim.model.target.enabled > 0.5 {
        let body = &case.sim.model.target;
        let t = &case.sim.state.target;
        let p = t.velocity * body.mass;
        let l = t.position.cross(&p) + t.angular_velocity * body.inertia;
        total = total.add(&Force { lin: p, ang: l });
        lin = lin.max(p.norm());
        ang = ang.max(l.norm());
    }
    (
        [
            total.lin.x,
            total.lin.y,
            total.lin.z,
            total.ang.x,
            total.ang.y,
            total.ang.z,
        ],
        lin,
        ang,
    )
}

/// The contact at the case's state (the CPU's sphere-sphere law).
pub fn contact(case: &Case) -> Contact {
    case.sim.contact()
}

/// The separation of target and EE centres at t = 0, |D0| [m].
pub fn initial_separation(case: &Case) -> f64 {
    if case.sim.model.target.enabled > 0.5 {
        (case.sim.state.target.position - case.ee0).norm()
    } else {
        0.0
    }
}

/// Where the controller's GJM is taken: the EE point, or W for controller prismatic.
pub fn control_point(case: &Case, d: &Data) -> Vector3<f64> {
    control::control_point(&case.sim.model.mech, d, &case.sim.state.robot)
}

/// The CPU's Jacobians at `point`: the base coupling X = Mbb^-1 Mb_q over every joint (the
/// CPU's `coupling` has the revolute columns; the slider's is solved here the same way), J_D
/// and the point's twist J v over the base and the revolute joints.
pub fn jacobians(
    case: &Case,
    d: &Data,
    point: &Vector3<f64>,
) -> (Vec<[f64; 6]>, ArmJacobians, [f64; 6]) {
    let model = &case.sim.model.mech;
    let mut j = ArmJacobians::new();
    j.compute(model, d, &reduction(case, d), point);
    let mut mbb = [[0.0; 6]; 6];
    for r in 0..6 {
        mbb[r].copy_from_slice(&d.mass_matrix[r][..6]);
    }
    assert!(linalg::cholesky(&mut mbb, 6));
    let x = (0..model.n_joints)
        .map(|c| {
            let mut col = [0.0; 6];
            for (r, v) in col.iter_mut().enumerate() {
                *v = d.mass_matrix[r][6 + c];
            }
            linalg::cholesky_solve(&mbb, 6, &mut col);
            col
        })
        .collect();
    let v = &case.sim.state.robot.velocity;
    let mut xd = [0.0; 6];
    for (r, out) in xd.iter_mut().enumerate() {
        *out = (0..6 + model.n_revolute)
            .map(|c| j.jacobian[r][c] * v[c])
            .sum();
    }
    (x, j, xd)
}

/// The condition number of Mbb (its extreme eigenvalues' ratio).
pub fn base_block_condition(d: &Data) -> f64 {
    let m = nalgebra::Matrix6::from_fn(|r, c| d.mass_matrix[r][c]);
    let e = m.symmetric_eigenvalues();
    e.max() / e.min()
}

/// Jdot_D thetad at the EE point by a central difference of J_D along the motion (positions
/// moved by +-h times the velocity, velocity fixed), in f64.
pub fn gjm_rate(case: &Case, h: f64) -> [f64; 6] {
    let model = &case.sim.model.mech;
    let nr = model.n_revolute;
    let gjm_at = |sign: f64| {
        let mut st = case.sim.state.robot;
        let v = st.velocity;
        let r = st.base_orientation.to_rotation_matrix();
        st.base_position += r * Vector3::new(v[0], v[1], v[2]) * (sign * h);
        st.base_orientation = st.base_orientation.mul(&Quat::from_scaled_axis(
            &(Vector3::new(v[3], v[4], v[5]) * (sign * h)),
        ));
        for j in 0..model.n_joints {
            st.joint_positions[j] += sign * h * v[6 + j];
        }
        let mut d = Data::new();
        kinematics::forward_kinematics(model, &mut d, &st);
        crba(model, &mut d);
        let mut red = BaseReduction::default();
        reduce_base(model, &d, &mut red);
        let p = kinematics::ee_point(model, &d);
        let mut j = ArmJacobians::new();
        j.compute(model, &d, &red, &p);
        j.gjm
    };
    let (plus, minus) = (gjm_at(1.0), gjm_at(-1.0));
    let v = &case.sim.state.robot.velocity;
    let mut g = [0.0; 6];
    for (r, out) in g.iter_mut().enumerate() {
        *out = (0..nr)
            .map(|k| (plus[r][k] - minus[r][k]) / (2.0 * h) * v[6 + k])
            .sum();
    }
    g
}

/// The command of the case's controller at its first control update (G = 0 for model_based,
/// as the CPU's backward difference has no previous J_D), and the GJM's condition number at
/// the controller's point.
/// The controller's command at the case's state, the GJM's condition number and the
/// controller's memory after the update.
pub fn command(case: &Case) -> (Command, f64, ControllerMemory) {
    let model = &case.sim.model.mech;
    let d = data(case);
    let red = reduction(case, &d);
    let point = control_point(case, &d);
    let mut j = ArmJacobians::new();
    j.compute(model, &d, &red, &point);
    let c = case.sim.contact();
    let on_ee = -c.force_on_target;
    let moment = (c.point - ee_point(case, &d)).cross(&on_ee);
    let sensors = Sensors {
        time: case.sim.time(),
        ee_wrench: Vector6::new(on_ee.x, on_ee.y, on_ee.z, moment.x, moment.y, moment.z),
        slider_axial_force: on_ee.dot(&d.joint_axis[model.slider()]),
    };
    let params = &case.sim.model.control;
    let pinv = DampedPseudoInverse::new(&j.gjm, model.n_revolute, params.dls_damping);
    let sim = &case.sim;
    let gains =
        ffsweep::control::schedule::gains_at(&sim.model.schedule, &sim.state.schedule, sim.time());
    let input = ControlInput {
        model,
        data: &d,
        state: &case.sim.state.robot,
        sensors,
        jacobians: &j,
        reduction: &red,
        pinv: &pinv,
        gains: &gains,
        desired: &ffsweep::control::desired(
            &sim.model.trajectory,
            &sim.state.schedule,
            &d,
            sim.time(),
            true,
        ),
        trajectory: &sim.model.trajectory,
        scheduled: true,
    };
    // The case's memory: no previous J_D, as at the first control update, and (controller
    // admittance) the case's reference.
    let mut memory: ControllerMemory = case.sim.state.controller.clone();
    let cmd = control::command(params, &input, &mut memory, true);
    (cmd, j.condition_number(model.n_revolute), memory)
}

/// The implicit solve (M + dt C) a = f - b + u - C v with the case's held command, as the CPU's
/// step forms and solves it; None where not positive definite.
pub fn implicit_solve(case: &Case, explicit: &[f64], damping: &[f64]) -> Option<Vec<f64>> {
    let model = &case.sim.model.mech;
    let d = data(case);
    let c = case.sim.contact();
    let mut tau = [0.0; MAX_DOF];
    if c.active {
        rnea::add_wrench(
            &d,
            model.n_joints,
            &Force::at_point(&-c.force_on_target, &c.point),
            &mut tau,
        );
    }
    let locked = case.kind == ControllerKind::ModelBased;
    let nr = model.n_revolute;
    let n = if locked { 6 + nr } else { model.nv() };
    let v = &case.sim.state.robot.velocity;
    let mut system = d.mass_matrix;
    let mut a = [0.0; MAX_DOF];
    for i in 0..n {
        a[i] = tau[i] - d.bias[i];
    }
    for j in 0..n - 6 {
        system[6 + j][6 + j] += case.sim.dt() * damping[j];
        a[6 + j] += explicit[j] - damping[j] * v[6 + j];
    }
    if !linalg::cholesky(&mut system, n) {
        return None;
    }
    linalg::cholesky_solve(&system, n, &mut a);
    Some(a[..model.nv()].to_vec())
}

/// The state after one CPU step from the case (velocities, joint positions, base position and
/// attitude, target position and velocity, applied joint forces, stopped).
pub struct AfterStep {
    pub velocity: Vec<f64>,
    pub joints: Vec<f64>,
    pub base_position: Vector3<f64>,
    pub base_attitude: UnitQuaternion<f64>,
    pub target_position: Vector3<f64>,
    pub target_velocity: Vector3<f64>,
    pub applied: Vec<f64>,
    pub stopped: bool,
}

pub fn step(case: &mut Case) -> AfterStep {
    let record = case.sim.step();
    let model = &case.sim.model.mech;
    let st = &case.sim.state.robot;
    let (tp, tv) = if case.sim.model.target.enabled > 0.5 {
        let t = &case.sim.state.target;
        (t.position, t.velocity)
    } else {
        (Vector3::zeros(), Vector3::zeros())
    };
    let clock = &case.sim.clock;
    AfterStep {
        velocity: st.velocity[..model.nv()].to_vec(),
        joints: st.joint_positions[..model.n_joints].to_vec(),
        base_position: st.base_position,
        base_attitude: st.base_orientation.to_unit_quaternion(),
        target_position: tp,
        target_velocity: tv,
        applied: record.applied[..model.n_joints].to_vec(),
        stopped: case.sim.finished() && clock.step_index < clock.total_steps,
    }
}

/// A rotation as its row-major entries.
pub fn rows(m: &Matrix3<f64>) -> [f64; 9] {
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ]
}

/// What the CPU's capture stage does at the case's state and step (src/sim/capture.rs, as the
/// integrator calls it): the hold and capture update, then the grasp, and the target after the
/// grasp's pull and one step's turn.
pub struct CaptureStep {
    /// The contact was held (active with a positive normal force).
    pub held: bool,
    pub events: ffsweep::sim::capture::CaptureEvents<f64>,
    pub state: ffsweep::sim::capture::CaptureState,
    /// The grasp's force on the EE [N], the grasped point [m], whether it acts.
    pub force: Vector3<f64>,
    pub point: Vector3<f64>,
    pub on: bool,
    /// The EE centre [m] and the target centre [m].
    pub ee: Vector3<f64>,
    pub target: Vector3<f64>,
    /// The target's velocity and angular velocity after the grasp's pull over one step
    /// (the integrator's target update without the contact's push).
    pub velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
}

pub fn capture_step(case: &Case) -> CaptureStep {
    use ffsweep::sim::capture;
    let sim = &case.sim;
    let d = data(case);
    let mech = &sim.model.mech;
    let ee = kinematics::ee_point(mech, &d);
    let ee_velocity = d.twist[mech.n_joints].point_velocity(&ee);
    let c = sim.contact();
    let target = &sim.state.target;
    let relative = target.velocity - ee_velocity;
    let mut state = sim.state.capture.clone();
    let params = &sim.model.capture;
    let events = capture::update(
        params,
        &mut state,
        sim.time(),
        &c,
        &ee,
        target,
        &relative,
        true,
    );
    let (force, point, on) = capture::grasp_force(params, &state, &ee, &ee_velocity, target);
    // The integrator's pull: -F on the target at the grasped point.
    let body = &sim.model.target;
    let dt = sim.dt();
    let (mut velocity, mut angular_velocity) = (target.velocity, target.angular_velocity);
    if on {
        let pull = -force;
        velocity += pull * (dt / body.mass);
        angular_velocity += (point - target.position).cross(&pull) * (dt / body.inertia);
    }
    CaptureStep {
        held: c.active && c.normal_force > 0.0,
        events,
        state,
        force,
        point,
        on,
        ee,
        target: target.position,
        velocity,
        angular_velocity,
    }
}

/// The target's rotation over one step at angular velocity `w` from `q` (the integrator's
/// q <- exp(w dt) q, normalised).
pub fn turn(q: &Quat, w: &Vector3<f64>, dt: f64) -> Quat {
    Quat::from_scaled_axis(&(w * dt)).mul(q).normalized()
}

/// The CPU's schedule stage at the case's step with gap `gap` [m] (src/control/schedule.rs, as
/// the integrator calls it): the state after the phases due fire, and the gains then in force.
pub fn schedule_step(
    case: &Case,
    gap: f64,
) -> (
    ffsweep::control::schedule::ScheduleState,
    ffsweep::control::schedule::Gains<f64>,
) {
    use ffsweep::control::schedule;
    let sim = &case.sim;
    let mut state = sim.state.schedule.clone();
    let t = sim.time();
    let d = data(case);
    let now = ffsweep::control::desired(&sim.model.trajectory, &state, &d, t, true);
    let frame = schedule::FrameAtTrigger {
        position: now.position,
        orientation: now.orientation,
        base_position: d.position[0],
        base_rotation: d.rotation[0],
    };
    schedule::advance(
        &sim.model.schedule,
        &mut state,
        t,
        gap,
        sim.state.capture.captured > 0.5,
        sim.state.capture.time,
        sim.state.robot.joint_positions[sim.model.mech.slider()],
        &frame,
        true,
    );
    let gains = schedule::gains_at(&sim.model.schedule, &state, t);
    (state, gains)
}

/// The CPU step's solve under actuator limits (src/sim/integrator.rs, the loop around
/// `JointSystem::solve`) on the case's system, pass by pass: solve with the command, hold every
/// joint whose implicit-form force explicit - C (v + dt a) passes its limit (not yet held, not
/// the locked slider) at the limit with its gain dropped, solve again, until no joint passes or
/// every joint had its pass. The solve is [`implicit_solve`] (the same system by a full
/// Cholesky factorisation instead of the reduction onto the joints).
/// One pass of [`limited_solve`]: the command it solved with (explicit, gains), its
/// accelerations and the joints held before it.
pub type LimitedPass = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<bool>);

pub struct LimitedSolve {
    /// The accelerations of the last solve.
    pub accel: Vec<f64>,
    /// The command after (held joints at their limit, gain 0).
    pub explicit: Vec<f64>,
    pub damping: Vec<f64>,
    pub held: Vec<bool>,
    /// Per pass that checked the limits: the command it solved with, its accelerations and
    /// the joints held before it.
    pub passes: Vec<LimitedPass>,
}

pub fn limited_solve(
    case: &Case,
    explicit: &[f64],
    damping: &[f64],
    limit: &[f64],
) -> Option<LimitedSolve> {
    let nj = case.sim.robot.n_joints();
    let slider = case.sim.robot.n_revolute;
    let locked = case.kind == ControllerKind::ModelBased;
    let dt = case.sim.dt();
    let v = &case.sim.state.robot.velocity;
    let mut explicit = explicit.to_vec();
    let mut damping = damping.to_vec();
    let mut held = vec![false; nj];
    let mut passes = Vec::new();
    let mut rounds = 0;
    let accel = loop {
        let a = implicit_solve(case, &explicit, &damping)?;
        if rounds == nj {
            break a;
        }
        rounds += 1;
        passes.push((explicit.clone(), damping.clone(), a.clone(), held.clone()));
        let mut newly = false;
        for j in 0..nj {
            let applied = explicit[j] - damping[j] * (v[6 + j] + dt * a[6 + j]);
            if applied.abs() > limit[j] && !held[j] && !(locked && j == slider) {
                explicit[j] = if applied < 0.0 { -limit[j] } else { limit[j] };
                damping[j] = 0.0;
                held[j] = true;
                newly = true;
            }
        }
        if !newly {
            break a;
        }
    };
    Some(LimitedSolve {
        accel,
        explicit,
        damping,
        held,
        passes,
    })
}
