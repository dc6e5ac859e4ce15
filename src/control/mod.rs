//! Controllers: each maps (model, state, sensors, t) to joint commands. A [`Command`] has an
//! explicit part, applied as is over the step, and a diagonal of velocity gains C that the
//! integrator applies implicitly: the joint force over the step is `explicit - C v+`.
//!
//! Everything here is generic over the scalar ([`Real`]). A lane group of the batch backend
//! may mix controllers: each controller present in the group is computed for the whole group
//! and its command kept in its own lanes ([`ControlParams::select_command`]).

pub mod admittance;
pub mod model_based;
pub mod passive;
pub mod prismatic;
pub mod registry;
pub mod schedule;
pub mod trajectory;

pub use registry::ControllerMemory;

use crate::dynamics::jacobian::{generalized_jacobian, point_jacobian, ArmMatrix, PointJacobian};
use crate::dynamics::reduction::BaseReduction;
use crate::dynamics::{linalg, Data, RobotState};
use crate::model::{Mechanism, MAX_DOF, MAX_JOINTS, MAX_REVOLUTE};
use crate::real::{Mask, Real};
use crate::sim::scenario::{ControllerKind, Scenario};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
pub use trajectory::Trajectory;

/// Joint commands for one control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command<S: Real = f64> {
    /// Explicit joint forces [N m or N], one per joint (slider last).
    pub explicit: [S; MAX_JOINTS],
    /// Implicit velocity gains C [N m s/rad or N s/m], one per joint.
    pub damping: [S; MAX_JOINTS],
}

crate::impl_lanewise!(Command {
    lanes: [explicit, damping]
});

impl<S: Real> Default for Command<S> {
    fn default() -> Self {
        Command {
            explicit: [S::zero(); MAX_JOINTS],
            damping: [S::zero(); MAX_JOINTS],
        }
    }
}

impl<S: Real> Command<S> {
    /// Per lane: `a` where `m` is set, else `b`.
    #[inline(always)]
    pub fn select(m: S::Mask, a: &Command<S>, b: &Command<S>) -> Command<S> {
        let mut out = *b;
        for j in 0..MAX_JOINTS {
            out.explicit[j] = S::select(m, a.explicit[j], b.explicit[j]);
            out.damping[j] = S::select(m, a.damping[j], b.damping[j]);
        }
        out
    }

    /// Per lane: `a` where `m` is set, else `self` as it is; in place, so that the step does
    /// not copy the whole command (about 1.7 KB on eight lanes) to keep some lanes of it.
    #[inline(always)]
    pub fn set_lanes(&mut self, m: S::Mask, a: &Command<S>) {
        for j in 0..MAX_JOINTS {
            self.explicit[j] = S::select(m, a.explicit[j], self.explicit[j]);
            self.damping[j] = S::select(m, a.damping[j], self.damping[j]);
        }
    }
}

/// What the controller measures besides the robot state.
#[derive(Clone, Copy, Debug)]
pub struct Sensors<S: Real = f64> {
    /// Time [s].
    pub time: S,
    /// Contact wrench on the EE referred to the EE point, in I: force [N], moment [N m].
    pub ee_wrench: Vector6<S>,
    /// Contact force on the EE along the slider axis [N] (positive: extends the slider).
    pub slider_axial_force: S,
}

