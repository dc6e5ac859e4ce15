//! A real Slurm: the generated job array of 3 shards and the dependent merge job run on the
//! single-node cluster that `.ci/run` starts (`.ci/slurm.sh`), and the merged table equals a
//! direct run. Under CI=true a missing Slurm is a failure; elsewhere the test says loudly that
//! it was skipped.

use crate::common::{root, table};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
[sweep]
base = "paper.toml"
controllers = ["model_based", "prismatic"]
sampling = "lhs"
samples = 5
seed = 13
chunk_size = 2

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.2

[[axes]]
parameter = "approach.speed"
min = 1.0e-3
max = 3.0e-3

[[axes]]
parameter = "slider.damping"
min = 100.0
max = 1000.0

[[heatmaps]]
x = "approach.speed"
y = "slider.damping"
metric = "peak_contact_force_N"
bins = 3
"#;

fn slurm_is_up() -> bool {
    Command::new("sinfo")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.success() && !o.stdout.is_empty())
}

fn logs(out: &Path) -> String {
    let mut text = String::new();
    if let Ok(entries) = std::fs::read_dir(out.join("slurm")) {
        for e in entries.flatten() {
            if e.path().extension().is_some_and(|x| x == "log") {
                text += &format!(
                    "--- {}\n{}\n",
                    e.path().display(),
                    std::fs::read_to_string(e.path()).unwrap_or_default()
                );
            }
        }
    }
    if let Ok(dir) = std::env::var("FFSWEEP_SLURM_DIR") {
        for f in ["slurmctld.log", "slurmd.log"] {
            let tail: String = std::fs::read_to_string(Path::new(&dir).join(f))
                .unwrap_or_default()
                .lines()
                .rev()
                .take(30)
                .collect::<Vec<_>>()
                .join("\n");
            text += &format!("--- {f} (last lines, newest first)\n{tail}\n");
        }
    }
    let q = Command::new("squeue")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default();
    text + "--- squeue\n" + &q
}

#[test]
fn a_sharded_sweep_runs_as_a_slurm_job_array_and_merges_to_the_direct_table() {
    if !slurm_is_up() {
        if std::env::var("CI").as_deref() == Ok("true") {
            panic!("Slurm is not running; .ci/run starts it with .ci/slurm.sh (sinfo failed)");
        }
        eprintln!("\n*** SLURM TEST SKIPPED: no Slurm cluster answers `sinfo` (run `.ci/slurm.sh up DIR` first) ***\n");
        return;
    }
    let dir = std::env::temp_dir().join(format!("ffsweep-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = root()
        .join("sweeps")
        .join(format!("slurm-{}.test.toml", std::process::id()));
    std::fs::write(&config, CONFIG).unwrap();
    let direct = dir.join("direct");
    let run = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "sweep",
            config.to_str().unwrap(),
            "--out",
            direct.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );

    let out = dir.join("cluster");
    let submit = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "slurm",
            config.to_str().unwrap(),
            "--shards",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--cpus-per-task",
            "1",
            "--submit",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&submit.stdout).into_owned();
    assert!(
        submit.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&submit.stderr)
    );
    assert!(stdout.contains("submitted job array"), "{stdout}");
    let script = std::fs::read_to_string(out.join("slurm/shards.sbatch")).unwrap();
    assert!(
        script.starts_with("#!/bin/bash") && script.contains("#SBATCH --array=1-3"),
        "{script}"
    );

    let start = Instant::now();
    let merged = out.join("summary.md");
    while !merged.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the Slurm jobs did not finish in 300 s:\n{}",
            logs(&out)
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    // The merge writes summary.md last; give the job a moment to exit.
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        table(&out),
        table(&direct),
        "the merged table equals the direct run:\n{}",
        logs(&out)
    );
    let records = std::fs::read_dir(out.join("shards")).unwrap().count();
    assert_eq!(records, 3, "one record per array task");
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}
