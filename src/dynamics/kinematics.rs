//! Forward kinematics: body poses, joint axes and motion subspaces, body inertias in I, and
//! (with [`velocities`]) body twists.

use super::spatial::{
    axis_angle_rotation, mat_mat, mat_vec, rotate_inertia, turn_about_axis, zero3, Inertia, Motion,
};
use super::{Data, RobotState};
use crate::dynamics::spatial::Vec3Ops;
use crate::model::{AxisKind, JointKind, Mechanism};
use crate::real::Real;
use nalgebra::Vector3;

/// Poses, motion subspaces and spatial inertias of every body at configuration `state`.
#[inline(always)]
pub fn forward_kinematics<S: Real>(
    model: &Mechanism<S>,
    data: &mut Data<S>,
    state: &RobotState<S>,
) {
    let structure = &model.structure;
    let r0 = state.base_orientation.to_rotation_matrix();
    data.rotation[0] = r0;
    data.position[0] = state.base_position;
    data.inertia[0] = Inertia::from_body(
        model.base_mass,
        &(state.base_position + mat_vec(&r0, &model.base_com)),
        &rotate_inertia(&r0, &model.base_inertia, structure.base_inertia_diagonal),
    );
    for i in 0..model.n_joints {
        let parent_rotation = data.rotation[i];
        let joint_rotation = if structure.identity_placement[i] {
            parent_rotation
        } else {
            mat_mat(&parent_rotation, &model.placement_rotation[i])
        };
        let origin = data.position[i] + mat_vec(&parent_rotation, &model.placement_translation[i]);
        let axis = match structure.axes[i] {
            AxisKind::Coordinate(c) => joint_rotation.column(c).into_owned(),
            AxisKind::General => mat_vec(&joint_rotation, &model.joint_axis[i]),
        };
        let q = state.joint_positions[i];
        let (rotation, position, subspace) = match model.kinds[i] {
            JointKind::Revolute => {
                let rotation = match structure.axes[i] {
                    AxisKind::Coordinate(c) => {
                        let (sin, cos) = q.sin_cos();
                        turn_about_axis(&joint_rotation, c, sin, cos)
                    }
                    AxisKind::General => mat_mat(
                        &joint_rotation,
                        &axis_angle_rotation(&model.joint_axis[i], q),
                    ),
                };
                (rotation, origin, Motion::new(origin.cross3(&axis), axis))
            }
            JointKind::Prismatic => (
                joint_rotation,
                origin + axis * q,
                Motion::new(axis, zero3()),
            ),
        };
        data.rotation[i + 1] = rotation;
        data.position[i + 1] = position;
        data.joint_axis[i] = axis;
        data.joint_origin[i] = origin;
        data.motion_subspace[i] = subspace;
        data.inertia[i + 1] = Inertia::from_body(
            model.body_mass[i],
            &(position + mat_vec(&rotation, &model.body_com[i])),
            &rotate_inertia(
                &rotation,
                &model.body_inertia[i],
                structure.body_inertia_diagonal[i],
            ),
        );
    }
}

/// Body twists from the generalized velocity (after [`forward_kinematics`]).
#[inline(always)]
pub fn velocities<S: Real>(model: &Mechanism<S>, data: &mut Data<S>, state: &RobotState<S>) {
    let v = &state.velocity;
    let mut twist = Motion::zero();
    for k in 0..6 {
        twist = twist.add(&data.base_subspace(k).scale(v[k]));
    }
    data.twist[0] = twist;
    for i in 0..model.n_joints {
        twist = twist.add(&data.motion_subspace[i].scale(v[6 + i]));
        data.twist[i + 1] = twist;
    }
}

/// World position of the EE point (the end-effector sphere's centre) after
/// [`forward_kinematics`].
#[inline(always)]
pub fn ee_point<S: Real>(model: &Mechanism<S>, data: &Data<S>) -> Vector3<S> {
    let last = model.n_joints;
    data.position[last] + mat_vec(&data.rotation[last], &model.ee_offset)
}