/// Every controller's parameters of one instance (those of the other controllers unused), with
/// the controller as its registry code ([`registry::code`]) so that it can differ per lane.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlParams<S: Real = f64> {
    /// The controller's code (its index in [`registry::CONTROLLERS`]), as a number.
    pub controller: S,
    /// lambda_dls of the damped pseudo-inverse.
    pub dls_damping: S,
    // Controller "prismatic".
    /// G_thetad [N m s/rad].
    pub joint_gain: S,
    /// G_ee [1/s].
    pub pose_gain: S,
    /// 1 to add J_W+ xd0 to the commanded joint rates.
    pub velocity_feedforward: S,
    /// Slider E [N/m].
    pub slider_stiffness: S,
    /// Slider D [N s/m].
    pub slider_damping: S,
    /// 1 where an axial force sensor realises Md != m_s.
    pub has_force_sensor: S,
    /// m_s / Md where it does.
    pub sensor_ratio: S,
    /// The scenario's Md [kg] (m_s without one), which `sensor_ratio` refers to.
    pub initial_virtual_mass: S,
    // Controller "model_based".
    /// Md^-1 in I.
    pub inverse_mass: Matrix6<S>,
    /// D in I.
    pub damping: Matrix6<S>,
    /// E in I.
    pub stiffness: Matrix6<S>,
    /// The scenario's scale factors on Md, D, E, which the matrices above include.
    pub initial_scales: [S; 3],
    /// K_n [N m s/rad].
    pub nullspace_damping: S,
    // Controller "admittance": Ma, Da, Ea are model_based's matrices above; G_thetad, G_ee the
    // tracking gains.
    /// The time between control updates [s]: `control.period` rounded to whole steps (T_c of
    /// model_based's backward difference of J_D and of admittance's reference integration).
    pub update_period: S,
}

crate::impl_lanewise!(ControlParams {
    lanes: [
        controller,
        dls_damping,
        joint_gain,
        pose_gain,
        velocity_feedforward,
        slider_stiffness,
        slider_damping,
        has_force_sensor,
        sensor_ratio,
        initial_virtual_mass,
        inverse_mass,
        damping,
        stiffness,
        initial_scales,
        nullspace_damping,
        update_period,
    ],
});

/// R6 diag(d) R6^T with R6 = blockdiag(R, R): a diagonal in frame A rotated into I.
fn rotate_diagonal(frame: &Matrix3<f64>, d: &[f64; 6]) -> Matrix6<f64> {
    let mut r6 = Matrix6::zeros();
    r6.fixed_view_mut::<3, 3>(0, 0).copy_from(frame);
    r6.fixed_view_mut::<3, 3>(3, 3).copy_from(frame);
    r6 * Matrix6::from_diagonal(&Vector6::from_column_slice(d)) * r6.transpose()
}

impl ControlParams<f64> {
    /// The parameters of `kind` for `scenario` on `model` (the instance's own model), with the
    /// approach frame A of `trajectory`.
    pub fn new(
        kind: ControllerKind,
        scenario: &Scenario,
        end_effector_mass: f64,
        trajectory: &Trajectory,
    ) -> Self {
        let mb = &scenario.model_based;
        let s = &scenario.slider;
        let inv_mass = mb.mass.map(|m| 1.0 / (m * mb.mass_scale));
        let sensor_ratio = match (s.force_sensor, s.mass) {
            (true, Some(md)) => Some(end_effector_mass / md),
            _ => None,
        };
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        ControlParams {
            controller: registry::code(kind) as f64,
            dls_damping: scenario.control.dls_damping,
            joint_gain: scenario.tracking.joint_gain,
            pose_gain: scenario.tracking.pose_gain,
            velocity_feedforward: flag(scenario.tracking.velocity_feedforward),
            slider_stiffness: s.stiffness,
            slider_damping: s.damping,
            has_force_sensor: flag(sensor_ratio.is_some()),
            sensor_ratio: sensor_ratio.unwrap_or(1.0),
            initial_virtual_mass: s.mass.unwrap_or(end_effector_mass),
            inverse_mass: rotate_diagonal(&trajectory.frame, &inv_mass),
            damping: rotate_diagonal(&trajectory.frame, &mb.damping.map(|d| d * mb.damping_scale)),
            stiffness: rotate_diagonal(
                &trajectory.frame,
                &mb.stiffness.map(|e| e * mb.stiffness_scale),
            ),
            initial_scales: [mb.mass_scale, mb.damping_scale, mb.stiffness_scale],
            nullspace_damping: mb.nullspace_damping,
            update_period: scenario.integrator.dt
                * scenario.control.steps_per_update(scenario.integrator.dt) as f64,
        }
    }

    /// The controller kind these parameters are for.
    pub fn kind(&self) -> ControllerKind {
        registry::CONTROLLERS[self.controller as usize].kind
    }
}

