//! One instance: scenario parameters resolved against the robot model ([`SimModel`]), the
//! evolving state of robot, target and controller ([`SimState`]), the step (in
//! [`integrator`]), the metrics, and the clock that says which step an instance is at.
//!
//! The model, state, scratch and accumulators are generic over the scalar
//! ([`Real`](crate::real::Real)): [`Simulation`] is one instance in `f64` (the reference path,
//! traces), and the batch backend runs the same step on lane vectors, one instance per lane.

pub mod actuators;
pub mod capture;
pub mod contact;
pub mod integrator;
pub mod metric_catalogue;
pub mod metrics;
pub mod noise;
pub mod rate_loop;
pub mod robot;
pub mod scenario;
pub mod scenario_capture;
pub mod sensors;
pub mod trace;

use crate::control::schedule::{ScheduleParams, ScheduleState};
use crate::control::{ArmJacobians, ControlParams, ControllerMemory, Trajectory};
use crate::dynamics::spatial::{zero3, Quat};
use crate::dynamics::{crba::crba, kinematics, Data, RobotState};
use crate::model::{Mechanism, RobotModel};
use crate::real::Real;
use contact::ContactLaw;
use metrics::{Accumulator, RunMetrics, Status};
use nalgebra::Vector3;
use scenario::{ControllerKind, Scenario};
use std::sync::Arc;

/// The free-floating target sphere's properties.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetBody<S: Real = f64> {
    /// 1 where the instance has a target, else 0 (no contact; mass and inertia zero).
    pub enabled: S,
    /// [kg]
    pub mass: S,
    /// [m]
    pub radius: S,
    /// Isotropic inertia 0.4 m R^2 [kg m^2].
    pub inertia: S,
}

crate::impl_lanewise!(TargetBody {
    lanes: [enabled, mass, radius, inertia],
});

/// The target's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetState<S: Real = f64> {
    /// Centre in I [m].
    pub position: Vector3<S>,
    pub orientation: Quat<S>,
    /// [m/s] in I.
    pub velocity: Vector3<S>,
    /// [rad/s] in I.
    pub angular_velocity: Vector3<S>,
}

crate::impl_lanewise!(TargetState {
    lanes: [position, orientation, velocity, angular_velocity],
});

/// Slider end stops and stroke.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndStops<S: Real = f64> {
    pub lower: S,
    pub upper: S,
    /// [N/m]
    pub stiffness: S,
    /// [N s/m]
    pub damping: S,
}

crate::impl_lanewise!(EndStops {
    lanes: [lower, upper, stiffness, damping],
});

/// Bounds past which an instance stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits<S: Real = f64> {
    /// Largest revolute joint rate [rad/s] before the run counts as diverged.
    pub max_joint_rate: S,
    /// Largest GJM condition number before the run counts as singular.
    pub max_condition_number: S,
}

crate::impl_lanewise!(Limits {
    lanes: [max_joint_rate, max_condition_number],
});

/// Everything constant of one instance: its robot's numbers, the scenario's parameters, the
/// controller's gains and the virtual trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct SimModel<S: Real = f64> {
    pub mech: Mechanism<S>,
    /// Time step [s].
    pub dt: S,
    pub contact: ContactLaw<S>,
    pub stops: EndStops<S>,
    pub trajectory: Trajectory<S>,
    pub target: TargetBody<S>,
    pub control: ControlParams<S>,
    pub limits: Limits<S>,
    /// A probe force [N] in I applied at the EE point besides the contact (zero unless set):
    /// for tests and disturbance studies of the controllers. The EE's ideal force sensor reads
    /// it. It is external, so it breaks momentum conservation by design.
    pub probe_force: Vector3<S>,
    pub capture: capture::CaptureParams<S>,
    pub schedule: crate::control::schedule::ScheduleParams<S>,
    pub sensors: sensors::SensorParams<S>,
    pub actuators: actuators::ActuatorParams<S>,
}

impl SimModel {
    /// Whether this instance uses any capture-phase option (capture, the impedance schedule,
    /// sensor or actuator models): the step must then be the one compiled with them.
    pub fn uses_options(&self) -> bool {
        self.capture.enabled > 0.5
            || self.schedule.active > 0.5
            || self.sensors.on > 0.5
            || self.actuators.limited > 0.5
            || self.actuators.delay > 0.0
    }
}

