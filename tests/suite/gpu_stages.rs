//! Each stage of the WGSL kernel alone against the CPU's f64 stage, on random states: the
//! kernel's stage test entry points (shaders/stage_tests.wgsl) run the stages of the kernel from
//! the same packed buffers as a sweep, up to the stage under test, at 120 random states of the
//! paper arm (and of the largest arm the kernel supports for the kinematics, mass matrix and
//! step), both controllers and the passive one, in and out of contact.
//!
//! Tolerances are f32 rounding bounds derived per family of outputs: |gpu - cpu| <= gamma(n)
//! kappa S, with gamma(n) = n u / (1 - n u) (u = 2^-24, the f32 unit roundoff) the first-order
//! bound of n roundings on a chain of operations, n counted from the stage and what feeds it,
//! kappa the f64 condition number of any solve on the way (1 if none), and S the family's
//! magnitude (its largest CPU value in the case, or the magnitude of the terms summed where
//! they cancel). Quantities the kernel keeps as differences of displacements (the EE's
//! displacement, the contact gap) add the double-f32 reference's error, 2^-44 of the lengths.
//! Each test prints, per family, the worst ratio of difference to tolerance.
//!
//! The builtins' accuracy the tolerances assume: +, -, * correctly rounded, / within 2.5 ulp,
//! sqrt within 4.5 ulp, log within WGSL's bound (all WGSL's requirements); sin, cos and atan2 are
//! the kernel's own (shaders/mathf.wgsl, within 2^-23, 2^-23 and 2^-21 absolute), whose bounds
//! the last test here measures on the device.

// Index loops read as the math does here.
#![allow(clippy::needless_range_loop)]

use crate::common;
use crate::common::stages;

use ffsweep::backend::gpu::{testing, GpuBackend};
use ffsweep::model::{RobotModel, MAX_REVOLUTE};
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use stages::{Case, Rng};
use std::sync::Arc;

const U: f64 = 5.960464477539063e-8; // 2^-24
const CASES: usize = 120;

fn gamma(n: f64) -> f64 {
    n * U / (1.0 - n * U)
}

/// The double-f32 reference's absolute error on positions of magnitude `length` [m].
fn df(length: f64) -> f64 {
    length * 2f64.powi(-44)
}

/// Worst ratio of |gpu - cpu| to its tolerance, per family.
#[derive(Default)]
struct Report {
    families: Vec<(String, f64, String)>,
}

impl Report {
    fn check(&mut self, family: &str, case: usize, what: &str, gpu: f64, cpu: f64, tol: f64) {
        assert!(tol > 0.0 && tol.is_finite(), "{family}: tolerance {tol}");
        let ratio = if gpu == cpu {
            0.0
        } else {
            (gpu - cpu).abs() / tol
        };
        let ratio = if ratio.is_nan() { f64::INFINITY } else { ratio };
        let entry = match self.families.iter_mut().find(|(n, _, _)| n == family) {
            Some(e) => e,
            None => {
                self.families.push((family.to_string(), 0.0, String::new()));
                self.families.last_mut().unwrap()
            }
        };
        if ratio > entry.1 || entry.2.is_empty() {
            entry.1 = entry.1.max(ratio);
            entry.2 =
                format!("case {case} {what}: gpu {gpu:.9e} cpu {cpu:.9e} tolerance {tol:.3e}");
        }
    }

    fn finish(&self, stage: &str) {
        eprintln!("stage {stage}: worst |gpu - cpu| / tolerance per family");
        for (name, ratio, at) in &self.families {
            eprintln!("  {name:28} {ratio:9.3e}  ({at})");
        }
        for (name, ratio, at) in &self.families {
            assert!(*ratio <= 1.0, "stage {stage}, {name}: {at}");
        }
    }
}

/// The outputs of one case, read in order.
struct Out<'a> {
    words: &'a [u32],
    at: usize,
}

impl Out<'_> {
    fn f(&mut self) -> f64 {
        let x = f32::from_bits(self.words[self.at]) as f64;
        self.at += 1;
        x
    }

    fn v(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.f()).collect()
    }

    fn u(&mut self) -> u32 {
        self.at += 1;
        self.words[self.at - 1]
    }
}

fn gpu() -> Option<&'static GpuBackend> {
    testing::backend_for_tests()
}

fn model_of(revolute: usize) -> Arc<RobotModel> {
    if revolute == 7 {
        common::model()
    } else {
        Arc::new(ffsweep::model::urdf::parse(&common::arm_urdf(revolute), "arm.urdf").unwrap())
    }
}

fn scenario_of(revolute: usize) -> Scenario {
    let (_, mut s) = common::paper();
    s.robot.joint_angles_deg = common::arm_angles(revolute);
    s
}

/// `n` random cases, the controllers in turn, two in three near contact.
fn cases(revolute: usize, n: usize, seed: u64) -> Vec<Case> {
    let model = model_of(revolute);
    let paper = scenario_of(revolute);
    let mut rng = Rng(seed);
    (0..n)
        .map(|k| {
            let kind = [
                ControllerKind::ModelBased,
                ControllerKind::Prismatic,
                ControllerKind::Passive,
            ][k % 3];
            stages::random_case(&model, &paper, &mut rng, kind, k % 3 != 2)
        })
        .collect()
}

fn run(
    gpu: &GpuBackend,
    revolute: usize,
    entry: &str,
    cases: &[Case],
    input: &[u32],
) -> Vec<Vec<u32>> {
    let packed: Vec<_> = cases.iter().map(|c| c.packed.clone()).collect();
    gpu.run_stage_test(revolute, entry, &packed, input).unwrap()
}

fn max_abs(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// The condition number of a symmetric positive definite matrix after its symmetric diagonal
/// scaling D^-1/2 A D^-1/2 (Cholesky's rounding errors are governed by this one, not by the
/// unscaled condition: van der Sluis).
fn scaled_condition(a: &nalgebra::DMatrix<f64>) -> f64 {
    let n = a.nrows();
    let s = nalgebra::DMatrix::from_fn(n, n, |r, c| a[(r, c)] / (a[(r, r)] * a[(c, c)]).sqrt());
    let e = s.symmetric_eigenvalues();
    e.max() / e.min()
}

/// Per component, the magnitude of x in the norm of the scaled system: max_j |x_j| sqrt(A_jj)
/// over sqrt(A_ii).
fn scaled_magnitudes(a: &nalgebra::DMatrix<f64>, x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let norm = (0..n)
        .map(|j| x[j].abs() * a[(j, j)].sqrt())
        .fold(0.0, f64::max);
    (0..n).map(|i| norm / a[(i, i)].sqrt()).collect()
}

/// The system (M + dt C) of the implicit solve at the case, with the held command's gains
/// (the locked slider's row left out where it is locked).
fn system(case: &Case, d: &ffsweep::dynamics::Data, damping: &[f64]) -> nalgebra::DMatrix<f64> {
    let model = &case.sim.robot;
    let locked = case.kind == ControllerKind::ModelBased;
    let n = if locked {
        6 + model.n_revolute
    } else {
        model.nv()
    };
    let mut m = nalgebra::DMatrix::from_fn(n, n, |r, c| d.mass_matrix[r][c]);
    for j in 0..n - 6 {
        m[(6 + j, 6 + j)] += case.sim.dt() * damping[j];
    }
    m
}

/// A characteristic length of the arm at the case's state: the largest |body origin| [m].
fn length(d: &ffsweep::dynamics::Data, bodies: usize) -> f64 {
    (0..bodies)
        .map(|b| d.position[b].norm())
        .fold(1.0, f64::max)
}

fn kinematics_stage(revolute: usize, seed: u64) {
    let Some(gpu) = gpu() else { return };
    let cases = cases(revolute, CASES, seed);
    let out = run(gpu, revolute, "test_kinematics", &cases, &[]);
    let mut report = Report::default();
    let nb = revolute + 2;
    let nbf = nb as f64;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let l = length(&d, nb);
        let mut o = Out { words, at: 0 };
        // Rotations: one 3x3 product pair per joint on the chain (6 roundings) and the sum
        // R_ref + dR; entries at most 1. Positions as lengths. Inertias: R I R^T plus the
        // parallel axis (12 more). Twists: a sum of one subspace times a rate per joint.
        let n_rot = 6.0 * nbf + 4.0;
        let rot_max = max_abs((0..nb).flat_map(|b| stages::rows(&d.inertia[b].rotational)));
        let twist_scale: f64 = (0..nb - 1)
            .map(|j| {
                (d.motion_subspace[j].lin.norm() + d.motion_subspace[j].ang.norm())
                    * case.sim.state.robot.velocity[6 + j].abs()
            })
            .sum::<f64>()
            + case.sim.state.robot.velocity[..6]
                .iter()
                .map(|v| v.abs())
                .sum::<f64>()
                * (1.0 + l);
        for b in 0..nb {
            let i = &d.inertia[b];
            for c in 0..3 {
                report.check(
                    "inertia first moment",
                    k,
                    &format!("body {b}"),
                    o.f(),
                    i.first_moment[c],
                    gamma(n_rot + 4.0) * i.mass * l,
                );
            }
            report.check(
                "inertia mass",
                k,
                &format!("body {b}"),
                o.f(),
                i.mass,
                gamma(1.0) * i.mass,
            );
            for (c, x) in stages::rows(&i.rotational).into_iter().enumerate() {
                report.check(
                    "inertia rotational",
                    k,
                    &format!("body {b} entry {c}"),
                    o.f(),
                    x,
                    gamma(n_rot + 12.0) * rot_max,
                );
            }
            let t = d.twist[b];
            for (c, x) in t.lin.iter().chain(t.ang.iter()).enumerate() {
                report.check(
                    "twist",
                    k,
                    &format!("body {b} component {c}"),
                    o.f(),
                    *x,
                    gamma(n_rot + 6.0) * twist_scale,
                );
            }
        }
        for j in 0..nb - 1 {
            let s = d.motion_subspace[j];
            for c in 0..3 {
                report.check(
                    "subspace linear",
                    k,
                    &format!("joint {j}"),
                    o.f(),
                    s.lin[c],
                    gamma(n_rot + 4.0) * l,
                );
            }
            for c in 0..3 {
                report.check(
                    "subspace angular",
                    k,
                    &format!("joint {j}"),
                    o.f(),
                    s.ang[c],
                    gamma(n_rot),
                );
            }
        }
        let ee = stages::ee_point(case, &d);
        for c in 0..3 {
            report.check("EE point", k, "", o.f(), ee[c], gamma(n_rot + 4.0) * l);
        }
        // The EE's displacement since t = 0: the df reference plus the f32 change since it.
        let disp = ee - case.ee0;
        for c in 0..3 {
            report.check(
                "EE displacement",
                k,
                "",
                o.f(),
                disp[c],
                gamma(n_rot + 6.0) * disp.norm() + df(l),
            );
        }
        for (c, x) in stages::rows(&d.rotation[nb - 1]).into_iter().enumerate() {
            report.check(
                "EE rotation",
                k,
                &format!("entry {c}"),
                o.f(),
                x,
                gamma(n_rot),
            );
        }
        for (c, x) in stages::rows(&d.rotation[0]).into_iter().enumerate() {
            report.check(
                "base rotation",
                k,
                &format!("entry {c}"),
                o.f(),
                x,
                gamma(8.0),
            );
        }
        for c in 0..3 {
            report.check(
                "base origin",
                k,
                "",
                o.f(),
                d.position[0][c],
                gamma(4.0) * l,
            );
        }
    }
    report.finish(&format!("kinematics ({revolute} revolute)"));
}

#[test]
fn stage_kinematics_matches_the_cpu() {
    kinematics_stage(7, 0x6b1e);
}

#[test]
fn stage_kinematics_of_the_largest_arm_matches_the_cpu() {
    kinematics_stage(MAX_REVOLUTE, 0x6b1f);
}

fn crba_stage(revolute: usize, seed: u64) {
    let Some(gpu) = gpu() else { return };
    let cases = cases(revolute, CASES, seed);
    let out = run(gpu, revolute, "test_crba", &cases, &[]);
    let mut report = Report::default();
    let nbf = (revolute + 2) as f64;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let nv = case.sim.robot.nv();
        let mut o = Out { words, at: 0 };
        let scale = max_abs((0..nv).flat_map(|r| d.mass_matrix[r][..nv].to_vec()));
        // The kinematics' inertias (6 nb + 16), the composite sum over the bodies (nb), an
        // inertia times a subspace and a dot product (12), the base force (6).
        let tol = gamma(7.0 * nbf + 34.0) * scale;
        for r in 0..nv {
            for c in 0..nv {
                report.check(
                    "mass matrix",
                    k,
                    &format!("({r}, {c})"),
                    o.f(),
                    d.mass_matrix[r][c],
                    tol,
                );
            }
        }
    }
    report.finish(&format!("crba ({revolute} revolute)"));
}

#[test]
fn stage_crba_matches_the_cpu() {
    crba_stage(7, 0xc4ba);
}

#[test]
fn stage_crba_of_the_largest_arm_matches_the_cpu() {
    crba_stage(MAX_REVOLUTE, 0xc4bb);
}

#[test]
fn stage_rnea_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let cases = cases(7, CASES, 0x4ea);
    let mut rng = Rng(99);
    let wrenches: Vec<[f32; 6]> = (0..CASES)
        .map(|_| std::array::from_fn(|_| rng.f32_range(-2.0, 2.0)))
        .collect();
    let input: Vec<u32> = wrenches
        .iter()
        .flat_map(|w| w.iter().map(|x| x.to_bits()).chain([0, 0]))
        .collect();
    let out = run(gpu, 7, "test_rnea", &cases, &input);
    let mut report = Report::default();
    let nbf = 9.0;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let nv = case.sim.robot.nv();
        let l = length(&d, 9);
        let mut o = Out { words, at: 0 };
        // The bias sums body forces that cancel: its scale is theirs. The recursion adds two
        // cross products per body forward and a sum per body back, on the kinematics' inputs.
        let scale = stages::bias_scale(case, &d).max(max_abs(d.bias[..nv].iter().copied()));
        for r in 0..nv {
            report.check(
                "bias",
                k,
                &format!("{r}"),
                o.f(),
                d.bias[r],
                gamma(10.0 * nbf + 40.0) * scale * (1.0 + l),
            );
        }
        let w = &wrenches[k];
        let wrench = ffsweep::dynamics::spatial::Force {
            lin: nalgebra::Vector3::new(w[0] as f64, w[1] as f64, w[2] as f64),
            ang: nalgebra::Vector3::new(w[3] as f64, w[4] as f64, w[5] as f64),
        };
        let f = stages::ee_wrench_forces(case, &d, &wrench);
        let wn = max_abs(w.iter().map(|x| *x as f64));
        for r in 0..nv {
            report.check(
                "wrench forces",
                k,
                &format!("{r}"),
                o.f(),
                f[r],
                gamma(6.0 * nbf + 16.0) * wn * (1.0 + l),
            );
        }
    }
    report.finish("rnea");
}

