//! Controllers: each maps (model, state, sensors, t) to joint commands. A [`Command`] has an
//! explicit part, applied as is over the step, and a diagonal of velocity gains C that the
//! integrator applies implicitly (SPEC section 7): the joint force over the step is
//! `explicit - C v+`.

pub mod model_based;
pub mod passive;
pub mod prismatic;
pub mod trajectory;

use crate::dynamics::jacobian::{
    base_coupling, generalized_jacobian, point_jacobian, ArmMatrix, PointJacobian,
};
use crate::dynamics::{Data, RobotState};
use crate::model::{RobotModel, MAX_DOF, MAX_JOINTS, MAX_REVOLUTE};
use crate::sim::scenario::{ControllerKind, Scenario};
use nalgebra::{Matrix3, Vector3, Vector6};
pub use trajectory::Trajectory;

/// Joint commands for one control period.
#[derive(Clone, Copy, Debug, Default)]
pub struct Command {
    /// Explicit joint forces [N m or N], one per joint (slider last).
    pub explicit: [f64; MAX_JOINTS],
    /// Implicit velocity gains C [N m s/rad or N s/m], one per joint.
    pub damping: [f64; MAX_JOINTS],
}

/// What the controller measures besides the robot state.
#[derive(Clone, Copy, Debug)]
pub struct Sensors {
    /// Time [s].
    pub time: f64,
    /// Contact wrench on the EE referred to the EE point, in I: force [N], moment [N m].
    pub ee_wrench: Vector6<f64>,
    /// Contact force on the EE along the slider axis [N] (positive: extends the slider).
    pub slider_axial_force: f64,
}

/// The 6 x n_revolute generalized Jacobian of one point of the EE body and what it is built from.
#[derive(Clone, Debug)]
pub struct ArmJacobians {
    /// Full point Jacobian (6 x nv).
    pub jacobian: PointJacobian,
    /// Mbb^-1 Mb_theta.
    pub coupling: ArmMatrix,
    /// J_D over the revolute joints.
    pub gjm: ArmMatrix,
}

impl ArmJacobians {
    pub fn new() -> Self {
        ArmJacobians {
            jacobian: [[0.0; MAX_DOF]; 6],
            coupling: [[0.0; MAX_REVOLUTE]; 6],
            gjm: [[0.0; MAX_REVOLUTE]; 6],
        }
    }

    /// Jacobians of world point `point` moving with the EE body (needs the mass matrix).
    pub fn compute(&mut self, model: &RobotModel, data: &Data, point: &Vector3<f64>) {
        let mut mbb = [[0.0; 6]; 6];
        point_jacobian(data, model.joints.len(), point, &mut self.jacobian);
        base_coupling(model, data, &mut mbb, &mut self.coupling);
        generalized_jacobian(model, &self.jacobian, &self.coupling, &mut self.gjm);
    }

    /// Condition number of the GJM (ratio of its largest to smallest singular value).
    pub fn condition_number(&self, n: usize) -> f64 {
        let mut jjt = nalgebra::Matrix6::<f64>::zeros();
        for r in 0..6 {
            for c in 0..6 {
                jjt[(r, c)] = (0..n).map(|k| self.gjm[r][k] * self.gjm[c][k]).sum();
            }
        }
        let eig = jjt.symmetric_eigenvalues();
        let (lo, hi) = (eig.min(), eig.max());
        if lo <= 0.0 {
            f64::INFINITY
        } else {
            (hi / lo).sqrt()
        }
    }
}

impl Default for ArmJacobians {
    fn default() -> Self {
        Self::new()
    }
}

/// Damped least-squares pseudo-inverse J+ = J^T (J J^T + lambda^2 I)^-1 of a 6 x n matrix,
/// kept as the Cholesky factor of (J J^T + lambda^2 I).
pub struct DampedPseudoInverse {
    factor: [[f64; 6]; 6],
}

impl DampedPseudoInverse {
    pub fn new(j: &ArmMatrix, n: usize, lambda: f64) -> Self {
        let mut factor = [[0.0; 6]; 6];
        for r in 0..6 {
            for c in 0..=r {
                let mut s: f64 = (0..n).map(|k| j[r][k] * j[c][k]).sum();
                if r == c {
                    s += lambda * lambda;
                }
                factor[r][c] = s;
                factor[c][r] = s;
            }
        }
        let ok = crate::dynamics::linalg::cholesky(&mut factor, 6);
        debug_assert!(ok, "J J^T + lambda^2 I is positive definite");
        DampedPseudoInverse { factor }
    }

    /// (J J^T + lambda^2 I)^-1 y.
    pub fn solve(&self, y: &Vector6<f64>) -> Vector6<f64> {
        let mut b = [y[0], y[1], y[2], y[3], y[4], y[5]];
        crate::dynamics::linalg::cholesky_solve(&self.factor, 6, &mut b);
        Vector6::from_column_slice(&b)
    }

