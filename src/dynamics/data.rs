//! Per-instance state and scratch of the dynamics algorithms, sized by the model maxima so
//! that nothing is allocated during a step.

use super::spatial::{mat_t_vec, zero3, Force, Inertia, Motion, Quat};
use crate::dynamics::spatial::Vec3Ops;
use crate::model::{MAX_BODIES, MAX_DOF, MAX_JOINTS};
use crate::real::Real;
use nalgebra::{Matrix3, Vector3};

/// Configuration and velocity of the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState<S: Real = f64> {
    /// Base frame origin (the base centre of mass) in I [m].
    pub base_position: Vector3<S>,
    /// Base attitude: rotates base-frame vectors into I.
    pub base_orientation: Quat<S>,
    /// Joint coordinates: revolute angles [rad], then the slider [m].
    pub joint_positions: [S; MAX_JOINTS],
    /// Generalized velocity (see the module header of `dynamics`).
    pub velocity: [S; MAX_DOF],
}

crate::impl_lanewise!(RobotState {
    lanes: [base_position, base_orientation, joint_positions, velocity],
});

impl RobotState<f64> {
    /// The base at the origin, aligned with I, joints at `joints`, everything at rest.
    pub fn at_rest(joints: &[f64]) -> Self {
        let mut joint_positions = [0.0; MAX_JOINTS];
        joint_positions[..joints.len()].copy_from_slice(joints);
        RobotState {
            base_position: Vector3::zeros(),
            base_orientation: Quat::identity(),
            joint_positions,
            velocity: [0.0; MAX_DOF],
        }
    }
}

/// Scratch of the algorithms: poses, motion subspaces, inertias in I, mass matrix, bias.
/// Body 0 is the base; body i+1 is moved by joint i.
#[derive(Clone, Debug)]
pub struct Data<S: Real = f64> {
    /// Body rotations (body axes into I).
    pub rotation: [Matrix3<S>; MAX_BODIES],
    /// Body frame origins in I [m].
    pub position: [Vector3<S>; MAX_BODIES],
    /// Joint axes in I.
    pub joint_axis: [Vector3<S>; MAX_JOINTS],
    /// Joint frame origins in I [m].
    pub joint_origin: [Vector3<S>; MAX_JOINTS],
    /// Joint motion subspaces in I about the origin (one column each).
    pub motion_subspace: [Motion<S>; MAX_JOINTS],
    /// Body spatial inertias in I about the origin.
    pub inertia: [Inertia<S>; MAX_BODIES],
    /// Composite inertia of the subtree rooted at each body.
    pub composite: [Inertia<S>; MAX_BODIES],
    /// Body twists in I about the origin.
    pub twist: [Motion<S>; MAX_BODIES],
    /// Scratch forces of the bias recursion.
    pub force: [Force<S>; MAX_BODIES],
    /// Joint-space mass matrix (leading nv x nv block is used), symmetric.
    pub mass_matrix: [[S; MAX_DOF]; MAX_DOF],
    /// Coriolis and centrifugal bias forces (no gravity in orbit).
    pub bias: [S; MAX_DOF],
}

impl<S: Real> Default for Data<S> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: Real> Data<S> {
    pub fn new() -> Self {
        let z = S::zero();
        Data {
            rotation: [Matrix3::identity(); MAX_BODIES],
            position: [zero3(); MAX_BODIES],
            joint_axis: [zero3(); MAX_JOINTS],
            joint_origin: [zero3(); MAX_JOINTS],
            motion_subspace: [Motion::zero(); MAX_JOINTS],
            inertia: [Inertia::zero(); MAX_BODIES],
            composite: [Inertia::zero(); MAX_BODIES],
            twist: [Motion::zero(); MAX_BODIES],
            force: [Force::zero(); MAX_BODIES],
            mass_matrix: [[z; MAX_DOF]; MAX_DOF],
            bias: [z; MAX_DOF],
        }
    }

    /// The base's six motion-subspace columns in I about the origin: base linear velocity in B
    /// (columns 0..3) and base angular velocity in B (columns 3..6).
    #[inline(always)]
    pub fn base_subspace(&self, k: usize) -> Motion<S> {
        let r = &self.rotation[0];
        let axis = Vector3::new(r[(0, k % 3)], r[(1, k % 3)], r[(2, k % 3)]);
        if k < 3 {
            Motion::new(axis, zero3())
        } else {
            Motion::new(self.position[0].cross3(&axis), axis)
        }
    }

    /// `S_base^T f`: the generalized base force of a wrench `f` (about the base origin, in B).
    #[inline(always)]
    pub fn base_force(&self, f: &Force<S>) -> [S; 6] {
        let r = &self.rotation[0];
        let lin = mat_t_vec(r, &f.lin);
        let ang = mat_t_vec(r, &(f.ang - self.position[0].cross3(&f.lin)));
        [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]
    }
}
