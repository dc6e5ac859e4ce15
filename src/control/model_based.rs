//! Controller "model_based" (the paper's eq. 40): a 6-DoF Cartesian impedance at the EE point
//! realised by the revolute joints through the GJM and the reduced mass matrix, the slider
//! locked at lambda = 0.
//!
//!   a_d = xdd0 + Md^-1 [E e + D (xd0 - xd) + F_int]
//!   tau = Mm J+ (a_d - G) + c_m - J_D^T F_int - (I - J+ J_D) K_n thetad
//!
//! with Mm = M_tt - M_tb Mbb^-1 M_bt, c_m = b_t - M_tb Mbb^-1 b_b and G = Jdot_D thetad by a
//! backward difference of J_D over one control period (zero at the first update).

use super::{
    pose_error, schedule, times, transpose_times, Command, ControlInput, ControlParams,
    ControllerMemory,
};
use crate::dynamics::kinematics::ee_point;
use crate::dynamics::spatial::{mat6_vec, select6, zero6};
use crate::model::MAX_REVOLUTE;
use crate::real::Real;

/// What model_based remembers between control updates (its part of [`ControllerMemory`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Memory<S: Real = f64> {
    /// J_D at the previous control update.
    pub previous_gjm: super::ArmMatrix<S>,
    /// 1 once `previous_gjm` holds a J_D (G is zero at the first update).
    pub has_previous_gjm: S,
}

crate::impl_lanewise!(Memory {
    lanes: [previous_gjm, has_previous_gjm],
});

impl<S: Real> Default for Memory<S> {
    fn default() -> Self {
        Memory {
            previous_gjm: [[S::zero(); MAX_REVOLUTE]; 6],
            has_previous_gjm: S::zero(),
        }
    }
}

/// The command, and (in the lanes of `update`) J_D remembered for the next update's G.
#[inline(always)]
pub fn command<S: Real>(
    params: &ControlParams<S>,
    input: &ControlInput<S>,
    memory: &mut ControllerMemory<S>,
    update: S::Mask,
) -> Command<S> {
    let model = input.model;
    let data = input.data;
    let nr = model.n_revolute;
    let v = &input.state.velocity;
    let thetad = &v[6..6 + nr];
    let jd = &input.jacobians.gjm;
    let reduction = input.reduction;
    let jac = &input.jacobians.jacobian;
    let z = S::zero();

    // Measured EE twist (with the base's motion; the slider is locked).
    let mut xd = zero6();
    for r in 0..6 {
        let mut s = z;
        for c in 0..6 + nr {
            s += jac[r][c] * v[c];
        }
        xd[r] = s;
    }
    let desired = input.desired;
    let x = ee_point(model, data);
    let e = pose_error(
        &desired.position,
        &desired.orientation,
        &x,
        &data.rotation[model.n_joints],
    );
    let xd0 = desired.velocity;
    let xdd0 = desired.acceleration;
    let f_int = input.sensors.ee_wrench;
    // The schedule's scale factors relative to the scenario's (exactly 1 without a schedule,
    // where the step compiled without the options leaves them out: the same bits).
    let stiffness = mat6_vec(&params.stiffness, &e);
    let damping = mat6_vec(&params.damping, &(xd0 - xd));
    let a_d = if input.scheduled {
        let gains = input.gains;
        let initial = &params.initial_scales;
        let stiffness_factor = gains.value[schedule::STIFFNESS_SCALE] / initial[2];
        let damping_factor = gains.value[schedule::DAMPING_SCALE] / initial[1];
        let inverse_mass_factor = initial[0] / gains.value[schedule::MASS_SCALE];
        let impedance = stiffness * stiffness_factor + damping * damping_factor + f_int;
        xdd0 + mat6_vec(&params.inverse_mass, &impedance) * inverse_mass_factor
    } else {
        xdd0 + mat6_vec(&params.inverse_mass, &(stiffness + damping + f_int))
    };

    // G = Jdot_D thetad by a backward difference over the time between updates (T_c).
    let memory = &mut memory.model_based;
    let prev = memory.previous_gjm;
    let mut djd = [[z; MAX_REVOLUTE]; 6];
    let inverse_period = S::one() / params.update_period;
    for r in 0..6 {
        for k in 0..nr {
            djd[r][k] = (jd[r][k] - prev[r][k]) * inverse_period;
        }
    }
    let g_diff = times(&djd, nr, thetad);
    let has_previous = memory.has_previous_gjm.gt(S::splat(0.5));
    let g = select6(has_previous, &g_diff, &zero6());
    for r in 0..6 {
        for k in 0..nr {
            memory.previous_gjm[r][k] = S::select(update, jd[r][k], prev[r][k]);
        }
    }
    memory.has_previous_gjm = S::select(update, S::one(), memory.has_previous_gjm);

    let pinv = input.pinv;
    let thetadd_d = pinv.apply(jd, nr, &(a_d - g));

    // Reduced mass matrix Mm = M_tt - M_tb Mbb^-1 M_bt (the reduction's S on the revolute
    // joints) and c_m = b_t - M_tb Mbb^-1 b_b = b_t - X^T b_b.
    let b = &data.bias;
    let coupling = &reduction.coupling;
    let jt_f = transpose_times(jd, nr, &f_int);
    let mut w = [z; MAX_REVOLUTE];
    for k in 0..nr {
        w[k] = params.nullspace_damping * thetad[k];
    }
    let null_proj = pinv.apply(jd, nr, &times(jd, nr, &w));
    let mut command = Command::default();
    for i in 0..nr {
        let mut tau = z;
        for j in 0..nr {
            tau += reduction.schur_entry(i, j) * thetadd_d[j];
        }
        let mut c_m = b[6 + i];
        for k in 0..6 {
            c_m -= coupling[k][i] * b[k];
        }
        command.explicit[i] = tau + c_m - jt_f[i] - (w[i] - null_proj[i]);
    }
    command
}
