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

// Index loops read as the math does here.
#![allow(clippy::needless_range_loop)]

mod common;
#[path = "common/stages.rs"]
mod stages;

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
    let cases = cases(7, CASES, 0xc7c7);
    let out = run(gpu, 7, "test_controller", &cases, &[]);
    let mut report = Report::default();
    let nbf = 9.0;
    for (k, (case, words)) in cases.iter().zip(&out).enumerate() {
        let d = stages::data(case);
        let l = length(&d, 9);
        let model = &case.sim.robot;
        let nj = model.n_joints();
        let (cmd, cond) = stages::command(case);
        let mut o = Out { words, at: 0 };
        let explicit = o.v(nj);
        let damping = o.v(nj);
        let cond_gpu = o.f();
        // The command goes through the kinematics, the mass matrix, X (kappa of Mbb) and the
        // damped pseudo-inverse (its condition, at most that of the GJM squared), whose errors
        // add; the scale is the command's magnitude and that of the velocity feedback it holds.
        let kappa = stages::base_block_condition(&d) + cond * cond;
        let v = &case.sim.state.robot.velocity;
        let gains = match case.kind {
            ControllerKind::Prismatic => case.scenario.tracking.joint_gain,
            ControllerKind::ModelBased => case.scenario.model_based.nullspace_damping,
            ControllerKind::Passive => 0.0,
        };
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
        let (cmd, cond) = stages::command(case);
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
        let gains = match case.kind {
            ControllerKind::Prismatic => case.scenario.tracking.joint_gain,
            ControllerKind::ModelBased => case.scenario.model_based.nullspace_damping,
            ControllerKind::Passive => 0.0,
        };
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

#[test]
fn noise_streams_are_bit_identical_on_cpu_and_gpu() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(0x9e37);
    let n = 2000;
    let triples: Vec<(u64, u32, u64)> = (0..n)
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
    let mut worst_normal = 0.0f64;
    for ((seed, channel, index), words) in triples.iter().zip(&out) {
        let mut cpu = ffsweep::sim::noise::NoiseStream::new(*seed, *channel, *index);
        let mut o = Out { words, at: 0 };
        for w in 0..8 {
            assert_eq!(
                o.u(),
                cpu.next_u32(),
                "word {w} of ({seed}, {channel}, {index})"
            );
        }
        let (z0, z1) = ffsweep::sim::noise::NoiseStream::new(*seed, *channel, *index).normal_pair();
        // f32 normals from the same words: the uniforms differ by the f32 rounding (2^-24 of
        // the word's scale) and Box-Muller's radius amplifies it near u1 = 0.
        for (g, c) in [(o.f(), z0), (o.f(), z1)] {
            worst_normal = worst_normal.max((g - c).abs() / (1.0 + c * c));
        }
    }
    eprintln!(
        "{n} streams: 8 words each bit-identical; worst normal difference {worst_normal:.2e}"
    );
    assert!(worst_normal < 1e-5);
}
