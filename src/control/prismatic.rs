//! Controller "prismatic" (the paper's eqs. 41 and 43): the revolute joints track the virtual
//! trajectory with the GJM Cartesian velocity controller at W (the EE point with the slider at
//! rest), and the slider alone provides the impedance along the approach.
//!
//!   tau_r = G_thetad (J_W+ G_ee e_W - thetad)       (the -G_thetad thetad part implicit)
//!   u     = -E (lambda - lambda0) - D (lambdad - lambdad0)   (the -D lambdad part implicit)
//!
//! With the axial-force-sensor option, a virtual mass Md != m_s:
//!   u = (m_s / Md) (-E lambda - D lambdad + F_ax) - F_ax.

use super::{control_point, pose_error, Command, ControlInput, ControlParams, Trajectory};
use crate::dynamics::spatial::select6;
use crate::real::Real;
use nalgebra::Vector6;

#[inline(always)]
pub fn command<S: Real>(
    params: &ControlParams<S>,
    trajectory: &Trajectory<S>,
    input: &ControlInput<S>,
) -> Command<S> {
    let model = input.model;
    let data = input.data;
    let state = input.state;
    let nr = model.n_revolute;
    let slider = model.slider();
    let jw = &input.jacobians.gjm;

    let target = trajectory.at(input.sensors.time);
    let lambda = state.joint_positions[slider];
    let w = control_point(model, data, state);
    let e_w = pose_error(
        &target.position,
        &trajectory.orientation,
        &w,
        &data.rotation[model.n_joints],
    );
    let tracking = e_w * params.pose_gain;
    let z = S::zero();
    let feedforward = tracking
        + Vector6::new(
            target.velocity.x,
            target.velocity.y,
            target.velocity.z,
            z,
            z,
            z,
        );
    let ff = params.velocity_feedforward.gt(S::splat(0.5));
    let desired_twist = select6(ff, &feedforward, &tracking);
    let thetad_cmd = input.pinv.apply(jw, nr, &desired_twist);

    let mut command = Command::default();
    for k in 0..nr {
        command.explicit[k] = params.joint_gain * thetad_cmd[k];
        command.damping[k] = params.joint_gain;
    }
    // Slider impedance about lambda0 = 0, lambdad0 = 0.
    let position_only = -params.slider_stiffness * lambda;
    let ratio = params.sensor_ratio;
    let f_ax = input.sensors.slider_axial_force;
    let with_sensor = ratio * (-params.slider_stiffness * lambda + f_ax) - f_ax;
    let sensor = params.has_force_sensor.gt(S::splat(0.5));
    command.explicit[slider] = S::select(sensor, with_sensor, position_only);
    command.damping[slider] =
        S::select(sensor, ratio * params.slider_damping, params.slider_damping);
    command
}
