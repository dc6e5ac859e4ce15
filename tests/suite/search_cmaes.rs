//! CMA-ES against pycma: on Sphere, Rosenbrock and a rotated ellipsoid (condition 1e6) in 2, 5
//! and 10 dimensions, from the same start points and step sizes, over 25 seeds each, ours
//! reaches f <= 1e-10 as often as pycma's (up to two runs) and its median number of
//! evaluations lies within [0.8, 1.25] of pycma's. The reference counts are written by
//! `tests/pycma_reference.py` (pycma 4.x, its defaults: the active covariance update, the
//! default population, no restarts) into tests/data/pycma_reference.json.
//!
//! Why the band: both are the same algorithm (the tutorial's Table 1), so the medians differ
//! only by sampling noise and by pycma's small deviations from the tutorial (lazy eigen
//! decomposition, its own termination details). Over 25 runs the median's standard error is
//! about 3 % of it (the counts vary by about 10 to 15 % run to run), the difference of two
//! medians about 5 %, so 0.8 to 1.25 is four standard errors either way: a wrong weight, a
//! missing factor in the step-size or covariance update, or a lost rotation invariance moves
//! the median by far more. Also: deterministic in the seed; IPOP and BIPOP restarts solve the
//! 5-D Rastrigin function about as often and as fast as pycma's.

use ffsweep::search::cmaes::{CmaEs, Tolerances};
use ffsweep::search::restarts::{RestartCmaEs, Restarts};
use ffsweep::sweep::rng::Rng;
use serde_json::Value;

type Objective = Box<dyn Fn(&[f64]) -> f64>;

fn reference() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/pycma_reference.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2)
        .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
        .sum()
}

fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64
        + x.iter()
            .map(|v| v * v - 10.0 * (std::f64::consts::TAU * v).cos())
            .sum::<f64>()
}

/// A rotation of R^n: Gram-Schmidt on a seeded Gaussian matrix (CMA-ES is invariant to the
/// choice, so it need not be pycma's).
fn rotation(n: usize) -> Vec<Vec<f64>> {
    let mut rng = Rng::new(12345);
    let mut q: Vec<Vec<f64>> = Vec::new();
    while q.len() < n {
        let mut v: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        for u in &q {
            let d: f64 = u.iter().zip(&v).map(|(a, b)| a * b).sum();
            for (vi, ui) in v.iter_mut().zip(u) {
                *vi -= d * ui;
            }
        }
        let norm = sphere(&v).sqrt();
        if norm > 1e-8 {
            q.push(v.iter().map(|x| x / norm).collect());
        }
    }
    q
}

fn ellipsoid(n: usize) -> impl Fn(&[f64]) -> f64 {
    let r = rotation(n);
    let scales: Vec<f64> = (0..n)
        .map(|i| {
            if n > 1 {
                1e6f64.powf(i as f64 / (n - 1) as f64)
            } else {
                1.0
            }
        })
        .collect();
    move |x: &[f64]| {
        r.iter()
            .zip(&scales)
            .map(|(row, s)| {
                let y: f64 = row.iter().zip(x).map(|(a, b)| a * b).sum();
                s * y * y
            })
            .sum()
    }
}

/// Evaluations until the best value reaches `target` (None: the run stopped first).
fn count(
    f: &dyn Fn(&[f64]) -> f64,
    start: &[f64],
    sigma0: f64,
    seed: u64,
    target: f64,
) -> Option<u64> {
    let mut es = CmaEs::new(start, sigma0, 0, seed);
    while es.stopped().is_none() && es.evaluations() < 1_000_000 {
        let xs = es.ask();
        let values: Vec<f64> = xs.iter().map(|x| f(x)).collect();
        es.tell_values(&values);
        if values.iter().any(|&v| v <= target) {
            return Some(es.evaluations());
        }
    }
    None
}

fn median(mut v: Vec<u64>) -> f64 {
    v.sort_unstable();
    let k = v.len() / 2;
    if v.len() % 2 == 1 {
        v[k] as f64
    } else {
        0.5 * (v[k - 1] + v[k]) as f64
    }
}