crate::impl_lanewise!(SimModel {
    lanes: [
        mech,
        dt,
        contact,
        stops,
        trajectory,
        target,
        control,
        limits,
        probe_force,
        capture,
        schedule,
        sensors,
        actuators,
    ],
});

/// The evolving state of one instance.
#[derive(Clone, Debug, PartialEq)]
pub struct SimState<S: Real = f64> {
    pub robot: RobotState<S>,
    pub target: TargetState<S>,
    pub controller: ControllerMemory<S>,
    pub capture: capture::CaptureState<S>,
    pub schedule: crate::control::schedule::ScheduleState<S>,
    pub sensors: sensors::SensorState<S>,
    /// Commands computed and not yet applied (the computation delay).
    pub delay: actuators::DelayLine<S>,
}

crate::impl_lanewise!(SimState {
    lanes: [robot, target, controller, capture, schedule, sensors, delay],
});

/// Scratch of one step (recomputed every step from the state).
#[derive(Clone, Debug)]
pub struct Scratch<S: Real = f64> {
    pub data: Data<S>,
    pub jacobians: ArmJacobians<S>,
    /// The mass matrix reduced onto the joints by its base block.
    pub reduction: crate::dynamics::reduction::BaseReduction<S>,
    /// Kinematics, reduction and Jacobians of the measured state (where sensors are on).
    pub measured: Data<S>,
    pub measured_reduction: crate::dynamics::reduction::BaseReduction<S>,
    pub measured_jacobians: ArmJacobians<S>,
    /// The joints' implicit system S + dt C and its Cholesky factor (lower triangle only).
    pub system: [[S; crate::model::MAX_JOINTS]; crate::model::MAX_JOINTS],
}

impl<S: Real> Default for Scratch<S> {
    fn default() -> Self {
        Scratch {
            data: Data::new(),
            jacobians: ArmJacobians::new(),
            reduction: Default::default(),
            measured: Data::new(),
            measured_reduction: Default::default(),
            measured_jacobians: ArmJacobians::new(),
            system: [[S::zero(); crate::model::MAX_JOINTS]; crate::model::MAX_JOINTS],
        }
    }
}

/// Which step an instance is at, how it ended, and its step counts: plain integers and text,
/// one per instance (per lane in a lane group).
#[derive(Clone, Debug, PartialEq)]
pub struct Clock {
    /// Steps completed.
    pub step_index: u64,
    /// Steps of the whole run.
    pub total_steps: u64,
    /// Steps per control update (zero-order hold).
    pub control_every: u64,
    /// Steps between checks of the GJM's condition number.
    pub condition_every: u64,
    /// Step of the last condition check.
    pub last_condition_check: Option<u64>,
    /// The run stopped early.
    pub stopped: bool,
    pub status: Status,
    /// Why it stopped (empty when it did not).
    pub failure: String,
    /// The key of the instance's sensor noise (its seed).
    pub noise_seed: u64,
}

impl Clock {
    /// Whether the run is over (all steps done, or stopped early).
    pub fn finished(&self) -> bool {
        self.stopped || self.step_index >= self.total_steps
    }

    /// A clock that never runs (an empty lane).
    pub fn idle() -> Clock {
        Clock {
            step_index: 0,
            total_steps: 0,
            control_every: 1,
            condition_every: 1,
            last_condition_check: None,
            stopped: true,
            status: Status::Ok,
            failure: String::new(),
            noise_seed: 0,
        }
    }

    /// Whether a control update is due at this step.
    pub fn control_due(&self) -> bool {
        self.step_index.is_multiple_of(self.control_every)
    }

    /// Whether a condition check is due at this step.
    pub fn condition_due(&self) -> bool {
        self.last_condition_check
            .is_none_or(|last| self.step_index >= last + self.condition_every)
    }

    pub(crate) fn stop(&mut self, status: Status, why: String) {
        self.stopped = true;
        self.status = status;
        self.failure = why;
    }
}

/// A problem with a scenario that shows only against the robot model.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupError {
    pub key: String,
    pub message: String,
}

/// One instance resolved on the `f64` path: its model, initial state, clock and accumulators.
pub struct Setup {
    /// The instance's own robot model (the shared one, or a copy with its slider mass).
    pub robot: Arc<RobotModel>,
    pub model: SimModel,
    pub state: SimState,
    pub clock: Clock,
    pub metrics: Accumulator,
}

