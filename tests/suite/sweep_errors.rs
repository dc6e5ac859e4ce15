//! Bad sweep configs are refused before anything runs: a message naming the file, the line
//! where TOML gives one, the key and what was expected, and exit code 2; never a panic.

use crate::common::root;
use std::process::Command;

/// Run `ffsweep sweep` on `text` (written beside the shipped configs, so `base = "paper.toml"`
/// resolves) and return (exit code, stderr).
fn sweep_on(name: &str, text: &str) -> (Option<i32>, String, String) {
    let path = root()
        .join("sweeps")
        .join(format!("err-{name}-{}.test.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let out_dir = std::env::temp_dir().join(format!("ffsweep-err-{name}-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "sweep",
            path.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_dir_all(&out_dir);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (out.status.code(), stderr, path.display().to_string())
}

const GOOD_HEAD: &str = "[sweep]\nbase = \"paper.toml\"\ncontrollers = [\"prismatic\"]\n";

fn assert_refused(name: &str, text: &str, line: usize, key: &str, expected: &str) {
    let (code, stderr, file) = sweep_on(name, text);
    assert_eq!(code, Some(2), "{name}: {stderr}");
    let head = format!("{file}:{line}:");
    assert!(stderr.contains(&head), "{name}: no `{head}` in: {stderr}");
    assert!(
        stderr.contains(&format!("key `{key}`")),
        "{name}: no key `{key}` in: {stderr}"
    );
    assert!(
        stderr.contains(expected),
        "{name}: no `{expected}` in: {stderr}"
    );
}

#[test]
fn syntax_error_names_line_and_column() {
    let (code, stderr, file) = sweep_on("syntax", "[sweep]\nname = \"x\"\nseed = = 3\n");
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains(&format!("{file}:3:")), "{stderr}");
}

#[test]
fn unknown_key_is_refused() {
    let text = format!("{GOOD_HEAD}sampels = 3\n");
    assert_refused(
        "unknown",
        &text,
        4,
        "sweep.sampels",
        "unknown field `sampels`",
    );
}

#[test]
fn wrong_type_is_refused() {
    let text = format!("{GOOD_HEAD}seed = \"one\"\n");
    assert_refused("type", &text, 4, "sweep.seed", "invalid type");
}

#[test]
fn reversed_range_and_empty_axis_are_refused_together() {
    let text = format!(
        "{GOOD_HEAD}\n[[axes]]\nparameter = \"slider.damping\"\nmin = 100.0\nmax = 10.0\ncount = 3\n\n[[axes]]\nparameter = \"target.mass\"\nvalues = []\n"
    );
    let (code, stderr, file) = sweep_on("range", &text);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("{file}:8:"))
            && stderr.contains("key `axes[0].max`")
            && stderr.contains("min < max"),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("{file}:13:"))
            && stderr.contains("key `axes[1].values`")
            && stderr.contains("no samples"),
        "{stderr}"
    );
}

#[test]
fn unknown_parameter_and_negative_spread_are_refused() {
    let text = format!(
        "{GOOD_HEAD}\n[[dispersions]]\nparameter = \"target.colour\"\ndistribution = \"normal\"\nstd = -1.0\n"
    );
    let (code, stderr, file) = sweep_on("disp", &text);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("{file}:6:"))
            && stderr.contains("unknown parameter `target.colour`"),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("{file}:8:")) && stderr.contains("key `dispersions[0].std`"),
        "{stderr}"
    );
}

#[test]
fn heatmap_with_unknown_metric_is_refused() {
    let text = format!(
        "{GOOD_HEAD}\n[[axes]]\nparameter = \"slider.damping\"\nvalues = [1.0, 2.0]\n\n[[heatmaps]]\nx = \"slider.damping\"\ny = \"slider.damping\"\nmetric = \"peak_fun\"\n"
    );
    assert_refused(
        "metric",
        &text,
        12,
        "heatmaps[0].metric",
        "unknown metric `peak_fun`",
    );
}

#[test]
fn unphysical_override_names_the_scenario_key() {
    let text = format!("{GOOD_HEAD}\n[scenario.target]\nmass = -5.0\n");
    assert_refused(
        "physical",
        &text,
        6,
        "scenario.target.mass",
        "positive mass",
    );
}

#[test]
fn a_design_for_a_controller_the_sweep_does_not_run_is_refused() {
    let text = format!(
        "{GOOD_HEAD}\n[[designs]]\ncontroller = \"model_based\"\nvalues = {{ \"model_based.stiffness_scale\" = 0.5 }}\n"
    );
    assert_refused(
        "design-controller",
        &text,
        6,
        "designs[0].controller",
        "is not one of the sweep's controllers (prismatic)",
    );
}

#[test]
fn a_design_value_that_an_axis_sweeps_or_outside_its_domain_is_refused() {
    let text = format!(
        "{GOOD_HEAD}\n[[axes]]\nparameter = \"slider.stiffness\"\nvalues = [10.0, 20.0]\n\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.stiffness\" = 15.0 }}\n"
    );
    assert_refused(
        "design-swept",
        &text,
        11,
        "designs[0].values",
        "`slider.stiffness` is varied by an axis",
    );
    let text = format!(
        "{GOOD_HEAD}\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.damping\" = -1.0 }}\n"
    );
    assert_refused(
        "design-domain",
        &text,
        7,
        "designs[0].values",
        "`slider.damping` must be",
    );
    let text = format!(
        "{GOOD_HEAD}\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.stifness\" = 1.0 }}\n"
    );
    assert_refused(
        "design-unknown",
        &text,
        7,
        "designs[0].values",
        "did you mean `slider.stiffness`?",
    );
    let text = format!(
        "{GOOD_HEAD}\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.damping\" = 1.0 }}\n\n[[designs]]\ncontroller = \"prismatic\"\nvalues = {{ \"slider.stiffness\" = 1.0 }}\n"
    );
    assert_refused(
        "design-twice",
        &text,
        10,
        "designs[1].controller",
        "controller `prismatic` has two designs",
    );
}

#[test]
fn a_corners_design_without_room_for_each_extreme_is_refused() {
    let text = format!(
        "{GOOD_HEAD}replicates = 3\nreplicate_design = \"corners+random\"\n\n[[dispersions]]\nparameter = \"target.mass\"\ndistribution = \"normal\"\nstd = 10.0\n\n[[dispersions]]\nparameter = \"approach.speed\"\ndistribution = \"normal\"\nstd = 1e-5\n"
    );
    assert_refused(
        "corners",
        &text,
        5,
        "sweep.replicate_design",
        "with 2 dispersions needs at least 4 replicates",
    );
}