#[test]
fn cmaes_matches_pycma_evaluation_counts() {
    let reference = reference();
    let target = reference["target"].as_f64().unwrap();
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for run in reference["runs"].as_array().unwrap() {
        let name = run["function"].as_str().unwrap();
        let n = run["dimension"].as_u64().unwrap() as usize;
        let start: Vec<f64> = run["start"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let sigma0 = run["sigma0"].as_f64().unwrap();
        let seeds = run["seeds"].as_u64().unwrap();
        let f: Objective = match name {
            "sphere" => Box::new(sphere),
            "rosenbrock" => Box::new(rosenbrock),
            "ellipsoid" => Box::new(ellipsoid(n)),
            other => panic!("unknown function {other}"),
        };
        let counts: Vec<Option<u64>> = (1..=seeds)
            .map(|s| count(&*f, &start, sigma0, s, target))
            .collect();
        let ok: Vec<u64> = counts.iter().flatten().copied().collect();
        let theirs_ok = run["successes"].as_u64().unwrap();
        let theirs = run["median_evaluations"].as_f64().unwrap();
        let ours = median(ok.clone());
        let ratio = ours / theirs;
        report.push(format!(
            "{name} n={n}: ours {}/{seeds} runs, median {ours} evaluations; pycma {theirs_ok}/{seeds}, median {theirs}; ratio {ratio:.3}",
            ok.len()
        ));
        if (ok.len() as u64) + 2 < theirs_ok || !(0.8..=1.25).contains(&ratio) {
            failures.push(report.last().unwrap().clone());
        }
    }
    println!("{}", report.join("\n"));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn cmaes_is_deterministic_in_the_seed() {
    let f = ellipsoid(5);
    let trace = |seed: u64| {
        let mut es = CmaEs::new(&[1.0; 5], 1.0, 0, seed);
        let mut all = Vec::new();
        for _ in 0..50 {
            let xs = es.ask();
            let values: Vec<f64> = xs.iter().map(|x| f(x)).collect();
            es.tell_values(&values);
            all.extend(xs.into_iter().flatten().map(f64::to_bits));
        }
        all
    };
    assert_eq!(trace(4), trace(4));
    assert_ne!(trace(4), trace(5));
}

/// Evaluations until Rastrigin 5-D reaches 1e-8 with restarts (None: not within the budget).
fn rastrigin_with_restarts(strategy: Restarts, seed: u64, budget: u64) -> Option<u64> {
    let mut starts = Rng::new(seed ^ 0xABCD);
    let start: Vec<f64> = (0..5).map(|_| -5.0 + 10.0 * starts.uniform()).collect();
    let mut es = RestartCmaEs::new(
        strategy,
        &start,
        (vec![-5.0; 5], vec![5.0; 5]),
        2.0,
        0,
        seed,
        Tolerances::default(),
    );
    let mut evaluations = 0;
    while evaluations < budget && !es.exhausted() {
        let xs = es.ask();
        let values: Vec<f64> = xs.iter().map(|x| rastrigin(x)).collect();
        evaluations += xs.len() as u64;
        let order = ffsweep::search::cmaes::order_by_value(&values);
        es.tell(&order, &values);
        if values.iter().any(|&v| v <= 1e-8) {
            return Some(evaluations);
        }
    }
    None
}

#[test]
fn ipop_and_bipop_solve_rastrigin_as_pycma_does() {
    // Multi-modal: a single default run almost never finds the global optimum; restarts with
    // growing populations do. Same band as above on the median, over 15 seeds; the success
    // count may fall short of pycma's by at most 3 of 15.
    let reference = reference();
    let mut failures = Vec::new();
    for r in reference["restarts"].as_array().unwrap() {
        let strategy = match r["strategy"].as_str().unwrap() {
            "ipop" => Restarts::Ipop,
            _ => Restarts::Bipop,
        };
        let seeds = r["seeds"].as_u64().unwrap();
        let budget = r["max_evaluations"].as_f64().unwrap() as u64;
        let ok: Vec<u64> = (1..=seeds)
            .filter_map(|s| rastrigin_with_restarts(strategy, s, budget))
            .collect();
        let theirs_ok = r["successes"].as_u64().unwrap();
        let theirs = r["median_evaluations"].as_f64().unwrap();
        let ours = median(ok.clone());
        let line = format!(
            "{strategy:?}: ours {}/{seeds}, median {ours}; pycma {theirs_ok}/{seeds}, median {theirs}; ratio {:.3}",
            ok.len(),
            ours / theirs
        );
        println!("{line}");
        // Restart medians vary more (the number of restarts is a small integer): a band of
        // [0.5, 2] is one restart either way.
        if (ok.len() as u64) + 3 < theirs_ok || !(0.5..=2.0).contains(&(ours / theirs)) {
            failures.push(line);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