impl Setup {
    /// Resolve `scenario` under controller `kind` on `base_model`, with noise seed 0.
    pub fn new(
        base_model: &Arc<RobotModel>,
        scenario: &Scenario,
        kind: ControllerKind,
    ) -> Result<Setup, SetupError> {
        Self::with_seed(base_model, scenario, kind, 0)
    }

    /// Resolve `scenario` under controller `kind` on `base_model`; `seed` keys its sensor
    /// noise (a sweep passes the instance's seed).
    pub fn with_seed(
        base_model: &Arc<RobotModel>,
        scenario: &Scenario,
        kind: ControllerKind,
        seed: u64,
    ) -> Result<Setup, SetupError> {
        let robot = if robot::changes_robot(&scenario.robot) {
            Arc::new(robot::instance_model(base_model, scenario)?)
        } else {
            base_model.clone()
        };
        let robot = match (scenario.slider.mass, scenario.slider.force_sensor) {
            (Some(md), false) if md != robot.end_effector_mass() => {
                Arc::new(robot.with_end_effector_mass(md))
            }
            _ => robot,
        };
        let nr = robot.n_revolute;
        let angles = &scenario.robot.joint_angles_deg;
        if angles.len() != nr {
            return Err(SetupError {
                key: "robot.joint_angles_deg".into(),
                message: format!(
                    "expected {nr} angles (one per revolute joint of the model), got {}",
                    angles.len()
                ),
            });
        }
        // A `gap` trigger deeper than the EE radius can never fire: the run stops (diverged)
        // when the penetration passes the radius.
        for (k, phase) in scenario.schedule.iter().enumerate() {
            if let (scenario_capture::Trigger::Gap, Some(gap)) = (phase.trigger, phase.gap) {
                if gap < -robot.ee_radius {
                    return Err(SetupError {
                        key: format!("schedule[{k}].gap"),
                        message: format!(
                            "a gap trigger at {gap} m can never fire: the run stops when the penetration passes the EE radius, {} m",
                            robot.ee_radius
                        ),
                    });
                }
            }
        }
        let limits = scenario.actuators.torque_limits.len();
        if limits != 0 && limits != nr {
            return Err(SetupError {
                key: "actuators.torque_limits".into(),
                message: format!(
                    "expected {nr} limits (one per revolute joint of the model), got {limits}; for one limit on every joint write torque_limit"
                ),
            });
        }
        let mech = Mechanism::from_model(&robot);
        let q: Vec<f64> = angles.iter().map(|a| a.to_radians()).chain([0.0]).collect();
        let mut state = RobotState::at_rest(&q);
        for (k, rate) in scenario.robot.joint_rates_deg_s.iter().enumerate() {
            state.velocity[6 + k] = rate.to_radians();
        }
        // The base starts aligned with I, so I-frame and base-frame components agree.
        for k in 0..3 {
            state.velocity[k] = scenario.robot.base_velocity[k];
            state.velocity[3 + k] = scenario.robot.base_angular_rate_deg_s[k].to_radians();
        }
        let mut data = Data::new();
        kinematics::forward_kinematics(&mech, &mut data, &state);
        let ee = kinematics::ee_point(&mech, &data);
        let approach = data.joint_axis[robot.slider()];
        let trajectory = Trajectory::new(
            ee,
            data.rotation[robot.n_joints()],
            approach,
            scenario.approach.gap + scenario.approach.overshoot,
            scenario.approach_duration(),
        );
        let t = &scenario.target;
        let frame = &trajectory.frame;
        let centre = ee
            + approach * (robot.ee_radius + scenario.approach.gap + t.radius)
            + frame.column(0) * t.lateral_offset[0]
            + frame.column(1) * t.lateral_offset[1];
        let (target, target_state) = if t.enabled {
            (
                TargetBody {
                    enabled: 1.0,
                    mass: t.mass,
                    radius: t.radius,
                    inertia: 0.4 * t.mass * t.radius * t.radius,
                },
                TargetState {
                    position: centre,
                    orientation: Quat::identity(),
                    velocity: t.initial_velocity(frame),
                    angular_velocity: Vector3::from(t.angular_velocity_deg_s).map(f64::to_radians),
                },
            )
        } else {
            (
                TargetBody {
                    enabled: 0.0,
                    mass: 0.0,
                    radius: t.radius,
                    inertia: 0.0,
                },
                TargetState {
                    position: centre,
                    orientation: Quat::identity(),
                    velocity: zero3(),
                    angular_velocity: zero3(),
                },
            )
        };
        // The slider starts at rest at the setpoint in force at t = 0 (the trajectory and the
        // target refer to it at lambda = 0); controller model_based locks it at 0.
        let schedule = ScheduleParams::new(scenario, robot.end_effector_mass());
        let lambda0 = if crate::control::registry::spec(kind).locks_slider {
            0.0
        } else {
            schedule.initial_setpoint()
        };
        state.joint_positions[robot.slider()] = lambda0;
        if scenario.robot.zero_momentum {
            // Base twist = -Mbb^-1 Mb_q qdot: the robot's total momentum is zero.
            if lambda0 != 0.0 {
                kinematics::forward_kinematics(&mech, &mut data, &state);
            }
            crba(&mech, &mut data);
            let mut mbb = [[0.0; 6]; 6];
            for r in 0..6 {
                mbb[r].copy_from_slice(&data.mass_matrix[r][..6]);
            }
            if !crate::dynamics::linalg::cholesky(&mut mbb, 6) {
                return Err(SetupError {
                    key: "robot.zero_momentum".into(),
                    message: "the base block of the mass matrix is not positive definite, so \
                              no base twist cancels the arm's momentum"
                        .into(),
                });
            }
            let mut rhs = [0.0; 6];
            for (r, value) in rhs.iter_mut().enumerate() {
                *value = -(0..robot.n_joints())
                    .map(|j| data.mass_matrix[r][6 + j] * state.velocity[6 + j])
                    .sum::<f64>();
            }
            crate::dynamics::linalg::cholesky_solve(&mbb, 6, &mut rhs);
            state.velocity[..6].copy_from_slice(&rhs);
        }

        let control = ControlParams::new(kind, scenario, robot.end_effector_mass(), &trajectory);
        let dt = scenario.integrator.dt;
        let control_every = scenario.control.steps_per_update(dt);
        let (lower, upper) = robot.slider_limits;
        let model = SimModel {
            mech,
            dt,
            contact: ContactLaw {
                stiffness: scenario.contact.stiffness,
                damping: scenario.contact.damping,
                friction: scenario.contact.friction,
                friction_velocity: scenario.contact.friction_velocity,
            },
            stops: EndStops {
                lower,
                upper,
                stiffness: scenario.slider.end_stop_stiffness,
                damping: scenario.slider.end_stop_damping,
            },
            trajectory,
            target,
            control,
            limits: Limits {
                max_joint_rate: scenario.limits.max_joint_rate,
                max_condition_number: scenario.limits.max_condition_number,
            },
            probe_force: zero3(),
            capture: capture::CaptureParams::new(scenario),
            sensors: sensors::SensorParams::new(scenario, dt * control_every as f64),
            actuators: actuators::ActuatorParams::new(scenario, robot.n_revolute),
            schedule: schedule.clone(),
        };
        let clock = Clock {
            step_index: 0,
            total_steps: scenario.steps(),
            control_every,
            condition_every: ((0.01 / dt).round() as u64).max(1),
            last_condition_check: None,
            stopped: false,
            status: Status::Ok,
            failure: String::new(),
            noise_seed: seed,
        };
        Ok(Setup {
            robot,
            model,
            state: SimState {
                robot: state,
                target: target_state,
                controller: ControllerMemory::default(),
                capture: capture::CaptureState::default(),
                schedule: ScheduleState::new(&schedule),
                sensors: sensors::SensorState::default(),
                delay: actuators::DelayLine::default(),
            },
            clock,
            metrics: Accumulator::new(lambda0),
        })
    }
}