impl<S: Real> ControlParams<S> {
    /// Lanes of controller `kind`.
    #[inline(always)]
    pub fn lanes_of(&self, kind: ControllerKind) -> S::Mask {
        self.controller
            .eq_mask(S::splat(registry::code(kind) as f64))
    }

    /// Lanes whose slider is locked at lambda = 0, a rigid EE of the same mass (the controllers
    /// the registry declares so).
    #[inline(always)]
    pub fn locked_slider_mask(&self) -> S::Mask {
        let mut m = S::Mask::splat(false);
        for c in registry::CONTROLLERS.iter().filter(|c| c.locks_slider) {
            m = m.or(self.lanes_of(c.kind));
        }
        m
    }

    /// Lanes whose controller reads the bias forces (the registry declares which).
    #[inline(always)]
    pub fn bias_forces_mask(&self) -> S::Mask {
        let mut m = S::Mask::splat(false);
        for c in registry::CONTROLLERS.iter().filter(|c| c.reads_bias_forces) {
            m = m.or(self.lanes_of(c.kind));
        }
        m
    }

    /// Lanes of controller `passive`.
    #[inline(always)]
    pub fn passive_mask(&self) -> S::Mask {
        self.lanes_of(ControllerKind::Passive)
    }
}

/// The 6 x n_revolute generalized Jacobian of one point of the EE body and what it is built from.
#[derive(Clone, Debug)]
pub struct ArmJacobians<S: Real = f64> {
    /// Full point Jacobian (6 x nv).
    pub jacobian: PointJacobian<S>,
    /// J_D over the revolute joints.
    pub gjm: ArmMatrix<S>,
}

impl<S: Real> ArmJacobians<S> {
    pub fn new() -> Self {
        ArmJacobians {
            jacobian: [[S::zero(); MAX_DOF]; 6],
            gjm: [[S::zero(); MAX_REVOLUTE]; 6],
        }
    }

    /// Jacobians of world point `point` moving with the EE body, the base coupling taken
    /// from the reduction of the mass matrix.
    #[inline(always)]
    pub fn compute(
        &mut self,
        model: &Mechanism<S>,
        data: &Data<S>,
        reduction: &BaseReduction<S>,
        point: &Vector3<S>,
    ) {
        point_jacobian(data, model.n_joints, point, &mut self.jacobian);
        generalized_jacobian(model, &self.jacobian, &reduction.coupling, &mut self.gjm);
    }

    /// Condition number of the GJM (ratio of its largest to smallest singular value), from the
    /// eigenvalues of J J^T; infinite where J J^T is singular.
    #[inline(always)]
    pub fn condition_number(&self, n: usize) -> S {
        let mut jjt = [[S::zero(); 6]; 6];
        for r in 0..6 {
            for c in 0..6 {
                let mut s = S::zero();
                for k in 0..n {
                    s += self.gjm[r][k] * self.gjm[c][k];
                }
                jjt[r][c] = s;
            }
        }
        linalg::symmetric_eigenvalues(&mut jjt, 6);
        let mut lo = jjt[0][0];
        let mut hi = jjt[0][0];
        for k in 1..6 {
            lo = lo.min(jjt[k][k]);
            hi = hi.max(jjt[k][k]);
        }
        S::select(
            lo.le(S::zero()),
            S::splat(f64::INFINITY),
            (hi / S::select(lo.le(S::zero()), S::one(), lo)).sqrt(),
        )
    }
}

impl<S: Real> Default for ArmJacobians<S> {
    fn default() -> Self {
        Self::new()
    }
}

/// Damped least-squares pseudo-inverse J+ = J^T (J J^T + lambda^2 I)^-1 of a 6 x n matrix,
/// kept as the Cholesky factor of (J J^T + lambda^2 I).
pub struct DampedPseudoInverse<S: Real = f64> {
    factor: [[S; 6]; 6],
}