#[test]
fn stage_momentum_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let cases = cases(7, CASES, 0x3030);
    let out = run(gpu, 7, "test_momentum", &cases, &[]);
    let mut report = Report::default();
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let (total, lin, ang) = stages::momentum(case, &d);
        let mut o = Out { words, at: 0 };
        // A sum of the 9 bodies' and the target's momenta, each an inertia times a twist from
        // the kinematics (6 nb + 20 roundings): bounded by the sum of their magnitudes.
        let n = gamma(6.0 * 9.0 + 30.0);
        for c in 0..3 {
            report.check("linear momentum", k, "", o.f(), total[c], n * 11.0 * lin);
        }
        for c in 3..6 {
            report.check("angular momentum", k, "", o.f(), total[c], n * 11.0 * ang);
        }
        report.check("largest linear", k, "", o.f(), lin, n * lin);
        report.check("largest angular", k, "", o.f(), ang, n * ang);
    }
    report.finish("momentum");
}

#[test]
fn stage_contact_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let cases = cases(7, CASES, 0xc0c0);
    let out = run(gpu, 7, "test_contact", &cases, &[]);
    let mut report = Report::default();
    let mut contacts = 0;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let c = stages::contact(case);
        let mut o = Out { words, at: 0 };
        let in_contact = o.f() != 0.0;
        let penetration = o.f();
        if !penetration.is_finite() || penetration < -1e30 {
            assert!(
                c.penetration == f64::NEG_INFINITY,
                "case {k}: a target on one side only"
            );
            continue;
        }
        let (tol_gap, tol_f) = contact_tolerances(case, &d);
        report.check("penetration", k, "", penetration, c.penetration, tol_gap);
        if c.penetration.abs() > tol_gap {
            assert_eq!(in_contact, c.active, "case {k}: contact on one side only");
        }
        let f_gpu = o.v(3);
        let from_ee = o.v(3);
        if !(in_contact && c.active) {
            continue;
        }
        contacts += 1;
        for (x, y) in f_gpu.iter().zip(c.force_on_target.iter()) {
            report.check("contact force", k, "", *x, *y, tol_f);
        }
        let point = c.point - stages::ee_point(case, &d);
        for (x, y) in from_ee.iter().zip(point.iter()) {
            report.check(
                "contact point",
                k,
                "",
                *x,
                *y,
                tol_gap + gamma(20.0) * case.sim.robot.ee_radius + df(length(&d, 9)),
            );
        }
    }
    assert!(contacts >= 40, "{contacts} cases in contact");
    report.finish("contact");
}

/// Tolerances of the contact's gap and force at the case. The gap: the f32 rounding of the
/// initial separation D0 (the geometry the kernel simulates, 2 u |D0|), the displacements since
/// t = 0 (the EE's, the target's) in f32, and the df reference. The force F = k delta^1.5
/// (1 + alpha delta_dot): 1.5 times the gap's relative error plus the approach rate's; friction:
/// mu F_n times the slip direction's error.
fn contact_tolerances(case: &Case, d: &ffsweep::dynamics::Data) -> (f64, f64) {
    let nb = case.sim.robot.n_joints() + 1;
    let nbf = nb as f64;
    let l = length(d, nb);
    let c = stages::contact(case);
    let ee = stages::ee_point(case, d);
    if case.sim.model.target.enabled <= 0.5 {
        return (f64::MIN_POSITIVE, f64::MIN_POSITIVE);
    }
    let target = &case.sim.state.target;
    let moved = (ee - case.ee0).norm()
        + (target.position - nalgebra::Vector3::from(case.packed.target0)).norm();
    let d0 = stages::initial_separation(case);
    let tol_gap = 2.0 * U * d0 + gamma(6.0 * nbf + 20.0) * moved + df(l);
    if !c.active {
        return (tol_gap, f64::MIN_POSITIVE);
    }
    let fnorm = c.force_on_target.norm();
    let mu = case.sim.model.contact.friction;
    let tw = d.twist[nb - 1];
    let v_scale = tw.lin.norm()
        + tw.ang.norm() * (1.0 + l)
        + target.velocity.norm()
        + target.angular_velocity.norm();
    let slip_tol = gamma(6.0 * nbf + 30.0) * v_scale / case.sim.model.contact.friction_velocity;
    let tol_f = fnorm * (1.5 * tol_gap / c.penetration + gamma(30.0))
        + mu * c.normal_force * slip_tol.min(2.0);
    (tol_gap, tol_f.max(f64::MIN_POSITIVE))
}

#[test]
fn stage_jacobian_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let cases = cases(7, CASES, 0x7ac0);
    let out = run(gpu, 7, "test_jacobian", &cases, &[]);
    let mut report = Report::default();
    let nbf = 9.0;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let l = length(&d, 9);
        let model = &case.sim.robot;
        let nr = model.n_revolute;
        let kappa = stages::base_block_condition(&d);
        let ee = stages::ee_point(case, &d);
        let (x, j, xd) = stages::jacobians(case, &d, &ee);
        let mut o = Out { words, at: 0 };
        assert_eq!(o.f(), 1.0, "case {k}: Mbb positive definite");
        // X = Mbb^-1 Mb_q: the mass matrix's rounding and the 6x6 Cholesky solve, times the
        // condition of Mbb.
        let n_m = 7.0 * nbf + 34.0;
        let x_max = max_abs(x.iter().flatten().copied());
        let tol_x = kappa * gamma(n_m + 40.0) * x_max;
        for r in 0..6 {
            for c in 0..model.n_joints() {
                report.check(
                    "coupling X",
                    k,
                    &format!("({r}, {c})"),
                    o.f(),
                    x[c][r],
                    tol_x,
                );
            }
        }
        // J_D = J_theta - J_b X: the columns (lever arms from the kinematics) and J_b X.
        let tol_j = gamma(6.0 * nbf + 20.0) * l + 6.0 * (1.0 + l) * tol_x;
        for r in 0..6 {
            for c in 0..nr {
                report.check("GJM", k, &format!("({r}, {c})"), o.f(), j.gjm[r][c], tol_j);
            }
        }
        let v = &case.sim.state.robot.velocity;
        let v_scale: f64 = v[..6].iter().map(|x| x.abs()).sum::<f64>() * (1.0 + l)
            + v[6..6 + nr].iter().map(|x| x.abs()).sum::<f64>() * l;
        for (c, y) in xd.iter().enumerate() {
            report.check(
                "point twist J v",
                k,
                &format!("{c}"),
                o.f(),
                *y,
                gamma(6.0 * nbf + 20.0) * v_scale,
            );
        }
        let point = stages::control_point(case, &d);
        let w = match case.kind {
            ControllerKind::Prismatic => point,
            _ => {
                let s = model.slider();
                ee - d.joint_axis[s] * case.sim.state.robot.joint_positions[s]
            }
        };
        let (_, jw, _) = stages::jacobians(case, &d, &w);
        for r in 0..6 {
            for c in 0..nr {
                report.check(
                    "GJM at W",
                    k,
                    &format!("({r}, {c})"),
                    o.f(),
                    jw.gjm[r][c],
                    tol_j,
                );
            }
        }
        // Jdot_D thetad against a central difference of J_D along the motion (h = 1e-4 s, its
        // error O(h^2) far below f32): products of two rates through J_D and X.
        let g = stages::gjm_rate(case, 1e-4);
        let rates = v[..6 + nr].iter().map(|x| x.abs()).sum::<f64>();
        let g_scale = rates * rates * (1.0 + l) * (1.0 + l) * (1.0 + x_max);
        for (c, y) in g.iter().enumerate() {
            report.check(
                "GJM rate times rates",
                k,
                &format!("{c}"),
                o.f(),
                *y,
                kappa * gamma(10.0 * nbf + 100.0) * g_scale,
            );
        }
    }
    report.finish("jacobian");
}

#[test]
fn stage_controllers_match_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let mut cases = cases(7, CASES, 0xc7c7);
    let (model, paper) = (model_of(7), scenario_of(7));
    let mut rng = Rng(0xad31);
    for k in 0..CASES / 3 {
        let kind = ControllerKind::Admittance;
        cases.push(stages::random_case(
            &model,
            &paper,
            &mut rng,
            kind,
            k % 3 != 2,
        ));
    }
    let out = run(gpu, 7, "test_controller", &cases, &[]);
    let mut report = Report::default();
    let nbf = 9.0;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let l = length(&d, 9);
        let model = &case.sim.robot;
        let nj = model.n_joints();
        let (cmd, cond, memory) = stages::command(case);
        let mut o = Out { words, at: 0 };
        let explicit = o.v(nj);
        let damping = o.v(nj);
        let cond_gpu = o.f();
        let reference_twist = o.v(6);
        // The command goes through the kinematics, the mass matrix, X (kappa of Mbb) and the
        // damped pseudo-inverse (its condition, at most that of the GJM squared), whose errors
        // add; the scale is the command's magnitude and that of the velocity feedback it holds.
        let kappa = stages::base_block_condition(&d) + cond * cond;
        let v = &case.sim.state.robot.velocity;
        let gains = velocity_gain(case);
        let scale = max_abs(cmd.explicit[..nj].iter().copied())
            + gains * max_abs(v[6..].iter().copied()) * (1.0 + l);
        let tol = kappa * gamma(12.0 * nbf + 150.0) * scale.max(f64::MIN_POSITIVE);
        let name = format!("{:?} explicit", case.kind);
        for j in 0..nj {
            report.check(
                &name,
                k,
                &format!("joint {j}"),
                explicit[j],
                cmd.explicit[j],
                tol,
            );
            report.check(
                &format!("{:?} gains", case.kind),
                k,
                &format!("joint {j}"),
                damping[j],
                cmd.damping[j],
                gamma(2.0) * cmd.damping[j].abs().max(1.0),
            );
        }
        // Admittance's reference twist after one control period: v_r + T_c a_r, with a_r from
        // the wrench, the twist against xd0 and the offset against x0 (f32 values given to both
        // paths, so the errors are those of the update's arithmetic and of the pose errors'
        // kinematics).
        if case.kind == ControllerKind::Admittance {
            let before = &case.sim.state.controller.admittance.reference_velocity;
            let after = &memory.admittance.reference_velocity;
            let tc = case.sim.model.dt;
            let scale = max_abs(before.iter().copied())
                + max_abs(after.iter().zip(before).map(|(a, b)| (a - b) / tc)) * tc
                + tc * 0.1 * 5000.0 * (1e-3 + l * 1e-2);
            for q in 0..6 {
                report.check(
                    "admittance reference twist",
                    k,
                    &format!("{q}"),
                    reference_twist[q],
                    after[q],
                    gamma(12.0 * nbf + 150.0) * scale,
                );
            }
        }
        // The condition number: f32 Jacobi on the rows against f64 eigenvalues; a relative bound
        // of the singular values' rounding, times the condition number.
        if case.kind != ControllerKind::Passive {
            report.check(
                "GJM condition number",
                k,
                "",
                cond_gpu,
                cond,
                gamma(12.0 * nbf + 200.0) * cond * cond,
            );
        }
    }
    report.finish("controllers");
}

#[test]
fn stage_implicit_solve_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let cases = cases(7, CASES, 0x501e);
    let out = run(gpu, 7, "test_solve", &cases, &[]);
    let mut report = Report::default();
    let nbf = 9.0;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let model = &case.sim.robot;
        let nj = model.n_joints();
        let g = &case.packed.state;
        let explicit: Vec<f64> = g.cmd_explicit[..nj].iter().map(|x| *x as f64).collect();
        let damping: Vec<f64> = g.cmd_damping[..nj].iter().map(|x| *x as f64).collect();
        let a = stages::implicit_solve(case, &explicit, &damping).expect("positive definite");
        let mut o = Out { words, at: 0 };
        assert_eq!(o.f(), 1.0, "case {k}: the GPU's system positive definite");
        // (M + dt C): its scaled condition (f64) times the rounding of the mass matrix, the
        // bias, the contact forces and the two Cholesky solves by blocks, per component in the
        // scaled system's norm.
        let m = system(case, &d, &damping);
        let n = m.nrows();
        let kappa = scaled_condition(&m);
        let mags = scaled_magnitudes(&m, &a[..n]);
        for (c, y) in a.iter().enumerate() {
            let tol = if c < n {
                kappa * gamma(10.0 * nbf + 100.0) * mags[c]
            } else {
                f64::MIN_POSITIVE
            };
            report.check("accelerations", k, &format!("{c}"), o.f(), *y, tol);
        }
    }
    report.finish("solve");
}

