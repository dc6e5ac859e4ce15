//! Reliability of sweeps: a sweep killed with SIGKILL part-way and resumed gives a table equal
//! row for row to an uninterrupted run; a resume with a changed config is refused; rows are
//! identical for 1, 2 and 4 threads and two chunk sizes; instances built to diverge end with
//! the right status while their neighbours finish; mutated configs never panic.

use crate::common;
use crate::common::{root, table, temp_dir};
use ffsweep::sweep::config::SweepConfig;
use ffsweep::sweep::job::{self, SweepRequest};
use ffsweep::sweep::load::model_facts;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Write a config beside the shipped ones (so `base = "paper.toml"` resolves).
fn write_config(name: &str, text: &str) -> PathBuf {
    let path = root()
        .join("sweeps")
        .join(format!("rel-{name}-{}.test.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// 12 short instances (0.5 s of contact dynamics each), 2 per chunk.
fn config_text(chunk_size: u64, seed: u64) -> String {
    format!(
        r#"
[sweep]
base = "paper.toml"
controllers = ["model_based", "prismatic"]
sampling = "lhs"
samples = 6
seed = {seed}
chunk_size = {chunk_size}

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.3

[[axes]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0
spacing = "log"

[[axes]]
parameter = "approach.speed"
min = 1.0e-3
max = 3.0e-3
"#
    )
}

fn run_sweep(config: &Path, out: &Path, threads: usize) {
    job::run_sweep(&SweepRequest {
        out: Some(out.to_path_buf()),
        threads,
        ..SweepRequest::new(config)
    })
    .unwrap();
}

#[test]
fn a_sweep_killed_part_way_and_resumed_equals_an_uninterrupted_one() {
    let dir = temp_dir("kill");
    let config = write_config("kill", &config_text(2, 5));
    let reference = dir.join("reference");
    run_sweep(&config, &reference, 2);

    let out = dir.join("killed");
    let finished_before = common::process::kill_after_chunks("sweep", &config, &out, 2);
    let chunks = out.join("chunks");
    assert!(
        finished_before < 6,
        "the kill came too late to interrupt anything ({finished_before} chunks)"
    );
    assert!(
        !out.join("runs.parquet").exists(),
        "an interrupted sweep has no merged table"
    );

    // Resume in-process; it must keep the finished chunks and produce the same table.
    let before: Vec<_> = (0..finished_before)
        .map(|k| {
            std::fs::metadata(chunks.join(format!("chunk-{k:06}.parquet")))
                .unwrap()
                .modified()
                .unwrap()
        })
        .collect();
    run_sweep(&config, &out, 2);
    for (k, t) in before.iter().enumerate() {
        let now = std::fs::metadata(chunks.join(format!("chunk-{k:06}.parquet")))
            .unwrap()
            .modified()
            .unwrap();
        assert_eq!(&now, t, "chunk {k} was kept, not recomputed");
    }
    assert_eq!(table(&out), table(&reference));
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("were already done and were kept"),
        "{summary}"
    );

    // A resume with a changed config is refused, and --restart starts over.
    std::fs::write(&config, config_text(2, 6)).unwrap();
    let refused = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "sweep",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("different config") && stderr.contains("--restart"),
        "{stderr}"
    );
    let restarted = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "sweep",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--restart",
        ])
        .output()
        .unwrap();
    assert!(
        restarted.status.success(),
        "{}",
        String::from_utf8_lossy(&restarted.stderr)
    );
    assert_ne!(
        table(&out),
        table(&reference),
        "a new seed gives new instances"
    );
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn rows_are_identical_for_any_thread_count_and_chunk_size() {
    let dir = temp_dir("determinism");
    let mut tables = Vec::new();
    for (chunk, threads) in [(2, 1), (2, 2), (2, 4), (5, 2)] {
        let config = write_config(&format!("det{chunk}"), &config_text(chunk, 9));
        let out = dir.join(format!("c{chunk}-t{threads}"));
        run_sweep(&config, &out, threads);
        let _ = std::fs::remove_file(&config);
        tables.push(table(&out));
    }
    for t in &tables[1..] {
        assert_eq!(t, &tables[0]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn diverging_instances_get_their_status_and_their_neighbours_finish() {
    let dir = temp_dir("diverge");
    // A huge slider stiffness with a coarse step makes the explicit slider spring unstable
    // (dt sqrt(E / m_s) = 5e-3 * sqrt(1e8 / 4) = 25 >> 2); at dt = 1e-4 it is 0.5, stable.
    let text = r#"
[sweep]
base = "paper.toml"
controllers = ["prismatic"]
chunk_size = 2

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.3

[[axes]]
parameter = "slider.stiffness"
values = [40.0, 1.0e8]

[[axes]]
parameter = "integrator.dt"
values = [1.0e-4, 5.0e-3]
"#;
    let config = write_config("diverge", text);
    let out = dir.join("out");
    run_sweep(&config, &out, 2);
    let _ = std::fs::remove_file(&config);
    let df = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    let status = df.column("status").unwrap().str().unwrap().clone();
    let e = df
        .column("slider.stiffness")
        .unwrap()
        .f64()
        .unwrap()
        .clone();
    let dt = df.column("integrator.dt").unwrap().f64().unwrap().clone();
    for i in 0..df.height() {
        let (e, dt, st) = (
            e.get(i).unwrap(),
            dt.get(i).unwrap(),
            status.get(i).unwrap(),
        );
        if e > 1e6 && dt > 1e-3 {
            assert_eq!(st, "diverged", "E = {e}, dt = {dt}");
        } else {
            assert!(
                st == "ok" || st == "stroke_limit",
                "E = {e}, dt = {dt}: {st}"
            );
        }
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("did not finish normally")
            && summary.contains("slider.stiffness = 1.0000e8"),
        "{summary}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_output_folder_that_cannot_be_written_is_refused() {
    let dir = temp_dir("unwritable");
    let blocker = dir.join("file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let config = write_config("unwritable", &config_text(2, 1));
    let out = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            "sweep",
            config.to_str().unwrap(),
            "--out",
            blocker.join("sub").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&config);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot write the results folder"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Deterministic mutations of a text: delete, duplicate or insert characters, lines and
/// numbers that are out of range.
fn mutate(text: &str, seed: u64) -> String {
    let mut rng = ffsweep::sweep::rng::Rng::new(seed);
    let mut s: Vec<char> = text.chars().collect();
    let pieces = [
        "-",
        "1e308",
        "nan",
        "0",
        "\"",
        "[",
        "]",
        "=",
        "\n",
        "[[axes]]\n",
        "-1.0",
        "[[heatmaps]]\n",
        "1e-300",
        "inf",
        ",",
        "999999999999",
    ];
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(s.len() as u64 + 1) as usize;
        match rng.below(4) {
            0 if !s.is_empty() => {
                let n = (1 + rng.below(8) as usize).min(s.len() - at.min(s.len()));
                s.drain(at.min(s.len())..at.min(s.len()) + n);
            }
            1 => {
                let p = pieces[rng.below(pieces.len() as u64) as usize];
                for (k, c) in p.chars().enumerate() {
                    s.insert(at.min(s.len()) + k, c);
                }
            }
            2 => {
                // Replace a number with a hostile one.
                let text: String = s.iter().collect();
                let digits: Vec<usize> = text
                    .char_indices()
                    .filter(|(_, c)| c.is_ascii_digit())
                    .map(|(i, _)| i)
                    .collect();
                if let Some(&i) = digits.get(rng.below(digits.len().max(1) as u64) as usize) {
                    let p = pieces[rng.below(pieces.len() as u64) as usize];
                    let mut t = text.clone();
                    t.replace_range(i..i + 1, p);
                    s = t.chars().collect();
                }
            }
            _ => {
                let text: String = s.iter().collect();
                let lines: Vec<&str> = text.lines().collect();
                if !lines.is_empty() {
                    let l = lines[rng.below(lines.len() as u64) as usize].to_string();
                    let mut t = text.clone();
                    t.push('\n');
                    t.push_str(&l);
                    s = t.chars().collect();
                }
            }
        }
    }
    s.into_iter().collect()
}

#[test]
fn mutated_shipped_configs_never_panic() {
    use ffsweep::sim::scenario::Scenario;
    let sweeps = [
        "impedance_map.toml",
        "approach_vs_mass.toml",
        "monte_carlo.toml",
    ];
    let mut checked = 0;
    for (f, name) in sweeps.iter().chain(["paper.toml"].iter()).enumerate() {
        let text = std::fs::read_to_string(root().join("sweeps").join(name)).unwrap();
        for k in 0..150u64 {
            let mutated = mutate(&text, (f as u64) << 32 | k);
            let path = root().join("sweeps").join(name);
            let result = std::panic::catch_unwind(|| {
                if *name == "paper.toml" {
                    if let Ok(mut s) = Scenario::from_toml(&mutated, "paper.toml") {
                        s.resolve_paths(&root().join("sweeps"));
                        let model = common::model();
                        if let Ok(mut sim) = ffsweep::sim::Simulation::new(
                            &model,
                            &s,
                            ffsweep::sim::scenario::ControllerKind::Prismatic,
                        ) {
                            for _ in 0..20 {
                                if sim.finished() {
                                    break;
                                }
                                sim.step();
                            }
                        }
                    }
                } else if let Ok(config) = SweepConfig::from_text(&mutated, &path, &model_facts) {
                    let design = ffsweep::sweep::design::Design::new(&config);
                    if !design.is_empty() {
                        let instance = design.instance(design.len() - 1);
                        let model = common::model();
                        if instance.invalid_reason().is_none() {
                            if let Ok(mut sim) = ffsweep::sim::Simulation::new(
                                &model,
                                &instance.scenario,
                                instance.controller,
                            ) {
                                for _ in 0..20 {
                                    if sim.finished() {
                                        break;
                                    }
                                    sim.step();
                                }
                            }
                        }
                    }
                }
            });
            assert!(result.is_ok(), "{name}, mutation {k} panicked:\n{mutated}");
            checked += 1;
        }
    }
    assert_eq!(checked, 600);
}
