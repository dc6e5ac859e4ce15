//! A study's results folder is checked as a sweep's is: on resume every chunk file is verified
//! (a truncated, bit-flipped or swapped chunk is named and run again, and the tables equal an
//! undisturbed run's), a lost manifest is rebuilt only from chunks of this study (a chunk of
//! another config refuses the folder), one process writes the folder at a time, and
//! `--restart` removes only what the study wrote.

use crate::common::{cells, root, temp_dir};
use ffsweep::output::parquet::read_table;
use ffsweep::sweep::lock::{lock_folder, LockPurpose};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ffsweep(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: Output) -> Output {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
    o
}

fn run(command: &str, config: &Path, out: &Path) -> Output {
    ffsweep(&[
        command,
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "2",
    ])
}

fn chunk(out: &Path, k: u64) -> PathBuf {
    out.join("chunks").join(format!("chunk-{k:06}.parquet"))
}

fn table(path: &Path) -> Vec<Vec<String>> {
    cells(&read_table(path).unwrap())
}

/// A Sobol study of 2 factors, 8 base samples: 32 short instances in 8 chunks of 4.
fn sensitivity_config(dir: &Path, seed: u64) -> PathBuf {
    let path = dir.join(format!("sens-{seed}.toml"));
    std::fs::write(
        &path,
        format!(
            r#"
[sensitivity]
name = "sens"
base = "{}"
controllers = ["prismatic"]
method = "sobol"
samples = 8
seed = {seed}
resamples = 50
chunk_size = 4
metrics = ["peak_contact_force_N"]

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.1

[[factors]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"

[[factors]]
parameter = "approach.speed"
min = 2.0e-3
max = 8.0e-3
"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    path
}

/// Flip one bit in the middle of a file.
fn flip_bit(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x10;
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn damaged_study_chunks_are_found_and_run_again() {
    let dir = temp_dir("study-damaged");
    let config = sensitivity_config(&dir, 3);
    let reference = dir.join("reference");
    ok(run("sensitivity", &config, &reference));
    let out = dir.join("out");
    ok(run("sensitivity", &config, &out));
    assert_eq!(
        table(&out.join("runs.parquet")),
        table(&reference.join("runs.parquet"))
    );

    // One chunk bit-flipped, one truncated, one overwritten by another chunk of the study.
    flip_bit(&chunk(&out, 1));
    let bytes = std::fs::read(chunk(&out, 2)).unwrap();
    std::fs::write(chunk(&out, 2), &bytes[..bytes.len() / 3]).unwrap();
    std::fs::copy(chunk(&out, 5), chunk(&out, 4)).unwrap();
    let o = ok(run("sensitivity", &config, &out));
    let e = stderr(&o);
    for k in [1, 2, 4] {
        assert!(
            e.contains(&format!("chunk-{k:06}.parquet is"))
                && e.contains(&format!("running chunk {k} again")),
            "chunk {k} was not reported: {e}"
        );
    }
    for k in [0, 3, 5, 6, 7] {
        assert!(
            !e.contains(&format!("running chunk {k} again")),
            "chunk {k} was run again: {e}"
        );
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("ran 3 chunks") && summary.contains("5 chunks were already done"),
        "{summary}"
    );
    for name in ["runs.parquet", "sensitivity.parquet"] {
        assert_eq!(
            table(&out.join(name)),
            table(&reference.join(name)),
            "{name}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_lost_study_manifest_is_rebuilt_only_from_its_own_chunks() {
    let dir = temp_dir("study-manifest");
    let config = sensitivity_config(&dir, 3);
    let out = dir.join("out");
    ok(run("sensitivity", &config, &out));
    let reference = table(&out.join("runs.parquet"));

    // Lost manifest, own chunks: rebuilt, nothing reruns.
    std::fs::remove_file(out.join("manifest.toml")).unwrap();
    let o = ok(run("sensitivity", &config, &out));
    assert!(
        stderr(&o).contains("rebuilt it from 8 chunk files"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("again"), "{}", stderr(&o));
    assert_eq!(table(&out.join("runs.parquet")), reference);

    // Lost manifest and a chunk of another config (another seed): refused, nothing changed.
    let other = dir.join("other");
    ok(run("sensitivity", &sensitivity_config(&dir, 4), &other));
    std::fs::remove_file(out.join("manifest.toml")).unwrap();
    std::fs::copy(chunk(&other, 2), chunk(&out, 2)).unwrap();
    let before = std::fs::read(chunk(&out, 2)).unwrap();
    let o = run("sensitivity", &config, &out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("manifest.toml is missing")
            && e.contains("chunk-000002.parquet")
            && e.contains("not of this sweep"),
        "{e}"
    );
    assert_eq!(std::fs::read(chunk(&out, 2)).unwrap(), before);
    assert!(!out.join("manifest.toml").exists());

    // The same foreign chunk with the manifest there: it is found and run again.
    ok(run("sensitivity", &config, &dir.join("fresh")));
    std::fs::copy(dir.join("fresh/manifest.toml"), out.join("manifest.toml")).unwrap();
    let o = ok(run("sensitivity", &config, &out));
    assert!(
        stderr(&o).contains("running chunk 2 again"),
        "{}",
        stderr(&o)
    );
    assert_eq!(table(&out.join("runs.parquet")), reference);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_study_folder_in_use_is_refused_and_restart_keeps_a_users_files() {
    let dir = temp_dir("study-lock");
    let config = sensitivity_config(&dir, 3);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let held = lock_folder(&out, LockPurpose::Sweep).unwrap();
    let o = run("sensitivity", &config, &out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("in use") && e.contains(&format!("pid {}", std::process::id())),
        "{e}"
    );
    assert!(!out.join("manifest.toml").exists(), "nothing is written");
    drop(held);

    ok(run("sensitivity", &config, &out));
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    // --restart removes the study's files (every output it wrote, the chunks) and keeps mine.
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    for written in [
        "sensitivity.parquet",
        "sensitivity_peak_contact_force_N.png",
    ] {
        assert!(manifest.contains(written), "{written} is not recorded");
    }
    let o = ffsweep(&[
        "sensitivity",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--restart",
    ]);
    ok(o);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A small two-controller optimisation (two generations of 6 per controller).
fn optimize_config(dir: &Path) -> PathBuf {
    let path = dir.join("opt.toml");
    std::fs::write(
        &path,
        format!(
            r#"
[optimize]
name = "opt"
base = "{}"
controllers = ["prismatic", "model_based"]
replicates = 2
budget = 12
population = 6
seed = 2

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.1

[[variables]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
spacing = "log"
controllers = ["prismatic"]

[[variables]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0
spacing = "log"
controllers = ["prismatic"]

[[variables]]
parameter = "model_based.stiffness_scale"
min = 0.1
max = 10.0
spacing = "log"
controllers = ["model_based"]

[[variables]]
parameter = "model_based.damping_scale"
min = 0.1
max = 10.0
spacing = "log"
controllers = ["model_based"]

[[objectives]]
metric = "peak_base_rate_degps"
"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    path
}

#[test]
fn damaged_optimisation_chunks_are_run_again_and_the_history_is_unchanged() {
    let dir = temp_dir("study-optimize");
    let config = optimize_config(&dir);
    let reference = dir.join("reference");
    ok(run("optimize", &config, &reference));
    let out = dir.join("out");
    ok(run("optimize", &config, &out));
    // Chunks: generation g of controller c is chunk 2 g + c.
    assert!(chunk(&out, 3).exists() && !chunk(&out, 4).exists());
    flip_bit(&chunk(&out, 0));
    std::fs::copy(chunk(&out, 3), chunk(&out, 2)).unwrap();
    let o = ok(run("optimize", &config, &out));
    let e = stderr(&o);
    for k in [0, 2] {
        assert!(e.contains(&format!("running chunk {k} again")), "{e}");
    }
    assert!(!e.contains("running chunk 1 again") && !e.contains("running chunk 3 again"));
    for name in ["history.parquet", "runs.parquet"] {
        assert_eq!(
            table(&out.join(name)),
            table(&reference.join(name)),
            "{name}"
        );
    }
    // The rows carry the instance ids of the chunk's provenance and the full seed.
    let runs = read_table(&out.join("runs.parquet")).unwrap();
    assert_eq!(runs.column("instance_id").unwrap().len(), 2 * 12 * 2);
    assert_eq!(
        runs.column("seed").unwrap().dtype(),
        &polars::prelude::DataType::UInt64
    );

    // A lost manifest: rebuilt from chunks that carry this config's provenance; a foreign
    // chunk refuses the folder.
    std::fs::remove_file(out.join("manifest.toml")).unwrap();
    let o = ok(run("optimize", &config, &out));
    assert!(
        stderr(&o).contains("rebuilt it from 4 chunk files"),
        "{}",
        stderr(&o)
    );
    let sens = dir.join("sens");
    ok(run("sensitivity", &sensitivity_config(&dir, 3), &sens));
    std::fs::remove_file(out.join("manifest.toml")).unwrap();
    std::fs::copy(chunk(&sens, 1), chunk(&out, 1)).unwrap();
    let o = run("optimize", &config, &out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("chunk-000001.parquet"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_smaller_budget_on_a_finished_study_is_refused_and_its_history_and_optimum_kept() {
    let dir = temp_dir("study-budget");
    let config = optimize_config(&dir);
    let out = dir.join("out");
    ok(run("optimize", &config, &out));
    let before: Vec<Vec<u8>> = ["history.parquet", "runs.parquet", "summary.md"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let best = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().contains("best"))
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect::<Vec<_>>();
    let o = ffsweep(&[
        "optimize",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--budget",
        "6",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--budget 12"), "{}", stderr(&o));
    for (f, bytes) in ["history.parquet", "runs.parquet", "summary.md"]
        .iter()
        .zip(&before)
    {
        assert_eq!(&std::fs::read(out.join(f)).unwrap(), bytes, "{f}");
    }
    for (p, bytes) in &best {
        assert_eq!(&std::fs::read(p).unwrap(), bytes, "{}", p.display());
    }
    // A rerun of the same budget keeps every chunk and says it ran nothing (no overhead
    // figure over a simulation that did not run).
    ok(run("optimize", &config, &out));
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("This invocation ran nothing"), "{summary}");
    assert!(!summary.contains("Optimiser overhead"), "{summary}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn stray_chunks_in_study_folders_are_reported_by_status_and_refused_by_optimize() {
    let dir = temp_dir("study-strays");
    // Sensitivity (8 chunks): a chunk copied past the last is reported by status (exit 1)
    // and named on resume; status works on the study's folder.
    let sens = dir.join("sens");
    ok(run("sensitivity", &sensitivity_config(&dir, 3), &sens));
    let o = ffsweep(&["status", sens.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        text.contains("study `sens`") && text.contains("8 done, 0 missing"),
        "{text}"
    );
    std::fs::copy(chunk(&sens, 0), chunk(&sens, 9)).unwrap();
    let o = ffsweep(&["status", sens.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("chunk-000009.parquet"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let o = ok(run("sensitivity", &sensitivity_config(&dir, 3), &sens));
    assert!(
        stderr(&o).contains("chunk-000009.parquet"),
        "{}",
        stderr(&o)
    );
    // merge on a study's folder says what to do instead.
    let o = ffsweep(&["merge", sens.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("a study's folder"), "{}", stderr(&o));
    // A damaged chunk of a study: status names it.
    flip_bit(&chunk(&sens, 2));
    let o = ffsweep(&["status", sens.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("chunk 2"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );

    // Optimisation: status checks its chunks; a stray chunk refuses the rerun before any
    // table is written.
    let config = optimize_config(&dir);
    let out = dir.join("opt");
    ok(run("optimize", &config, &out));
    let o = ffsweep(&["status", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("4 done"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    std::fs::copy(chunk(&out, 1), chunk(&out, 9)).unwrap();
    let history = std::fs::read(out.join("history.parquet")).unwrap();
    let o = run("optimize", &config, &out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("chunk-000009.parquet"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(out.join("history.parquet")).unwrap(), history);
    std::fs::remove_dir_all(&dir).unwrap();
}
