//! Composite rigid body algorithm: the joint-space mass matrix of the floating-base system.

use super::spatial::{mat_t_vec, Force, Inertia};
use super::Data;
use crate::dynamics::spatial::Vec3Ops;
use crate::model::Mechanism;
use crate::real::Real;

/// Fill `data.mass_matrix` (leading nv x nv block, both triangles) after
/// [`forward_kinematics`](super::kinematics::forward_kinematics).
#[inline(always)]
pub fn crba<S: Real>(model: &Mechanism<S>, data: &mut Data<S>) {
    let nj = model.n_joints;
    // Composite inertias, tip to base (in I about the origin they simply add up).
    let mut composite = Inertia::zero();
    for b in (0..=nj).rev() {
        composite = composite.add(&data.inertia[b]);
        data.composite[b] = composite;
    }
    let base_subspace: [_; 6] = std::array::from_fn(|c| data.base_subspace(c));
    let m = &mut data.mass_matrix;
    for j in 0..nj {
        // Joint j moves body j+1 and everything beyond it.
        let f: Force<S> = data.composite[j + 1].mul_motion(&data.motion_subspace[j]);
        for k in 0..=j {
            let value = data.motion_subspace[k].dot(&f);
            m[6 + k][6 + j] = value;
            m[6 + j][6 + k] = value;
        }
        let base = base_force(&data.rotation[0], &data.position[0], &f);
        for (r, value) in base.iter().enumerate() {
            m[r][6 + j] = *value;
            m[6 + j][r] = *value;
        }
    }
    // The trip count is kept opaque: at MAX_REVOLUTE = 12 the compiler unrolled this loop,
    // with the arrays' sizes, into about 12 KB of AVX-512 code executed every step, which
    // pushed the lanes' step out of the instruction cache (the same operations, in the same
    // order, as a 0.5 KB loop).
    let base_columns = std::hint::black_box(6);
    for c in 0..base_columns {
        let f = data.composite[0].mul_motion(&base_subspace[c]);
        let base = base_force(&data.rotation[0], &data.position[0], &f);
        for r in 0..6 {
            m[r][c] = base[r];
        }
    }
}

/// [`Data::base_force`] on the base pose alone (so that the mass matrix can be borrowed
/// mutably beside it).
#[inline(always)]
fn base_force<S: Real>(
    rotation: &nalgebra::Matrix3<S>,
    position: &nalgebra::Vector3<S>,
    f: &Force<S>,
) -> [S; 6] {
    let lin = mat_t_vec(rotation, &f.lin);
    let ang = mat_t_vec(rotation, &(f.ang - position.cross3(&f.lin)));
    [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]
}
