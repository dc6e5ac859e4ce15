//! Forward kinematics: body poses, joint axes and motion subspaces, body inertias in I, and
//! (with [`velocities`]) body twists.

use super::spatial::{axis_angle_rotation, zero3, Inertia, Motion};
use super::{Data, RobotState};
use crate::model::{JointKind, Mechanism};
use crate::real::Real;
use nalgebra::Vector3;

/// Poses, motion subspaces and spatial inertias of every body at configuration `state`.
#[inline(always)]
pub fn forward_kinematics<S: Real>(
    model: &Mechanism<S>,
    data: &mut Data<S>,
    state: &RobotState<S>,
) {
    let r0 = state.base_orientation.to_rotation_matrix();
    data.rotation[0] = r0;
    data.position[0] = state.base_position;
    data.inertia[0] = Inertia::from_body(
        model.base_mass,
        &(state.base_position + r0 * model.base_com),
        &(r0 * model.base_inertia * r0.transpose()),
    );
    for i in 0..model.n_joints {
        let parent_rotation = data.rotation[i];
        let joint_rotation = parent_rotation * model.placement_rotation[i];
        let origin = data.position[i] + parent_rotation * model.placement_translation[i];
        let axis = joint_rotation * model.joint_axis[i];
        let q = state.joint_positions[i];
        let (rotation, position, subspace) = match model.kinds[i] {
            JointKind::Revolute => {
                let turn = axis_angle_rotation(&model.joint_axis[i], q);
                (
                    joint_rotation * turn,
                    origin,
                    Motion::new(origin.cross(&axis), axis),
                )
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
            &(position + rotation * model.body_com[i]),
            &(rotation * model.body_inertia[i] * rotation.transpose()),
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
    data.position[last] + data.rotation[last] * model.ee_offset
}
