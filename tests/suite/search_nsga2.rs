//! NSGA-II on ZDT1 against the published figures, NSGA-II and CMA-ES on constrained problems
//! with known optima (constraints handled by Deb's feasibility rules, infeasible candidates
//! never reported).

use ffsweep::search::cmaes::{CmaEs, Tolerances};
use ffsweep::search::constraints::{rank, violation, Best, Fitness};
use ffsweep::search::nsga2::{Nsga2, Settings};
use ffsweep::search::pareto::Point;

/// ZDT1 (Zitzler, Deb, Thiele 2000), n = 30 on [0, 1]^30: its Pareto front is f2 = 1 - sqrt(f1).
fn zdt1(x: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    let g = 1.0 + 9.0 * x[1..].iter().sum::<f64>() / (n - 1.0);
    vec![x[0], g * (1.0 - (x[0] / g).sqrt())]
}

fn run_zdt1(seed: u64) -> Vec<Vec<f64>> {
    // The paper's settings: population 100, 250 generations, crossover 0.9, mutation 1/n,
    // eta_c = eta_m = 20.
    let mut ga = Nsga2::new(30, Settings::default(), seed);
    for _ in 0..250 {
        let xs = ga.ask();
        let points: Vec<Point> = xs
            .iter()
            .map(|x| Point {
                objectives: zdt1(x),
                violation: 0.0,
            })
            .collect();
        ga.tell(&points);
    }
    ga.parents()
        .iter()
        .filter(|m| m.front == 0)
        .map(|m| m.point.objectives.clone())
        .collect()
}