fn step_stage(revolute: usize, seed: u64) {
    let Some(gpu) = gpu() else { return };
    let mut cases = cases(revolute, CASES, seed);
    let out = run(gpu, revolute, "test_step", &cases, &[]);
    let mut report = Report::default();
    let nbf = (revolute + 2) as f64;
    for (k, (case, words)) in cases.iter_mut().zip(&out).enumerate() {
        let d = stages::data(case);
        let l = length(&d, revolute + 2);
        let model = case.sim.robot.clone();
        let (nv, nj) = (model.nv(), model.n_joints());
        let dt = case.sim.dt();
        let before_v = case.sim.state.robot.velocity;
        let before_q = case.sim.state.robot.joint_positions;
        let q0 = case.packed.q0;
        let before_base = case.sim.state.robot.base_position;
        let before_target = (case.sim.model.target.enabled > 0.5).then_some((
            case.sim.state.target.position,
            case.sim.state.target.velocity,
        ));
        let (_, tol_f) = contact_tolerances(case, &d);
        // The command where control is due (the controller stage's tolerance), and the solve
        // with it (the solve stage's, in the scaled system's norm).
        let (cmd, cond, _) = stages::command(case);
        let damping = cmd.damping[..nj].to_vec();
        let sys = system(case, &d, &damping);
        let kappa = scaled_condition(&sys);
        let after = stages::step(case);
        let mut o = Out { words, at: 0 };
        let v = o.v(nv);
        let q = o.v(nj);
        let cont = o.v(16);
        let applied = o.v(nj);
        let _contact_force = o.f();
        let stopped = o.f() != 0.0;
        assert_eq!(stopped, after.stopped, "case {k}: stopped on one side only");
        if stopped {
            continue;
        }
        let dv: Vec<f64> = (0..sys.nrows())
            .map(|c| after.velocity[c] - before_v[c])
            .collect();
        let mags = scaled_magnitudes(&sys, &dv);
        let n = gamma(12.0 * nbf + 150.0);
        let tol_v: Vec<f64> = (0..nv)
            .map(|c| if c < sys.nrows() { kappa * n * mags[c] } else { 0.0 } + gamma(2.0) * after.velocity[c].abs() + 1e-15)
            .collect();
        for c in 0..nv {
            report.check(
                "velocity",
                k,
                &format!("{c}"),
                v[c],
                after.velocity[c],
                tol_v[c],
            );
        }
        // Joint displacements from the initial angles: q + dt v+, the f32 velocity's error
        // times dt, and the compensated sum's.
        for j in 0..nj {
            let cpu = after.joints[j] - q0[j];
            let tol = dt * tol_v[6 + j] + gamma(2.0) * (before_q[j] - q0[j]).abs() + 1e-15;
            report.check("joint displacement", k, &format!("{j}"), q[j], cpu, tol);
        }
        let base_step = (after.base_position - before_base).norm();
        let base_v_tol = tol_v[..6].iter().fold(0.0f64, |m, x| m.max(*x));
        for c in 0..3 {
            report.check(
                "base position",
                k,
                "",
                cont[c],
                after.base_position[c],
                gamma(8.0) * base_step
                    + gamma(2.0) * after.base_position.norm()
                    + base_v_tol * dt * (1.0 + l),
            );
        }
        let qa = after.base_attitude;
        for (c, x) in [qa.w - 1.0, qa.i, qa.j, qa.k].into_iter().enumerate() {
            report.check(
                "base attitude",
                k,
                &format!("{c}"),
                cont[3 + c],
                x,
                gamma(12.0) * (qa.i.abs() + qa.j.abs() + qa.k.abs() + 1e-6) + base_v_tol * dt,
            );
        }
        if let Some((p0, v0)) = before_target {
            // The target: its velocity changes by F dt / m with the contact force's error.
            let body = case.sim.model.target;
            let tol_v = tol_f * dt / body.mass;
            let t0 = case.packed.target0;
            for c in 0..3 {
                let disp = after.target_position[c] - t0[c];
                report.check(
                    "target position",
                    k,
                    "",
                    cont[7 + c],
                    disp,
                    gamma(4.0) * (disp.abs() + (p0[c] - t0[c]).abs()) + tol_v * dt + 1e-15,
                );
                report.check(
                    "target velocity",
                    k,
                    "",
                    cont[10 + c],
                    after.target_velocity[c],
                    tol_v + gamma(4.0) * v0[c].abs(),
                );
            }
        }
        // The applied force: the command (the controller stage's tolerance) minus its gain times
        // the end-of-step velocity.
        let gains = velocity_gain(case);
        let cmd_scale = max_abs(cmd.explicit[..nj].iter().copied())
            + gains * max_abs(before_v[6..].iter().copied()) * (1.0 + l);
        let tol_cmd = (stages::base_block_condition(&d) + cond * cond)
            * gamma(12.0 * nbf + 150.0)
            * cmd_scale;
        for j in 0..nj {
            let tol = tol_cmd
                + cmd.damping[j] * tol_v[6 + j]
                + gamma(4.0) * after.applied[j].abs()
                + 1e-12;
            report.check(
                "applied",
                k,
                &format!("joint {j}"),
                applied[j],
                after.applied[j],
                tol,
            );
        }
    }
    report.finish(&format!("step ({revolute} revolute)"));
}

#[test]
fn stage_step_matches_the_cpu() {
    step_stage(7, 0x57e9);
}

#[test]
fn stage_step_of_the_largest_arm_matches_the_cpu() {
    step_stage(MAX_REVOLUTE, 0x57ea);
}

// ---------------------------------------------------------------------------------------------
// The capture and schedule stages (shaders/capture.wgsl, shaders/schedule.wgsl) against their
// CPU twins (src/sim/capture.rs, src/control/schedule.rs).

/// GpuState.flags bits the capture keeps (shaders/common.wgsl).
const FLAG_WAS_HELD: u32 = 16;
const FLAG_CAPTURED: u32 = ffsweep::backend::gpu::layout::FLAG_CAPTURED;
const NO_STEP: u32 = ffsweep::backend::gpu::layout::NO_STEP;
const NEG_HUGE: f64 = ffsweep::backend::gpu::layout::NEG_HUGE as f64;

/// A random capture state on both sides of case `case`: the hold (running for one step less
/// than, exactly or one step more than the closing time, or a random time; or not held, with a
/// stale start the kernel must replace), and in about one case in three an earlier capture with
/// the grasped point stretched by up to 0.2 mm per axis from the EE centre and the target turned
/// by up to 0.3 rad since. Returns the residual D0 + Delta_cap + lever_cap of the f32 lever and
/// Delta the kernel holds (the CPU holds the lever alone).
fn random_capture_state(case: &mut Case, rng: &mut Rng) -> nalgebra::Vector3<f64> {
    use ffsweep::dynamics::spatial::Quat;
    use nalgebra::Vector3;
    let step = case.packed.state.step;
    let dt = case.sim.dt();
    let close = case.packed.instance.close_steps;
    let d = stages::data(case);
    let ee = stages::ee_point(case, &d);
    let g = &mut case.packed.state;
    let cs = &mut case.sim.state.capture;
    if rng.next() < 0.6 {
        let pick = rng.next();
        let elapsed = if pick < 0.25 {
            close.saturating_sub(1)
        } else if pick < 0.5 {
            close
        } else if pick < 0.65 {
            close + 1
        } else {
            rng.range(0.0, 2.0 * close as f64 + 2.0) as u32
        }
        .min(step);
        g.flags |= FLAG_WAS_HELD;
        g.held_since = step - elapsed;
        cs.was_held = 1.0;
        cs.held_since = (step - elapsed) as f64 * dt;
    } else {
        g.held_since = rng.range(0.0, step as f64) as u32;
    }
    // The target's turn (since the capture where there was one): a random axis, up to 0.3 rad.
    let axis = Vector3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.5).normalize();
    let angle = rng.range(0.0, 0.3);
    let q = [
        (0.5 * angle).cos() as f32,
        (axis.x * (0.5 * angle).sin()) as f32,
        (axis.y * (0.5 * angle).sin()) as f32,
        (axis.z * (0.5 * angle).sin()) as f32,
    ];
    g.target_turn = q;
    case.sim.state.target.orientation = Quat {
        w: q[0] as f64,
        x: q[1] as f64,
        y: q[2] as f64,
        z: q[3] as f64,
    }
    .normalized();
    let mut residual = Vector3::zeros();
    if rng.next() < 0.35 {
        let cap = step - rng.range(0.0, step.min(5000) as f64) as u32;
        g.flags |= FLAG_CAPTURED;
        case.packed.metrics.capture_step = cap;
        let t0 = Vector3::from(case.packed.target0);
        let delta_now = (case.sim.state.target.position - t0) - (ee - case.ee0);
        let d0 = t0 - case.ee0;
        for k in 0..3 {
            let delta_cap = (delta_now[k] - rng.range(-2e-4, 2e-4)) as f32;
            let lever_cap = (-(d0[k] + delta_cap as f64)) as f32;
            g.grasp_delta[k] = delta_cap;
            g.grasp_lever[k] = lever_cap;
            residual[k] = d0[k] + delta_cap as f64 + lever_cap as f64;
            cs.point[k] = lever_cap as f64;
        }
        cs.captured = 1.0;
        cs.time = cap as f64 * dt;
    }
    residual
}

#[test]
fn stage_capture_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let model = model_of(7);
    let paper = scenario_of(7);
    let mut rng = Rng(0xca97);
    let dt = paper.integrator.dt;
    let mut cases = Vec::new();
    let mut residuals = Vec::new();
    for k in 0..CASES {
        let mut s = paper.clone();
        s.capture.enabled = true;
        s.capture.grasp = k % 4 != 3;
        // Closing times on the step grid and between steps.
        s.capture.closing_time = if k % 2 == 0 {
            rng.range(1.0, 3000.0).floor() * dt
        } else {
            rng.range(0.01, 0.3)
        };
        s.capture.grasp_stiffness = rng.range(2e3, 3e4);
        s.capture.grasp_damping = rng.range(50.0, 400.0);
        let kind = [
            ControllerKind::ModelBased,
            ControllerKind::Prismatic,
            ControllerKind::Passive,
        ][k % 3];
        let mut case = stages::random_case(&model, &s, &mut rng, kind, k % 3 != 2);
        residuals.push(random_capture_state(&mut case, &mut rng));
        cases.push(case);
    }
    let out = run(gpu, 7, "test_capture", &cases, &[]);
    let mut report = Report::default();
    let nbf = 9.0;
    let (mut edges, mut captured_now, mut broke, mut grasped, mut held_edge) = (0, 0, 0, 0, 0);
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let l = length(&d, 9);
        let cpu = stages::capture_step(case);
        let (tol_gap, _) = contact_tolerances(case, &d);
        let c = stages::contact(case);
        let step = case.packed.state.step;
        let sim_dt = case.sim.dt();
        let mut o = Out { words, at: 0 };
        let held = o.f() != 0.0;
        let flags = o.u();
        let held_since = o.u();
        let capture_step = o.u();
        let lever = o.v(3);
        let delta = o.v(3);
        let separation = o.f();
        let on = o.f() != 0.0;
        let force = o.v(3);
        let grasp_lever = o.v(3);
        let pulled: Vec<f64> = (0..6)
            .map(|_| {
                let hi = o.f();
                let lo = o.f();
                hi - lo
            })
            .collect();
        let turned = o.v(4);
        if held != cpu.held {
            // Only at the contact's edge (the contact stage's gap tolerance).
            assert!(
                c.penetration.abs() <= tol_gap,
                "case {k}: held on one side only, penetration {:.3e}",
                c.penetration
            );
            edges += 1;
            continue;
        }
        // The hold and the capture: the same decisions, the same steps.
        assert_eq!(
            flags & FLAG_WAS_HELD != 0,
            cpu.state.was_held > 0.5,
            "case {k}: held"
        );
        assert_eq!(
            flags & FLAG_CAPTURED != 0,
            cpu.state.captured > 0.5,
            "case {k}: captured (step {step}, held since {held_since}, closing {} steps)",
            case.packed.instance.close_steps
        );
        if cpu.held {
            assert_eq!(held_since as f64 * sim_dt, cpu.state.held_since, "case {k}");
            let elapsed = step - held_since;
            let close = case.packed.instance.close_steps;
            if elapsed + 1 == close || elapsed == close {
                held_edge += 1;
            }
        }
        if cpu.state.captured > 0.5 {
            assert_eq!(capture_step as f64 * sim_dt, cpu.state.time, "case {k}");
        } else {
            assert_eq!(capture_step, NO_STEP, "case {k}");
        }
        let target0 = nalgebra::Vector3::from(case.packed.target0);
        let moved = (cpu.ee - case.ee0).norm() + (cpu.target - target0).norm();
        // Delta = dc_t - dc_e and d = D0 + Delta: the contact stage's f32 differences of
        // displacements (and, for d, the f32 rounding of D0), plus the sums' own rounding.
        let delta_cpu = (cpu.target - target0) - (cpu.ee - case.ee0);
        let tol_delta = gamma(6.0 * nbf + 20.0) * moved + df(l) + gamma(2.0) * delta_cpu.norm();
        if cpu.events.captured_now {
            captured_now += 1;
            let lever_cpu = cpu.ee - cpu.target;
            for i in 0..3 {
                report.check(
                    "lever at capture",
                    k,
                    &format!("{i}"),
                    lever[i],
                    lever_cpu[i],
                    tol_gap + tol_delta + gamma(2.0) * lever_cpu.norm(),
                );
                report.check(
                    "Delta at capture",
                    k,
                    &format!("{i}"),
                    delta[i],
                    delta_cpu[i],
                    tol_delta,
                );
            }
        }
        // The relative normal speed at a break: the EE's point velocity (the kinematics' twist
        // at the EE point, 6 nb + 20 roundings of the velocities' scale) against the target's
        // (exact inputs), along the f32 normal.
        let tw = d.twist[8];
        let target = &case.sim.state.target;
        let v_scale = tw.lin.norm()
            + tw.ang.norm() * (1.0 + l)
            + target.velocity.norm()
            + target.angular_velocity.norm();
        let tol_v = gamma(6.0 * nbf + 30.0) * v_scale;
        if cpu.events.broke {
            broke += 1;
            report.check(
                "separation speed",
                k,
                "",
                separation,
                cpu.events.normal_speed,
                tol_v,
            );
        } else {
            assert_eq!(
                separation, NEG_HUGE,
                "case {k}: no break, no separation speed"
            );
        }
        assert_eq!(on, cpu.on, "case {k}: grasp on one side only");
        let params = &case.sim.model.capture;
        let (kg, cg) = (params.stiffness, params.damping);
        let lever_cpu = cpu.point - cpu.target;
        let mut tol_force = f64::MIN_POSITIVE;
        let mut tol_lever = f64::MIN_POSITIVE;
        if on {
            grasped += 1;
            // The grasp: the stretch (Delta - Delta_cap) + (R - I) lever_cap. The GPU's lever
            // and Delta at capture are f32 roundings that the CPU's single lever does not have:
            // their residual D0 + Delta_cap + lever_cap is known exactly. Then Delta's error, the
            // turn's (a quaternion product, 12 roundings of |lever|, the f32 quaternion's norm
            // 1 +- 2u) and the sums'. The relative velocity: the EE's point velocity, and
            // w_t x lever with the lever's error. F = k_g stretch + c_g v_rel.
            let captured_before = !cpu.events.captured_now;
            let g = &case.packed.state;
            let delta_cap = nalgebra::Vector3::new(
                g.grasp_delta[0] as f64,
                g.grasp_delta[1] as f64,
                g.grasp_delta[2] as f64,
            );
            let residual = if captured_before {
                residuals[k].norm()
            } else {
                // Captured at this step: the lever and Delta the kernel just stored.
                tol_gap + tol_delta
            };
            let stretch = lever_cpu + cpu.target - cpu.ee;
            tol_lever = residual + gamma(14.0) * lever_cpu.norm();
            let tol_stretch = residual
                + tol_delta
                + gamma(14.0) * lever_cpu.norm()
                + gamma(3.0) * (delta_cpu.norm() + delta_cap.norm() + 2.0 * lever_cpu.norm());
            let w = target.angular_velocity;
            let v_rel = target.velocity + w.cross(&lever_cpu) - tw.lin - tw.ang.cross(&cpu.ee);
            let tol_vrel = tol_v + w.norm() * (tol_lever + gamma(4.0) * lever_cpu.norm());
            tol_force = kg * tol_stretch
                + cg * tol_vrel
                + gamma(3.0) * (kg * stretch.norm() + cg * v_rel.norm());
            for i in 0..3 {
                report.check(
                    "grasp force",
                    k,
                    &format!("{i}"),
                    force[i],
                    cpu.force[i],
                    tol_force,
                );
                report.check(
                    "grasp lever",
                    k,
                    &format!("{i}"),
                    grasp_lever[i],
                    lever_cpu[i],
                    tol_lever,
                );
            }
        }
        // The pull over one step, -F dt / m and lever x -F dt / I, into the compensated
        // velocities (their value hi - lo keeps the sum to about u^2).
        let body = &case.sim.model.target;
        let f_norm = cpu.force.norm();
        let tol_dv = (tol_force + gamma(4.0) * f_norm) * sim_dt / body.mass
            + U * U * cpu.velocity.norm()
            + 1e-30;
        let tol_dw = (lever_cpu.norm() * tol_force
            + tol_lever * f_norm
            + gamma(6.0) * lever_cpu.norm() * f_norm)
            * sim_dt
            / body.inertia
            + U * U * cpu.angular_velocity.norm()
            + 1e-30;
        for i in 0..3 {
            report.check(
                "target velocity after pull",
                k,
                &format!("{i}"),
                pulled[i],
                cpu.velocity[i],
                tol_dv,
            );
            report.check(
                "target rate after pull",
                k,
                &format!("{i}"),
                pulled[3 + i],
                cpu.angular_velocity[i],
                tol_dw,
            );
        }
        // The turn over one step from the kernel's turn before it (reset at a capture), at the
        // angular velocity after the pull (the kernel reads its hi part: u |w| more): the
        // rotation's half-angle terms and the product and normalisation, about 30 roundings.
        let q0 = if cpu.events.captured_now {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            case.packed.state.target_turn.map(|x| x as f64)
        };
        let q_ref = ffsweep::dynamics::spatial::Quat {
            w: q0[0],
            x: q0[1],
            y: q0[2],
            z: q0[3],
        };
        let q_cpu = stages::turn(&q_ref, &cpu.angular_velocity, sim_dt);
        let tol_q = gamma(30.0) + (tol_dw + U * cpu.angular_velocity.norm()) * sim_dt;
        for (i, x) in [q_cpu.w, q_cpu.x, q_cpu.y, q_cpu.z].into_iter().enumerate() {
            report.check("target turn", k, &format!("{i}"), turned[i], x, tol_q);
        }
    }
    eprintln!(
        "capture: {captured_now} captured at the step, {held_edge} held within a step of the closing time, {broke} breaks, {grasped} grasps, {edges} at the contact's edge (skipped)"
    );
    assert!(captured_now >= 8 && held_edge >= 8 && broke >= 8 && grasped >= 20);
    assert!(edges <= 3);
    report.finish("capture");
}