    /// J+ y (n entries).
    pub fn apply(&self, j: &ArmMatrix, n: usize, y: &Vector6<f64>) -> [f64; MAX_REVOLUTE] {
        transpose_times(j, n, &self.solve(y))
    }
}

/// J^T y for a 6 x n matrix.
pub fn transpose_times(j: &ArmMatrix, n: usize, y: &Vector6<f64>) -> [f64; MAX_REVOLUTE] {
    let mut out = [0.0; MAX_REVOLUTE];
    for (k, o) in out.iter_mut().enumerate().take(n) {
        *o = (0..6).map(|r| j[r][k] * y[r]).sum();
    }
    out
}

/// J x for a 6 x n matrix.
pub fn times(j: &ArmMatrix, n: usize, x: &[f64]) -> Vector6<f64> {
    Vector6::from_fn(|r, _| (0..n).map(|k| j[r][k] * x[k]).sum())
}

/// Pose error e = [x0 - x ; log(R0 R^T)] (SPEC section 4).
pub fn pose_error(
    x0: &Vector3<f64>,
    r0: &Matrix3<f64>,
    x: &Vector3<f64>,
    r: &Matrix3<f64>,
) -> Vector6<f64> {
    let dp = x0 - x;
    let rot = rotation_log(&(r0 * r.transpose()));
    Vector6::new(dp.x, dp.y, dp.z, rot.x, rot.y, rot.z)
}

/// The rotation vector of rotation matrix `r` (log map), robust near the identity where
/// acos((tr R - 1) / 2) loses its argument to rounding.
pub fn rotation_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let axial = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let sin = axial.norm();
    let cos = 0.5 * (r.trace() - 1.0);
    if sin < 1e-12 {
        return axial;
    }
    let angle = sin.atan2(cos);
    axial * (angle / sin)
}

/// Everything a controller reads in one control update.
pub struct ControlInput<'a> {
    pub model: &'a RobotModel,
    pub data: &'a Data,
    pub state: &'a RobotState,
    pub sensors: Sensors,
    /// Jacobians of the controller's control point ([`Controller::control_point`]).
    pub jacobians: &'a ArmJacobians,
}

/// A controller with its own state (held Jacobians, gains rotated into I).
pub enum Controller {
    ModelBased(Box<model_based::ModelBased>),
    Prismatic(prismatic::Prismatic),
    Passive,
}

impl Controller {
    pub fn new(
        kind: ControllerKind,
        scenario: &Scenario,
        model: &RobotModel,
        trajectory: &Trajectory,
    ) -> Self {
        let period = scenario.control.period.unwrap_or(scenario.integrator.dt);
        match kind {
            ControllerKind::ModelBased => Controller::ModelBased(Box::new(
                model_based::ModelBased::new(scenario, trajectory, period),
            )),
            ControllerKind::Prismatic => {
                Controller::Prismatic(prismatic::Prismatic::new(scenario, model))
            }
            ControllerKind::Passive => Controller::Passive,
        }
    }

    /// The model-based controller locks the slider at lambda = 0 (a rigid EE of the same mass).
    pub fn slider_locked(&self) -> bool {
        matches!(self, Controller::ModelBased(_))
    }

    /// The point whose GJM the controller uses: the EE point, or W (the EE point with the
    /// slider at its rest position) for controller "prismatic".
    pub fn control_point(
        &self,
        model: &RobotModel,
        data: &Data,
        state: &RobotState,
    ) -> Vector3<f64> {
        let ee = crate::dynamics::kinematics::ee_point(model, data);
        match self {
            Controller::Prismatic(_) => {
                let s = model.slider();
                ee - data.joint_axis[s] * state.joint_positions[s]
            }
            _ => ee,
        }
    }

    pub fn command(&mut self, input: &ControlInput, trajectory: &Trajectory) -> Command {
        match self {
            Controller::ModelBased(c) => c.command(input, trajectory),
            Controller::Prismatic(c) => c.command(input, trajectory),
            Controller::Passive => passive::command(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    #[test]
    fn rotation_log_inverts_the_exponential_and_survives_the_identity() {
        let axis = Unit::new_normalize(Vector3::new(0.2, -0.5, 0.8));
        for &angle in &[1e-9, 1e-4, 0.3, 2.5] {
            let r = Rotation3::from_axis_angle(&axis, angle).into_inner();
            let w = rotation_log(&r);
            assert!(
                (w - axis.into_inner() * angle).norm() < 1e-12 * angle.max(1e-3),
                "{angle}"
            );
        }
        // A product that should be the identity but carries rounding: no NaN.
        let r = Rotation3::from_axis_angle(&axis, 0.7).into_inner();
        let w = rotation_log(&(r * r.transpose()));
        assert!(w.iter().all(|x| x.is_finite()) && w.norm() < 1e-15);
    }
}
