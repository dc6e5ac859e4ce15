//! Forward dynamics and momentum: the plain (explicit) solve M a = tau - b used by tests and
//! checks; the simulator's step uses the implicit-damping form in `sim::integrator`.

use super::jacobian::{point_jacobian, PointJacobian};
use super::spatial::Force;
use super::{crba::crba, kinematics, linalg, rnea, Data, RobotState};
use crate::model::{Mechanism, MAX_DOF};
use crate::real::Real;
use nalgebra::Vector3;

/// Generalized accelerations under generalized forces `tau` plus a world force `ee_force` at
/// the EE point. Returns None where the mass matrix is not positive definite.
pub fn forward_dynamics(
    model: &Mechanism,
    data: &mut Data,
    state: &RobotState,
    tau: &[f64; MAX_DOF],
    ee_force: &Vector3<f64>,
) -> Option<[f64; MAX_DOF]> {
    let nv = model.nv();
    kinematics::forward_kinematics(model, data, state);
    kinematics::velocities(model, data, state);
    crba(model, data);
    rnea::bias_forces(model, data, &state.velocity);
    let p = kinematics::ee_point(model, data);
    let mut jac: PointJacobian = [[0.0; MAX_DOF]; 6];
    point_jacobian(data, model.n_joints, &p, &mut jac);
    let mut rhs = [0.0; MAX_DOF];
    for i in 0..nv {
        rhs[i] = tau[i] - data.bias[i] + (0..3).map(|r| jac[r][i] * ee_force[r]).sum::<f64>();
    }
    let mut m = data.mass_matrix;
    if !linalg::cholesky(&mut m, nv) {
        return None;
    }
    linalg::cholesky_solve(&m, nv, &mut rhs);
    Some(rhs)
}

/// Total momentum of the robot in I about the origin (linear, angular), after
/// [`kinematics::forward_kinematics`] and [`kinematics::velocities`].
#[inline(always)]
pub fn robot_momentum<S: Real>(model: &Mechanism<S>, data: &Data<S>) -> Force<S> {
    let mut h = Force::zero();
    for b in 0..=model.n_joints {
        h = h.add(&data.inertia[b].mul_motion(&data.twist[b]));
    }
    h
}
