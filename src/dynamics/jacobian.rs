//! Point Jacobians and the Generalized Jacobian Matrix (GJM) of a free-floating arm.

use super::Data;
use crate::model::{Mechanism, MAX_DOF, MAX_JOINTS, MAX_REVOLUTE};
use crate::real::Real;
use nalgebra::Vector3;

/// A 6 x nv Jacobian of a point: rows 0..3 the point's linear velocity in I, rows 3..6 the
/// body's angular velocity in I.
pub type PointJacobian<S = f64> = [[S; MAX_DOF]; 6];

/// A 6 x n_revolute matrix (GJM and friends).
pub type ArmMatrix<S = f64> = [[S; MAX_REVOLUTE]; 6];

/// Jacobian of world point `point`, rigidly attached to body `body` (0 = base).
#[inline(always)]
pub fn point_jacobian<S: Real>(
    data: &Data<S>,
    body: usize,
    point: &Vector3<S>,
    jac: &mut PointJacobian<S>,
) {
    for c in 0..6 {
        let s = data.base_subspace(c);
        put_column(jac, c, &s.point_velocity(point), &s.ang);
    }
    for j in 0..body {
        let s = &data.motion_subspace[j];
        put_column(jac, 6 + j, &s.point_velocity(point), &s.ang);
    }
    for c in 6 + body..MAX_DOF {
        for row in jac.iter_mut() {
            row[c] = S::zero();
        }
    }
}

#[inline(always)]
fn put_column<S: Real>(jac: &mut PointJacobian<S>, c: usize, lin: &Vector3<S>, ang: &Vector3<S>) {
    for r in 0..3 {
        jac[r][c] = lin[r];
        jac[3 + r][c] = ang[r];
    }
}

/// The GJM over the revolute joints: J_D = J_theta - J_b Mbb^-1 Mb_theta, with `coupling`
/// Mbb^-1 Mb_q over every joint (the base reduction's; its revolute columns are read).
#[inline(always)]
pub fn generalized_jacobian<S: Real>(
    model: &Mechanism<S>,
    jac: &PointJacobian<S>,
    coupling: &[[S; MAX_JOINTS]; 6],
    gjm: &mut ArmMatrix<S>,
) {
    let nr = model.n_revolute;
    for r in 0..6 {
        for j in 0..nr {
            let mut s = jac[r][6 + j];
            for k in 0..6 {
                s -= jac[r][k] * coupling[k][j];
            }
            gjm[r][j] = s;
        }
    }
}
