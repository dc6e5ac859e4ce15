//! Sensitivity indices on the Ishigami function (a = 7, b = 0.1, x uniform on [-pi, pi]^3):
//! the Sobol estimators equal SALib 1.6's on SALib's own sample matrices, and on our Saltelli
//! design they match the analytic indices within their bootstrap intervals; Morris statistics
//! equal SALib's on SALib's trajectories. The reference data is written by
//! `tests/salib_reference.py` into tests/data/salib_reference.json.

#![allow(clippy::needless_range_loop)]

use ffsweep::search::morris;
use ffsweep::search::sobol_indices::{analyze, SaltelliDesign};
use serde_json::Value;
use std::f64::consts::PI;

fn reference() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/salib_reference.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn ishigami(x: &[f64]) -> f64 {
    let (a, b) = (7.0, 0.1);
    x[0].sin() + a * x[1].sin().powi(2) + b * x[2].powi(4) * x[0].sin()
}

/// The analytic first-order and total indices of Ishigami (Sobol' and Levitan 1999): with
/// V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2, V1 = (1 + b pi^4/5)^2 / 2, V2 = a^2/8,
/// V13 = 8 b^2 pi^8 / 225: S = (V1, V2, 0)/V, ST = (V1 + V13, V2, V13)/V.
fn analytic() -> ([f64; 3], [f64; 3]) {
    let (a, b) = (7.0f64, 0.1f64);
    let pi4 = PI.powi(4);
    let pi8 = PI.powi(8);
    let v = a * a / 8.0 + b * pi4 / 5.0 + b * b * pi8 / 18.0 + 0.5;
    let v1 = 0.5 * (1.0 + b * pi4 / 5.0).powi(2);
    let v2 = a * a / 8.0;
    let v13 = 8.0 * b * b * pi8 / 225.0;
    ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
}

/// Bootstrap half-widths estimated from 1000 resamples each have a relative standard error of
/// about 1/sqrt(2 * 999) = 2.2 %; two independent ones (ours, SALib's: different random
/// resamples) differ by about 3.2 %; five of those is 16 %.
const CONF_TOLERANCE: f64 = 0.16;

#[test]
fn analytic_values_are_the_published_ones() {
    let (s, st) = analytic();
    for (got, want) in s
        .iter()
        .chain(&st)
        .zip([0.314, 0.442, 0.0, 0.558, 0.442, 0.244])
    {
        assert!((got - want).abs() < 5e-4, "{got} vs {want}");
    }
}

#[test]
fn sobol_indices_equal_salib_on_its_sample_matrices() {
    let r = &reference()["sobol"];
    let y = floats(&r["y"]);
    let n = r["base_samples"].as_u64().unwrap() as usize;
    assert_eq!(y.len(), n * 5);
    let ours = analyze(&y, 3, 1000, 0.95, 1).unwrap();
    for (name, got, want) in [
        ("S1", &ours.first, floats(&r["S1"])),
        ("ST", &ours.total, floats(&r["ST"])),
    ] {
        for j in 0..3 {
            assert!(
                (got[j] - want[j]).abs() < 1e-12,
                "{name}[{j}]: ours {} SALib {}",
                got[j],
                want[j]
            );
        }
    }
    for (name, got, want) in [
        ("S1_conf", &ours.first_conf, floats(&r["S1_conf"])),
        ("ST_conf", &ours.total_conf, floats(&r["ST_conf"])),
    ] {
        for j in 0..3 {
            let rel = (got[j] - want[j]).abs() / want[j];
            assert!(
                rel < CONF_TOLERANCE,
                "{name}[{j}]: ours {} SALib {} ({rel:.3})",
                got[j],
                want[j]
            );
        }
    }
}

#[test]
fn ishigami_indices_match_the_analytic_values_within_the_bootstrap_intervals() {
    // Six intervals checked together: each at the Bonferroni level 1 - 0.05/6, so that a
    // correct estimator fails this test with probability below 5 %. N = 8192 base samples
    // (40960 runs), so that the half-widths stay below 0.05, a fifth of the smallest gap the
    // test must resolve (S1 and ST of x1, and ST of x3 against 0, differ by 0.244).
    let design = SaltelliDesign::new(3, 8192, 2024);
    let y: Vec<f64> = (0..design.rows())
        .map(|row| {
            let (u, _) = design.row(row);
            let x: Vec<f64> = u.iter().map(|v| -PI + 2.0 * PI * v).collect();
            ishigami(&x)
        })
        .collect();
    let level = 1.0 - 0.05 / 6.0;
    let s = analyze(&y, 3, 1000, level, 9).unwrap();
    let (first, total) = analytic();
    for j in 0..3 {
        println!(
            "x{}: S1 {:.4} +- {:.4} (analytic {:.4}), ST {:.4} +- {:.4} (analytic {:.4})",
            j + 1,
            s.first[j],
            s.first_conf[j],
            first[j],
            s.total[j],
            s.total_conf[j],
            total[j]
        );
        assert!((s.first[j] - first[j]).abs() <= s.first_conf[j], "S1[{j}]");
        assert!((s.total[j] - total[j]).abs() <= s.total_conf[j], "ST[{j}]");
        assert!(s.first_conf[j] < 0.05 && s.total_conf[j] < 0.05);
        assert!(s.first_conf[j] > 0.0 && s.total_conf[j] > 0.0);
    }
}

#[test]
fn morris_statistics_equal_salib_on_its_trajectories() {
    let r = &reference()["morris"];
    let x: Vec<Vec<f64>> = r["x"].as_array().unwrap().iter().map(floats).collect();
    let y = floats(&r["y"]);
    let levels = r["levels"].as_u64().unwrap() as u32;
    let m = morris::analyze(&x, &y, levels, 1000, 0.95, 3).unwrap();
    for (name, got, want) in [
        ("mu", &m.mu, floats(&r["mu"])),
        ("mu_star", &m.mu_star, floats(&r["mu_star"])),
        ("sigma", &m.sigma, floats(&r["sigma"])),
    ] {
        for j in 0..3 {
            assert!(
                (got[j] - want[j]).abs() < 1e-12 * want[j].abs().max(1.0),
                "{name}[{j}]: ours {} SALib {}",
                got[j],
                want[j]
            );
        }
    }
    let want = floats(&r["mu_star_conf"]);
    for j in 0..3 {
        // x2's effects are all equal on the 4-level grid (sin^2 is symmetric): both half-widths
        // are zero up to rounding, hence the absolute floor.
        let diff = (m.mu_star_conf[j] - want[j]).abs();
        assert!(
            diff <= CONF_TOLERANCE * want[j] + 1e-12 * m.mu_star[j],
            "mu_star_conf[{j}]: {} vs {}",
            m.mu_star_conf[j],
            want[j]
        );
    }
    assert_eq!(m.effects, vec![50; 3]);
}
