//! Composite rigid body algorithm: the joint-space mass matrix of the floating-base system.

use super::spatial::{Force, Inertia};
use super::Data;
use crate::model::RobotModel;

/// Fill `data.mass_matrix` (leading nv x nv block, both triangles) after
/// [`forward_kinematics`](super::kinematics::forward_kinematics).
pub fn crba(model: &RobotModel, data: &mut Data) {
    let nj = model.joints.len();
    // Composite inertias, tip to base (in I about the origin they simply add up).
    let mut composite = Inertia::ZERO;
    for b in (0..=nj).rev() {
        composite = composite.add(&data.inertia[b]);
        data.composite[b] = composite;
    }
    let mut m = data.mass_matrix;
    for j in 0..nj {
        // Joint j moves body j+1 and everything beyond it.
        let f: Force = data.composite[j + 1].mul_motion(&data.motion_subspace[j]);
        for k in 0..=j {
            let value = data.motion_subspace[k].dot(&f);
            m[6 + k][6 + j] = value;
            m[6 + j][6 + k] = value;
        }
        let base = data.base_force(&f);
        for (r, value) in base.iter().enumerate() {
            m[r][6 + j] = *value;
            m[6 + j][r] = *value;
        }
    }
    for c in 0..6 {
        let f = data.composite[0].mul_motion(&data.base_subspace(c));
        let base = data.base_force(&f);
        for r in 0..6 {
            m[r][c] = base[r];
        }
    }
    data.mass_matrix = m;
}
