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
                p.setpoint = Some(rng.range(-0.03, 0.03));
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