/// The f32 `n` ulps above `x` (below for n < 0), for x != 0.
fn ulps_above(x: f32, n: i32) -> f32 {
    let step = if x > 0.0 { n } else { -n };
    f32::from_bits((x.to_bits() as i32 + step) as u32)
}

/// How a schedule case places each phase's trigger against its step: `Some(o)` where it is due
/// from step + o (time and capture triggers) or its gap threshold is o ulps from the gap.
struct ScheduleSetup {
    gap: f32,
    /// Per phase: the trigger kind (1 time, 2 gap, 3 capture) and its offset.
    phases: Vec<(u32, i64)>,
}

/// A random schedule of 1 to 4 phases around a random step (time triggers due one step
/// before, at, one step after or far from it, on and off the step grid; gap thresholds 1 ulp
/// under, at, over the gap or far from it; capture triggers likewise after a capture, or with no
/// capture), and a random schedule state on both sides: some phases already fired, each gain
/// in a ramp at its start, middle, last step, end or past it, or at rest.
fn schedule_case(
    model: &Arc<RobotModel>,
    paper: &Scenario,
    rng: &mut Rng,
    k: usize,
) -> (Case, ScheduleSetup) {
    use ffsweep::sim::scenario::{Phase, Trigger};
    let dt = paper.integrator.dt;
    let step = rng.range(4000.0, 150_000.0) as u32;
    let mut s = paper.clone();
    s.capture.enabled = true;
    let kind = [
        ControllerKind::ModelBased,
        ControllerKind::Prismatic,
        ControllerKind::Passive,
    ][k % 3];
    if kind == ControllerKind::Prismatic && rng.next() < 0.5 {
        s.slider.force_sensor = true;
        s.slider.mass = Some(rng.range(2.0, 8.0));
    }
    let captured = rng.next() < 0.6;
    let cap = step - rng.range(0.0, 3000.0) as u32;
    let offset = |rng: &mut Rng| {
        let pick = rng.next();
        if pick < 0.25 {
            -1
        } else if pick < 0.5 {
            0
        } else if pick < 0.75 {
            1
        } else {
            rng.range(-3000.0, 3000.0) as i64
        }
    };
    let gap = rng.f32_range(-1e-3, 3e-3);
    let n_phases = 1 + (rng.next() * 4.0) as usize;
    let mut phases = Vec::new();
    for _ in 0..n_phases {
        let pick = rng.next();
        let o = offset(rng);
        let mut p;
        if pick < 0.4 {
            p = Phase::new(Trigger::Time);
            let n = (step as i64 + o).max(0) as f64;
            // On the step grid, or half a step after it (due one step later).
            let off_grid = rng.next() < 0.3;
            p.at = Some(if off_grid {
                (n - 0.5).max(0.0) * dt
            } else {
                n * dt
            });
            phases.push((1, o));
        } else if pick < 0.7 {
            p = Phase::new(Trigger::Gap);
            // Due at the gap's value and one ulp under it (o = -1, 0), not one ulp over it.
            let threshold = if o.abs() <= 1 {
                ulps_above(gap, -o as i32)
            } else {
                gap - o as f32 * 1e-7
            };
            p.gap = Some(threshold as f64);
            phases.push((2, o));
        } else {
            p = Phase::new(Trigger::Capture);
            let n = ((step - cap) as i64 + o).max(0);
            p.delay = n as f64 * dt;
            phases.push((3, o));
        }
        p.ramp = if rng.next() < 0.3 {
            0.0
        } else {
            rng.range(0.001, 0.5)
        };
        let mut named = false;
        while !named {
            if rng.next() < 0.5 {
                // About one in six a held setpoint (the slider's position at the trigger).
                let v = rng.range(-0.03, 0.03);
                p.setpoint = Some(if v > 0.02 {
                    ffsweep::sim::scenario::Setpoint::Hold
                } else {
                    ffsweep::sim::scenario::Setpoint::Value(v)
                });
                named = true;
            }
            if rng.next() < 0.5 {
                p.stiffness = Some(rng.range(5.0, 500.0));
                named = true;
            }
            if rng.next() < 0.4 {
                p.damping = Some(rng.range(50.0, 1500.0));
                named = true;
            }
            if s.slider.force_sensor && rng.next() < 0.5 {
                p.mass = Some(rng.range(1.0, 10.0));
                named = true;
            }
            if rng.next() < 0.4 {
                p.mass_scale = Some(rng.range(0.3, 3.0));
                named = true;
            }
            if rng.next() < 0.4 {
                p.damping_scale = Some(rng.range(0.3, 3.0));
                named = true;
            }
            if rng.next() < 0.4 {
                p.stiffness_scale = Some(rng.range(0.3, 3.0));
                named = true;
            }
        }
        s.schedule.push(p);
    }
    let mut case = stages::random_case(model, &s, rng, kind, k % 3 != 2);
    // The step of the case, on both sides.
    case.packed.state.step = step;
    case.sim.clock.step_index = step as u64;
    // The capture trigger's delay in whole steps on the kernel (DEVIATIONS): the CPU's delay is
    // put half a step under it, so that its comparison of times decides as the kernel's of steps.
    let sched = &mut case.sim.model.schedule;
    for j in 0..n_phases {
        if sched.on_capture[j] > 0.5 && sched.delay[j] > 0.0 {
            sched.delay[j] -= 0.5 * dt;
        }
    }
    if captured {
        case.packed.state.flags |= FLAG_CAPTURED;
        case.packed.metrics.capture_step = cap;
        case.sim.state.capture.captured = 1.0;
        case.sim.state.capture.time = cap as f64 * dt;
    }
    // The schedule's state.
    let next = if rng.next() < 0.5 {
        0
    } else {
        (rng.next() * (n_phases + 1) as f64) as usize
    };
    let g = &mut case.packed.state;
    let st = &mut case.sim.state.schedule;
    g.phase_next = next as u32;
    st.next = next as f64;
    for j in 0..next {
        let fired = step - rng.range(0.0, 4000.0) as u32;
        case.packed.metrics.phase_step[j] = fired;
        st.fired_at[j] = fired as f64 * dt;
    }
    let ranges = [
        (-0.03, 0.03),
        (5.0, 500.0),
        (50.0, 1500.0),
        (1.0, 10.0),
        (0.3, 3.0),
        (0.3, 3.0),
        (0.3, 3.0),
    ];
    for (gi, (lo, hi)) in ranges.into_iter().enumerate() {
        if rng.next() < 0.3 {
            continue;
        }
        let from = rng.f32_range(lo, hi);
        let to = rng.f32_range(lo, hi);
        let (duration, start) = if rng.next() < 0.15 {
            (0.0f32, step - rng.range(0.0, 4000.0) as u32)
        } else {
            let m = rng.range(10.0, 5000.0) as u32;
            let d = (m as f64 * dt) as f32;
            let pick = rng.next();
            let elapsed = if pick < 0.2 {
                0
            } else if pick < 0.4 {
                m / 2
            } else if pick < 0.55 {
                m - 1
            } else if pick < 0.7 {
                m
            } else if pick < 0.8 {
                m + 1
            } else {
                rng.range(0.0, 2.0 * m as f64) as u32
            };
            (d, step - elapsed.min(step))
        };
        g.ramp_from[gi] = from;
        g.ramp_to[gi] = to;
        g.ramp_start[gi] = start;
        g.ramp_duration[gi] = duration;
        st.from[gi] = from as f64;
        st.to[gi] = to as f64;
        st.start[gi] = start as f64 * dt;
        st.duration[gi] = duration as f64;
    }
    (case, ScheduleSetup { gap, phases })
}

