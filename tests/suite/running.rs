//! Running a sweep as a user sees it: progress lines in logs when stderr is not a terminal, the
//! real timing kept when a finished sweep is run again, traces of chosen instances (`ffsweep
//! run SWEEP --trace`, `ffsweep sweep --trace`) with an integer `instance_id` and their plots.

use crate::common::{cells, root, temp_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ffsweep(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// 12 short instances in 6 chunks, a diverging corner among them.
fn write_config(name: &str) -> PathBuf {
    let path = root()
        .join("sweeps")
        .join(format!("run-{name}-{}.test.toml", std::process::id()));
    std::fs::write(
        &path,
        r#"
[sweep]
base = "paper.toml"
controllers = ["prismatic"]
chunk_size = 2

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.1

[[axes]]
parameter = "slider.stiffness"
values = [40.0, 400.0, 1.0e8]

[[axes]]
parameter = "integrator.dt"
values = [1.0e-4, 2.0e-4, 4.0e-4, 5.0e-3]
"#,
    )
    .unwrap();
    path
}

fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let reader = decoder.read_info().unwrap();
    (reader.info().width, reader.info().height)
}

#[test]
fn progress_shows_in_logs_and_a_rerun_keeps_the_real_timing() {
    let dir = temp_dir("run-progress");
    let config = write_config("progress");
    let out = dir.join("out");
    let args = [
        "sweep",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let o = ffsweep(&args);
    let e = String::from_utf8_lossy(&o.stderr);
    let last = e
        .lines()
        .rfind(|l| l.starts_with("progress: "))
        .unwrap_or_else(|| panic!("no progress line in: {e}"));
    let df = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    let status = df.column("status").unwrap().str().unwrap().clone();
    let failed = status
        .iter()
        .flatten()
        .filter(|s| ["diverged", "singular", "invalid"].contains(s))
        .count();
    assert!(failed > 0, "the config has a diverging corner");
    assert!(
        last.starts_with("progress: 12/12 instances (100 %), chunk 6/6, ")
            && last.contains("instance-steps/s")
            && last.contains("ETA")
            && last.ends_with(&format!("{failed} failed (diverged, singular or invalid)")),
        "{last}"
    );
    let first = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let took = |s: &str| -> f64 {
        let at = s.find("The 6 chunks took ").expect("the chunks' timing") + 18;
        s[at..].split(' ').next().unwrap().parse().unwrap()
    };
    assert!(took(&first) > 0.0, "{first}");

    // Again on the finished folder: nothing runs, the timing of the chunks stays.
    ffsweep(&args);
    let again = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(again.contains("This invocation ran 0 chunks"), "{again}");
    assert_eq!(took(&again), took(&first), "{again}");
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn traces_of_chosen_instances_have_integer_ids_and_plots() {
    let dir = temp_dir("run-traces");
    let config = write_config("traces");
    let c = config.to_str().unwrap();

    // The whole sweep with --trace: traces.parquet and the trace plots.
    let out = dir.join("sweep");
    ffsweep(&["sweep", c, "--out", out.to_str().unwrap(), "--trace", "1,4"]);
    let traces = ffsweep::output::parquet::read_table(&out.join("traces.parquet")).unwrap();
    let names = traces.get_column_names();
    assert_eq!(names[0].as_str(), "instance_id");
    assert_eq!(names[1].as_str(), "controller");
    let ids = traces.column("instance_id").unwrap().i64().unwrap().clone();
    let mut seen: Vec<i64> = ids.iter().flatten().collect();
    seen.dedup();
    assert_eq!(seen, [1, 4]);
    for png in [
        "joint_torques.png",
        "contact_force.png",
        "base_rates.png",
        "slider.png",
    ] {
        let (w, h) = png_size(&out.join(png));
        assert!(w > 100 && h > 100, "{png}");
    }
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    assert!(manifest.contains("\"joint_torques.png\""), "{manifest}");

    // Only those instances, traced, without running the sweep.
    let only = dir.join("only");
    let o = ffsweep(&["run", c, "--trace", "4,1", "--out", only.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("instance 4 (prismatic): ok"), "{text}");
    let rows = ffsweep::output::parquet::read_table(&only.join("runs.parquet")).unwrap();
    let all = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    let all = cells(&all);
    let rows = cells(&rows);
    assert_eq!(
        rows,
        vec![all[4].clone(), all[1].clone()],
        "the sweep's rows"
    );
    let traced = ffsweep::output::parquet::read_table(&only.join("traces.parquet")).unwrap();
    assert_eq!(traced.height(), traces.height());
    assert!(only.join("contact_force.png").exists());
    assert!(!dir.join("results").exists());
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}
