//! The robot model as the algorithms read it: the numbers of a [`RobotModel`] (masses,
//! inertias, placements, axes) in the scalar of the physics, with the chain's structure (joint
//! count and kinds). On the `f64` path it is the model itself; in a lane group of the batch
//! backend every lane may carry its own values (per-instance mass properties), while the
//! structure is shared by the group.

use super::{JointKind, RobotModel, MAX_JOINTS};
use crate::real::Real;
use nalgebra::{Matrix3, Vector3};

/// The direction of a joint axis, as far as the structure goes: along one of the joint frame's
/// coordinate axes (the common case, which the kinematics computes with fewer operations) or
/// any unit vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AxisKind {
    /// +x, +y or +z of the joint frame (0, 1, 2).
    Coordinate(usize),
    General,
}

/// What every lane of a group must share: the chain's shape, and which of its placements,
/// axes and inertias have the special forms the kinematics exploits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Structure {
    pub n_joints: usize,
    pub n_revolute: usize,
    pub kinds: [JointKind; MAX_JOINTS],
    pub axes: [AxisKind; MAX_JOINTS],
    /// The joint frame's rotation relative to its parent is the identity.
    pub identity_placement: [bool; MAX_JOINTS],
    /// The base's inertia is diagonal in the base frame.
    pub base_inertia_diagonal: bool,
    /// Each body's inertia is diagonal in its frame.
    pub body_inertia_diagonal: [bool; MAX_JOINTS],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Mechanism<S: Real = f64> {
    /// Number of joints (revolute, then the prismatic stage).
    pub n_joints: usize,
    /// Number of revolute joints; joint `n_revolute` is the slider.
    pub n_revolute: usize,
    /// Kind of each joint (padding past `n_joints`: revolute).
    pub kinds: [JointKind; MAX_JOINTS],
    /// The special forms of the chain's numbers (shared by a lane group).
    pub structure: Structure,
    /// Base mass [kg].
    pub base_mass: S,
    /// Base centre of mass in the base frame [m].
    pub base_com: Vector3<S>,
    /// Base inertia about its centre of mass, base axes [kg m^2].
    pub base_inertia: Matrix3<S>,
    /// Mass of the body moved by each joint [kg].
    pub body_mass: [S; MAX_JOINTS],
    /// Centre of mass of each body in its frame [m].
    pub body_com: [Vector3<S>; MAX_JOINTS],
    /// Inertia of each body about its centre of mass, body axes [kg m^2].
    pub body_inertia: [Matrix3<S>; MAX_JOINTS],
    /// Unit axis of each joint in its joint frame.
    pub joint_axis: [Vector3<S>; MAX_JOINTS],
    /// Rotation of each joint frame relative to its parent body frame.
    pub placement_rotation: [Matrix3<S>; MAX_JOINTS],
    /// Origin of each joint frame in its parent body frame [m].
    pub placement_translation: [Vector3<S>; MAX_JOINTS],
    /// EE point (the end-effector sphere's centre) in the slider body frame [m].
    pub ee_offset: Vector3<S>,
    /// End-effector sphere radius [m].
    pub ee_radius: S,
    /// Slider stroke limits [m].
    pub slider_lower: S,
    pub slider_upper: S,
}

crate::impl_lanewise!(Mechanism {
    lanes: [
        base_mass,
        base_com,
        base_inertia,
        body_mass,
        body_com,
        body_inertia,
        joint_axis,
        placement_rotation,
        placement_translation,
        ee_offset,
        ee_radius,
        slider_lower,
        slider_upper,
    ],
    shared: [n_joints, n_revolute, kinds, structure],
});

impl Mechanism<f64> {
    /// The numbers of `model`.
    pub fn from_model(model: &RobotModel) -> Self {
        let nj = model.n_joints();
        let diagonal =
            |i: &Matrix3<f64>| (0..3).all(|r| (0..3).all(|c| r == c || i[(r, c)] == 0.0));
        let mut structure = Structure {
            n_joints: nj,
            n_revolute: model.n_revolute,
            kinds: [JointKind::Revolute; MAX_JOINTS],
            axes: [AxisKind::General; MAX_JOINTS],
            identity_placement: [false; MAX_JOINTS],
            base_inertia_diagonal: diagonal(&model.base.inertia_com),
            body_inertia_diagonal: [false; MAX_JOINTS],
        };
        for (j, joint) in model.joints.iter().enumerate() {
            structure.kinds[j] = joint.kind;
            structure.axes[j] = (0..3)
                .find(|&c| joint.axis == Vector3::ith(c, 1.0))
                .map_or(AxisKind::General, AxisKind::Coordinate);
            structure.identity_placement[j] = joint.placement_rotation == Matrix3::identity();
            structure.body_inertia_diagonal[j] = diagonal(&model.bodies[j].inertia_com);
        }
        let mut m = Mechanism {
            n_joints: nj,
            n_revolute: model.n_revolute,
            kinds: [JointKind::Revolute; MAX_JOINTS],
            structure,
            base_mass: model.base.mass,
            base_com: model.base.com,
            base_inertia: model.base.inertia_com,
            body_mass: [0.0; MAX_JOINTS],
            body_com: [Vector3::zeros(); MAX_JOINTS],
            body_inertia: [Matrix3::zeros(); MAX_JOINTS],
            joint_axis: [Vector3::z(); MAX_JOINTS],
            placement_rotation: [Matrix3::identity(); MAX_JOINTS],
            placement_translation: [Vector3::zeros(); MAX_JOINTS],
            ee_offset: model.ee_offset,
            ee_radius: model.ee_radius,
            slider_lower: model.slider_limits.0,
            slider_upper: model.slider_limits.1,
        };
        for (j, joint) in model.joints.iter().enumerate() {
            m.kinds[j] = joint.kind;
            m.joint_axis[j] = joint.axis;
            m.placement_rotation[j] = joint.placement_rotation;
            m.placement_translation[j] = joint.placement_translation;
            let body = &model.bodies[j];
            m.body_mass[j] = body.mass;
            m.body_com[j] = body.com;
            m.body_inertia[j] = body.inertia_com;
        }
        m
    }
}

impl<S: Real> Mechanism<S> {
    /// Number of generalized velocities with the slider free.
    #[inline(always)]
    pub fn nv(&self) -> usize {
        6 + self.n_joints
    }

    /// Index of the slider among the joints.
    #[inline(always)]
    pub fn slider(&self) -> usize {
        self.n_revolute
    }
}
