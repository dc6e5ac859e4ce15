//! `ffsweep optimize` on the physics: the constrained optimum of two slider parameters against
//! the best feasible cell of a 32 x 32 grid over the same box, computed here; an optimisation
//! killed part-way and resumed gives the same history as an uninterrupted one; two objectives
//! give a Pareto front of feasible, mutually non-dominated evaluations; an impossible
//! constraint leaves no optimum; bad configs are refused with file, line and key.

use crate::common;
use crate::common::{cells, root, temp_dir};
use ffsweep::output::parquet::read_table;
use ffsweep::study::config::OptimizeConfig;
use ffsweep::study::{run_optimize as optimize, StudyRequest};
use ffsweep::sweep::job::{run_sweep, SweepRequest};
use ffsweep::sweep::load::model_facts;
use std::path::{Path, PathBuf};
use std::process::Command;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn base() -> String {
    root().join("sweeps/paper.toml").display().to_string()
}

fn run_optimize(config: &Path, out: &Path, threads: usize, budget: Option<u64>) {
    optimize(&StudyRequest {
        threads,
        out: Some(out.to_path_buf()),
        budget,
        ..StudyRequest::new(config)
    })
    .unwrap();
}

fn bools(df: &polars::prelude::DataFrame, name: &str) -> Vec<bool> {
    column(df, name).iter().map(|&v| v == 1.0).collect()
}

fn column(df: &polars::prelude::DataFrame, name: &str) -> Vec<f64> {
    ffsweep::study::store::float_column(df, name).unwrap()
}

/// The shortened instances of the test: the approach starts 1 mm from the target at 2 mm/s
/// (contact after about 0.67 s) and the run ends 1 s after the virtual trajectory stops: 2.5 s
/// in all, a tenth of the paper case's steps, with the same contact physics.
const SHORT: &str = r#"
[scenario.approach]
gap = 0.001
speed = 2.0e-3
hold_time = 1.0
"#;

/// The constraint: the contact lasts at least 1.8 s of the 1.83 s between first contact and
/// the end of the run. The unconstrained peak base rate is lowest at the softest corner of
/// the box (least stiffness and damping, where the sphere bounces off in several short
/// contacts); this constraint removes that corner and the optimum moves inside the box.
const CONTACT_TIME: f64 = 1.8;

