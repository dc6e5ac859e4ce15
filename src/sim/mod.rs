//! One instance: scenario parameters resolved against the robot model, the state of robot and
//! target, the controller, the step (in [`integrator`]) and the metrics.

pub mod contact;
pub mod integrator;
pub mod metrics;
pub mod noise;
pub mod scenario;
pub mod trace;

use crate::control::{ArmJacobians, Command, Controller, Trajectory};
use crate::dynamics::{crba::crba, kinematics, Data, RobotState};
use crate::model::RobotModel;
use contact::ContactLaw;
use metrics::{MetricsAccumulator, RunMetrics};
use nalgebra::{UnitQuaternion, Vector3};
use scenario::{ControllerKind, Scenario};
use std::sync::Arc;

/// The free-floating target sphere's properties.
#[derive(Clone, Copy, Debug)]
pub struct TargetBody {
    /// [kg]
    pub mass: f64,
    /// [m]
    pub radius: f64,
    /// Isotropic inertia 0.4 m R^2 [kg m^2].
    pub inertia: f64,
}

/// The target's state.
#[derive(Clone, Copy, Debug)]
pub struct TargetState {
    /// Centre in I [m].
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    /// [m/s] in I.
    pub velocity: Vector3<f64>,
    /// [rad/s] in I.
    pub angular_velocity: Vector3<f64>,
}

/// Slider end stops and stroke.
#[derive(Clone, Copy, Debug)]
pub struct EndStops {
    pub lower: f64,
    pub upper: f64,
    /// [N/m]
    pub stiffness: f64,
    /// [N s/m]
    pub damping: f64,
}

/// A problem with a scenario that shows only against the robot model.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupError {
    pub key: String,
    pub message: String,
}

/// One running instance.
pub struct Simulation {
    pub model: Arc<RobotModel>,
    pub data: Data,
    pub state: RobotState,
    pub target: Option<(TargetBody, TargetState)>,
    pub controller: Controller,
    pub trajectory: Trajectory,
    pub contact_law: ContactLaw,
    pub end_stops: EndStops,
    /// Time step [s].
    pub dt: f64,
    /// Steps of the whole run.
    pub total_steps: u64,
    /// Steps completed.
    pub step_index: u64,
    /// Steps per control update (zero-order hold).
    pub control_every: u64,
    /// Steps between checks of the GJM's condition number.
    pub condition_every: u64,
    pub max_joint_rate: f64,
    pub max_condition_number: f64,
    pub(crate) jacobians: ArmJacobians,
    pub(crate) command: Command,
    pub(crate) last_condition_check: Option<u64>,
    pub metrics: MetricsAccumulator,
    pub(crate) stopped: bool,
    /// A probe force [N] in I applied at the EE point besides the contact (zero unless set):
    /// for tests and disturbance studies of the controllers. The EE's ideal force sensor reads
    /// it. It is external, so it breaks momentum conservation by design.
    pub external_ee_force: Vector3<f64>,
}