#[test]
fn nsga2_reaches_the_zdt1_front() {
    // Deb et al. 2002, Table II/III, real-coded NSGA-II on ZDT1 (same settings): convergence
    // metric gamma (mean distance of the obtained points to 500 points spread uniformly on the
    // true front) 0.033482 (variance 0.004750), spread Delta 0.390307 (variance 0.001876).
    // Ours must do at least as well as the published mean in gamma and within two standard
    // deviations of it in Delta.
    let front = run_zdt1(1);
    assert!(
        front.len() >= 50,
        "only {} points on the first front",
        front.len()
    );
    let truth: Vec<(f64, f64)> = (0..500)
        .map(|i| {
            let f1 = i as f64 / 499.0;
            (f1, 1.0 - f1.sqrt())
        })
        .collect();
    let distance = |p: &[f64]| {
        truth
            .iter()
            .map(|(a, b)| ((p[0] - a).powi(2) + (p[1] - b).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min)
    };
    let gamma = front.iter().map(|p| distance(p)).sum::<f64>() / front.len() as f64;
    let worst = front.iter().map(|p| distance(p)).fold(0.0, f64::max);
    // Spread: consecutive distances along the front, and the distances of its ends to the
    // extreme points (0, 1) and (1, 0) of the true front.
    let mut sorted = front.clone();
    sorted.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let gaps: Vec<f64> = sorted
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .collect();
    let mean_gap = gaps.iter().sum::<f64>() / gaps.len() as f64;
    let first = &sorted[0];
    let last = &sorted[sorted.len() - 1];
    let d_f = (first[0].powi(2) + (first[1] - 1.0).powi(2)).sqrt();
    let d_l = ((last[0] - 1.0).powi(2) + last[1].powi(2)).sqrt();
    let spread = (d_f + d_l + gaps.iter().map(|g| (g - mean_gap).abs()).sum::<f64>())
        / (d_f + d_l + gaps.len() as f64 * mean_gap);
    println!(
        "ZDT1: {} points, gamma {gamma:.5}, worst distance {worst:.5}, spread {spread:.4}",
        front.len()
    );
    assert!(gamma <= 0.033482, "gamma {gamma}");
    assert!(
        spread <= 0.390307 + 2.0 * 0.001876f64.sqrt(),
        "spread {spread}"
    );
    // Deterministic in the seed.
    assert_eq!(run_zdt1(1), front);
}

/// Deb's CONSTR: minimise (x1, (1 + x2)/x1) on x1 in [0.1, 1], x2 in [0, 5] subject to
/// x2 + 9 x1 >= 6 and -x2 + 9 x1 >= 1. Its front: f2 = (7 - 9 f1)/f1 for f1 in [7/18, 2/3]
/// (on the first constraint) and f2 = 1/f1 for f1 in [2/3, 1] (x2 = 0).
fn constr(u: &[f64]) -> (Vec<f64>, f64) {
    let x1 = 0.1 + 0.9 * u[0];
    let x2 = 5.0 * u[1];
    let v = violation(x2 + 9.0 * x1, 6.0, false, 1.0) + violation(-x2 + 9.0 * x1, 1.0, false, 1.0);
    (vec![x1, (1.0 + x2) / x1], v)
}

#[test]
fn nsga2_finds_the_constrained_front_and_keeps_only_feasible_points() {
    // The paper's settings (population 100, 250 generations).
    let mut ga = Nsga2::new(2, Settings::default(), 3);
    for _ in 0..250 {
        let xs = ga.ask();
        let points: Vec<Point> = xs
            .iter()
            .map(|x| {
                let (objectives, violation) = constr(x);
                Point {
                    objectives,
                    violation,
                }
            })
            .collect();
        ga.tell(&points);
    }
    let front: Vec<&Vec<f64>> = ga
        .parents()
        .iter()
        .filter(|m| m.front == 0)
        .map(|m| {
            assert!(m.point.feasible(), "an infeasible point on the front");
            &m.point.objectives
        })
        .collect();
    assert!(front.len() >= 30);
    // No feasible point can lie below the analytic front (one that did would have passed a
    // constraint); the mean relative gap to it shows convergence.
    let mut f1s: Vec<f64> = Vec::new();
    let mut gaps = Vec::new();
    for p in &front {
        let (f1, f2) = (p[0], p[1]);
        let truth = if f1 < 2.0 / 3.0 {
            (7.0 - 9.0 * f1) / f1
        } else {
            1.0 / f1
        };
        assert!(f1 >= 7.0 / 18.0 - 1e-12, "({f1}, {f2}) left of the front");
        assert!(
            f2 >= truth * (1.0 - 1e-12),
            "({f1}, {f2}) below the front ({truth})"
        );
        gaps.push((f2 - truth) / truth);
        f1s.push(f1);
    }
    let mean_gap = gaps.iter().sum::<f64>() / gaps.len() as f64;
    let worst_gap = gaps.iter().fold(0.0f64, |a, &b| a.max(b));
    println!(
        "CONSTR: {} points, mean gap {mean_gap:.2e}, worst {worst_gap:.2e}",
        front.len()
    );
    assert!(mean_gap < 0.01, "mean relative gap to the front {mean_gap}");
    // Both parts of the front are covered.
    assert!(f1s.iter().any(|&f| f < 0.5) && f1s.iter().any(|&f| f > 0.9));
}

#[test]
fn cmaes_with_feasibility_rules_converges_to_the_constrained_optimum() {
    // Minimise |x - (1, 1)|^2 subject to x1 + x2 <= 1: the unconstrained optimum is
    // infeasible; the constrained one is (0.5, 0.5) with value 0.5. The best reported is
    // always feasible, and every candidate better than it was infeasible.
    let f = |x: &[f64]| (x[0] - 1.0).powi(2) + (x[1] - 1.0).powi(2);
    let g = |x: &[f64]| violation(x[0] + x[1], 1.0, true, 1.0);
    let mut es = CmaEs::new(&[-2.0, 0.0], 1.0, 0, 8).with_tolerances(Tolerances {
        max_generations: 400,
        ..Tolerances::default()
    });
    let mut best: Best<Vec<f64>> = Best::default();
    let mut lowest_infeasible = f64::INFINITY;
    while es.stopped().is_none() {
        let xs = es.ask();
        let fitness: Vec<Fitness> = xs
            .iter()
            .map(|x| Fitness {
                objective: f(x),
                violation: g(x),
            })
            .collect();
        for (x, fit) in xs.iter().zip(&fitness) {
            best.offer(*fit, x);
            if !fit.feasible() {
                lowest_infeasible = lowest_infeasible.min(fit.objective);
            }
        }
        let order = rank(&fitness);
        let values: Vec<f64> = fitness.iter().map(Fitness::criterion_value).collect();
        es.tell(&order, &values);
    }
    let (fit, x) = best.best.expect("a feasible candidate");
    println!(
        "best {x:?} value {} after {} evaluations",
        fit.objective,
        es.evaluations()
    );
    assert!(x[0] + x[1] <= 1.0, "the reported optimum is infeasible");
    assert!((fit.objective - 0.5).abs() < 1e-6, "{}", fit.objective);
    assert!(lowest_infeasible < fit.objective, "the constraint did bind");
}