#[test]
fn two_slider_parameters_reach_the_best_feasible_grid_cell_with_a_fifth_of_its_evaluations() {
    let dir = temp_dir("optimize-grid");
    // The reference: the 32 x 32 grid over the box of sweeps/impedance_map.toml (stiffness 4 to
    // 4000 N/m, damping 20 to 5000 N s/m, log axes), computed here with the sweep engine on
    // the same shortened instances (about 40 s on 2 cores), so that it always matches the
    // physics the optimiser sees.
    let grid = write(
        &dir,
        "grid.toml",
        &format!(
            r#"
[sweep]
name = "grid"
base = "{}"
controllers = ["prismatic"]
sampling = "grid"
chunk_size = 128
{SHORT}
[[axes]]
parameter = "slider.stiffness"
min = 4.0
max = 4000.0
count = 32
spacing = "log"

[[axes]]
parameter = "slider.damping"
min = 20.0
max = 5000.0
count = 32
spacing = "log"
"#,
            base()
        ),
    );
    run_sweep(&SweepRequest {
        out: Some(dir.join("grid")),
        ..SweepRequest::new(&grid)
    })
    .unwrap();
    let df = read_table(&dir.join("grid/runs.parquet")).unwrap();
    let rate = column(&df, "peak_base_rate_degps");
    let time = column(&df, "contact_time_s");
    let stiffness = column(&df, "slider.stiffness");
    let damping = column(&df, "slider.damping");
    assert_eq!(rate.len(), 1024);
    let argmin = |feasible: &dyn Fn(usize) -> bool| {
        (0..rate.len())
            .filter(|&i| feasible(i))
            .min_by(|&a, &b| rate[a].total_cmp(&rate[b]))
            .unwrap()
    };
    let free = argmin(&|_| true);
    let best = argmin(&|i| time[i] >= CONTACT_TIME);
    let corner = |i: usize| {
        [4.0, 4000.0]
            .iter()
            .any(|v| (stiffness[i] - v).abs() < 1e-9 * v)
            && [20.0, 5000.0]
                .iter()
                .any(|v| (damping[i] - v).abs() < 1e-9 * v)
    };
    println!(
        "grid: unconstrained minimum {:.6e} at E = {:.4}, D = {:.4}; feasible minimum {:.6e} at E = {:.4}, D = {:.4} ({} of 1024 cells feasible)",
        rate[free],
        stiffness[free],
        damping[free],
        rate[best],
        stiffness[best],
        damping[best],
        time.iter().filter(|&&t| t >= CONTACT_TIME).count()
    );
    assert!(
        corner(free),
        "the unconstrained optimum is the softest corner"
    );
    assert!(!corner(best), "the constrained optimum is not a corner");
    assert!(rate[free] < rate[best], "the constraint binds");

    // The optimisation: CMA-ES with IPOP restarts from the box centre, at most 1024 / 5
    // evaluations.
    let config = write(
        &dir,
        "opt.toml",
        &format!(
            r#"
[optimize]
name = "slider_opt"
base = "{}"
controllers = ["prismatic"]
budget = 204
seed = 1
{SHORT}
[[variables]]
parameter = "slider.stiffness"
min = 4.0
max = 4000.0
spacing = "log"

[[variables]]
parameter = "slider.damping"
min = 20.0
max = 5000.0
spacing = "log"

[[objectives]]
metric = "peak_base_rate_degps"

[[constraints]]
metric = "contact_time_s"
at_least = {CONTACT_TIME}
"#,
            base()
        ),
    );
    let out = dir.join("opt");
    run_optimize(&config, &out, 0, None);
    let history = read_table(&out.join("history.parquet")).unwrap();
    assert!(
        history.height() <= 1024 / 5,
        "{} evaluations",
        history.height()
    );
    let objective = column(&history, "mean_peak_base_rate_degps");
    let feasible = bools(&history, "feasible");
    let found = (0..objective.len())
        .filter(|&i| feasible[i])
        .map(|i| objective[i])
        .fold(f64::INFINITY, f64::min);
    println!(
        "optimiser: best feasible {found:.6e} after {} evaluations ({:+.3} % against the grid)",
        history.height(),
        100.0 * (found / rate[best] - 1.0)
    );
    assert!(
        found <= 1.01 * rate[best],
        "{found} vs the grid's {}",
        rate[best]
    );
    // The reported optimum is the best feasible evaluation, and best.toml runs it.
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains(&format!("{found:.6e}")), "{summary}");
    let best_toml = ffsweep::sim::scenario::Scenario::load(&out.join("best.toml")).unwrap();
    let rerun = common::run(
        &common::model(),
        &best_toml,
        ffsweep::sim::scenario::ControllerKind::Prismatic,
    );
    assert_eq!(
        rerun.peak_base_rate, found,
        "best.toml reproduces the optimum"
    );
    assert!(rerun.contact_time >= CONTACT_TIME);
    // The summary's `[[designs]]` block, pasted into a sweep of the same case, runs the optimum.
    let block = summary
        .split("```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("a [[designs]] block in summary.md");
    let sweep_text = format!(
        "[sweep]\nbase = \"{}\"\ncontrollers = [\"prismatic\"]\n{SHORT}\n{block}",
        base()
    );
    let sweep = ffsweep::sweep::config::SweepConfig::from_text(
        &sweep_text,
        &dir.join("designs.toml"),
        &model_facts,
    )
    .unwrap_or_else(|e| panic!("{e}\n{sweep_text}"));
    let instance = ffsweep::sweep::design::Design::new(&sweep).instance(0);
    assert_eq!(
        (
            instance.scenario.slider.stiffness,
            instance.scenario.slider.damping
        ),
        (best_toml.slider.stiffness, best_toml.slider.damping),
        "the designs carry the optimum's exact values"
    );
    let from_designs = common::run(&common::model(), &instance.scenario, instance.controller);
    assert_eq!(from_designs.peak_base_rate, found);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A small robust problem: 2 replicates with a dispersed approach speed, IPOP restarts after
/// short runs (a coarse TolX), 0.7 s instances.
fn small_config(dir: &Path, seed: u64) -> PathBuf {
    write(
        dir,
        &format!("small-{seed}.toml"),
        &format!(
            r#"
[optimize]
name = "small"
base = "{}"
controllers = ["prismatic", "model_based"]
replicates = 2
budget = 60
seed = {seed}
restarts = "ipop"
tol_x = 0.05

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.2

[[variables]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0
spacing = "log"
controllers = ["prismatic"]

[[variables]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"
controllers = ["prismatic"]

[[variables]]
parameter = "model_based.stiffness_scale"
min = 0.1
max = 10.0
spacing = "log"
controllers = ["model_based"]

[[objectives]]
metric = "peak_base_rate_degps"
aggregate = "max"

[[constraints]]
metric = "peak_contact_force_N"
aggregate = "p95"
at_most = 7.2

[[constraints]]
metric = "in_contact_at_end"
equals = true
fraction = 0.5

[[dispersions]]
parameter = "approach.speed"
distribution = "uniform"
min = -0.1
max = 0.1
relative = true
"#,
            base()
        ),
    )
}

#[test]
fn an_optimisation_killed_part_way_and_resumed_has_the_same_history() {
    let dir = temp_dir("optimize-kill");
    let config = small_config(&dir, 4);
    let reference = dir.join("reference");
    run_optimize(&config, &reference, 2, None);
    let killed = dir.join("killed");
    let before = common::process::kill_after_chunks("optimize", &config, &killed, 3);
    let total = std::fs::read_dir(reference.join("chunks")).unwrap().count();
    assert!(
        before < total,
        "the kill came too late ({before} of {total} chunks)"
    );
    assert!(!killed.join("history.parquet").exists());
    run_optimize(&config, &killed, 2, None);
    for name in ["history.parquet", "runs.parquet"] {
        let a = read_table(&reference.join(name)).unwrap();
        let b = read_table(&killed.join(name)).unwrap();
        assert_eq!(cells(&a), cells(&b), "{name}");
    }
    let summary = std::fs::read_to_string(killed.join("summary.md")).unwrap();
    assert!(
        summary.contains("were already done and were kept"),
        "{summary}"
    );
    // Restarts happened (the coarse TolX ends runs early) and were replayed identically.
    let history = read_table(&reference.join("history.parquet")).unwrap();
    assert!(
        column(&history, "run").iter().any(|&r| r > 0.0),
        "no restart happened"
    );
    // The same seed gives the same history; another seed another one.
    let again = dir.join("again");
    run_optimize(&config, &again, 1, None);
    assert_eq!(
        cells(&read_table(&again.join("history.parquet")).unwrap()),
        cells(&history)
    );
    let other = dir.join("other");
    run_optimize(&small_config(&dir, 5), &other, 2, None);
    assert_ne!(
        cells(&read_table(&other.join("history.parquet")).unwrap()),
        cells(&history)
    );
    // A larger --budget continues the same run: its history starts with the shorter one.
    run_optimize(&config, &killed, 2, Some(90));
    let longer = read_table(&killed.join("history.parquet")).unwrap();
    let (short, long) = (cells(&history), cells(&longer));
    assert!(long.len() > short.len());
    for row in &short {
        assert!(long.contains(row), "a row of the shorter run is missing");
    }
    // A changed config is refused.
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("at_most = 7.2", "at_most = 7.0");
    std::fs::write(&config, text).unwrap();
    let refused = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "optimize",
            config.to_str().unwrap(),
            "--out",
            killed.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--restart"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn constraints_are_honoured_and_an_impossible_one_leaves_no_optimum() {
    let dir = temp_dir("optimize-constraints");
    let config = small_config(&dir, 9);
    let out = dir.join("out");
    run_optimize(&config, &out, 2, Some(24));
    let history = read_table(&out.join("history.parquet")).unwrap();
    let feasible = bools(&history, "feasible");
    let p95 = column(&history, "c0_p95_peak_contact_force_N");
    let held = column(&history, "c1_fraction_in_contact_at_end");
    for i in 0..feasible.len() {
        let ok = p95[i] <= 7.2 && held[i] >= 0.5;
        assert_eq!(feasible[i], ok, "row {i}: p95 {}, held {}", p95[i], held[i]);
    }
    // Every controller's reported optimum is its best feasible evaluation.
    let controller = ffsweep::study::store::text_column(&history, "controller").unwrap();
    let objective = column(&history, "max_peak_base_rate_degps");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    for c in ["prismatic", "model_based"] {
        let best = (0..objective.len())
            .filter(|&i| controller[i] == c && feasible[i])
            .map(|i| objective[i])
            .fold(f64::INFINITY, f64::min);
        assert!(best.is_finite(), "{c} found something feasible");
        assert!(summary.contains(&format!("{best:.6e}")), "{c}: {summary}");
    }
    assert!(out.join("best_prismatic.toml").exists() && out.join("best.toml").exists());

    // Nothing can keep the contact force at zero: no optimum, no best.toml.
    let text = std::fs::read_to_string(&config).unwrap().replace(
        "aggregate = \"p95\"\nat_most = 7.2",
        "aggregate = \"p95\"\nat_most = 0.0",
    );
    let impossible = write(&dir, "impossible.toml", &text);
    let out = dir.join("impossible");
    run_optimize(&impossible, &out, 2, Some(12));
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("no feasible candidate was found"),
        "{summary}"
    );
    assert!(!out.join("best.toml").exists() && !out.join("best_prismatic.toml").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn two_objectives_give_a_pareto_front_of_feasible_non_dominated_points() {
    let dir = temp_dir("optimize-pareto");
    // A real trade-off: a faster approach makes contact sooner but disturbs the base more.
    let text = format!(
        r#"
[optimize]
base = "{}"
controllers = ["prismatic"]
replicates = 2
budget = 32
population = 8
seed = 2

[scenario.approach]
gap = 0.0005
hold_time = 0.2

[[variables]]
parameter = "approach.speed"
min = 1.0e-3
max = 1.0e-2
spacing = "log"

[[variables]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"

[[objectives]]
metric = "peak_base_rate_degps"
aggregate = "max"

[[objectives]]
metric = "first_contact_time_s"

[[constraints]]
metric = "peak_contact_force_N"
aggregate = "max"
at_most = 7.2

[[dispersions]]
parameter = "target.lateral_offset.x"
distribution = "normal"
std = 0.002
"#,
        base()
    );
    let config = write(&dir, "pareto.toml", &text);
    let out = dir.join("out");
    run_optimize(&config, &out, 2, Some(32));
    let front = read_table(&out.join("pareto.parquet")).unwrap();
    assert!(front.height() >= 2, "{} points", front.height());
    let controller = ffsweep::study::store::text_column(&front, "controller").unwrap();
    let a = column(&front, "max_peak_base_rate_degps");
    let b = column(&front, "mean_first_contact_time_s");
    for i in 0..a.len() {
        for j in 0..a.len() {
            if controller[i] == controller[j] && i != j {
                let dominates = a[j] <= a[i] && b[j] <= b[i] && (a[j] < a[i] || b[j] < b[i]);
                assert!(!dominates, "front point {i} is dominated by {j}");
            }
        }
    }
    // Every front point is a feasible evaluation of the history.
    let history = read_table(&out.join("history.parquet")).unwrap();
    let ha = column(&history, "max_peak_base_rate_degps");
    let feasible = bools(&history, "feasible");
    for v in &a {
        let i = ha.iter().position(|h| h == v).expect("in the history");
        assert!(feasible[i]);
    }
    assert!(out.join("pareto.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_optimisation_configs_are_refused_with_file_line_and_key() {
    let dir = temp_dir("optimize-errors");
    let good = std::fs::read_to_string(small_config(&dir, 1)).unwrap();
    let cases = [
        (
            good.replace("metric = \"peak_base_rate_degps\"", "metric = \"peak_base_rat\""),
            "objectives[0].metric",
        ),
        (
            good.replace("fraction = 0.5", "fraction = 1.5"),
            "constraints[1].fraction",
        ),
        (
            good.replace("equals = true", "equals = true\nat_most = 1"),
            "constraints[1].metric",
        ),
        (
            good.replace("min = 10.0\nmax = 1000.0", "min = 1000.0\nmax = 10.0"),
            "variables[0].max",
        ),
        (
            good.replace("parameter = \"slider.damping\"", "parameter = \"slider.dampin\""),
            "variables[1].parameter",
        ),
        (
            good.replace("controllers = [\"model_based\"]", "controllers = [\"prismatic\"]"),
            "variables",
        ),
        (good.replace("budget = 60", "budget = 0"), "optimize.budget"),
        (
            good.replace("restarts = \"ipop\"", "restarts = \"ipop\"\nalgorithm = \"cmaes\"")
                .replace(
                    "[[constraints]]\nmetric = \"peak_contact_force_N\"",
                    "[[objectives]]\nmetric = \"contact_time_s\"\n\n[[constraints]]\nmetric = \"peak_contact_force_N\"",
                ),
            "optimize.algorithm",
        ),
        (good.replace("seed = 1", "seed = 1\nbudjet = 3"), "optimize.budjet"),
        // Accepted before and surely unintended, or past what a sweep allows:
        (
            good.replace("equals = true", "equals = nan"),
            "constraints[1].equals",
        ),
        (good.replace("seed = 1", "seed = 1\nsigma0 = 1e300"), "optimize.sigma0"),
        (
            good.replace(
                "parameter = \"slider.damping\"\nmin = 50.0\nmax = 2000.0",
                "parameter = \"integrator.dt\"\nmin = 1.0e-12\nmax = 1.0e-4",
            ),
            "optimize",
        ),
        (
            good.replace(
                "parameter = \"slider.damping\"\nmin = 50.0\nmax = 2000.0",
                "parameter = \"approach.hold_time\"\nmin = 1.0\nmax = 1.0e12",
            ),
            "optimize",
        ),
        (
            good.replace("replicates = 2", "replicates = 100\npopulation = 1000000")
                .replace("budget = 60", "budget = 1000000"),
            "optimize",
        ),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let path = write(&dir, &format!("bad{i}.toml"), text);
        let err = OptimizeConfig::load(&path, &model_facts).unwrap_err();
        let message = err.to_string();
        assert!(
            message.contains(&format!("key `{key}`")),
            "case {i}: {message}"
        );
        assert!(
            message.contains(&format!("bad{i}.toml:")),
            "case {i}: {message}"
        );
        let status = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
            .args([
                "optimize",
                path.to_str().unwrap(),
                "--out",
                dir.join("x").to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert_eq!(status.status.code(), Some(2), "case {i}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every problem of a study file at once, each with the line and the key where it is written:
/// a typo in a `[[variables]]` entry, a string where a number belongs in an `[[objectives]]`
/// entry, a typo and a negative mass in the `[scenario]` overrides, a box outside the
/// parameter's domain, a name that is not a plain folder name, and a URDF that does not exist
/// (named by the line that asked for it).
#[test]
fn every_problem_of_a_study_file_is_reported_at_once_with_its_line() {
    let dir = temp_dir("optimize-all-errors");
    let good = std::fs::read_to_string(small_config(&dir, 1)).unwrap();
    let text = good
        .replace(
            "spacing = \"log\"\ncontrollers = [\"prismatic\"]\n\n[[variables]]\nparameter = \"slider.damping\"",
            "spacing = \"log\"\ncontrollers = [\"prismatic\"]\nstrat = 3.0\n\n[[variables]]\nparameter = \"slider.damping\"",
        )
        .replace("aggregate = \"max\"\n", "aggregate = 3\n")
        .replace("hold_time = 0.2", "hold_time = 0.2\nhold_tim = 1.0\n\n[scenario.target]\nmass = -3.0")
        .replace("min = 50.0\nmax = 2000.0", "min = -50.0\nmax = 2000.0")
        .replace("name = \"", "name = \"../");
    let path = write(&dir, "all.toml", &text);
    let message = OptimizeConfig::load(&path, &model_facts)
        .unwrap_err()
        .to_string();
    let line_of = |needle: &str| {
        text.lines()
            .position(|l| l.trim_start().starts_with(needle))
            .map(|i| i + 1)
            .unwrap_or_else(|| panic!("{needle} is not in the config"))
    };
    for (key, needle) in [
        ("variables[0].strat", "strat"),
        ("objectives[0].aggregate", "aggregate = 3"),
        ("scenario.approach.hold_tim", "hold_tim ="),
        ("scenario.target.mass", "mass = -3.0"),
        ("variables[1].min", "min = -50.0"),
        ("optimize.name", "name = \"../"),
    ] {
        let line = line_of(needle);
        assert!(
            message.contains(&format!("all.toml:{line}:"))
                && message.contains(&format!("key `{key}`")),
            "{key} at line {line} is not reported: {message}"
        );
    }
    // A missing URDF names the study file and the line that asked for it.
    let text = good.replace(
        "hold_time = 0.2",
        "hold_time = 0.2\n\n[scenario.robot]\nurdf = \"missing.urdf\"",
    );
    let path = write(&dir, "urdf.toml", &text);
    let message = OptimizeConfig::load(&path, &model_facts)
        .unwrap_err()
        .to_string();
    let line = text.lines().position(|l| l.starts_with("urdf")).unwrap() + 1;
    assert!(
        message.contains(&format!("urdf.toml:{line}:"))
            && message.contains("key `scenario.robot.urdf`")
            && message.contains("missing.urdf"),
        "{message}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The value of `parameter` at `controller`'s optimum, as the summary's "Optima" list writes
/// it (`` `slider.damping` = 1.234567e2 ``).
fn optimum_value(summary: &str, controller: &str, parameter: &str) -> f64 {
    let line = summary
        .lines()
        .find(|l| l.starts_with(&format!("- {controller}: evaluation ")))
        .unwrap_or_else(|| panic!("no optimum of {controller}: {summary}"));
    let key = format!("`{parameter}` = ");
    let rest = &line[line.find(&key).expect("the variable") + key.len()..];
    let end = rest.find([',', ';']).unwrap_or(rest.len());
    rest[..end].parse().unwrap()
}

#[test]
fn an_optimum_on_a_bound_of_its_box_is_flagged_in_the_summary_and_an_interior_one_is_not() {
    let dir = temp_dir("optimize-bounds");
    // The sooner the first contact the better: the fastest approach, the upper bound of its
    // box. CMA-ES starts there with steps of 0.2 % of the box (a step beyond the box is
    // reflected into it), so every candidate's speed lies within 1 % of the bound, and every
    // candidate's damping within about 1 % of its box's centre: one variable on a bound, one
    // inside, whichever candidate wins.
    let text = format!(
        r#"
[optimize]
base = "{}"
controllers = ["prismatic"]
replicates = 1
budget = 12
seed = 3
sigma0 = 0.002

[scenario.approach]
gap = 0.0005
hold_time = 0.1

[[variables]]
parameter = "approach.speed"
min = 1.0e-3
max = 1.0e-2
spacing = "log"
start = 1.0e-2

[[variables]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"

[[objectives]]
metric = "first_contact_time_s"
"#,
        base()
    );
    let config = write(&dir, "bounds.toml", &text);
    let out = dir.join("out");
    run_optimize(&config, &out, 2, None);
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let flagged = |parameter: &str, side: &str| {
        summary.lines().any(|l| {
            l.starts_with("  - bound: `")
                && l.contains(&format!("`{parameter}` = "))
                && l.contains(&format!("is on the {side} bound of its box"))
                && l.ends_with("widen the box or accept the physics' limit")
        })
    };
    // The unit coordinates in the log boxes, computed here.
    let unit = |x: f64, min: f64, max: f64| (x / min).ln() / (max / min).ln();
    let speed = optimum_value(&summary, "prismatic", "approach.speed");
    assert!(unit(speed, 1e-3, 1e-2) >= 0.99, "speed {speed}: {summary}");
    assert!(flagged("approach.speed", "upper"), "{summary}");
    assert!(!flagged("approach.speed", "lower"), "{summary}");
    let damping = optimum_value(&summary, "prismatic", "slider.damping");
    let u = unit(damping, 50.0, 2000.0);
    assert!(
        (0.01..0.99).contains(&u),
        "the damping at the optimum, {damping}, is not at the box's centre"
    );
    assert!(
        !flagged("slider.damping", "lower") && !flagged("slider.damping", "upper"),
        "{summary}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_shipped_study_configs_load() {
    let o = OptimizeConfig::load(&root().join("sweeps/optimize_paper.toml"), &model_facts).unwrap();
    assert_eq!(o.studies.len(), 2);
    assert_eq!(o.studies[0].variables.len(), 2);
    assert_eq!(o.studies[1].variables.len(), 3);
    // The capture study's forms: every controller, the same replicates, objectives and
    // constraints; five schedule variables per controller against two fixed ones.
    let mut forms = Vec::new();
    for (name, variables) in [
        ("optimize_capture", 5),
        ("optimize_capture_fixed", 2),
        ("optimize_capture_front", 5),
    ] {
        let o = OptimizeConfig::load(&root().join(format!("sweeps/{name}.toml")), &model_facts)
            .unwrap();
        assert_eq!(o.studies.len(), 3, "{name}");
        for st in &o.studies {
            assert_eq!(st.variables.len(), variables, "{name}: {:?}", st.controller);
        }
        assert!(o.base.capture.enabled, "{name}");
        assert_eq!(
            o.file.optimize.replicate_design,
            ffsweep::study::config::ReplicateDesign::CornersRandom,
            "{name}"
        );
        let captured = o
            .file
            .constraints
            .iter()
            .find(|c| c.metric == "captured")
            .expect("the capture constraint");
        assert!(captured.fraction.unwrap_or(1.0) >= 0.95, "{name}");
        assert_eq!(
            o.file.objectives[0].metric, "peak_base_rate_from_contact_degps",
            "{name}"
        );
        forms.push(o);
    }
    let same = |o: &OptimizeConfig| {
        (
            o.file.optimize.replicates,
            o.file.optimize.seed,
            format!("{:?}", o.file.dispersions),
            format!("{:?}", o.file.constraints),
        )
    };
    assert_eq!(same(&forms[0]), same(&forms[1]));
    assert_eq!(same(&forms[0]), same(&forms[2]));
    assert_eq!(forms[2].algorithm, ffsweep::study::config::Algorithm::Nsga2);
    let s = ffsweep::study::config::SensitivityConfig::load(
        &root().join("sweeps/sensitivity.toml"),
        &model_facts,
    )
    .unwrap();
    assert_eq!(s.file.factors.len(), 8);
    for name in ["approach_vs_mass", "monte_carlo"] {
        ffsweep::sweep::load::load_sweep(&root().join(format!("sweeps/{name}.toml"))).unwrap();
    }
}