/// One running instance on the `f64` reference path.
pub struct Simulation {
    /// The instance's own robot model.
    pub robot: Arc<RobotModel>,
    /// The controller it runs.
    pub kind: ControllerKind,
    pub model: SimModel,
    pub state: SimState,
    pub scratch: Scratch,
    pub clock: Clock,
    pub metrics: Accumulator,
}

impl Simulation {
    /// Build the instance of `scenario` under controller `kind`.
    pub fn new(
        base_model: &Arc<RobotModel>,
        scenario: &Scenario,
        kind: ControllerKind,
    ) -> Result<Self, SetupError> {
        Self::with_seed(base_model, scenario, kind, 0)
    }

    /// Build the instance of `scenario` under controller `kind`, its sensor noise keyed by
    /// `seed` (a sweep passes the instance's seed).
    pub fn with_seed(
        base_model: &Arc<RobotModel>,
        scenario: &Scenario,
        kind: ControllerKind,
        seed: u64,
    ) -> Result<Self, SetupError> {
        let setup = Setup::with_seed(base_model, scenario, kind, seed)?;
        Ok(Simulation::from_setup(setup, kind))
    }

    /// The simulation of a resolved instance.
    pub fn from_setup(setup: Setup, kind: ControllerKind) -> Self {
        Simulation {
            robot: setup.robot,
            kind,
            model: setup.model,
            state: setup.state,
            scratch: Scratch::default(),
            clock: setup.clock,
            metrics: setup.metrics,
        }
    }