#[test]
fn stage_schedule_matches_the_cpu() {
    use ffsweep::control::schedule::{
        DAMPING_SCALE, MASS, MASS_SCALE, N_GAINS, SETPOINT, STIFFNESS_SCALE,
    };
    let Some(gpu) = gpu() else { return };
    let model = model_of(7);
    let paper = scenario_of(7);
    let mut rng = Rng(0x5c4e);
    let built: Vec<(Case, ScheduleSetup)> = (0..CASES)
        .map(|k| schedule_case(&model, &paper, &mut rng, k))
        .collect();
    let input: Vec<u32> = built
        .iter()
        .flat_map(|(_, s)| [s.gap.to_bits(), 0, 0, 0, 0, 0, 0, 0])
        .collect();
    let (cases, setups): (Vec<Case>, Vec<ScheduleSetup>) = built.into_iter().unzip();
    let out = run(gpu, 7, "test_schedule", &cases, &input);
    let mut report = Report::default();
    // fired[kind][0: fired now, 1: armed and not due]
    let mut fired = [[0usize; 2]; 4];
    let mut edge_fired = 0;
    let mut edge_waiting = 0;
    let (mut at_start, mut mid, mut at_end) = (0, 0, 0);
    for (k, ((case, setup), words)) in cases.iter().zip(&setups).zip(&out).enumerate() {
        let dt = case.sim.dt();
        let (st, gains) = stages::schedule_step(case, setup.gap as f64);
        let before = &case.sim.state.schedule;
        let t = case.sim.time();
        let mut o = Out { words, at: 0 };
        assert_eq!(o.u(), st.next as u32, "case {k}: the next phase");
        for j in 0..4 {
            let s = o.u();
            if st.fired_at[j].is_nan() {
                assert_eq!(s, NO_STEP, "case {k}: phase {j} fired on the GPU only");
            } else {
                assert_eq!(s as f64 * dt, st.fired_at[j], "case {k}: phase {j}'s step");
            }
        }
        // Which phases this step fired or kept waiting (armed: the first not fired).
        for (j, (kind, off)) in setup.phases.iter().enumerate() {
            let now = before.fired_at[j].is_nan() && st.fired_at[j] == t;
            let armed_waiting = j == st.next as usize;
            if now {
                fired[*kind as usize][0] += 1;
                edge_fired += (*off == 0) as usize;
            } else if armed_waiting {
                fired[*kind as usize][1] += 1;
                edge_waiting += (*off == 1) as usize;
            }
        }
        // Each gain: value = from + (to - from) s(u), u = (step - start) dt / d, its rate
        // (to - from) s'(u) / d. u carries 4 roundings (the step count is exact; dt and d are
        // f32 roundings; a product and a quotient), s(u) = u^3 (10 - 15 u + 6 u^2) 7 roundings
        // of terms up to 31 (|s'| <= 1.875 times u's error), the value 2 more of |from| +
        // |span|: |span| (7 * 31 + 1.875 * 4) u + gamma(2) (|from| + |span|) = gamma(226) |span|
        // + gamma(2) (|from| + |span|). s'(u) = 30 u^2 (1 - 2 u + u^2): 6 roundings of terms up
        // to 120 and |s''| <= 5.8 times u's error, then the product and the quotient:
        // |span| / d (6 * 120 + 5.8 * 4 + 2) u. A ramp restarted at this step starts from the
        // old ramp's value (its own tolerance, twice: from and span) towards the phase's new
        // value (an f32 rounding); where phases restart it twice at one step, the second starts
        // from the first's new value (a step: its f32 rounding too). A ramp's from and to are
        // f32 roundings of the CPU's (the initial values, the phases' values).
        let mut tol_value = [0.0f64; N_GAINS];
        for gi in 0..N_GAINS {
            let from = o.f();
            let to = o.f();
            let start = o.u();
            let duration = o.f();
            let restarted = st.start[gi] == t;
            let e_from = if restarted {
                let span = before.to[gi] - before.from[gi];
                let sched = &case.sim.model.schedule;
                let largest_new = (0..4)
                    .map(|j| sched.values[j][gi])
                    .filter(|v| !v.is_nan())
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                gamma(226.0) * span.abs()
                    + gamma(2.0) * (before.from[gi].abs() + span.abs())
                    + U * largest_new
            } else {
                0.0
            };
            assert_eq!(
                start as f64 * dt,
                st.start[gi],
                "case {k}: gain {gi}'s start"
            );
            report.check(
                "ramp duration",
                k,
                &format!("gain {gi}"),
                duration,
                st.duration[gi],
                U * st.duration[gi] + f64::MIN_POSITIVE,
            );
            report.check(
                "ramp from",
                k,
                &format!("gain {gi}"),
                from,
                st.from[gi],
                e_from + U * st.from[gi].abs() + f64::MIN_POSITIVE,
            );
            report.check(
                "ramp to",
                k,
                &format!("gain {gi}"),
                to,
                st.to[gi],
                U * st.to[gi].abs() + f64::MIN_POSITIVE,
            );
            let span = (st.to[gi] - st.from[gi]).abs();
            tol_value[gi] = gamma(226.0) * span
                + gamma(2.0) * (st.from[gi].abs() + span)
                + 2.0 * (e_from + U * st.from[gi].abs())
                + U * st.to[gi].abs()
                + f64::MIN_POSITIVE;
            if st.duration[gi] > 0.0 {
                let u = (t - st.start[gi]) / st.duration[gi];
                if u <= 1e-12 {
                    at_start += 1;
                } else if u < 1.0 - 1e-9 {
                    mid += 1;
                } else {
                    at_end += 1;
                }
            }
        }
        let values = o.v(N_GAINS);
        for gi in 0..N_GAINS {
            report.check(
                "gain value",
                k,
                &format!("gain {gi}"),
                values[gi],
                gains.value[gi],
                tol_value[gi],
            );
        }
        let d0 = st.duration[SETPOINT];
        let tol_rate = if d0 > 0.0 {
            let span = (st.to[SETPOINT] - st.from[SETPOINT]).abs();
            span / d0 * (6.0 * 120.0 + 5.8 * 4.0 + 2.0) * U * 1.01
                + 1.875 * (tol_value[SETPOINT] - gamma(226.0) * span) / d0
        } else {
            f64::MIN_POSITIVE
        };
        report.check("setpoint rate", k, "", o.f(), gains.setpoint_rate, tol_rate);
        // The controllers' parameters from the gains (prismatic.rs, model_based.rs): the
        // setpoint, its rate, E and D as they are; the sensor ratio m_s / Md times Md0 / Md and
        // the model-based factors Md0_s / Md_s, D_s / D0_s, E_s / E0_s (a quotient and a
        // product more, and the gain's error relative to it).
        let setpoint = o.f();
        let rate = o.f();
        let e = o.f();
        let dd = o.f();
        report.check(
            "prismatic setpoint",
            k,
            "",
            setpoint,
            gains.value[SETPOINT],
            tol_value[SETPOINT],
        );
        report.check(
            "prismatic setpoint rate",
            k,
            "",
            rate,
            gains.setpoint_rate,
            tol_rate,
        );
        report.check("prismatic E", k, "", e, gains.value[1], tol_value[1]);
        report.check("prismatic D", k, "", dd, gains.value[2], tol_value[2]);
        let control = &case.sim.model.control;
        let sensor = o.f();
        if case.packed.instance.has_sensor != 0 {
            let cpu = control.sensor_ratio * (control.initial_virtual_mass / gains.value[MASS]);
            report.check(
                "sensor ratio",
                k,
                "",
                sensor,
                cpu,
                cpu.abs() * (gamma(4.0) + tol_value[MASS] / gains.value[MASS].abs()),
            );
        } else {
            assert_eq!(sensor, 0.0, "case {k}: no sensor");
        }
        let initial = &control.initial_scales;
        let factors = [
            (initial[0] / gains.value[MASS_SCALE], MASS_SCALE),
            (gains.value[DAMPING_SCALE] / initial[1], DAMPING_SCALE),
            (gains.value[STIFFNESS_SCALE] / initial[2], STIFFNESS_SCALE),
        ];
        for (i, (cpu, gi)) in factors.into_iter().enumerate() {
            report.check(
                "model-based factor",
                k,
                &format!("{i}"),
                o.f(),
                cpu,
                cpu.abs() * (gamma(3.0) + tol_value[gi] / gains.value[gi].abs()),
            );
        }
    }
    eprintln!(
        "schedule: fired now / armed and waiting: time {:?}, gap {:?}, capture {:?}; {edge_fired} fired at their threshold, {edge_waiting} waiting one step or ulp short of it; ramps at their start {at_start}, inside {mid}, at or past their end {at_end}",
        fired[1], fired[2], fired[3]
    );
    for kind in 1..4 {
        assert!(fired[kind][0] >= 8 && fired[kind][1] >= 5, "{fired:?}");
    }
    assert!(edge_fired >= 8 && edge_waiting >= 5);
    assert!(at_start >= 20 && mid >= 20 && at_end >= 20);
    report.finish("schedule");
}

// ---------------------------------------------------------------------------------------------
// The sensor and actuator stages (shaders/noise.wgsl, shaders/sensors.wgsl,
// shaders/actuators.wgsl) against their CPU twins (src/sim/noise.rs, src/sim/sensors.rs,
// src/sim/actuators.rs and the limited solve of src/sim/integrator.rs).
//
// The f32 builtins' accuracy these tolerances take: +, -, * correctly rounded and / within
// 2.5 ulp (WGSL's requirements); log within 2^-21 absolute on [0.5, 2] and 3 ulp elsewhere
// (WGSL's); sqrt within 4.5 ulp (WGSL's: 1 / inverseSqrt, 2 + 2.5 ulp); sin and cos within
// 2^-21 absolute. The last is tighter than WGSL's guarantee for the builtins (2^-11 on
// [-pi, pi]), so the kernel calls its own (shaders/mathf.wgsl), which hold 2^-23 absolute and,
// for small angles, 2^-23 relative on any device (mathf_sin_cos_and_atan2_are_within_their_bounds
// below measures it); every stage test above takes the same bounds.

use ffsweep::sim::noise::{self, NoiseStream};
use ffsweep::sim::sensors::{measure, SensorParams, SensorState};

/// log's absolute error on [0.5, 2], its ulps elsewhere; sqrt's ulps; sin's and cos's absolute
/// error (see above).
const LOG_ABS: f64 = 4.76837158203125e-7; // 2^-21
const LOG_ULPS: f64 = 3.0;
const SQRT_ULPS: f64 = 4.5;
const TRIG_ABS: f64 = 4.76837158203125e-7; // 2^-21

/// The spacing of f32 numbers at |x| (the smallest normal's at 0).
fn ulp32(x: f64) -> f64 {
    let a = (x.abs() as f32).max(f32::MIN_POSITIVE);
    (f32::from_bits(a.to_bits() + 1) - a) as f64
}

/// The GPU's uniform of a word ((top 24 bits + 1/2) 2^-24 in f32: exact here, the shader's +
/// and * being correctly rounded).
fn gpu_uniform(word: u32) -> f64 {
    (((word >> 8) as f32 + 0.5f32) * (1.0f32 / 16_777_216.0)) as f64
}

/// Bounds on |z_gpu - z_cpu| for the normal pair of the words (w1, w2): the CPU's f64 pair
/// from its 32-bit uniforms against the pair at the GPU's 24-bit ones (evaluated here in f64:
/// the uniforms' own difference), plus the f32 evaluation of Box-Muller at the GPU's uniforms:
/// log (LOG_ABS or LOG_ULPS) through -2 x (exact) and sqrt (SQRT_ULPS) into the radius, the
/// angle's f32 product (its error computed exactly here) and cos/sin (TRIG_ABS), the final
/// product's rounding.
fn normal_tolerance(w1: u32, w2: u32) -> [f64; 2] {
    use std::f64::consts::TAU;
    let (u1g, u2g) = (gpu_uniform(w1), gpu_uniform(w2));
    let scale = 1.0 / 4_294_967_296.0;
    let (u1c, u2c) = ((w1 as f64 + 0.5) * scale, (w2 as f64 + 0.5) * scale);
    let pair = |u1: f64, u2: f64| {
        let r = (-2.0 * u1.ln()).sqrt();
        [r * (TAU * u2).cos(), r * (TAU * u2).sin()]
    };
    let (zg, zc) = (pair(u1g, u2g), pair(u1c, u2c));
    let l = u1g.ln();
    let dlog = if u1g >= 0.5 {
        LOG_ABS
    } else {
        LOG_ULPS * ulp32(l)
    };
    let (a, da) = (-2.0 * l, 2.0 * dlog);
    let r = a.sqrt();
    let dr = da / (r + (a - da).max(0.0).sqrt()) + SQRT_ULPS * ulp32(r + da.sqrt());
    // The shader's constant 6.283185307179586 as f32 is TAU's f32.
    let angle32 = (std::f32::consts::TAU * u2g as f32) as f64;
    let dtrig = TRIG_ABS + (angle32 - TAU * u2g).abs();
    let trig = [(TAU * u2g).cos().abs(), (TAU * u2g).sin().abs()];
    [0, 1].map(|i| {
        (zg[i] - zc[i]).abs()
            + dr * (trig[i] + dtrig)
            + r * dtrig
            + 0.5 * ulp32(zg[i].abs() + dr + r * dtrig)
            + 1e-15
    })
}

#[test]
fn noise_streams_are_bit_identical_on_cpu_and_gpu() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(0x9e37);
    // Random triples, and every combination of the edges: seed and index words at 0 and
    // 2^32 - 1 (the key schedule's and the 64-bit index's carries between words), the channels
    // of the sensors' first and last components and the largest.
    let mut triples: Vec<(u64, u32, u64)> = (0..2000)
        .map(|k| {
            let seed = (rng.next() * u64::MAX as f64) as u64;
            let channel = (rng.next() * 64.0) as u32;
            let index = if k % 2 == 0 {
                (rng.next() * 1e6) as u64
            } else {
                (rng.next() * u64::MAX as f64) as u64
            };
            (seed, channel, index)
        })
        .collect();
    for seed in [0, u64::MAX, 0xffff_ffff, 1 << 32, 0xffff_ffff_0000_0000] {
        for channel in [0, 15, 47, u32::MAX] {
            for index in [0, 0xffff_ffff, 1 << 32, u64::MAX, u64::MAX - 1] {
                triples.push((seed, channel, index));
            }
        }
    }
    let n = triples.len();
    let input: Vec<u32> = triples
        .iter()
        .flat_map(|(s, c, i)| {
            [
                *s as u32,
                (*s >> 32) as u32,
                *c,
                *i as u32,
                (*i >> 32) as u32,
                0,
                0,
                0,
            ]
        })
        .collect();
    // One case per triple (the noise entry point reads no instance).
    let cases: Vec<_> = {
        let one = cases(7, 1, 1).remove(0);
        (0..n).map(|_| one.packed.clone()).collect()
    };
    let out = gpu.run_stage_test(7, "test_noise", &cases, &input).unwrap();
    let mut report = Report::default();
    for (k, ((seed, channel, index), words)) in triples.iter().zip(&out).enumerate() {
        let mut cpu = NoiseStream::new(*seed, *channel, *index);
        let mut o = Out { words, at: 0 };
        let cpu_words: Vec<u32> = (0..8).map(|_| cpu.next_u32()).collect();
        for (w, c) in cpu_words.iter().enumerate() {
            assert_eq!(o.u(), *c, "word {w} of ({seed}, {channel}, {index})");
        }
        let (z0, z1) = NoiseStream::new(*seed, *channel, *index).normal_pair();
        let tol = normal_tolerance(cpu_words[0], cpu_words[1]);
        let what = format!("({seed}, {channel}, {index})");
        report.check("normal 0 (cos)", k, &what, o.f(), z0, tol[0]);
        report.check("normal 1 (sin)", k, &what, o.f(), z1, tol[1]);
        // The four normals of noise group `channel` (its channels 4 channel .. 4 channel + 3):
        // words 0 and 1, then 2 and 3, of block 0.
        let group = noise::instance_group_normals(*seed, *channel, *index);
        for slot in 0..4u32 {
            let z = group[slot as usize];
            let (a, b) = (2 * (slot / 2) as usize, 2 * (slot / 2) as usize + 1);
            let tol = normal_tolerance(cpu_words[a], cpu_words[b])[(slot % 2) as usize];
            report.check("group normal", k, &what, o.f(), z, tol);
        }
    }
    eprintln!("{n} streams: 8 words each bit-identical");
    report.finish("noise");
}

/// f32's unit roundoff squared: the double-f32 pairs' relative precision.
const U2: f64 = U * U;
/// f64's unit roundoff.
const U64: f64 = 1.1102230246251565e-16; // 2^-53

/// The sensor parameters of an encoder with resolution `resolution` alone (no noise, ideal
/// rates, no filters).
fn encoder_only(resolution: f64) -> SensorParams {
    SensorParams {
        on: 1.0,
        joint_noise: 0.0,
        joint_resolution: resolution,
        slider_noise: 0.0,
        slider_resolution: 0.0,
        noisy_rates: 0.0,
        difference_rates: 0.0,
        joint_rate_noise: 0.0,
        slider_rate_noise: 0.0,
        rate_filter: 1.0,
        period: 1.0,
        force_noise: 0.0,
        torque_noise: 0.0,
        bias: [0.0; 6],
        force_filter: 1.0,
        attitude_noise: 0.0,
        rate_noise: 0.0,
    }
}

