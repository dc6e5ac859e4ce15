//! Recursive Newton-Euler: the Coriolis and centrifugal bias forces b(q, v), and the mapping of
//! an external wrench to generalized forces.

use super::spatial::{Force, Motion};
use super::Data;
use crate::model::{Mechanism, MAX_DOF};
use crate::real::Real;

/// Fill `data.bias` with b(q, v) (zero acceleration, no gravity) after
/// [`forward_kinematics`](super::kinematics::forward_kinematics) and
/// [`velocities`](super::kinematics::velocities).
#[inline(always)]
pub fn bias_forces<S: Real>(model: &Mechanism<S>, data: &mut Data<S>, velocity: &[S; MAX_DOF]) {
    let nj = model.n_joints;
    // The base's spatial acceleration is S_base * vdot_base (dS_base/dt * v_base vanishes in I).
    let mut accel = Motion::zero();
    let v0 = data.twist[0];
    data.force[0] = v0.cross_force(&data.inertia[0].mul_motion(&v0));
    for i in 0..nj {
        let vi = data.twist[i + 1];
        accel = accel.add(&vi.cross_motion(&data.motion_subspace[i].scale(velocity[6 + i])));
        let inertia = &data.inertia[i + 1];
        data.force[i + 1] = inertia
            .mul_motion(&accel)
            .add(&vi.cross_force(&inertia.mul_motion(&vi)));
    }
    let mut subtree = Force::zero();
    for i in (0..nj).rev() {
        subtree = subtree.add(&data.force[i + 1]);
        data.bias[6 + i] = data.motion_subspace[i].dot(&subtree);
    }
    subtree = subtree.add(&data.force[0]);
    let base = data.base_force(&subtree);
    data.bias[..6].copy_from_slice(&base);
}

/// Add to `tau` the generalized force of wrench `f` (in I about the origin) acting on body
/// `body` (0 = base, i+1 = the body of joint i).
#[inline(always)]
pub fn add_wrench<S: Real>(data: &Data<S>, body: usize, f: &Force<S>, tau: &mut [S; MAX_DOF]) {
    let base = data.base_force(f);
    for r in 0..6 {
        tau[r] += base[r];
    }
    for j in 0..body {
        tau[6 + j] += data.motion_subspace[j].dot(f);
    }
}
