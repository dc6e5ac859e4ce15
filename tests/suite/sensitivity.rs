//! `ffsweep sensitivity` on the physics: a factor the controller does not read (the
//! model-based stiffness scale under controller `prismatic`) has indices exactly zero, since
//! every pair of runs that differ only in it gives identical outputs; factors that drive the
//! contact have clearly non-zero ones; a rerun keeps every chunk and writes the same table;
//! Morris screening gives the same zero; bad configs are refused.

use crate::common::{cells, root, temp_dir};
use ffsweep::output::parquet::read_table;
use ffsweep::study::config::SensitivityConfig;
use ffsweep::study::store::{float_column, text_column};
use ffsweep::study::{run_sensitivity as sensitivity, StudyRequest};
use ffsweep::sweep::load::model_facts;
use std::path::{Path, PathBuf};

fn config(dir: &Path, method: &str, samples: u64) -> PathBuf {
    let path = dir.join(format!("{method}.toml"));
    std::fs::write(
        &path,
        format!(
            r#"
[sensitivity]
name = "sens"
base = "{}"
controllers = ["prismatic"]
method = "{method}"
samples = {samples}
seed = 3
resamples = 200
chunk_size = 16
metrics = ["peak_base_rate_degps", "largest_peak_joint_torque_Nm", "contact_time_s"]

[scenario.approach]
gap = 0.0005
hold_time = 0.2

[[factors]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"

[[factors]]
parameter = "approach.speed"
min = 2.0e-3
max = 8.0e-3

[[factors]]
parameter = "model_based.stiffness_scale"
min = 0.5
max = 2.0
"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    path
}

fn run(config: &Path, out: &Path) {
    sensitivity(&StudyRequest {
        out: Some(out.to_path_buf()),
        ..StudyRequest::new(config)
    })
    .unwrap();
}

/// (factor, metric) -> the row's four values.
fn table(out: &Path, a: &str, b: &str) -> Vec<(String, String, f64, f64)> {
    let df = read_table(&out.join("sensitivity.parquet")).unwrap();
    let factor = text_column(&df, "factor").unwrap();
    let metric = text_column(&df, "metric").unwrap();
    let x = float_column(&df, a).unwrap();
    let y = float_column(&df, b).unwrap();
    (0..df.height())
        .map(|i| (factor[i].clone(), metric[i].clone(), x[i], y[i]))
        .collect()
}

#[test]
fn sobol_indices_of_the_physics() {
    let dir = temp_dir("sensitivity-sobol");
    let cfg = config(&dir, "sobol", 32);
    let out = dir.join("out");
    run(&cfg, &out);
    let rows = table(&out, "S1", "ST");
    assert_eq!(rows.len(), 3 * 3);
    for (factor, metric, s1, st) in &rows {
        println!("{metric} {factor}: S1 {s1:.4} ST {st:.4}");
        if factor == "model_based.stiffness_scale" {
            assert_eq!((*s1, *st), (0.0, 0.0), "{metric}");
        }
    }
    // The approach speed drives the impact: a clearly non-zero total index on every metric.
    for (factor, metric, _, st) in &rows {
        if factor == "approach.speed" {
            assert!(*st > 0.1, "{metric}: ST {st}");
        }
    }
    let runs = read_table(&out.join("runs.parquet")).unwrap();
    assert_eq!(runs.height(), 32 * 5);
    assert!(out.join("sensitivity_peak_base_rate_degps.png").exists());
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("| prismatic | `approach.speed` |"),
        "{summary}"
    );
    // A rerun keeps every chunk and writes the same table.
    let before = cells(&read_table(&out.join("sensitivity.parquet")).unwrap());
    run(&cfg, &out);
    assert_eq!(
        cells(&read_table(&out.join("sensitivity.parquet")).unwrap()),
        before
    );
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("chunks were already done and were kept"),
        "{summary}"
    );
    // A design row's factors are those of the design (the A and B blocks of base sample 0).
    let design = text_column(&runs, "design").unwrap();
    assert_eq!(&design[..5], ["A", "AB1", "AB2", "AB3", "B"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn morris_screening_of_the_physics() {
    let dir = temp_dir("sensitivity-morris");
    let out = dir.join("out");
    run(&config(&dir, "morris", 8), &out);
    let rows = table(&out, "mu_star", "sigma");
    for (factor, metric, mu_star, sigma) in &rows {
        println!("{metric} {factor}: mu* {mu_star:.4e} sigma {sigma:.4e}");
        if factor == "model_based.stiffness_scale" {
            assert_eq!((*mu_star, *sigma), (0.0, 0.0), "{metric}");
        } else if factor == "approach.speed" {
            assert!(*mu_star > 0.0);
        }
    }
    assert_eq!(
        read_table(&out.join("runs.parquet")).unwrap().height(),
        8 * 4
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_sensitivity_configs_are_refused() {
    let dir = temp_dir("sensitivity-errors");
    let good = std::fs::read_to_string(config(&dir, "sobol", 8)).unwrap();
    let cases = [
        (
            good.replace("samples = 8", "samples = 0"),
            "sensitivity.samples",
        ),
        (
            good.replace("\"contact_time_s\"]", "\"contact_tim\"]"),
            "sensitivity.metrics",
        ),
        (good.replace("min = 50.0", "min = -50.0"), "factors[0].min"),
        (
            good.replace("method = \"sobol\"", "method = \"morris\"\nlevels = 3"),
            "sensitivity.levels",
        ),
        // Accepted before and meaningless, or past what a sweep allows:
        (
            good.replace("resamples = 200", "resamples = 0"),
            "sensitivity.resamples",
        ),
        (
            good.replace("samples = 8", "samples = 1"),
            "sensitivity.samples",
        ),
        (
            good.replace("chunk_size = 16", "chunk_size = 1000000000000000000"),
            "sensitivity.chunk_size",
        ),
        // A design for a controller not analysed, or setting a factor's parameter.
        (
            format!("{good}\n[[designs]]\ncontroller = \"model_based\"\nvalues = {{ \"slider.stiffness\" = 20.0 }}\n"),
            "designs[0].controller",
        ),
        (
            format!("{good}\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.damping\" = 20.0 }}\n"),
            "designs[0].values",
        ),
        (
            good.replace("samples = 8", "samples = 10000000").replace(
                "parameter = \"approach.speed\"\nmin = 2.0e-3\nmax = 8.0e-3",
                "parameter = \"integrator.dt\"\nmin = 1.0e-8\nmax = 1.0e-4",
            ),
            "sensitivity",
        ),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let message = SensitivityConfig::load(&path, &model_facts)
            .unwrap_err()
            .to_string();
        assert!(
            message.contains(&format!("key `{key}`")),
            "case {i}: {message}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ranks_tie_and_heavy_tails_and_wide_intervals_are_flagged_naming_the_statistic() {
    use ffsweep::study::config::Transform;
    use ffsweep::study::sensitivity::{warnings, IndexRow};
    // Ranks: ties share their mean rank, NaN stays out.
    let r = Transform::Rank.apply(&[3.0, f64::NAN, 1.0, 3.0, 2.0]);
    assert_eq!(r[0], 3.5);
    assert!(r[1].is_nan());
    assert_eq!((r[2], r[3], r[4]), (1.0, 3.5, 2.0));
    let l = Transform::Log.apply(&[1.0, 0.0, -1.0]);
    assert!(l[0] == 0.0 && l[1].is_nan() && l[2].is_nan());

    let dir = temp_dir("sensitivity-warnings");
    let config = SensitivityConfig::load(&config(&dir, "sobol", 8), &model_facts).unwrap();
    // One controller, three metrics: the first heavy-tailed (one run 100x the others), the
    // second ordinary, the third with an index of 0.2 +- 0.3.
    let n = 40;
    let heavy: Vec<f64> = (0..n)
        .map(|i| if i == 7 { 100.0 } else { 1.0 + 0.01 * i as f64 })
        .collect();
    let plain: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let outputs = vec![vec![heavy, plain.clone(), plain]];
    let row = |metric: &str, values: [f64; 4]| IndexRow {
        controller: "prismatic".into(),
        metric: metric.into(),
        factor: "slider.damping".into(),
        values,
        used: 8,
        dropped: 0,
    };
    let rows = vec![
        row("peak_base_rate_degps", [0.5, 0.1, 0.6, 0.1]),
        row("largest_peak_joint_torque_Nm", [0.5, 0.1, 0.6, 0.1]),
        row("contact_time_s", [0.2, 0.3, 0.6, 0.1]),
    ];
    let w = warnings(&config, &rows, &outputs);
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(
        w[0].contains("`peak_base_rate_degps` is heavy-tailed") && w[0].contains("excess kurtosis"),
        "{w:?}"
    );
    assert!(
        w[1].contains("`contact_time_s`") && w[1].contains("S1 0.200 +- 0.300"),
        "{w:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn morris_names_the_factors_whose_effects_were_left_out_once() {
    let dir = temp_dir("sensitivity-morris-left-out");
    let path = dir.join("morris.toml");
    // E up to 1e8 at dt = 5e-3 diverges under `prismatic`: some effects are left out.
    std::fs::write(
        &path,
        format!(
            r#"
[sensitivity]
name = "left_out"
base = "{}"
controllers = ["prismatic"]
method = "morris"
samples = 6
seed = 5
resamples = 50
chunk_size = 32
metrics = ["peak_base_rate_degps", "contact_time_s", "peak_contact_force_N"]

[scenario.integrator]
dt = 5.0e-3

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.5

[[factors]]
parameter = "slider.stiffness"
min = 10.0
max = 1.0e8
spacing = "log"

[[factors]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"
"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    run(&path, &out);
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let lines: Vec<&str> = summary.lines().filter(|l| l.contains("left out")).collect();
    assert_eq!(lines.len(), 1, "{summary}");
    assert!(lines[0].contains("`slider.stiffness`"), "{}", lines[0]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_design_holds_its_values_in_every_instance_of_its_controller_while_the_factors_vary() {
    use ffsweep::study::sensitivity::{instance, Design};
    let dir = temp_dir("sensitivity-design");
    let text = std::fs::read_to_string(config(&dir, "sobol", 8))
        .unwrap()
        .replace(
            "controllers = [\"prismatic\"]",
            "controllers = [\"prismatic\", \"model_based\"]",
        );
    let path = dir.join("design.toml");
    std::fs::write(
        &path,
        format!("{text}\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.stiffness\" = 123.0 }}\n"),
    )
    .unwrap();
    let config = SensitivityConfig::load(&path, &model_facts).unwrap();
    let design = Design::new(&config);
    let n = ffsweep::study::sensitivity::instance_count(&config);
    assert_eq!(n, 8 * (3 + 2) * 2);
    let mut dampings = std::collections::BTreeSet::new();
    for id in 0..n {
        let (i, _) = instance(&config, &design, id);
        let expected = match i.controller.name() {
            "prismatic" => 123.0,
            _ => config.base.slider.stiffness,
        };
        assert_eq!(i.scenario.slider.stiffness, expected, "instance {id}");
        dampings.insert(i.scenario.slider.damping.to_bits());
    }
    assert!(dampings.len() > 8, "the factors still vary");
    std::fs::remove_dir_all(&dir).unwrap();
}