/// The CPU's measurement of a revolute joint at angle `x` through an encoder of resolution
/// `resolution` (crate::sim::sensors::measure).
fn cpu_quantised(template: &ffsweep::dynamics::RobotState, x: f64, resolution: f64) -> f64 {
    let mut truth = *template;
    truth.joint_positions[0] = x;
    let mut memory = SensorState::default();
    let zero = nalgebra::Vector6::zeros();
    let m = measure(
        &encoder_only(resolution),
        &mut memory,
        &truth,
        &zero,
        1,
        1,
        true,
        &mut |_| unreachable!("no noise"),
    );
    m.state.joint_positions[0]
}

/// The guard band of the quantiser's rounding decision at angle `x` (q0 the initial angle,
/// `change` the state's change): the GPU's double-f32 remainder minus half a step carries the
/// double-f32 sums' errors (the angle q0 + change, k res, their difference and the half step's:
/// 16 roundings of 2^-48 of the terms; the resolution's own pair is within 2^-48 of it), and
/// the CPU's x / res is rounded in f64.
fn quantiser_band(x: f64, q0: f64, change: f64) -> f64 {
    16.0 * U2 * (q0.abs() + change.abs() + x.abs()) + 4.0 * U64 * x.abs()
}

/// The quantised value's error where both sides take the same multiple: the double-f32 sums
/// and the representation of q0 and res in two f32 each (2^-48 of the terms), and the CPU's
/// f64 product and difference.
fn quantised_tolerance(x: f64, q0: f64) -> f64 {
    16.0 * U2 * (q0.abs() + x.abs()) + 4.0 * U64 * x.abs() + f64::MIN_POSITIVE
}

/// The distance of `x` from the nearest rounding threshold (k + 1/2) res.
fn threshold_distance(x: f64, res: f64) -> f64 {
    let f = x / res - (x / res).floor();
    (f - 0.5).abs() * res
}

#[test]
fn stage_quantise_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let n = 1200;
    let mut rng = Rng(0x9a47);
    let template = cases(7, 1, 1).remove(0).sim.state.robot;
    // (q0, change as (hi, lo), res): encoders (resolutions 1e-4 to 0.1 deg, angles within
    // +-3 rad) and slider sensors (1e-7 to 1e-4 m, positions within 0.1 m); in half the cases
    // the angle placed at a relative distance of 1e-15 to 1e-1 of a step from a threshold.
    let mut rows = Vec::new();
    for k in 0..n {
        let slider = k % 4 == 3;
        let (q0, res) = if slider {
            (rng.range(-0.1, 0.1), 10f64.powf(rng.range(-7.0, -4.0)))
        } else {
            (
                rng.range(-3.0, 3.0),
                10f64.powf(rng.range(-4.0, -1.0)).to_radians(),
            )
        };
        let q0_hi = q0 as f32;
        let q0_lo = (q0 - q0_hi as f64) as f32;
        let res_hi = res as f32;
        let res_lo = (res - res_hi as f64) as f32;
        let reach = if slider { 0.02 } else { 0.05 };
        let (hi, lo) = if k % 2 == 0 {
            let hi = rng.f32_range(-reach, reach);
            let lo = (rng.range(-0.5, 0.5) * ulp32(hi as f64)) as f32;
            (hi, lo)
        } else {
            let x0 = q0 + rng.range(-reach, reach);
            let side = if rng.next() < 0.5 { -1.0 } else { 1.0 };
            let delta = side * 10f64.powf(rng.range(-15.0, -1.0));
            let target = ((x0 / res).floor() + 0.5 + delta) * res;
            let value = target - q0;
            let hi = value as f32;
            let lo = (hi as f64 - value) as f32;
            (hi, lo)
        };
        rows.push((q0, q0_hi, q0_lo, res, res_hi, res_lo, hi, lo));
    }
    let input: Vec<u32> = rows
        .iter()
        .flat_map(|r| {
            [
                r.6.to_bits(),
                r.7.to_bits(),
                r.1.to_bits(),
                r.2.to_bits(),
                r.4.to_bits(),
                r.5.to_bits(),
                0,
                0,
            ]
        })
        .collect();
    let cases: Vec<_> = {
        let one = cases(7, 1, 1).remove(0);
        (0..n).map(|_| one.packed.clone()).collect()
    };
    let out = gpu
        .run_stage_test(7, "test_quantise", &cases, &input)
        .unwrap();
    let mut report = Report::default();
    let (mut in_band, mut differ, mut near) = (0, 0, 0);
    for (k, (r, words)) in rows.iter().zip(&out).enumerate() {
        let &(q0, q0_hi, q0_lo, res, _, res_lo, hi, lo) = r;
        // The CPU's angle: its q0 plus the state's change (the GPU's initial angle is q0 to
        // 2^-48; that difference is in the band and the tolerance).
        let change = hi as f64 - lo as f64;
        let x = q0 + change;
        let cpu = cpu_quantised(&template, x, res) - q0;
        let mut o = Out { words, at: 0 };
        let gpu_value = o.f() - o.f();
        let q0_err = (q0_hi as f64 + q0_lo as f64 - q0).abs();
        let band = quantiser_band(x, q0, change) + q0_err;
        let tol = quantised_tolerance(x, q0) + q0_err;
        let distance = threshold_distance(x, res);
        if distance < 1e-3 * res {
            near += 1;
        }
        let what = format!("x {x:.17e} res {res:.6e} threshold at {distance:.3e} (q0 {q0:e}, change ({hi:e}, {lo:e}), res ({:e}, {res_lo:e}), gpu ({:e}, {:e}))", r.4, f32::from_bits(words[0]), f32::from_bits(words[1]));
        if distance <= band {
            in_band += 1;
            let steps = ((gpu_value - cpu) / res).round();
            assert!(
                steps.abs() <= 1.0,
                "case {k} ({what}): {steps} steps apart inside the band {band:.3e}"
            );
            if steps != 0.0 {
                differ += 1;
            }
            report.check(
                "value (in the band)",
                k,
                &what,
                gpu_value - steps * res,
                cpu,
                tol + U64 * res,
            );
        } else {
            report.check("value", k, &what, gpu_value, cpu, tol);
        }
    }
    eprintln!(
        "quantise: {n} cases, {near} within 1e-3 steps of a threshold, {in_band} inside the guard band, {differ} of them one step apart"
    );
    assert!(near >= n / 4, "too few cases near a threshold: {near}");
    report.finish("quantise");
}

/// A random sensors section: each noise off in a third of the cases, the velocity mode and the
/// rate filter from `k` (each of the three modes with and without the low-pass), the F/T
/// low-pass in half the cases, resolutions in half.
fn random_sensors(rng: &mut Rng, k: usize) -> ffsweep::sim::scenario_capture::SensorsSection {
    use ffsweep::sim::scenario_capture::{SensorsSection, VelocityMode};
    let mut maybe = |lo: f64, hi: f64| {
        if rng.next() < 1.0 / 3.0 {
            0.0
        } else {
            rng.range(lo, hi)
        }
    };
    let mut s = SensorsSection {
        joint_noise_deg: maybe(0.005, 0.1),
        slider_noise: maybe(1e-6, 1e-4),
        joint_rate_noise_deg_s: maybe(0.05, 0.5),
        slider_rate_noise: maybe(1e-4, 1e-3),
        force_noise: maybe(0.1, 1.0),
        torque_noise: maybe(0.01, 0.1),
        attitude_noise_deg: maybe(1e-4, 0.05),
        rate_noise_deg_s: maybe(1e-3, 0.01),
        ..Default::default()
    };
    s.velocity = [
        VelocityMode::Ideal,
        VelocityMode::Noisy,
        VelocityMode::Difference,
    ][k % 3];
    s.rate_cutoff_hz = if (k / 3).is_multiple_of(2) {
        0.0
    } else {
        rng.range(5.0, 100.0)
    };
    if rng.next() < 0.5 {
        s.joint_resolution_deg = 10f64.powf(rng.range(-4.0, -1.5));
        s.slider_resolution = 10f64.powf(rng.range(-7.0, -5.0));
    }
    if rng.next() < 0.5 {
        s.force_cutoff_hz = rng.range(5.0, 100.0);
    }
    for c in 0..3 {
        s.force_bias[c] = rng.range(-1.0, 1.0);
        s.torque_bias[c] = rng.range(-0.1, 0.1);
    }
    s
}

#[test]
fn stage_sense_matches_the_cpu() {
    use ffsweep::sim::sensors::channel;
    let Some(gpu) = gpu() else { return };
    let model = model_of(7);
    let paper = scenario_of(7);
    let mut rng = Rng(0x5e45);
    let n = 144;
    let mut cases = Vec::new();
    let mut inputs = Vec::new();
    let mut memories = Vec::new();
    for k in 0..n {
        let mut s = paper.clone();
        s.sensors = random_sensors(&mut rng, k);
        let kind = [
            ControllerKind::Prismatic,
            ControllerKind::ModelBased,
            ControllerKind::Passive,
        ][(k / 6) % 3];
        let mut case = stages::random_case(&model, &s, &mut rng, kind, k % 2 == 0);
        let seed = (rng.next() * u64::MAX as f64) as u64;
        case.sim.clock.noise_seed = seed;
        case.packed.instance.noise_seed_lo = seed as u32;
        case.packed.instance.noise_seed_hi = (seed >> 32) as u32;
        let nj = case.sim.robot.n_joints();
        let period = case.sim.model.sensors.period;
        let q0 = case.packed.q0;
        // The state's low words, and the sensors' memory on both sides.
        let started = rng.next() < 0.75;
        let mut memory = SensorState {
            started: if started { 1.0 } else { 0.0 },
            ..Default::default()
        };
        let g = &mut case.packed.state;
        g.sensed_started = started as u32;
        for j in 0..nj {
            let lo = (rng.range(-0.5, 0.5) * ulp32(g.q_hi[j] as f64)) as f32;
            g.q_lo[j] = lo;
            case.sim.state.robot.joint_positions[j] -= lo as f64;
            let rate = case.sim.state.robot.velocity[6 + j];
            let ph = (g.q_hi[j] as f64 - rate * period * rng.range(0.5, 1.5)) as f32;
            let pl = (rng.range(-0.5, 0.5) * ulp32(ph as f64)) as f32;
            g.sensed_previous_hi[j] = ph;
            g.sensed_previous_lo[j] = pl;
            memory.previous[j] = q0[j] + (ph as f64 - pl as f64);
            let reach = if j == nj - 1 { 0.01 } else { 0.3 };
            let y0 = rng.f32_range(-reach, reach);
            g.sensed_rates[j] = y0;
            memory.rates[j] = y0 as f64;
        }
        for c in 0..6 {
            let reach = if c < 3 { 5.0 } else { 0.5 };
            let y0 = rng.f32_range(-reach, reach);
            g.sensed_wrench[c] = y0;
            memory.wrench[c] = y0 as f64;
        }
        let update = (rng.next() * 2e5) as u32;
        let mut words = [0u32; 8];
        for c in 0..6 {
            let reach = if c < 3 { 20.0 } else { 2.0 };
            words[c] = rng.f32_range(-reach, reach).to_bits();
        }
        words[6] = update;
        inputs.extend_from_slice(&words);
        memories.push(memory);
        cases.push(case);
    }
    let out = run(gpu, 7, "test_sense", &cases, &inputs);
    let mut report = Report::default();
    let (mut in_band, mut differ) = (0, 0);
    let mut modes = [[0usize; 2]; 3];
    for (k, ((case, words), memory0)) in cases.iter().zip(&out).zip(&memories).enumerate() {
        let p = &case.sim.model.sensors;
        let nj = case.sim.robot.n_joints();
        let slider = case.sim.robot.n_revolute;
        let q0 = case.packed.q0;
        let g = &case.packed.state;
        let input = &inputs[k * 8..k * 8 + 8];
        let update = input[6];
        let wrench = nalgebra::Vector6::from_fn(|c, _| f32::from_bits(input[c]) as f64);
        let mut o = Out { words, at: 0 };
        let joints: Vec<[f64; 6]> = (0..nj)
            .map(|_| [o.f(), o.f(), o.f(), o.f(), o.f(), o.f()])
            .collect();
        let attitude = o.v(4);
        let base_rate = o.v(3);
        let ft = o.v(6);
        let ft_memory = o.v(6);
        let started_after = o.u();
        let z = o.v(48);
        // The GPU's normals against the CPU's of the instance's seed, channel and update.
        let seed = case.sim.clock.noise_seed;
        for (ch, zg) in z.iter().enumerate() {
            let ch = ch as u32;
            let mut s = NoiseStream::new(seed, ch / 4, update as u64);
            let words: Vec<u32> = (0..4).map(|_| s.next_u32()).collect();
            let pair = 2 * ((ch % 4) / 2) as usize;
            let zc = noise::channel_normal(seed, ch, update as u64);
            report.check(
                "noise sample",
                k,
                &format!("channel {ch}"),
                *zg,
                zc,
                normal_tolerance(words[pair], words[pair + 1])[(ch % 2) as usize],
            );
        }
        // The CPU's measurement with the GPU's normals (their own error is the noise stage's).
        let mut memory = memory0.clone();
        let truth = case.sim.state.robot;
        let m = measure(
            p,
            &mut memory,
            &truth,
            &wrench,
            nj,
            slider,
            true,
            &mut |ch| z[ch as usize],
        );
        let started = memory0.started > 0.5;
        let mode = if p.difference_rates > 0.5 {
            2
        } else if p.noisy_rates > 0.5 {
            1
        } else {
            0
        };
        let filtered = p.rate_filter != 1.0;
        modes[mode][filtered as usize] += 1;
        let period = p.period;
        let a = p.rate_filter;
        for j in 0..nj {
            let [m_hi, m_lo, rate, prev_hi, prev_lo, memory_rate] = joints[j];
            let (sigma, res) = if j == slider {
                (p.slider_noise, p.slider_resolution)
            } else {
                (p.joint_noise, p.joint_resolution)
            };
            let noise = if sigma > 0.0 {
                z[(channel::POSITION as usize) + j] * sigma
            } else {
                0.0
            };
            let change = g.q_hi[j] as f64 - g.q_lo[j] as f64;
            let x = truth.joint_positions[j] + noise;
            // Positions: the noise's f32 product and the compensated sum's rounding of it,
            // the pair's own precision, the CPU's f64 sum and the host's difference from q0.
            let mut tol_pos = gamma(3.0) * noise.abs()
                + 4.0 * U2 * (change.abs() + noise.abs())
                + 4.0 * U64 * x.abs()
                + f64::MIN_POSITIVE;
            if res > 0.0 {
                let band = tol_pos + quantiser_band(x, q0[j], change + noise);
                tol_pos += quantised_tolerance(x, q0[j]);
                if threshold_distance(x, res) <= band {
                    // Inside the band the two may take neighbouring multiples.
                    in_band += 1;
                    tol_pos += res;
                    if ((m_hi - m_lo) - (m.state.joint_positions[j] - q0[j])).abs() > 0.5 * res {
                        differ += 1;
                    }
                }
            }
            let what = format!("joint {j}");
            let measured = m.state.joint_positions[j] - q0[j];
            report.check("position", k, &what, m_hi - m_lo, measured, tol_pos);
            report.check(
                "position memory",
                k,
                &what,
                prev_hi - prev_lo,
                memory.previous[j] - q0[j],
                tol_pos,
            );
            // The difference rate: the position's error over the period, the f32 differences
            // (hi, lo and theirs), the division (2.5 ulp) and the period's f32 rounding.
            let ph = g.sensed_previous_hi[j] as f64;
            let pl = g.sensed_previous_lo[j] as f64;
            let raw = if started {
                (m.state.joint_positions[j] - memory0.previous[j]) / period
            } else {
                0.0
            };
            let tol_raw = if started {
                (tol_pos + 4.0 * U64 * x.abs()) / period
                    + U * ((m_hi - ph).abs() + (m_lo - pl).abs() + (measured - change).abs())
                        / period
                    + 6.0 * U * raw.abs()
            } else {
                0.0
            };
            let y0 = memory0.rates[j];
            let tol_filtered = if filtered {
                a * tol_raw + gamma(3.0) * (y0.abs() + (a * (raw - y0)).abs())
            } else {
                tol_raw
            } + f64::MIN_POSITIVE;
            report.check(
                "rate memory (filtered difference)",
                k,
                &what,
                memory_rate,
                memory.rates[j],
                tol_filtered,
            );
            let true_rate = truth.velocity[6 + j];
            let tol_rate = match mode {
                2 => tol_filtered,
                1 => {
                    gamma(3.0) * (true_rate.abs() + (m.state.velocity[6 + j] - true_rate).abs())
                        + f64::MIN_POSITIVE
                }
                _ => f64::MIN_POSITIVE,
            };
            let family = ["rate (ideal)", "rate (noisy)", "rate (difference)"][mode];
            report.check(family, k, &what, rate, m.state.velocity[6 + j], tol_rate);
        }
        // Navigation: the attitude's small form (w - 1, x, y, z) and the base rate.
        let qt = truth.base_orientation;
        let v_norm = qt.x.abs() + qt.y.abs() + qt.z.abs();
        let angle = if p.attitude_noise > 0.0 {
            (0..3)
                .map(|c| (z[channel::ATTITUDE as usize + c] * p.attitude_noise).powi(2))
                .sum::<f64>()
                .sqrt()
        } else {
            0.0
        };
        let tol_att = if p.attitude_noise > 0.0 {
            1.1 * TRIG_ABS * (1.0 + v_norm) + gamma(2.0) * angle
        } else {
            0.0
        } + gamma(20.0) * (v_norm + angle + (qt.w - 1.0).abs())
            + f64::MIN_POSITIVE;
        let qm = m.state.base_orientation;
        for (c, x) in [qm.w - 1.0, qm.x, qm.y, qm.z].into_iter().enumerate() {
            report.check("base attitude", k, &format!("{c}"), attitude[c], x, tol_att);
        }
        for c in 0..3 {
            let x = m.state.velocity[3 + c];
            let v = truth.velocity[3 + c];
            report.check(
                "base rate",
                k,
                &format!("{c}"),
                base_rate[c],
                x,
                gamma(3.0) * (v.abs() + (x - v).abs()) + f64::MIN_POSITIVE,
            );
        }
        // The F/T sensor: the sum of wrench, bias (rounded to f32) and noise, then the filter.
        let alpha = p.force_filter;
        for c in 0..6 {
            let sigma = if c < 3 { p.force_noise } else { p.torque_noise };
            let noise = if sigma > 0.0 {
                z[channel::WRENCH as usize + c] * sigma
            } else {
                0.0
            };
            let raw = wrench[c] + p.bias[c] + noise;
            let tol_raw = gamma(3.0) * (wrench[c].abs() + p.bias[c].abs() + noise.abs());
            let y0 = memory0.wrench[c];
            let tol = if started && alpha < 1.0 {
                alpha * tol_raw + gamma(3.0) * (y0.abs() + (alpha * (raw - y0)).abs())
            } else {
                tol_raw
            } + f64::MIN_POSITIVE;
            let what = format!("component {c}");
            report.check("F/T wrench", k, &what, ft[c], m.wrench[c], tol);
            report.check("F/T memory", k, &what, ft_memory[c], memory.wrench[c], tol);
        }
        assert_eq!(started_after, 1, "case {k}: started after the update");
    }
    eprintln!(
        "sense: {n} cases; (ideal, noisy, difference) x (no filter, filter): {modes:?}; {in_band} quantised positions inside the guard band, {differ} of them a step apart"
    );
    for m in modes {
        assert!(m[0] >= 10 && m[1] >= 10, "{modes:?}");
    }
    report.finish("sense");
}

