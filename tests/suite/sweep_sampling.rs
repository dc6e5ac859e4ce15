//! Sampling designs: grid coverage and spacing, Latin hypercube stratification, Sobol balance,
//! dispersion statistics, identical parameters across the controller axis, and determinism.

use crate::common;
use crate::common::root;
use ffsweep::error::InputErrors;
use ffsweep::inputs::Source;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sweep::config::{ModelFacts, SweepConfig};
use ffsweep::sweep::design::Design;
use ffsweep::sweep::instance::Instance;

fn no_metrics(_: &Scenario, _: &Source) -> Result<ModelFacts, InputErrors> {
    Ok(ModelFacts {
        n_revolute: 7,
        metrics: vec!["peak_contact_force_N".into()],
        model: None,
    })
}

fn config(text: &str) -> SweepConfig {
    SweepConfig::from_text(text, &root().join("sweeps/test.toml"), &no_metrics)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn all(design: &Design) -> Vec<Instance> {
    (0..design.len()).map(|i| design.instance(i)).collect()
}

fn value(i: &Instance, path: &str) -> f64 {
    i.parameters.iter().find(|(p, _)| p == path).unwrap().1
}

#[test]
fn grid_covers_every_combination_once_with_the_asked_spacing() {
    let c = config(
        r#"
[sweep]
controllers = ["prismatic"]
[[axes]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0
count = 3
spacing = "log"
[[axes]]
parameter = "approach.speed"
min = 1e-4
max = 4e-4
count = 4
"#,
    );
    let d = Design::new(&c);
    let instances = all(&d);
    assert_eq!(instances.len(), 12);
    let mut pairs: Vec<(u64, u64)> = instances
        .iter()
        .map(|i| {
            (
                (value(i, "slider.stiffness") * 1e6).round() as u64,
                (value(i, "approach.speed") * 1e12).round() as u64,
            )
        })
        .collect();
    pairs.sort();
    pairs.dedup();
    assert_eq!(pairs.len(), 12, "every combination exactly once");
    let mut e: Vec<f64> = instances
        .iter()
        .map(|i| value(i, "slider.stiffness"))
        .collect();
    e.sort_by(f64::total_cmp);
    e.dedup();
    assert_eq!(e.len(), 3);
    assert!(
        (e[1] / e[0] - 10.0).abs() < 1e-9 && (e[2] / e[1] - 10.0).abs() < 1e-9,
        "log spacing: {e:?}"
    );
    let mut v: Vec<f64> = instances
        .iter()
        .map(|i| value(i, "approach.speed"))
        .collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    assert!(
        v.windows(2).all(|w| ((w[1] - w[0]) - 1e-4).abs() < 1e-15),
        "linear spacing: {v:?}"
    );
    // The parameters really reach the scenario.
    assert!(instances
        .iter()
        .all(|i| i.scenario.slider.stiffness == value(i, "slider.stiffness")));
}

#[test]
fn latin_hypercube_puts_one_sample_in_each_stratum_of_each_axis() {
    let n = 50;
    let c = config(&format!(
        r#"
[sweep]
controllers = ["prismatic"]
sampling = "lhs"
samples = {n}
seed = 9
[[axes]]
parameter = "slider.stiffness"
min = 0.0
max = 100.0
[[axes]]
parameter = "slider.damping"
min = 100.0
max = 1000.0
[[axes]]
parameter = "target.mass"
min = 1.0
max = 1e4
spacing = "log"
"#
    ));
    let d = Design::new(&c);
    let instances = all(&d);
    for (path, lo, hi, log) in [
        ("slider.stiffness", 0.0, 100.0, false),
        ("slider.damping", 100.0, 1000.0, false),
        ("target.mass", 1.0, 1e4, true),
    ] {
        let mut strata: Vec<usize> = instances
            .iter()
            .map(|i| {
                let x = value(i, path);
                let u = if log {
                    (x.ln() - f64::ln(lo)) / (f64::ln(hi) - f64::ln(lo))
                } else {
                    (x - lo) / (hi - lo)
                };
                (u * n as f64).floor() as usize
            })
            .collect();
        strata.sort();
        assert_eq!(strata, (0..n).collect::<Vec<_>>(), "{path}");
    }
}

#[test]
fn sobol_points_are_balanced_in_every_axis() {
    let n = 64;
    let c = config(&format!(
        r#"
[sweep]
controllers = ["prismatic"]
sampling = "sobol"
samples = {n}
seed = 4
[[axes]]
parameter = "slider.stiffness"
min = 0.0
max = 1.0
[[axes]]
parameter = "slider.damping"
min = 0.0
max = 1.0
[[axes]]
parameter = "contact.friction"
min = 0.0
max = 1.0
"#
    ));
    let instances = all(&Design::new(&c));
    for path in ["slider.stiffness", "slider.damping", "contact.friction"] {
        let mut strata: Vec<usize> = instances
            .iter()
            .map(|i| (value(i, path) * n as f64) as usize)
            .collect();
        strata.sort();
        assert_eq!(strata, (0..n).collect::<Vec<_>>(), "{path}");
    }
    // The first two axes form a (0, 6, 2)-net: one point per 8 x 8 box.
    let mut boxes = vec![0; 64];
    for i in &instances {
        let (x, y) = (
            (value(i, "slider.stiffness") * 8.0) as usize,
            (value(i, "slider.damping") * 8.0) as usize,
        );
        boxes[y * 8 + x] += 1;
    }
    assert!(boxes.iter().all(|&b| b == 1), "{boxes:?}");
}

#[test]
fn dispersions_have_the_configured_statistics_and_bounds() {
    let n = 4000;
    let c = config(&format!(
        r#"
[sweep]
controllers = ["prismatic"]
replicates = {n}
seed = 5
[[dispersions]]
parameter = "target.angular_velocity.x"
distribution = "normal"
mean = 0.2
std = 0.5
[[dispersions]]
parameter = "target.lateral_offset.y"
distribution = "uniform"
min = -0.01
max = 0.03
[[dispersions]]
parameter = "approach.speed"
distribution = "normal"
std = 0.5
relative = true
bounds = [2e-4, 6e-4]
"#
    ));
    let instances = all(&Design::new(&c));
    assert_eq!(instances.len(), n);
    let stats = |path: &str| {
        let v: Vec<f64> = instances.iter().map(|i| value(i, path)).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
        (mean, var.sqrt(), v)
    };
    let (mean, std, _) = stats("target.angular_velocity.x");
    let se = 0.5 / (n as f64).sqrt();
    assert!((mean - 0.2).abs() < 4.0 * se, "normal mean {mean}");
    assert!((std - 0.5).abs() < 0.05 * 0.5, "normal std {std}");
    let (mean, std, v) = stats("target.lateral_offset.y");
    assert!(v.iter().all(|&x| (-0.01..=0.03).contains(&x)));
    assert!(
        (mean - 0.01).abs() < 4.0 * 0.04 / 12f64.sqrt() / (n as f64).sqrt(),
        "uniform mean {mean}"
    );
    assert!(
        (std - 0.04 / 12f64.sqrt()).abs() < 0.05 * 0.04 / 12f64.sqrt(),
        "uniform std {std}"
    );
    let (_, _, v) = stats("approach.speed");
    assert!(v.iter().all(|&x| (2e-4..=6e-4).contains(&x)), "bounds hold");
    // The draws reach the scenario.
    assert!(instances
        .iter()
        .all(|i| i.scenario.target.angular_velocity_deg_s[0]
            == value(i, "target.angular_velocity.x")));
}

#[test]
fn controllers_share_parameters_and_the_same_seed_gives_the_same_instances() {
    let text = r#"
[sweep]
controllers = ["model_based", "prismatic"]
sampling = "random"
samples = 20
replicates = 3
seed = 11
[[axes]]
parameter = "target.mass"
min = 10.0
max = 1000.0
spacing = "log"
[[dispersions]]
parameter = "target.lateral_offset.x"
distribution = "normal"
std = 0.01
"#;
    let (a, b) = (config(text), config(text));
    let (da, db) = (Design::new(&a), Design::new(&b));
    assert_eq!(da.len(), 120);
    for id in 0..da.len() {
        let (x, y) = (da.instance(id), db.instance(id));
        assert_eq!(x.parameters, y.parameters);
        assert_eq!(
            (x.seed, x.sample, x.replicate, x.controller),
            (y.seed, y.sample, y.replicate, y.controller)
        );
    }
    for pair in (0..da.len()).step_by(2) {
        let (m, p) = (da.instance(pair), da.instance(pair + 1));
        assert_eq!(m.controller, ControllerKind::ModelBased);
        assert_eq!(p.controller, ControllerKind::Prismatic);
        assert_eq!(
            m.parameters, p.parameters,
            "identical instances across the controller axis"
        );
    }
    let other = config(&text.replace("seed = 11", "seed = 12"));
    assert_ne!(
        Design::new(&other).instance(0).parameters,
        da.instance(0).parameters
    );
}

#[test]
fn a_plain_scenario_file_sweeps_its_controllers_once_each() {
    let c = SweepConfig::load(&root().join("sweeps/paper.toml"), &no_metrics).unwrap();
    assert_eq!(
        c.name, "paper_sweep",
        "apart from the outputs of `ffsweep run`"
    );
    let d = Design::new(&c);
    let instances = all(&d);
    assert_eq!(instances.len(), 2);
    assert_eq!(instances[0].controller, ControllerKind::ModelBased);
    assert_eq!(instances[1].controller, ControllerKind::Prismatic);
    let (_, paper) = common::paper();
    assert_eq!(instances[0].scenario, paper);
}

#[test]
fn geometric_explicit_values_get_log_spacing_with_a_warning_unless_spacing_is_written() {
    let axis = |values: &str, spacing: &str| {
        format!(
            "[sweep]\ncontrollers = [\"prismatic\"]\n[[axes]]\nparameter = \"slider.stiffness\"\nvalues = {values}\n{spacing}\n[[axes]]\nparameter = \"approach.speed\"\nvalues = [1.0e-3, 2.0e-3]\n"
        )
    };
    use ffsweep::sweep::config::Spacing;
    use ffsweep::sweep::heatmaps::binning;
    // Powers of ten, a 1-3-10 series, the 1-2-5 series: log, said once.
    for values in [
        "[1.0, 10.0, 100.0, 1000.0]",
        "[3000.0, 10.0, 30.0, 100.0, 300.0, 1000.0]",
        "[1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]",
    ] {
        let c = config(&axis(values, ""));
        assert_eq!(c.file.axes[0].spacing, Spacing::Log, "{values}");
        assert_eq!(c.file.axes[1].spacing, Spacing::Linear);
        assert_eq!(c.warnings.len(), 1, "{:?}", c.warnings);
        assert!(
            c.warnings[0].contains("axis `slider.stiffness` (axes[0]) are geometric"),
            "{}",
            c.warnings[0]
        );
        // Heatmap cells are log-spaced: each value sits at the geometric centre of its cell.
        let b = binning(&c, "slider.stiffness", 16, (0.0, 1.0));
        assert!(b.log);
        let grid = b.grid.clone().unwrap();
        for (k, v) in grid.iter().enumerate() {
            let centre = (b.edges[k] * b.edges[k + 1]).sqrt();
            if k > 0 && k + 1 < grid.len() {
                assert!((centre / v - 1.0).abs() < 0.3, "{v} in {:?}", b.edges);
            }
        }
        // Written out, linear stays linear and nothing is said.
        let c = config(&axis(values, "spacing = \"linear\""));
        assert_eq!(c.file.axes[0].spacing, Spacing::Linear);
        assert!(c.warnings.is_empty(), "{:?}", c.warnings);
        assert!(!binning(&c, "slider.stiffness", 16, (0.0, 1.0)).log);
    }
    // Evenly spaced, too short, under a decade, or not positive: linear, nothing said.
    for values in [
        "[10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0]",
        "[1.0, 100.0]",
        "[1.0, 2.0, 4.0]",
        "[0.0, 10.0, 100.0]",
        "[1.0, 10.0, 11.0, 1000.0]",
    ] {
        let c = config(&axis(values, ""));
        assert_eq!(c.file.axes[0].spacing, Spacing::Linear, "{values}");
        assert!(c.warnings.is_empty(), "{values}: {:?}", c.warnings);
    }
}

#[test]
fn a_dispersed_axis_keeps_its_design_value_in_a_nominal_column() {
    let c = config(
        r#"
[sweep]
controllers = ["prismatic"]
replicates = 3
[[axes]]
parameter = "target.mass"
values = [100.0, 1000.0]
[[dispersions]]
parameter = "target.mass"
distribution = "normal"
std = 0.1
relative = true
"#,
    );
    let design = Design::new(&c);
    let blank = ffsweep::backend::cpu::invalid(String::new());
    for i in all(&design) {
        let row = ffsweep::sweep::runner::row(&i, &blank, &design, 7);
        let get = |name: &str| {
            row.iter()
                .find(|c| c.name == name)
                .map(|c| match c.value {
                    ffsweep::sim::metrics::CellValue::Float(x) => x,
                    _ => f64::NAN,
                })
                .unwrap_or_else(|| panic!("no column {name}"))
        };
        let nominal = get("target.mass_nominal");
        let dispersed = get("target.mass");
        assert_eq!(nominal, [100.0, 1000.0][(i.sample / 3) as usize]);
        assert!(dispersed != nominal && (dispersed / nominal - 1.0).abs() < 0.6);
    }
    // Without a dispersion of an axis, no such column: the table is as it was.
    let plain = config(
        "[sweep]\ncontrollers = [\"prismatic\"]\n[[axes]]\nparameter = \"target.mass\"\nvalues = [100.0]\n",
    );
    let d = Design::new(&plain);
    assert!(d.nominal_columns(&d.instance(0)).is_empty());
}

#[test]
fn each_controller_runs_its_own_design_and_the_rest_of_the_instance_is_shared() {
    let text = r#"
[sweep]
base = "capture_paper.toml"
controllers = ["model_based", "prismatic", "admittance"]
replicates = 2
seed = 3
[[axes]]
parameter = "target.mass"
values = [100.0, 1000.0]
[[dispersions]]
parameter = "target.lateral_offset.x"
distribution = "normal"
std = 0.002
[[designs]]
controller = "prismatic"
values = { "slider.stiffness" = 12.5, "schedule[1].damping" = 70.0 }
[[designs]]
controller = "model_based"
values = { "model_based.stiffness_scale" = 0.25 }
"#;
    let c = config(text);
    let base = &c.base;
    let design = Design::new(&c);
    let columns: Vec<&str> = design.columns().iter().map(|p| p.path).collect();
    assert_eq!(
        columns,
        [
            "target.mass",
            "target.lateral_offset.x",
            "schedule[1].damping",
            "slider.stiffness",
            "model_based.stiffness_scale"
        ],
        "the designs' parameters are columns after the axes and dispersions"
    );
    let instances = all(&design);
    assert_eq!(instances.len(), 12);
    for i in &instances {
        let s = &i.scenario;
        let (stiffness, damping, scale) = (
            s.slider.stiffness,
            s.schedule[1].damping,
            s.model_based.stiffness_scale,
        );
        match i.controller {
            ControllerKind::Prismatic => {
                assert_eq!((stiffness, damping), (12.5, Some(70.0)));
                assert_eq!(scale, base.model_based.stiffness_scale);
            }
            ControllerKind::ModelBased => {
                assert_eq!(scale, 0.25);
                assert_eq!(stiffness, base.slider.stiffness);
                assert_eq!(damping, base.schedule[1].damping);
            }
            _ => {
                assert_eq!(scale, base.model_based.stiffness_scale);
                assert_eq!(stiffness, base.slider.stiffness);
            }
        }
        assert_eq!(
            value(i, "slider.stiffness"),
            stiffness,
            "the row says what ran"
        );
        assert_eq!(value(i, "model_based.stiffness_scale"), scale);
    }
    // The axes and the dispersion draws stay identical across the controller axis.
    for triple in instances.chunks(3) {
        let shared = |i: &Instance| (value(i, "target.mass"), value(i, "target.lateral_offset.x"));
        assert_eq!(shared(&triple[0]), shared(&triple[1]));
        assert_eq!(shared(&triple[0]), shared(&triple[2]));
    }
}

#[test]
fn a_corners_design_puts_each_dispersion_at_its_extremes_first_for_every_controller() {
    let text = r#"
[sweep]
controllers = ["model_based", "prismatic"]
replicates = 6
replicate_design = "corners+random"
seed = 5
[[axes]]
parameter = "target.mass"
values = [100.0, 1000.0]
[[dispersions]]
parameter = "target.lateral_offset.x"
distribution = "normal"
std = 0.002
[[dispersions]]
parameter = "approach.speed"
distribution = "uniform"
min = -0.2
max = 0.2
relative = true
"#;
    let c = config(text);
    let design = Design::new(&c);
    let nominal_speed = c.base.approach.speed;
    let instances = all(&design);
    assert_eq!(instances.len(), 2 * 6 * 2);
    for i in &instances {
        let (x, v) = (
            value(i, "target.lateral_offset.x"),
            value(i, "approach.speed"),
        );
        // 2^2 = 4 corners fit in 6 replicates: replicate r's bit k says dispersion k is high.
        let expected = match i.replicate {
            0 => Some((-0.004, 0.8)),
            1 => Some((0.004, 0.8)),
            2 => Some((-0.004, 1.2)),
            3 => Some((0.004, 1.2)),
            _ => None,
        };
        match expected {
            Some((ex, ev)) => {
                assert!((x - ex).abs() < 1e-15, "replicate {}: x {x}", i.replicate);
                assert!(
                    (v - ev * nominal_speed).abs() < 1e-15,
                    "replicate {}: speed {v}",
                    i.replicate
                );
            }
            None => assert!(x.abs() < 0.02 && x != 0.0, "a random draw: {x}"),
        }
    }
    for pair in instances.chunks(2) {
        assert_eq!(
            pair[0].parameters, pair[1].parameters,
            "shared by both controllers"
        );
    }
}

#[test]
fn the_paper_replicates_are_the_tuned_replicates_without_their_designs() {
    let read = |name: &str| -> toml::Table {
        let mut t: toml::Table =
            toml::from_str(&std::fs::read_to_string(root().join("sweeps").join(name)).unwrap())
                .unwrap();
        t.remove("designs");
        t["sweep"].as_table_mut().unwrap().remove("name");
        t
    };
    let tuned = read("capture_replicates.toml");
    assert_eq!(tuned, read("capture_replicates_paper.toml"));
    assert!(
        std::fs::read_to_string(root().join("sweeps/capture_replicates.toml"))
            .unwrap()
            .contains("[[designs]]"),
        "the tuned file has its designs"
    );
}