impl<S: Real> DampedPseudoInverse<S> {
    #[inline(always)]
    pub fn new(j: &ArmMatrix<S>, n: usize, lambda: S) -> Self {
        let mut factor = [[S::zero(); 6]; 6];
        for r in 0..6 {
            for c in 0..=r {
                let mut s = S::zero();
                for k in 0..n {
                    s += j[r][k] * j[c][k];
                }
                if r == c {
                    s += lambda * lambda;
                }
                factor[r][c] = s;
                factor[c][r] = s;
            }
        }
        let ok = linalg::cholesky(&mut factor, 6);
        debug_assert!(ok.all(), "J J^T + lambda^2 I is positive definite");
        DampedPseudoInverse { factor }
    }

    /// (J J^T + lambda^2 I)^-1 y.
    #[inline(always)]
    pub fn solve(&self, y: &Vector6<S>) -> Vector6<S> {
        let mut b = [y[0], y[1], y[2], y[3], y[4], y[5]];
        linalg::cholesky_solve(&self.factor, 6, &mut b);
        Vector6::from_column_slice(&b)
    }

    /// J+ y (n entries).
    #[inline(always)]
    pub fn apply(&self, j: &ArmMatrix<S>, n: usize, y: &Vector6<S>) -> [S; MAX_REVOLUTE] {
        transpose_times(j, n, &self.solve(y))
    }
}

/// J^T y for a 6 x n matrix.
#[inline(always)]
pub fn transpose_times<S: Real>(j: &ArmMatrix<S>, n: usize, y: &Vector6<S>) -> [S; MAX_REVOLUTE] {
    let mut out = [S::zero(); MAX_REVOLUTE];
    for k in 0..n {
        let mut s = S::zero();
        for r in 0..6 {
            s += j[r][k] * y[r];
        }
        out[k] = s;
    }
    out
}

/// J x for a 6 x n matrix.
#[inline(always)]
pub fn times<S: Real>(j: &ArmMatrix<S>, n: usize, x: &[S]) -> Vector6<S> {
    let mut out = crate::dynamics::spatial::zero6();
    for r in 0..6 {
        let mut s = S::zero();
        for k in 0..n {
            s += j[r][k] * x[k];
        }
        out[r] = s;
    }
    out
}

/// Pose error e = [x0 - x ; log(R0 R^T)] (the rotation vector, in I).
#[inline(always)]
pub fn pose_error<S: Real>(
    x0: &Vector3<S>,
    r0: &Matrix3<S>,
    x: &Vector3<S>,
    r: &Matrix3<S>,
) -> Vector6<S> {
    let dp = x0 - x;
    let rot = rotation_log(&crate::dynamics::spatial::mat_mat_t(r0, r));
    Vector6::new(dp.x, dp.y, dp.z, rot.x, rot.y, rot.z)
}

/// The rotation vector of rotation matrix `r` (log map), robust near the identity where
/// acos((tr R - 1) / 2) loses its argument to rounding.
#[inline(always)]
pub fn rotation_log<S: Real>(r: &Matrix3<S>) -> Vector3<S> {
    let half = S::splat(0.5);
    let axial = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * half;
    let sin = crate::dynamics::spatial::norm3(&axial);
    let cos = half * (r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - S::one());
    let small = sin.lt(S::splat(1e-12));
    let angle = sin.atan2(cos);
    // angle / sin is NaN where sin = 0: the axial vector itself is selected there.
    let k = S::select(small, S::one(), angle / sin);
    axial * k
}

/// The controllers' Cartesian reference at one instant: x0 [m], R0, xd0 (the twist of the
/// reference frame at x0: linear [m/s], angular [rad/s]) and xdd0, in I.
#[derive(Clone, Copy, Debug)]
pub struct Desired<S: Real = f64> {
    pub position: Vector3<S>,
    pub orientation: Matrix3<S>,
    pub velocity: Vector6<S>,
    pub acceleration: Vector6<S>,
}