impl Simulation {
    /// Build the instance of `scenario` under controller `kind`.
    pub fn new(
        base_model: &Arc<RobotModel>,
        scenario: &Scenario,
        kind: ControllerKind,
    ) -> Result<Self, SetupError> {
        let model = match (scenario.slider.mass, scenario.slider.force_sensor) {
            (Some(md), false) if md != base_model.end_effector_mass() => {
                Arc::new(base_model.with_end_effector_mass(md))
            }
            _ => base_model.clone(),
        };
        let nr = model.n_revolute;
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
        let mut data = Data::new(&model);
        kinematics::forward_kinematics(&model, &mut data, &state);
        if scenario.robot.zero_momentum {
            // Base twist = -Mbb^-1 Mb_q qdot: the robot's total momentum is zero.
            crba(&model, &mut data);
            let mut mbb = [[0.0; 6]; 6];
            for r in 0..6 {
                mbb[r].copy_from_slice(&data.mass_matrix[r][..6]);
            }
            crate::dynamics::linalg::cholesky(&mut mbb, 6);
            let mut rhs = [0.0; 6];
            for (r, value) in rhs.iter_mut().enumerate() {
                *value = -(0..model.n_joints())
                    .map(|j| data.mass_matrix[r][6 + j] * state.velocity[6 + j])
                    .sum::<f64>();
            }
            crate::dynamics::linalg::cholesky_solve(&mbb, 6, &mut rhs);
            state.velocity[..6].copy_from_slice(&rhs);
        }

        let ee = kinematics::ee_point(&model, &data);
        let approach = data.joint_axis[model.slider()];
        let trajectory = Trajectory::new(
            ee,
            data.rotation[model.n_joints()],
            approach,
            scenario.approach.gap + scenario.approach.overshoot,
            scenario.approach_duration(),
        );
        let target = scenario.target.enabled.then(|| {
            let t = &scenario.target;
            let frame = &trajectory.frame;
            let centre = ee
                + approach * (model.ee_radius + scenario.approach.gap + t.radius)
                + frame.column(0) * t.lateral_offset[0]
                + frame.column(1) * t.lateral_offset[1];
            (
                TargetBody {
                    mass: t.mass,
                    radius: t.radius,
                    inertia: 0.4 * t.mass * t.radius * t.radius,
                },
                TargetState {
                    position: centre,
                    orientation: UnitQuaternion::identity(),
                    velocity: Vector3::from(t.velocity),
                    angular_velocity: Vector3::from(t.angular_velocity_deg_s).map(f64::to_radians),
                },
            )
        });
        let controller = Controller::new(kind, scenario, &model, &trajectory);
        let dt = scenario.integrator.dt;
        let control_every = scenario
            .control
            .period
            .map_or(1, |p| ((p / dt).round() as u64).max(1));
        let (lower, upper) = model.slider_limits;
        Ok(Simulation {
            data,
            state,
            target,
            controller,
            trajectory,
            contact_law: ContactLaw {
                stiffness: scenario.contact.stiffness,
                damping: scenario.contact.damping,
                friction: scenario.contact.friction,
                friction_velocity: scenario.contact.friction_velocity,
            },
            end_stops: EndStops {
                lower,
                upper,
                stiffness: scenario.slider.end_stop_stiffness,
                damping: scenario.slider.end_stop_damping,
            },
            dt,
            total_steps: scenario.steps(),
            step_index: 0,
            control_every,
            condition_every: ((0.01 / dt).round() as u64).max(1),
            max_joint_rate: scenario.limits.max_joint_rate,
            max_condition_number: scenario.limits.max_condition_number,
            jacobians: ArmJacobians::new(),
            command: Command::default(),
            last_condition_check: None,
            metrics: MetricsAccumulator::new(0.0),
            stopped: false,
            external_ee_force: Vector3::zeros(),
            model,
        })
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.step_index as f64 * self.dt
    }

    /// Whether the run is over (all steps done, or stopped early).
    pub fn finished(&self) -> bool {
        self.stopped || self.step_index >= self.total_steps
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
        self.finish()
    }

    /// Final metrics at the current state (after the last step, or where the run stopped).
    pub fn finish(&mut self) -> RunMetrics {
        let model = self.model.clone();
        kinematics::forward_kinematics(&model, &mut self.data, &self.state);
        kinematics::velocities(&model, &mut self.data, &self.state);
        if !self.stopped {
            self.observe_momentum();
        }
        let r = self.data.rotation[0];
        let v = &self.state.velocity;
        let lin = r * Vector3::new(v[0], v[1], v[2]);
        let ang = r * Vector3::new(v[3], v[4], v[5]);
        let contact = self.contact();
        let m = &mut self.metrics.metrics;
        m.final_base_velocity = lin.into();
        m.final_base_rate = ang.map(f64::to_degrees).into();
        m.final_target_velocity = self.target.map_or([0.0; 3], |(_, t)| t.velocity.into());
        m.in_contact_at_end = contact.active;
        m.clone()
    }
}
