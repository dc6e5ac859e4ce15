//! Controller "prismatic" (the paper's eqs. 41 and 43): the revolute joints track the virtual
//! trajectory with the GJM Cartesian velocity controller at W (the EE point with the slider at
//! rest), and the slider alone provides the impedance along the approach.
//!
//!   tau_r = G_thetad (J_W+ G_ee e_W - thetad)       (the -G_thetad thetad part implicit)
//!   u     = -E (lambda - lambda0) - D (lambdad - lambdad0)   (the -D lambdad part implicit)
//!
//! E, D, lambda0 (and Md) are those the impedance schedule puts in force (constant without one).
//!
//! With the axial-force-sensor option, a virtual mass Md != m_s:
//!   u = (m_s / Md) (-E (lambda - lambda0) - D (lambdad - lambdad0) + F_ax) - F_ax.

use super::{
    control_point, pose_error, schedule, Command, ControlInput, ControlParams, ControllerMemory,
};
use crate::dynamics::spatial::select6;
use crate::real::Real;

#[inline(always)]
pub fn command<S: Real>(
    params: &ControlParams<S>,
    input: &ControlInput<S>,
    _memory: &mut ControllerMemory<S>,
    _lanes: S::Mask,
) -> Command<S> {
    let model = input.model;
    let data = input.data;
    let state = input.state;
    let nr = model.n_revolute;
    let slider = model.slider();
    let jw = &input.jacobians.gjm;

    let desired = input.desired;
    let lambda = state.joint_positions[slider];
    let w = control_point(model, data, state);
    let e_w = pose_error(
        &desired.position,
        &desired.orientation,
        &w,
        &data.rotation[model.n_joints],
    );
    let tracking = e_w * params.pose_gain;
    let feedforward = tracking + desired.velocity;
    let ff = params.velocity_feedforward.gt(S::splat(0.5));
    let desired_twist = select6(ff, &feedforward, &tracking);
    let thetad_cmd = input.pinv.apply(jw, nr, &desired_twist);

    let mut command = Command::default();
    for k in 0..nr {
        command.explicit[k] = params.joint_gain * thetad_cmd[k];
        command.damping[k] = params.joint_gain;
    }
    // Slider impedance about the scheduled setpoint lambda0 (0 without a schedule) with its
    // rate lambdad0; the -D lambdad part is implicit. Where an axial force sensor realises a
    // virtual mass Md, its ratio m_s / Md follows a scheduled Md.
    let gains = input.gains;
    let stiffness = gains.value[schedule::STIFFNESS];
    let damping = gains.value[schedule::DAMPING];
    let position_only =
        -stiffness * (lambda - gains.value[schedule::SETPOINT]) + damping * gains.setpoint_rate;
    let ratio = params.sensor_ratio * (params.initial_virtual_mass / gains.value[schedule::MASS]);
    let f_ax = input.sensors.slider_axial_force;
    let with_sensor = ratio * (position_only + f_ax) - f_ax;
    let sensor = params.has_force_sensor.gt(S::splat(0.5));
    command.explicit[slider] = S::select(sensor, with_sensor, position_only);
    command.damping[slider] = S::select(sensor, ratio * damping, damping);
    command
}
