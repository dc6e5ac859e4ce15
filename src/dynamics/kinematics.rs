//! Forward kinematics: body poses, joint axes and motion subspaces, body inertias in I, and
//! (with [`velocities`]) body twists.

use super::spatial::{Inertia, Motion};
use super::{Data, RobotState};
use crate::model::{JointKind, RobotModel};
use nalgebra::{Rotation3, Unit};

/// Poses, motion subspaces and spatial inertias of every body at configuration `state`.
pub fn forward_kinematics(model: &RobotModel, data: &mut Data, state: &RobotState) {
    let r0 = state.base_orientation.to_rotation_matrix().into_inner();
    data.rotation[0] = r0;
    data.position[0] = state.base_position;
    let base = &model.base;
    data.inertia[0] = Inertia::from_body(
        base.mass,
        &(state.base_position + r0 * base.com),
        &(r0 * base.inertia_com * r0.transpose()),
    );
    for (i, joint) in model.joints.iter().enumerate() {
        let parent_rotation = data.rotation[i];
        let joint_rotation = parent_rotation * joint.placement_rotation;
        let origin = data.position[i] + parent_rotation * joint.placement_translation;
        let axis = joint_rotation * joint.axis;
        let q = state.joint_positions[i];
        let (rotation, position, subspace) = match joint.kind {
            JointKind::Revolute => {
                let turn = Rotation3::from_axis_angle(&Unit::new_unchecked(joint.axis), q);
                (
                    joint_rotation * turn.matrix(),
                    origin,
                    Motion::new(origin.cross(&axis), axis),
                )
            }
            JointKind::Prismatic => (
                joint_rotation,
                origin + axis * q,
                Motion::new(axis, nalgebra::Vector3::zeros()),
            ),
        };
        data.rotation[i + 1] = rotation;
        data.position[i + 1] = position;
        data.joint_axis[i] = axis;
        data.joint_origin[i] = origin;
        data.motion_subspace[i] = subspace;
        let body = &model.bodies[i];
        data.inertia[i + 1] = Inertia::from_body(
            body.mass,
            &(position + rotation * body.com),
            &(rotation * body.inertia_com * rotation.transpose()),
        );
    }
}

/// Body twists from the generalized velocity (after [`forward_kinematics`]).
pub fn velocities(model: &RobotModel, data: &mut Data, state: &RobotState) {
    let v = &state.velocity;
    let mut twist = Motion::ZERO;
    for k in 0..6 {
        twist = twist.add(&data.base_subspace(k).scale(v[k]));
    }
    data.twist[0] = twist;
    for i in 0..model.joints.len() {
        twist = twist.add(&data.motion_subspace[i].scale(v[6 + i]));
        data.twist[i + 1] = twist;
    }
}

/// World position of the EE point (the end-effector sphere's centre) after
/// [`forward_kinematics`].
pub fn ee_point(model: &RobotModel, data: &Data) -> nalgebra::Vector3<f64> {
    let last = model.joints.len();
    data.position[last] + data.rotation[last] * model.ee_offset
}