/// Pushes per case of test_delay (DELAY_TEST_PUSHES of stage_tests.wgsl).
const DELAY_PUSHES: usize = 12;

#[test]
fn stage_delay_line_matches_the_cpu() {
    use ffsweep::control::Command;
    use ffsweep::model::MAX_JOINTS;
    use ffsweep::sim::actuators::DelayLine;
    use ffsweep::sim::scenario::MAX_DELAY;
    let Some(gpu) = gpu() else { return };
    let n = 3 * (MAX_DELAY + 1) * 4;
    let mut rng = Rng(0xde1a);
    let one = cases(7, 1, 1).remove(0);
    let nj = one.sim.robot.n_joints();
    let stride = 1 + DELAY_PUSHES * 2 * MAX_JOINTS;
    let mut input = vec![0u32; n * stride];
    let mut sequences = Vec::new();
    for k in 0..n {
        // Delays 0, 1, 2 in three cases of four, every other delay up to the largest in the
        // fourth.
        let delay = if k % 4 < 3 {
            k % 4
        } else {
            (k / 4) % (MAX_DELAY + 1)
        };
        input[k * stride] = delay as u32;
        let mut commands = Vec::new();
        for p in 0..DELAY_PUSHES {
            let mut c = Command::default();
            for j in 0..nj {
                let e = rng.f32_range(-50.0, 50.0);
                let d = rng.f32_range(0.0, 200.0);
                c.explicit[j] = e as f64;
                c.damping[j] = d as f64;
                let at = k * stride + 1 + p * 2 * MAX_JOINTS;
                input[at + j] = e.to_bits();
                input[at + MAX_JOINTS + j] = d.to_bits();
            }
            commands.push(c);
        }
        sequences.push((delay, commands));
    }
    let packed: Vec<_> = (0..n).map(|_| one.packed.clone()).collect();
    let out = gpu
        .run_stage_test(7, "test_delay", &packed, &input)
        .unwrap();
    let mut seen = [0usize; MAX_DELAY + 1];
    for (k, ((delay, commands), words)) in sequences.iter().zip(&out).enumerate() {
        let mut line = DelayLine::<f64>::default();
        let mut o = Out { words, at: 0 };
        for (p, fresh) in commands.iter().enumerate() {
            let due = line.push(fresh, true, *delay as f64);
            // Exact: the line moves f32 values (zero before the first is due).
            let gpu_explicit = o.v(nj);
            let gpu_damping = o.v(nj);
            assert_eq!(
                (&gpu_explicit[..], &gpu_damping[..]),
                (&due.explicit[..nj], &due.damping[..nj]),
                "case {k}, delay {delay}, push {p}"
            );
            if p < *delay {
                assert!(due.explicit[..nj].iter().all(|x| *x == 0.0));
            } else {
                assert_eq!(
                    due,
                    commands[p - delay],
                    "case {k}: the command {delay} pushes ago"
                );
            }
        }
        seen[*delay] += 1;
    }
    eprintln!(
        "delay line: {n} sequences of {DELAY_PUSHES} pushes bit-identical, per delay {seen:?}"
    );
}

#[test]
fn stage_limited_solve_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let mut cases = cases(7, 150, 0x1a1e);
    let mut rng = Rng(0x11a1);
    let nbf = 9.0;
    // Limits from the unlimited solve's applied forces: in case k, (k mod (n + 1)) random
    // joints get a limit 0.2 to 0.9 times theirs, the others 1.2 to 4 times theirs or none;
    // in one case of five one more joint's limit lies within 1e-9 of its force (in the band).
    let mut limits = Vec::new();
    for (k, case) in cases.iter_mut().enumerate() {
        let nj = case.sim.robot.n_joints();
        let dt = case.sim.dt();
        let g = &case.packed.state;
        let explicit: Vec<f64> = g.cmd_explicit[..nj].iter().map(|x| *x as f64).collect();
        let damping: Vec<f64> = g.cmd_damping[..nj].iter().map(|x| *x as f64).collect();
        let a = stages::implicit_solve(case, &explicit, &damping).expect("positive definite");
        let v = &case.sim.state.robot.velocity;
        let applied: Vec<f64> = (0..nj)
            .map(|j| (explicit[j] - damping[j] * (v[6 + j] + dt * a[6 + j])).abs())
            .collect();
        let mut order: Vec<usize> = (0..nj).collect();
        for i in (1..nj).rev() {
            order.swap(i, (rng.next() * (i + 1) as f64) as usize);
        }
        let binding = k % (nj + 1);
        let mut limit = vec![f64::INFINITY; nj];
        for (r, &j) in order.iter().enumerate() {
            limit[j] = if r < binding {
                applied[j] * rng.range(0.2, 0.9)
            } else if rng.next() < 0.3 {
                f64::INFINITY
            } else {
                applied[j] * rng.range(1.2, 4.0)
            };
        }
        if k % 5 == 4 && binding < nj {
            let j = order[binding];
            limit[j] = applied[j] * (1.0 + rng.range(-1e-9, 1e-9));
        }
        let inst = &mut case.packed.instance;
        inst.limited = 1;
        for j in 0..nj {
            let l = limit[j] as f32;
            inst.force_limit[j] = l;
            limit[j] = l as f64;
        }
        limits.push(limit);
    }
    let out = run(gpu, 7, "test_limited_solve", &cases, &[]);
    let mut report = Report::default();
    let mut held_counts = vec![0usize; 10];
    let (mut in_band, mut band_differs) = (0, 0);
    for (k, ((case, words), limit)) in cases.iter().zip(&out).zip(&limits).enumerate() {
        let nj = case.sim.robot.n_joints();
        let nv = case.sim.robot.nv();
        let dt = case.sim.dt();
        let d = stages::data(case);
        let v = &case.sim.state.robot.velocity;
        let g = &case.packed.state;
        let explicit0: Vec<f64> = g.cmd_explicit[..nj].iter().map(|x| *x as f64).collect();
        let damping0: Vec<f64> = g.cmd_damping[..nj].iter().map(|x| *x as f64).collect();
        let cpu =
            stages::limited_solve(case, &explicit0, &damping0, limit).expect("positive definite");
        let mut o = Out { words, at: 0 };
        assert_eq!(o.f(), 1.0, "case {k}: the GPU's system positive definite");
        let saturated = o.f() != 0.0;
        let accel = o.v(nv);
        let explicit = o.v(nj);
        let damping = o.v(nj);
        let held: Vec<bool> = (0..nj)
            .map(|j| explicit[j] != explicit0[j] || damping[j] != damping0[j])
            .collect();
        // The solve's tolerance for a command (as stage_implicit_solve's), and the force's:
        // its gain times dt times the acceleration's, plus the rounding of the force itself.
        let tolerances = |damping: &[f64], a: &[f64]| {
            let m = system(case, &d, damping);
            let n = m.nrows();
            let kappa = scaled_condition(&m);
            let mags = scaled_magnitudes(&m, &a[..n]);
            let tol_a: Vec<f64> = (0..nv)
                .map(|c| {
                    if c < n {
                        kappa * gamma(10.0 * nbf + 100.0) * mags[c]
                    } else {
                        f64::MIN_POSITIVE
                    }
                })
                .collect();
            tol_a
        };
        let force_tolerance =
            |j: usize, explicit: &[f64], damping: &[f64], a: &[f64], tol_a: &[f64]| {
                damping[j] * dt * tol_a[6 + j]
                    + gamma(4.0)
                        * (explicit[j].abs() + damping[j] * (v[6 + j].abs() + dt * a[6 + j].abs()))
                    + f64::MIN_POSITIVE
            };
        // Inside the band of some decision (a force within its tolerance of the limit), the
        // two sides may hold different joints.
        let locked = case.kind == ControllerKind::ModelBased;
        let slider = case.sim.robot.n_revolute;
        let mut near = false;
        for (e, c, a, before) in &cpu.passes {
            let tol_a = tolerances(c, a);
            for j in 0..nj {
                if before[j] || (locked && j == slider) {
                    continue;
                }
                let applied = e[j] - c[j] * (v[6 + j] + dt * a[6 + j]);
                if (applied.abs() - limit[j]).abs() <= force_tolerance(j, e, c, a, &tol_a) {
                    near = true;
                }
            }
        }
        if near {
            in_band += 1;
            if held != cpu.held {
                band_differs += 1;
                continue;
            }
        }
        assert_eq!(
            held,
            cpu.held,
            "case {k}: joints held (limits {limit:?}, passes {})",
            cpu.passes.len()
        );
        assert_eq!(
            saturated,
            cpu.held.iter().any(|h| *h),
            "case {k}: saturated"
        );
        held_counts[cpu.held.iter().filter(|h| **h).count()] += 1;
        for j in 0..nj {
            if cpu.held[j] {
                // Held at the limit exactly, its gain dropped.
                assert_eq!(
                    (explicit[j], damping[j]),
                    (cpu.explicit[j], 0.0),
                    "case {k} joint {j}"
                );
            }
        }
        let tol_a = tolerances(&cpu.damping, &cpu.accel);
        for c in 0..nv {
            report.check(
                "accelerations",
                k,
                &format!("{c}"),
                accel[c],
                cpu.accel[c],
                tol_a[c],
            );
        }
        for j in 0..nj {
            let gpu_applied = explicit[j] - damping[j] * (v[6 + j] + dt * accel[6 + j]);
            let cpu_applied = cpu.explicit[j] - cpu.damping[j] * (v[6 + j] + dt * cpu.accel[6 + j]);
            let family = if cpu.held[j] {
                "applied (held)"
            } else {
                "applied (free)"
            };
            report.check(
                family,
                k,
                &format!("joint {j}"),
                gpu_applied,
                cpu_applied,
                force_tolerance(j, &cpu.explicit, &cpu.damping, &cpu.accel, &tol_a),
            );
        }
    }
    eprintln!(
        "limited solve: {} cases; cases by joints held {held_counts:?}; {in_band} with a decision inside the band, {band_differs} of them holding other joints on the GPU",
        cases.len()
    );
    assert!(held_counts[0] >= 10 && held_counts[3..].iter().sum::<usize>() >= 30);
    report.finish("limited solve");
}

