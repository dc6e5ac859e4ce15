//! Controller "prismatic" (the paper's eqs. 41 and 43, SPEC section 6): the revolute joints
//! track the virtual trajectory with the GJM Cartesian velocity controller at W (the EE point
//! with the slider at rest), and the slider alone provides the impedance along the approach.
//!
//!   tau_r = G_thetad (J_W+ G_ee e_W - thetad)       (the -G_thetad thetad part implicit)
//!   u     = -E (lambda - lambda0) - D (lambdad - lambdad0)   (the -D lambdad part implicit)

use super::{pose_error, Command, ControlInput, DampedPseudoInverse, Trajectory};
use crate::model::RobotModel;
use crate::sim::scenario::Scenario;
use nalgebra::Vector6;

pub struct Prismatic {
    pub joint_gain: f64,
    pub pose_gain: f64,
    pub velocity_feedforward: bool,
    pub dls_damping: f64,
    pub stiffness: f64,
    pub damping: f64,
    /// m_s / Md where an axial force sensor realises Md != m_s, else None.
    pub sensor_ratio: Option<f64>,
}

impl Prismatic {
    pub fn new(scenario: &Scenario, model: &RobotModel) -> Self {
        let s = &scenario.slider;
        let sensor_ratio = match (s.force_sensor, s.mass) {
            (true, Some(md)) => Some(model.end_effector_mass() / md),
            _ => None,
        };
        Prismatic {
            joint_gain: scenario.tracking.joint_gain,
            pose_gain: scenario.tracking.pose_gain,
            velocity_feedforward: scenario.tracking.velocity_feedforward,
            dls_damping: scenario.control.dls_damping,
            stiffness: s.stiffness,
            damping: s.damping,
            sensor_ratio,
        }
    }

    pub fn command(&mut self, input: &ControlInput, trajectory: &Trajectory) -> Command {
        let model = input.model;
        let data = input.data;
        let state = input.state;
        let nr = model.n_revolute;
        let slider = model.slider();
        let jw = &input.jacobians.gjm;

        let target = trajectory.at(input.sensors.time);
        let lambda = state.joint_positions[slider];
        let w =
            crate::dynamics::kinematics::ee_point(model, data) - data.joint_axis[slider] * lambda;
        let e_w = pose_error(
            &target.position,
            &trajectory.orientation,
            &w,
            &data.rotation[model.joints.len()],
        );
        let mut desired_twist = e_w * self.pose_gain;
        if self.velocity_feedforward {
            desired_twist += Vector6::new(
                target.velocity.x,
                target.velocity.y,
                target.velocity.z,
                0.0,
                0.0,
                0.0,
            );
        }
        let pinv = DampedPseudoInverse::new(jw, nr, self.dls_damping);
        let thetad_cmd = pinv.apply(jw, nr, &desired_twist);

        let mut command = Command::default();
        for k in 0..nr {
            command.explicit[k] = self.joint_gain * thetad_cmd[k];
            command.damping[k] = self.joint_gain;
        }
        // Slider impedance about lambda0 = 0, lambdad0 = 0.
        match self.sensor_ratio {
            None => {
                command.explicit[slider] = -self.stiffness * lambda;
                command.damping[slider] = self.damping;
            }
            Some(ratio) => {
                let f_ax = input.sensors.slider_axial_force;
                command.explicit[slider] = ratio * (-self.stiffness * lambda + f_ax) - f_ax;
                command.damping[slider] = ratio * self.damping;
            }
        }
        command
    }
}