/// The reference at time `t`: the virtual trajectory (section 4 of SPEC), or, in the lanes
/// where the schedule holds it in the base frame (`frame`, only with `options`), the base-fixed
/// frame x0 = p_b + R_b r, R0 = R_b Q of the base pose in `data` (the pose the caller's
/// kinematics saw), moving with the base's twist, xdd0 = 0.
#[inline(always)]
pub fn desired<S: Real>(
    trajectory: &Trajectory<S>,
    frame: &schedule::ScheduleState<S>,
    data: &Data<S>,
    t: S,
    options: bool,
) -> Desired<S> {
    let p = trajectory.at(t);
    let z = S::zero();
    let mut d = Desired {
        position: p.position,
        orientation: trajectory.orientation,
        velocity: Vector6::new(p.velocity.x, p.velocity.y, p.velocity.z, z, z, z),
        acceleration: Vector6::new(
            p.acceleration.x,
            p.acceleration.y,
            p.acceleration.z,
            z,
            z,
            z,
        ),
    };
    if !options {
        return d;
    }
    let on = frame.base_frame.gt(S::splat(0.5));
    if !on.any() {
        return d;
    }
    use crate::dynamics::spatial::{mat_mat, mat_vec};
    let rb = &data.rotation[0];
    let x0 = data.position[0] + mat_vec(rb, &frame.anchor);
    let r0 = mat_mat(rb, &frame.anchor_rotation);
    let base = data.twist[0];
    let v = base.point_velocity(&x0);
    let twist = Vector6::new(v.x, v.y, v.z, base.ang.x, base.ang.y, base.ang.z);
    for c in 0..3 {
        d.position[c] = S::select(on, x0[c], d.position[c]);
        for r in 0..3 {
            d.orientation[(r, c)] = S::select(on, r0[(r, c)], d.orientation[(r, c)]);
        }
    }
    for c in 0..6 {
        d.velocity[c] = S::select(on, twist[c], d.velocity[c]);
        d.acceleration[c] = S::select(on, z, d.acceleration[c]);
    }
    d
}

/// Everything a controller reads in one control update.
pub struct ControlInput<'a, S: Real = f64> {
    pub model: &'a Mechanism<S>,
    pub data: &'a Data<S>,
    pub state: &'a RobotState<S>,
    pub sensors: Sensors<S>,
    /// Jacobians of the control point ([`control_point`]).
    pub jacobians: &'a ArmJacobians<S>,
    /// The mass matrix reduced onto the joints (Mm and the base coupling).
    pub reduction: &'a BaseReduction<S>,
    /// The damped pseudo-inverse of `jacobians.gjm`.
    pub pinv: &'a DampedPseudoInverse<S>,
    /// The impedance parameters the schedule puts in force now.
    pub gains: &'a schedule::Gains<S>,
    /// The Cartesian reference in force now ([`desired`]).
    pub desired: &'a Desired<S>,
    /// The virtual trajectory (its start x0(0) and orientation R0, which admittance's reference
    /// refers to).
    pub trajectory: &'a Trajectory<S>,
    /// Whether `gains` may differ from the scenario's own values (false: the step compiled
    /// without the capture-phase options, where they are the scenario's).
    pub scheduled: bool,
}

/// The point whose GJM the controllers use: W, the EE point with the slider at its rest
/// position (for controller `model_based`, whose slider stays at lambda = 0, W is the EE point).
#[inline(always)]
pub fn control_point<S: Real>(
    model: &Mechanism<S>,
    data: &Data<S>,
    state: &RobotState<S>,
) -> Vector3<S> {
    let ee = crate::dynamics::kinematics::ee_point(model, data);
    let s = model.slider();
    ee - data.joint_axis[s] * state.joint_positions[s]
}

/// The command of every lane: each controller present in the group computed, and kept in its
/// own lanes (`passive` lanes get zero). `update` marks the lanes that take this update. The
/// dispatch is generated from the registry.
#[inline(always)]
pub fn command<S: Real>(
    params: &ControlParams<S>,
    input: &ControlInput<S>,
    memory: &mut ControllerMemory<S>,
    update: S::Mask,
) -> Command<S> {
    registry::command_of_every_lane(params, input, memory, update)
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