/// The limited solve's mirror (tests/suite/common/stages.rs) against the CPU step itself: at a step
/// where control is not due the step solves with the held command under the limits, and the
/// forces it applies are the mirror's (f64 both, the reduction against a full factorisation:
/// agreement to 1e-9 of the forces' terms), held joints at their limit exactly.
#[test]
fn the_limited_solve_mirror_is_the_cpu_steps_solve() {
    let model = model_of(7);
    let mut paper = scenario_of(7);
    paper.control.period = Some(10.0 * paper.integrator.dt);
    let mut rng = Rng(0x3e11);
    let (mut compared, mut held_total) = (0, 0);
    for k in 0..60 {
        let kind = [
            ControllerKind::ModelBased,
            ControllerKind::Prismatic,
            ControllerKind::Passive,
        ][k % 3];
        let mut case = stages::random_case(&model, &paper, &mut rng, kind, k % 2 == 0);
        assert!(case.sim.clock.control_every > 1);
        case.sim.clock.step_index += 1;
        let nj = case.sim.robot.n_joints();
        let dt = case.sim.dt();
        let g = &case.packed.state;
        let explicit: Vec<f64> = g.cmd_explicit[..nj].iter().map(|x| *x as f64).collect();
        let damping: Vec<f64> = g.cmd_damping[..nj].iter().map(|x| *x as f64).collect();
        case.sim.state.controller.command.explicit[..nj].copy_from_slice(&explicit);
        case.sim.state.controller.command.damping[..nj].copy_from_slice(&damping);
        let free = stages::limited_solve(&case, &explicit, &damping, &vec![f64::INFINITY; nj])
            .expect("positive definite");
        let v = case.sim.state.robot.velocity;
        let mut limit = vec![f64::INFINITY; nj];
        for j in 0..nj {
            let applied = explicit[j] - damping[j] * (v[6 + j] + dt * free.accel[6 + j]);
            if rng.next() < (k % 4) as f64 / 3.0 {
                limit[j] = applied.abs() * rng.range(0.2, 0.9);
            } else if rng.next() < 0.5 {
                limit[j] = applied.abs() * rng.range(1.2, 4.0);
            }
        }
        case.sim.model.actuators.limit[..nj].copy_from_slice(&limit);
        case.sim.model.actuators.limited = 1.0;
        let mirror =
            stages::limited_solve(&case, &explicit, &damping, &limit).expect("positive definite");
        let after = stages::step(&mut case);
        if after.stopped {
            continue;
        }
        compared += 1;
        for j in 0..nj {
            let (e, c, a) = (mirror.explicit[j], mirror.damping[j], mirror.accel[6 + j]);
            let applied = e - c * (v[6 + j] + dt * a);
            let applied = if kind == ControllerKind::ModelBased && j == nj - 1 {
                0.0
            } else {
                applied
            };
            if mirror.held[j] {
                held_total += 1;
                assert_eq!(after.applied[j], applied, "case {k} joint {j} held");
            } else {
                let scale = e.abs() + c * (v[6 + j].abs() + dt * a.abs());
                assert!(
                    (after.applied[j] - applied).abs() <= 1e-9 * scale + 1e-300,
                    "case {k} joint {j}: step {} mirror {applied}",
                    after.applied[j]
                );
            }
        }
    }
    eprintln!("limited solve mirror: {compared} steps compared, {held_total} joints held");
    assert!(compared >= 50 && held_total >= 50);
}

// ---------------------------------------------------------------------------------------------
// The kernel's own sin, cos and atan2 (shaders/mathf.wgsl) against f64, on the device. The
// angles the kernel takes: joint angles and their changes since the dispatch's reference
// (|q| within a few turns: [-4 pi, 4 pi] covers two turns either way), half and quarter base and
// target turns per step (small), the noise's 2 pi u in [0, 2 pi]; atan2 takes the rotation
// log's (|sin|, cos) of the EE's attitude error, every quadrant tested. Beyond [-4 pi, 4 pi], to
// the reduction's documented limit 2^13 pi / 2, the same bound is asserted.

/// Points per case of test_mathf (MATHF_POINTS of stage_tests.wgsl) and words per point.
const MATHF_POINTS: usize = 96;
const MATHF_WORDS: usize = 5;
/// The bounds asserted: sin and cos absolute everywhere tested, and relative for |x| <= pi/4
/// (the kernel divides sin(angle / 2) by the angle); atan2 absolute, and relative where
/// |atan2| <= pi/4 (the rotation log divides it by sin).
const MF_TRIG_ABS: f64 = 1.1920928955078125e-7; // 2^-23
const MF_TRIG_REL: f64 = 1.1920928955078125e-7; // 2^-23
const MF_ATAN2_ABS: f64 = 4.76837158203125e-7; // 2^-21
const MF_ATAN2_REL: f64 = 4.76837158203125e-7; // 2^-21

#[test]
fn mathf_sin_cos_and_atan2_are_within_their_bounds_on_the_device() {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(0x51ce);
    let mut xs: Vec<f32> = Vec::new();
    // A dense grid and random points on [-4 pi, 4 pi].
    let n = 16_000;
    for k in 0..=n {
        xs.push((-4.0 * PI + 8.0 * PI * k as f64 / n as f64) as f32);
    }
    for _ in 0..4000 {
        xs.push(rng.range(-4.0 * PI, 4.0 * PI) as f32);
    }
    // Within ulps of the quadrant edges k pi/2 and the reduction's switches (k + 1/2) pi/2.
    for k in -16..=16 {
        for base in [k as f64 * FRAC_PI_2, (k as f64 + 0.5) * FRAC_PI_2] {
            let b = base as f32;
            for d in -40i32..=40 {
                let x = f32::from_bits((b.to_bits() as i64 + d as i64).max(0) as u32);
                xs.push(if b == 0.0 {
                    x.abs() * d.signum() as f32
                } else {
                    x
                });
            }
        }
    }
    // Small angles, down to 1e-30 (relative accuracy), either sign.
    for e in 0..300 {
        let x = 10f64.powf(-(e as f64) / 10.0) * FRAC_PI_4 * rng.range(0.5, 1.0);
        xs.push(x as f32);
        xs.push(-x as f32);
    }
    // Beyond, to the reduction's limit.
    for _ in 0..2000 {
        xs.push(rng.range(-8192.0 * FRAC_PI_2, 8192.0 * FRAC_PI_2) as f32);
    }
    // atan2's pairs (y, x): every direction at magnitudes 1e-6 to 1e6, the axes and diagonals,
    // and the rotation log's near-identity (small |sin|, cos near 1).
    let mut pairs: Vec<(f32, f32)> = Vec::new();
    for k in 0..xs.len() {
        let pair = match k % 4 {
            0 | 1 => {
                let theta = rng.range(-PI, PI);
                let r = 10f64.powf(rng.range(-6.0, 6.0));
                ((r * theta.sin()) as f32, (r * theta.cos()) as f32)
            }
            2 => {
                let a = rng.range(0.0, 1e-3);
                (a as f32, (1.0 - 0.5 * a * a) as f32)
            }
            _ => {
                let s = [1.0f32, -1.0, 0.0][(k / 4) % 3];
                let c = [1.0f32, -1.0, 0.0, 1e-3][(k / 12) % 4];
                (s, c)
            }
        };
        pairs.push(pair);
    }
    let cases_n = xs.len().div_ceil(MATHF_POINTS);
    xs.resize(cases_n * MATHF_POINTS, 0.5);
    pairs.resize(cases_n * MATHF_POINTS, (1.0, 1.0));
    let input: Vec<u32> = pairs
        .iter()
        .flat_map(|(y, x)| [y.to_bits(), x.to_bits()])
        .collect();
    // test_mathf reads (x, y) and evaluates sincos at the first and atan2(first, second).
    let input_sc: Vec<u32> = xs
        .iter()
        .zip(input.chunks(2))
        .flat_map(|(x, yx)| [x.to_bits(), yx[1]])
        .collect();
    let one = cases(7, 1, 1).remove(0);
    let packed: Vec<_> = (0..cases_n).map(|_| one.packed.clone()).collect();
    let out_sc = gpu
        .run_stage_test(7, "test_mathf", &packed, &input_sc)
        .unwrap();
    let out_at = gpu
        .run_stage_test(7, "test_mathf", &packed, &input)
        .unwrap();
    let (mut sin_abs, mut cos_abs, mut sin_rel, mut at_abs, mut at_rel) =
        (0f64, 0f64, 0f64, 0f64, 0f64);
    let mut worst = [
        String::new(),
        String::new(),
        String::new(),
        String::new(),
        String::new(),
    ];
    let mut small = 0;
    for c in 0..cases_n {
        for k in 0..MATHF_POINTS {
            let i = c * MATHF_POINTS + k;
            let w = |out: &[Vec<u32>], j: usize| f32::from_bits(out[c][k * MATHF_WORDS + j]);
            let x = xs[i] as f64;
            let (s, co) = (w(&out_sc, 0), w(&out_sc, 1));
            assert_eq!(
                s.to_bits(),
                w(&out_sc, 2).to_bits(),
                "mf_sin({x}) is mf_sincos's"
            );
            assert_eq!(
                co.to_bits(),
                w(&out_sc, 3).to_bits(),
                "mf_cos({x}) is mf_sincos's"
            );
            let (es, ec) = ((s as f64 - x.sin()).abs(), (co as f64 - x.cos()).abs());
            if es.is_nan() || es > sin_abs {
                sin_abs = if es.is_nan() { f64::INFINITY } else { es };
                worst[0] = format!("sin({x:e}) = {s:e}, f64 {:e}", x.sin());
            }
            if ec.is_nan() || ec > cos_abs {
                cos_abs = if ec.is_nan() { f64::INFINITY } else { ec };
                worst[1] = format!("cos({x:e}) = {co:e}, f64 {:e}", x.cos());
            }
            if x.abs() <= FRAC_PI_4 && x != 0.0 {
                small += 1;
                let r = es / x.sin().abs();
                if r > sin_rel {
                    sin_rel = r;
                    worst[2] = format!("sin({x:e}) = {s:e}, f64 {:e}", x.sin());
                }
            }
            let (y, xx) = (pairs[i].0 as f64, pairs[i].1 as f64);
            let a = w(&out_at, 4) as f64;
            let exact = if y == 0.0 && xx == 0.0 {
                0.0
            } else {
                y.atan2(xx)
            };
            let e = (a - exact).abs();
            let e = if e.is_nan() { f64::INFINITY } else { e };
            if e > at_abs {
                at_abs = e;
                worst[3] = format!("atan2({y:e}, {xx:e}) = {a:e}, f64 {exact:e}");
            }
            if exact.abs() <= FRAC_PI_4 && exact != 0.0 && e / exact.abs() > at_rel {
                at_rel = e / exact.abs();
                worst[4] = format!("atan2({y:e}, {xx:e}) = {a:e}, f64 {exact:e}");
            }
        }
    }
    let l2 = |e: f64| e.log2();
    eprintln!(
        "mathf on {} points (|x| <= {:.0}): sin abs {sin_abs:.3e} (2^{:.2}; {}), cos abs {cos_abs:.3e} (2^{:.2}; {}), sin rel on |x| <= pi/4 ({small} points) {sin_rel:.3e} (2^{:.2}; {}), atan2 abs {at_abs:.3e} (2^{:.2}; {}), atan2 rel on |atan2| <= pi/4 {at_rel:.3e} (2^{:.2}; {})",
        xs.len(),
        8192.0 * FRAC_PI_2,
        l2(sin_abs), worst[0], l2(cos_abs), worst[1], l2(sin_rel), worst[2], l2(at_abs), worst[3], l2(at_rel), worst[4]
    );
    assert!(small > 500, "{small} small angles");
    assert!(sin_abs <= MF_TRIG_ABS, "sin: {}", worst[0]);
    assert!(cos_abs <= MF_TRIG_ABS, "cos: {}", worst[1]);
    assert!(sin_rel <= MF_TRIG_REL, "sin relative: {}", worst[2]);
    assert!(at_abs <= MF_ATAN2_ABS, "atan2: {}", worst[3]);
    assert!(at_rel <= MF_ATAN2_REL, "atan2 relative: {}", worst[4]);
}

/// The gain of the joint-rate feedback a controller's command holds (N m s/rad): the tracking
/// loop's G_thetad for a controller that reads the tracking gains, the null-space damping K_n
/// for one that reads it, zero for one that reads neither (from the registry).
fn velocity_gain(case: &Case) -> f64 {
    use ffsweep::control::registry::{spec, Family};
    let reads = spec(case.kind).reads;
    let mut gain: f64 = 0.0;
    if reads.contains(&Family::TrackingGains) {
        gain = gain.max(case.scenario.tracking.joint_gain);
    }
    if reads.contains(&Family::NullspaceDamping) {
        gain = gain.max(case.scenario.model_based.nullspace_damping);
    }
    gain
}
