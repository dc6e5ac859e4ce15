//! The mass matrix reduced onto the joints by its floating-base block:
//!
//!   Mbb = L L^T,   X = Mbb^-1 Mbq (6 x nj),   S = Mqq - Mqb X (nj x nj).
//!
//! X is what momentum conservation couples to a unit rate of each joint (with a minus sign),
//! so the Generalized Jacobian is built from it; S restricted to the revolute joints is the
//! reduced mass matrix Mm of the model-based controller; and the step's implicit system
//! (M + dt C) a = r, with C on the joints only, is solved through it:
//!
//!   (S + dt C) a_q = r_q - X^T r_b,   a_b = Mbb^-1 r_b - X a_q.
//!
//! One factorisation of the base block serves all three.

use super::{linalg, Data};
use crate::model::{Mechanism, MAX_JOINTS};
use crate::real::{Mask, Real};

#[derive(Clone, Debug)]
pub struct BaseReduction<S: Real = f64> {
    /// Cholesky factor of Mbb (reciprocal diagonal, as [`linalg::cholesky`] leaves it).
    pub factor: [[S; 6]; 6],
    /// X = Mbb^-1 Mbq, one column per joint.
    pub coupling: [[S; MAX_JOINTS]; 6],
    /// S = Mqq - Mqb X, lower triangle (i >= j).
    pub schur: [[S; MAX_JOINTS]; MAX_JOINTS],
    /// Lanes where Mbb is positive definite.
    pub base_positive_definite: S::Mask,
}

impl<S: Real> Default for BaseReduction<S> {
    fn default() -> Self {
        BaseReduction {
            factor: [[S::zero(); 6]; 6],
            coupling: [[S::zero(); MAX_JOINTS]; 6],
            schur: [[S::zero(); MAX_JOINTS]; MAX_JOINTS],
            base_positive_definite: S::Mask::splat(true),
        }
    }
}

impl<S: Real> BaseReduction<S> {
    /// Mbb^-1 b for a 6-vector `b`.
    #[inline(always)]
    pub fn solve_base(&self, b: &mut [S; 6]) {
        linalg::cholesky_solve(&self.factor, 6, b);
    }

    /// S_ij of the reduction (either triangle asked).
    #[inline(always)]
    pub fn schur_entry(&self, i: usize, j: usize) -> S {
        if i >= j {
            self.schur[i][j]
        } else {
            self.schur[j][i]
        }
    }
}

/// Fill `red` from `data.mass_matrix` (after [`crba`](super::crba::crba)).
#[inline(always)]
pub fn reduce_base<S: Real>(model: &Mechanism<S>, data: &Data<S>, red: &mut BaseReduction<S>) {
    let m = &data.mass_matrix;
    let nj = model.n_joints;
    for r in 0..6 {
        red.factor[r][..=r].copy_from_slice(&m[r][..=r]);
    }
    red.base_positive_definite = linalg::cholesky(&mut red.factor, 6);
    for j in 0..nj {
        let mut col = [S::zero(); 6];
        for r in 0..6 {
            col[r] = m[r][6 + j];
        }
        linalg::cholesky_solve(&red.factor, 6, &mut col);
        for r in 0..6 {
            red.coupling[r][j] = col[r];
        }
    }
    for i in 0..nj {
        for j in 0..=i {
            let mut s = m[6 + i][6 + j];
            for k in 0..6 {
                s -= m[6 + i][k] * red.coupling[k][j];
            }
            red.schur[i][j] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{crba::crba, kinematics, RobotState};
    use crate::model::MAX_DOF;

    #[test]
    fn the_reduction_solves_the_whole_system() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let model = crate::model::urdf::load(&root.join("sweeps/paper_arm.urdf")).unwrap();
        let mech = Mechanism::from_model(&model);
        let q: Vec<f64> = [10.0f64, -57.0, -7.0, -72.0, 7.0, 65.0, 0.0]
            .iter()
            .map(|a| a.to_radians())
            .chain([0.01])
            .collect();
        let mut data = Data::new();
        kinematics::forward_kinematics(&mech, &mut data, &RobotState::at_rest(&q));
        crba(&mech, &mut data);
        let mut red = BaseReduction::default();
        reduce_base(&mech, &data, &mut red);
        assert!(red.base_positive_definite);
        // Solve M a = r through the reduction and check M a against r.
        let n = mech.nv();
        let nj = mech.n_joints;
        let r: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut rb = [0.0; 6];
        rb.copy_from_slice(&r[..6]);
        let mut rq = [0.0; MAX_JOINTS];
        for j in 0..nj {
            rq[j] = r[6 + j];
            for k in 0..6 {
                rq[j] -= red.coupling[k][j] * rb[k];
            }
        }
        let mut s = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for i in 0..nj {
            for j in 0..=i {
                s[i][j] = red.schur[i][j];
            }
        }
        assert!(linalg::cholesky(&mut s, nj));
        linalg::cholesky_solve(&s, nj, &mut rq);
        red.solve_base(&mut rb);
        let mut a = [0.0; MAX_DOF];
        for k in 0..6 {
            a[k] = rb[k] - (0..nj).map(|j| red.coupling[k][j] * rq[j]).sum::<f64>();
        }
        a[6..6 + nj].copy_from_slice(&rq[..nj]);
        for i in 0..n {
            let ma: f64 = (0..n).map(|c| data.mass_matrix[i][c] * a[c]).sum();
            assert!((ma - r[i]).abs() < 1e-12, "row {i}: {ma} vs {}", r[i]);
        }
    }
}