    /// Time step [s].
    pub fn dt(&self) -> f64 {
        self.model.dt
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.clock.step_index as f64 * self.model.dt
    }

    /// Whether the run is over (all steps done, or stopped early).
    pub fn finished(&self) -> bool {
        self.clock.finished()
    }

    /// Run to the end, recording a trace where asked, and return the metrics.
    pub fn run(&mut self, mut trace: Option<&mut trace::Trace>) -> RunMetrics {
        if let Some(t) = trace.as_deref_mut() {
            t.record_initial(self);
        }
        while !self.finished() {
            let record = self.step();
            if let Some(t) = trace.as_deref_mut() {
                t.record(self, &record);
            }
        }
        let metrics = self.finish();
        if let Some(t) = trace {
            t.events = trace::events(&metrics);
        }
        metrics
    }

    /// Final metrics at the current state (after the last step, or where the run stopped).
    pub fn finish(&mut self) -> RunMetrics {
        finish(&self.model, &self.state, &mut self.metrics, &self.clock)
    }

    /// The contact at the current state.
    pub fn contact(&self) -> contact::Contact {
        let mut data = Data::new();
        kinematics::forward_kinematics(&self.model.mech, &mut data, &self.state.robot);
        kinematics::velocities(&self.model.mech, &mut data, &self.state.robot);
        integrator::contact(&self.model, &self.state, &data)
    }
}

/// The final row of one instance at its current state (after its last step, or where it
/// stopped): the accumulated metrics, and the base and target motion at the end.
pub fn finish(
    model: &SimModel,
    state: &SimState,
    metrics: &mut Accumulator,
    clock: &Clock,
) -> RunMetrics {
    let mut data = Data::new();
    kinematics::forward_kinematics(&model.mech, &mut data, &state.robot);
    kinematics::velocities(&model.mech, &mut data, &state.robot);
    if !clock.stopped {
        crba(&model.mech, &mut data);
        integrator::observe_momentum(model, state, &data, metrics, true);
    }
    let r = data.rotation[0];
    let v = &state.robot.velocity;
    let lin = r * Vector3::new(v[0], v[1], v[2]);
    let ang = r * Vector3::new(v[3], v[4], v[5]);
    let contact = integrator::contact(model, state, &data);
    let mut m = metrics.to_metrics(clock.status, &clock.failure, clock.step_index, model.dt);
    m.final_base_velocity = lin.into();
    m.final_base_rate = ang.map(crate::real::to_degrees).into();
    let q = &state.robot.base_orientation;
    m.final_base_attitude = [q.w, q.x, q.y, q.z];
    m.final_target_velocity = state.target.velocity.into();
    m.in_contact_at_end = contact.active;
    if model.target.enabled > 0.5 && model.capture.enabled > 0.5 {
        let ee = kinematics::ee_point(&model.mech, &data);
        let ee_velocity = data.twist[model.mech.n_joints].point_velocity(&ee);
        m.final_relative_speed = (state.target.velocity - ee_velocity).norm();
    }
    m.captured = state.capture.captured > 0.5;
    m.capture_time = state.capture.time;
    m.phase_time = state.schedule.fired_at;
    m
}
