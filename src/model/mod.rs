//! The immutable robot model: a floating base (the satellite) carrying a serial chain of revolute
//! joints followed by one prismatic compliant stage (the "slider") whose body is the end-effector
//! sphere. Loaded once from a URDF (see [`urdf`]) and shared read-only by every instance.

pub mod mechanism;
pub mod urdf;

pub use mechanism::{AxisKind, Mechanism, Structure};

use nalgebra::{Matrix3, Vector3};

/// Largest number of revolute joints a model may have (the prismatic stage comes on top).
/// Every per-instance array is sized from this, so the step never allocates.
pub const MAX_REVOLUTE: usize = 9;
/// Smallest number of revolute joints: a 6-DoF pose task needs at least six.
pub const MIN_REVOLUTE: usize = 6;
/// Largest number of joints (revolute plus the one prismatic stage).
pub const MAX_JOINTS: usize = MAX_REVOLUTE + 1;
/// Largest number of moving bodies (base plus one per joint).
pub const MAX_BODIES: usize = MAX_JOINTS + 1;
/// Largest number of generalized velocities (6 for the floating base plus the joints).
pub const MAX_DOF: usize = 6 + MAX_JOINTS;

/// Whether three principal moments of inertia make a physical rigid body: each positive and at
/// most the sum of the other two (within 1e-9 of their sum, for bodies that are flat).
pub fn principal_moments_physical(m: [f64; 3]) -> bool {
    let [a, b, c] = m;
    let tol = 1e-9 * (a.abs() + b.abs() + c.abs());
    a.is_finite()
        && b.is_finite()
        && c.is_finite()
        && a > 0.0
        && b > 0.0
        && c > 0.0
        && a + b >= c - tol
        && b + c >= a - tol
        && a + c >= b - tol
}

/// Whether an inertia tensor (symmetric 3 x 3) is physical: positive definite with principal
/// moments that satisfy the triangle inequality. The principal moments where it is not.
pub fn inertia_physical(i: &Matrix3<f64>) -> Result<(), [f64; 3]> {
    let eig = i.symmetric_eigenvalues();
    let m = [eig[0], eig[1], eig[2]];
    if principal_moments_physical(m) {
        Ok(())
    } else {
        Err(m)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// One joint of the chain. Its child body's frame is the joint frame moved by the joint.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Rotation of the joint frame relative to the parent body frame.
    pub placement_rotation: Matrix3<f64>,
    /// Origin of the joint frame in the parent body frame [m].
    pub placement_translation: Vector3<f64>,
}

/// Mass properties of one rigid body in its own frame.
#[derive(Clone, Debug)]
pub struct Body {
    pub name: String,
    /// Mass [kg].
    pub mass: f64,
    /// Centre of mass in the body frame [m].
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in body axes [kg m^2].
    pub inertia_com: Matrix3<f64>,
}

/// The robot: base body, joints, and the body each joint moves (`bodies[i]` is the child of
/// `joints[i]`). The first `n_revolute` joints are revolute; the last joint is the prismatic stage.
#[derive(Clone, Debug)]
pub struct RobotModel {
    pub name: String,
    pub base: Body,
    pub joints: Vec<Joint>,
    pub bodies: Vec<Body>,
    pub n_revolute: usize,
    /// Centre of the end-effector sphere (the EE point) in the slider body frame [m].
    pub ee_offset: Vector3<f64>,
    /// Radius of the end-effector sphere [m].
    pub ee_radius: f64,
    /// Slider stroke limits [m] (lower, upper), from the URDF joint limits.
    pub slider_limits: (f64, f64),
}

impl RobotModel {
    /// Number of joints (revolute plus the prismatic stage).
    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// Number of generalized velocities with the slider free.
    pub fn nv(&self) -> usize {
        6 + self.joints.len()
    }

    /// Index of the slider among the joints.
    pub fn slider(&self) -> usize {
        self.n_revolute
    }

    /// Total mass [kg].
    pub fn total_mass(&self) -> f64 {
        self.base.mass + self.bodies.iter().map(|b| b.mass).sum::<f64>()
    }

    /// Mass of the end-effector (slider) body [kg].
    pub fn end_effector_mass(&self) -> f64 {
        self.bodies[self.slider()].mass
    }

    /// A copy with the end-effector body's mass set to `mass`, its inertia scaled with it (the
    /// same solid sphere, denser or lighter). Used where a scenario sets the slider's mass.
    pub fn with_end_effector_mass(&self, mass: f64) -> RobotModel {
        let mut model = self.clone();
        let slider = model.slider();
        let body = &mut model.bodies[slider];
        let scale = mass / body.mass;
        body.mass = mass;
        body.inertia_com *= scale;
        model
    }
}
