//! Controller "admittance": the target impedance of controller `model_based` realised by
//! position. The slider is locked at lambda = 0; the measured interface wrench moves a reference
//! frame (p_r, R_r, twist v_r) through the impedance, and the revolute joints track that frame
//! with the GJM velocity controller of controller `prismatic`, its twist fed forward:
//!
//!   a_r = xdd0 + Ma^-1 [F_int - Da (v_r - xd0) - Ea e_r0],  e_r0 = [p_r - x0 ; log(R_r R0^T)]
//!   v_r <- v_r + T_c a_r,  p_r <- p_r + T_c v_r(lin),  R_r <- exp(T_c v_r(ang)) R_r
//!   tau_r = G_thetad (J_D+ (v_r + G_ee e_r) - thetad),  e_r = [p_r - x ; log(R_r R^T)]
//!
//! (the -G_thetad thetad part implicit). Ma, Da, Ea are model_based's Md, D, E (with their scale
//! factors and the schedule's), G_thetad and G_ee the tracking gains. The torque of an update
//! uses the reference after that update's integration step.
//!
//! The reference is kept as its offset from the virtual trajectory's start, p_r - x0(0), and its
//! turn R_r R0^T against the trajectory's constant orientation R0: both start at zero (the
//! identity), and both stay small, which keeps the f32 twin exact enough.

use super::{pose_error, schedule, Command, ControlInput, ControlParams, ControllerMemory};
use crate::dynamics::kinematics::ee_point;
use crate::dynamics::spatial::{mat6_vec, mat_mat, Quat};
use crate::real::Real;
use nalgebra::{Vector3, Vector6};

/// What admittance remembers between control updates (its part of [`ControllerMemory`]): the
/// reference's offset p_r - x0(0) [m], its turn R_r R0^T against the trajectory's orientation,
/// and its twist v_r (linear [m/s], angular [rad/s]).
#[derive(Clone, Debug, PartialEq)]
pub struct Memory<S: Real = f64> {
    pub reference_offset: Vector3<S>,
    pub reference_turn: Quat<S>,
    pub reference_velocity: Vector6<S>,
}

crate::impl_lanewise!(Memory {
    lanes: [reference_offset, reference_turn, reference_velocity],
});

/// WGSL twin: `AdmittanceMemory` (shaders/admittance.wgsl), the GPU state of the reference: its
/// offset from the virtual trajectory's point at the next control update (a Kahan pair: value
/// hi - lo) [m], the vector part of its turn against the EE's initial rotation, and its twist
/// (linear [m/s], angular [rad/s]). All zero at the start.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuMemory {
    pub offset_hi: [f32; 3],
    pub offset_lo: [f32; 3],
    pub turn: [f32; 3],
    pub velocity: [f32; 6],
}

impl<S: Real> Default for Memory<S> {
    fn default() -> Self {
        Memory {
            reference_offset: crate::dynamics::spatial::zero3(),
            reference_turn: Quat::identity(),
            reference_velocity: crate::dynamics::spatial::zero6(),
        }
    }
}

/// The command, and (in the lanes of `update`) the reference moved by one control period.
#[inline(always)]
pub fn command<S: Real>(
    params: &ControlParams<S>,
    input: &ControlInput<S>,
    memory: &mut ControllerMemory<S>,
    update: S::Mask,
) -> Command<S> {
    let memory = &mut memory.admittance;
    let model = input.model;
    let data = input.data;
    let nr = model.n_revolute;
    let desired = input.desired;
    let trajectory_start = &input.trajectory.start;
    let trajectory_orientation = &input.trajectory.orientation;

    // The reference now, and its offset from the desired pose.
    let position = trajectory_start + memory.reference_offset;
    let orientation = mat_mat(
        &memory.reference_turn.to_rotation_matrix(),
        trajectory_orientation,
    );
    let e_r0 = pose_error(
        &position,
        &orientation,
        &desired.position,
        &desired.orientation,
    );
    let v_r = memory.reference_velocity;
    let f_int = input.sensors.ee_wrench;
    let stiffness = mat6_vec(&params.stiffness, &e_r0);
    let damping = mat6_vec(&params.damping, &(v_r - desired.velocity));
    let a_r = if input.scheduled {
        let gains = input.gains;
        let initial = &params.initial_scales;
        let stiffness_factor = gains.value[schedule::STIFFNESS_SCALE] / initial[2];
        let damping_factor = gains.value[schedule::DAMPING_SCALE] / initial[1];
        let inverse_mass_factor = initial[0] / gains.value[schedule::MASS_SCALE];
        let impedance = f_int - damping * damping_factor - stiffness * stiffness_factor;
        desired.acceleration + mat6_vec(&params.inverse_mass, &impedance) * inverse_mass_factor
    } else {
        desired.acceleration + mat6_vec(&params.inverse_mass, &(f_int - damping - stiffness))
    };

    // Semi-implicit Euler over one control period.
    let period = params.update_period;
    let v_next: Vector6<S> = v_r + a_r * period;
    let linear = Vector3::new(v_next[0], v_next[1], v_next[2]);
    let angular = Vector3::new(v_next[3], v_next[4], v_next[5]);
    let offset_next = memory.reference_offset + linear * period;
    let turn_next = Quat::from_scaled_axis(&(angular * period))
        .mul(&memory.reference_turn)
        .normalized();
    for c in 0..6 {
        memory.reference_velocity[c] = S::select(update, v_next[c], v_r[c]);
    }
    for c in 0..3 {
        memory.reference_offset[c] = S::select(update, offset_next[c], memory.reference_offset[c]);
    }
    let turn = &mut memory.reference_turn;
    turn.w = S::select(update, turn_next.w, turn.w);
    turn.x = S::select(update, turn_next.x, turn.x);
    turn.y = S::select(update, turn_next.y, turn.y);
    turn.z = S::select(update, turn_next.z, turn.z);

    // Tracking of the moved reference, its twist fed forward.
    let position = trajectory_start + offset_next;
    let orientation = mat_mat(&turn_next.to_rotation_matrix(), trajectory_orientation);
    let e_r = pose_error(
        &position,
        &orientation,
        &ee_point(model, data),
        &data.rotation[model.n_joints],
    );
    let twist = v_next + e_r * params.pose_gain;
    let thetad_cmd = input.pinv.apply(&input.jacobians.gjm, nr, &twist);
    let mut command = Command::default();
    for k in 0..nr {
        command.explicit[k] = params.joint_gain * thetad_cmd[k];
        command.damping[k] = params.joint_gain;
    }
    command
}
