//! Config ergonomics: a scenario anywhere runs on the built-in arm; every problem of a file is
//! reported at once with its key and line, in scenario files, sweep files, their `[[axes]]`,
//! `[[dispersions]]` and `[scenario]` overrides, base scenarios and plain scenarios swept; a
//! missing URDF names the file and line that asked for it; `ffsweep show` prints the resolved
//! scenario, which is what `base_scenario.toml` holds and what runs.parquet's hash names; a
//! parameter a controller cannot feel is warned about and not cited for that controller.

use crate::common;
use crate::common::{root, temp_dir};
use ffsweep::sim::scenario::Scenario;
use std::path::Path;
use std::process::{Command, Output};

fn ffsweep(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!e.contains("panicked"), "{e}");
    e
}

/// Refused with exit code 2 and each of `expected` in stderr.
fn refused(o: Output, expected: &[String]) {
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    for x in expected {
        assert!(e.contains(x.as_str()), "no `{x}` in: {e}");
    }
}

const SHORT: &str = "[approach]\ngap = 0.0005\nspeed = 2.0e-3\nhold_time = 0.1\n";

#[test]
fn a_scenario_outside_sweeps_without_a_urdf_runs_on_the_built_in_arm() {
    let dir = temp_dir("cfg-builtin");
    std::fs::write(
        dir.join("min.toml"),
        format!("[target]\nmass = 50.0\n{SHORT}"),
    )
    .unwrap();
    let o = ffsweep(&dir, &["run", "min.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("results/min/runs.parquet").exists());
    // A sweep whose base lies outside sweeps/ too.
    std::fs::write(
        dir.join("s.toml"),
        "[sweep]\nbase = \"min.toml\"\ncontrollers = [\"prismatic\"]\n",
    )
    .unwrap();
    let o = ffsweep(&dir, &["sweep", "s.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let resolved = std::fs::read_to_string(dir.join("results/s/base_scenario.toml")).unwrap();
    assert!(
        resolved.contains("urdf = \"builtin:paper_arm.urdf\""),
        "{resolved}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_error_of_a_file_is_reported_at_once() {
    let dir = temp_dir("cfg-all");
    std::fs::write(
        dir.join("two.toml"),
        "[target]\nmass = -3.0\n[integrator]\ndtt = 1e-4\n",
    )
    .unwrap();
    let expected = [
        "two.toml:4:1: key `integrator.dtt`: unknown field `dtt`".to_string(),
        "two.toml:2:1: key `target.mass`: expected a positive mass".to_string(),
    ];
    refused(ffsweep(&dir, &["run", "two.toml"]), &expected);
    refused(ffsweep(&dir, &["sweep", "two.toml"]), &expected);
    std::fs::write(
        dir.join("s.toml"),
        format!(
            "[sweep]\nbase = {:?}\n\n[scenario.integrator]\ndtt = 1e-4\n\n[scenario.target]\nmass = -3.0\n",
            root().join("sweeps/paper.toml").display().to_string()
        ),
    )
    .unwrap();
    refused(
        ffsweep(&dir, &["sweep", "s.toml"]),
        &[
            "s.toml:5:1: key `scenario.integrator.dtt`: unknown field `dtt`".into(),
            "s.toml:8:1: key `scenario.target.mass`: expected a positive mass".into(),
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn serde_errors_in_sweep_configs_name_the_key_and_the_line() {
    let dir = temp_dir("cfg-serde");
    let base = root().join("sweeps/paper.toml").display().to_string();
    std::fs::write(
        dir.join("s.toml"),
        format!(
            r#"[sweep]
base = {base:?}
controllers = ["prismatic"]

[scenario.slider]
maxx = 3.0

[[axes]]
parameter = "slider.damping"
min = 1.0
max = "a lot"

[[dispersions]]
parameter = "target.velocity.x"
distribution = "normal"
std = 0.1
kind = "x"
"#
        ),
    )
    .unwrap();
    let o = ffsweep(&dir, &["sweep", "s.toml"]);
    let e = stderr(&o);
    refused(
        o,
        &[
            "s.toml:6:1: key `scenario.slider.maxx`: unknown field `maxx`".into(),
            "s.toml:11:7: key `axes[0].max`: invalid type: string \"a lot\", expected f64".into(),
            "s.toml:17:1: key `dispersions[0].kind`: unknown field `kind`".into(),
        ],
    );
    assert!(
        !e.contains("key `axes[0].min`") && !e.contains("key `axes[0].count`"),
        "no follow-on errors of the broken entry: {e}"
    );
    // An error in the base scenario names the base file and its line.
    std::fs::write(dir.join("base.toml"), "[slider]\nstiffness = \"stiff\"\n").unwrap();
    std::fs::write(dir.join("b.toml"), "[sweep]\nbase = \"base.toml\"\n").unwrap();
    refused(
        ffsweep(&dir, &["sweep", "b.toml"]),
        &["base.toml:2:13: key `slider.stiffness`: invalid type".into()],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_urdf_names_the_file_and_line_that_asked_for_it() {
    let dir = temp_dir("cfg-urdf");
    std::fs::write(
        dir.join("r.toml"),
        "[target]\nmass = 5.0\n[robot]\nurdf = \"gone.urdf\"\n",
    )
    .unwrap();
    refused(
        ffsweep(&dir, &["run", "r.toml"]),
        &["r.toml:4:1: key `robot.urdf`: cannot read the robot model".into()],
    );
    // Named by a sweep's base scenario, and by its overrides.
    std::fs::write(dir.join("b.toml"), "[sweep]\nbase = \"r.toml\"\n").unwrap();
    refused(
        ffsweep(&dir, &["sweep", "b.toml"]),
        &["r.toml:4:1: key `robot.urdf`: cannot read the robot model".into()],
    );
    std::fs::write(
        dir.join("o.toml"),
        format!("[sweep]\n\n{SHORT}\n[scenario.robot]\nurdf = \"also-gone.urdf\"\n")
            .replace("[approach]", "[scenario.approach]"),
    )
    .unwrap();
    refused(
        ffsweep(&dir, &["sweep", "o.toml"]),
        &["o.toml:9:1: key `scenario.robot.urdf`: cannot read the robot model".into()],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn show_prints_the_resolved_scenario_which_base_scenario_toml_holds() {
    let dir = temp_dir("cfg-show");
    let o = ffsweep(
        &dir,
        &["show", root().join("sweeps/paper.toml").to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    for key in [
        "[model_based]",
        "mass = [19.25",
        "stiffness = [5000.0",
        "[limits]",
        "dt = 0.0001",
    ] {
        assert!(text.contains(key), "no `{key}` in:\n{text}");
    }
    let (_, paper) = common::paper();
    let shown = Scenario::from_toml(&text, "shown").unwrap();
    assert_eq!(shown, paper, "the shown scenario is the one that runs");

    // A sweep: the base with its overrides.
    let sweep = root().join("sweeps/impedance_map.toml");
    let o = ffsweep(&dir, &["show", sweep.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let shown = Scenario::from_toml(&text, "shown").unwrap();
    let loaded = ffsweep::sweep::load::load_sweep(&sweep).unwrap();
    assert_eq!(shown, loaded.config.base);
    assert_eq!(shown.approach.gap, 0.001, "the override applied");
    assert!(text.contains("# swept: slider.stiffness"), "{text}");

    // base_scenario.toml of a results folder is the resolved form; runs.parquet names its hash.
    let config = dir.join("s.toml");
    std::fs::write(
        &config,
        format!(
            "[sweep]\nbase = {:?}\ncontrollers = [\"prismatic\"]\n\n{}",
            root().join("sweeps/paper.toml").display().to_string(),
            SHORT.replace("[approach]", "[scenario.approach]")
        ),
    )
    .unwrap();
    let o = ffsweep(&dir, &["sweep", "s.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.join("results/s");
    let resolved = std::fs::read_to_string(out.join("base_scenario.toml")).unwrap();
    let loaded = ffsweep::sweep::load::load_sweep(&config).unwrap();
    assert_eq!(
        Scenario::from_toml(&resolved, "x").unwrap(),
        loaded.config.base
    );
    let hash = loaded.config.scenario_hash();
    assert!(resolved.contains(&hash), "{resolved}");
    let meta = ffsweep::output::parquet::read_metadata(&out.join("runs.parquet")).unwrap();
    assert_eq!(meta.get("ffsweep.scenario_hash"), Some(&hash));
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    assert!(manifest.contains(&meta["ffsweep.config_hash"]));
    refused(
        ffsweep(&dir, &["show", "missing.toml"]),
        &["missing.toml: cannot read the file".into()],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_parameter_a_controller_cannot_feel_is_warned_about_once_and_not_cited_for_it() {
    let dir = temp_dir("cfg-inert");
    std::fs::write(
        dir.join("s.toml"),
        format!(
            "[sweep]\nbase = {:?}\ncontrollers = [\"model_based\", \"prismatic\"]\nsampling = \"random\"\nsamples = 4\n\n{}\n[[axes]]\nparameter = \"slider.stiffness\"\nmin = 10.0\nmax = 1000.0\n\n[[axes]]\nparameter = \"approach.speed\"\nmin = 1.0e-3\nmax = 3.0e-3\n",
            root().join("sweeps/paper.toml").display().to_string(),
            SHORT.replace("[approach]", "[scenario.approach]")
        ),
    )
    .unwrap();
    let o = ffsweep(&dir, &["sweep", "s.toml"]);
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert_eq!(
        e.matches("`slider.stiffness` cannot affect controller model_based")
            .count(),
        1,
        "{e}"
    );
    assert!(!e.contains("`approach.speed` cannot"), "{e}");
    let summary = std::fs::read_to_string(dir.join("results/s/summary.md")).unwrap();
    let table: Vec<&str> = summary
        .lines()
        .skip_while(|l| !l.starts_with("## Best and worst"))
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| ") && !l.starts_with("| metric"))
        .collect();
    let mut model_based_rows = 0;
    for row in &table {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // | metric | lowest | id (controller) | highest | id (controller) | parameters |
        let (controller, parameters) = (cells[5], cells[6]);
        assert!(parameters.contains("approach.speed"), "{row}");
        if controller.contains("model_based") {
            model_based_rows += 1;
            assert!(!parameters.contains("slider.stiffness"), "{row}");
        } else {
            assert!(parameters.contains("slider.stiffness"), "{row}");
        }
    }
    assert!(model_based_rows > 0, "{summary}");
    assert!(
        summary.contains("Note: `slider.stiffness` cannot affect"),
        "{summary}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn zero_momentum_with_a_singular_base_block_is_a_setup_error() {
    // Without masses the base block of the mass matrix has no Cholesky factor: before, the
    // failure was ignored and the base twist came out NaN.
    let mut model = (*common::model()).clone();
    model.base.mass = 0.0;
    model.base.inertia_com = nalgebra::Matrix3::zeros();
    for b in &mut model.bodies {
        b.mass = 0.0;
        b.inertia_com = nalgebra::Matrix3::zeros();
    }
    let mut scenario = common::default_scenario();
    scenario.robot.zero_momentum = true;
    scenario.robot.joint_rates_deg_s = vec![1.0; 7];
    let model = std::sync::Arc::new(model);
    let e = ffsweep::sim::Simulation::new(
        &model,
        &scenario,
        ffsweep::sim::scenario::ControllerKind::Passive,
    )
    .err()
    .expect("a setup error");
    assert_eq!(e.key, "robot.zero_momentum");
    assert!(e.message.contains("positive definite"), "{}", e.message);
    // With the real model it sets up and the robot's momentum is zero.
    scenario.robot.zero_momentum = true;
    assert!(ffsweep::sim::Simulation::new(
        &common::model(),
        &scenario,
        ffsweep::sim::scenario::ControllerKind::Passive
    )
    .is_ok());
}
