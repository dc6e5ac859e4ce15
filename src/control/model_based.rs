//! Controller "model_based" (the paper's eq. 40, SPEC section 5): a 6-DoF Cartesian impedance
//! at the EE point realised by the revolute joints through the GJM and the reduced mass matrix,
//! the slider locked at lambda = 0.
//!
//!   a_d = xdd0 + Md^-1 [E e + D (xd0 - xd) + F_int]
//!   tau = Mm J+ (a_d - G) + c_m - J_D^T F_int - (I - J+ J_D) K_n thetad

use super::{
    pose_error, times, transpose_times, ArmMatrix, Command, ControlInput, DampedPseudoInverse,
    Trajectory,
};
use crate::dynamics::kinematics::ee_point;
use crate::model::MAX_REVOLUTE;
use crate::sim::scenario::Scenario;
use nalgebra::{Matrix3, Matrix6, Vector6};

pub struct ModelBased {
    /// Md^-1 in I.
    pub inverse_mass: Matrix6<f64>,
    /// D in I.
    pub damping: Matrix6<f64>,
    /// E in I.
    pub stiffness: Matrix6<f64>,
    pub nullspace_damping: f64,
    pub dls_damping: f64,
    /// Control period [s], for the backward difference of J_D.
    pub period: f64,
    /// J_D at the previous control update.
    pub previous_gjm: Option<ArmMatrix>,
}

/// R6 diag(d) R6^T with R6 = blockdiag(R, R): a diagonal in frame A rotated into I.
fn rotate_diagonal(frame: &Matrix3<f64>, d: &[f64; 6]) -> Matrix6<f64> {
    let mut r6 = Matrix6::zeros();
    r6.fixed_view_mut::<3, 3>(0, 0).copy_from(frame);
    r6.fixed_view_mut::<3, 3>(3, 3).copy_from(frame);
    r6 * Matrix6::from_diagonal(&Vector6::from_column_slice(d)) * r6.transpose()
}

impl ModelBased {
    pub fn new(scenario: &Scenario, trajectory: &Trajectory, period: f64) -> Self {
        let mb = &scenario.model_based;
        let inv_mass = mb.mass.map(|m| 1.0 / (m * mb.mass_scale));
        ModelBased {
            inverse_mass: rotate_diagonal(&trajectory.frame, &inv_mass),
            damping: rotate_diagonal(&trajectory.frame, &mb.damping.map(|d| d * mb.damping_scale)),
            stiffness: rotate_diagonal(
                &trajectory.frame,
                &mb.stiffness.map(|e| e * mb.stiffness_scale),
            ),
            nullspace_damping: mb.nullspace_damping,
            dls_damping: scenario.control.dls_damping,
            period,
            previous_gjm: None,
        }
    }

    pub fn command(&mut self, input: &ControlInput, trajectory: &Trajectory) -> Command {
        let model = input.model;
        let data = input.data;
        let nr = model.n_revolute;
        let v = &input.state.velocity;
        let thetad = &v[6..6 + nr];
        let jd = &input.jacobians.gjm;
        let coupling = &input.jacobians.coupling;
        let jac = &input.jacobians.jacobian;

        // Measured EE twist (with the base's motion; the slider is locked).
        let xd = Vector6::from_fn(|r, _| (0..6 + nr).map(|c| jac[r][c] * v[c]).sum());
        let target = trajectory.at(input.sensors.time);
        let x = ee_point(model, data);
        let e = pose_error(
            &target.position,
            &trajectory.orientation,
            &x,
            &data.rotation[model.joints.len()],
        );
        let xd0 = Vector6::new(
            target.velocity.x,
            target.velocity.y,
            target.velocity.z,
            0.0,
            0.0,
            0.0,
        );
        let xdd0 = Vector6::new(
            target.acceleration.x,
            target.acceleration.y,
            target.acceleration.z,
            0.0,
            0.0,
            0.0,
        );
        let f_int = input.sensors.ee_wrench;
        let a_d =
            xdd0 + self.inverse_mass * (self.stiffness * e + self.damping * (xd0 - xd) + f_int);

        // G = Jdot_D thetad by a backward difference over one control period.
        let g = match &self.previous_gjm {
            Some(prev) => {
                let mut djd = [[0.0; MAX_REVOLUTE]; 6];
                for r in 0..6 {
                    for k in 0..nr {
                        djd[r][k] = (jd[r][k] - prev[r][k]) / self.period;
                    }
                }
                times(&djd, nr, thetad)
            }
            None => Vector6::zeros(),
        };
        self.previous_gjm = Some(*jd);

        let pinv = DampedPseudoInverse::new(jd, nr, self.dls_damping);
        let thetadd_d = pinv.apply(jd, nr, &(a_d - g));

        // Reduced mass matrix Mm = M_tt - M_tb Mbb^-1 M_bt and c_m = b_t - M_tb Mbb^-1 b_b.
        let m = &data.mass_matrix;
        let b = &data.bias;
        let jt_f = transpose_times(jd, nr, &f_int);
        let w: [f64; MAX_REVOLUTE] = std::array::from_fn(|k| {
            if k < nr {
                self.nullspace_damping * thetad[k]
            } else {
                0.0
            }
        });
        let null_proj = pinv.apply(jd, nr, &times(jd, nr, &w));
        let mut command = Command::default();
        for i in 0..nr {
            let mut tau = 0.0;
            for j in 0..nr {
                let mut mm = m[6 + i][6 + j];
                for k in 0..6 {
                    mm -= m[6 + i][k] * coupling[k][j];
                }
                tau += mm * thetadd_d[j];
            }
            let mut c_m = b[6 + i];
            for k in 0..6 {
                c_m -= coupling[k][i] * b[k];
            }
            command.explicit[i] = tau + c_m - jt_f[i] - (w[i] - null_proj[i]);
        }
        command
    }
}
