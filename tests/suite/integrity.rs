//! Results integrity: chunk files prove what they hold, so a lost manifest, a changed config,
//! a truncated, bit-flipped or swapped chunk is found (by resume, `status` and `merge`) and
//! never mixed in; output names cannot leave the results folder; one writer per folder;
//! `--restart` removes only what the engine wrote; a full disk says so and a resume elsewhere
//! completes the table.

use crate::common;
use crate::common::{root, table, temp_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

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

/// A config beside the shipped ones (so `base = "paper.toml"` resolves).
fn write_config(name: &str, text: &str) -> PathBuf {
    let path = root()
        .join("sweeps")
        .join(format!("int-{name}-{}.test.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// 12 short instances, 2 per chunk (6 chunks).
fn config_text(seed: u64, chunk_size: u64, hold_time: f64) -> String {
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
hold_time = {hold_time}

[[axes]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0
spacing = "log"
"#
    )
}

fn sweep_into(config: &Path, out: &Path) -> Output {
    ffsweep(&[
        "sweep",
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

#[test]
fn a_lost_manifest_with_a_changed_seed_or_chunk_size_is_refused_never_mixed() {
    let dir = temp_dir("int-manifest");
    let config = write_config("manifest", &config_text(5, 2, 0.1));
    let out = dir.join("out");
    ok(sweep_into(&config, &out));
    let reference = table(&out);

    for changed in [config_text(6, 2, 0.1), config_text(5, 3, 0.1)] {
        std::fs::remove_file(out.join("manifest.toml")).unwrap();
        std::fs::write(&config, &changed).unwrap();
        let o = sweep_into(&config, &out);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains("manifest.toml is missing") && e.contains("not of this sweep"),
            "{e}"
        );
        assert_eq!(
            table(&out),
            reference,
            "the old results are left as they were"
        );
        // Back to the config that made them: the manifest is rebuilt from the verified
        // chunks, nothing reruns, and the table is the same.
        std::fs::write(&config, config_text(5, 2, 0.1)).unwrap();
        let o = ok(sweep_into(&config, &out));
        assert!(
            stderr(&o).contains("rebuilt it from 6 chunk files"),
            "{}",
            stderr(&o)
        );
        assert!(out.join("manifest.toml").exists());
        assert_eq!(table(&out), reference);
    }
    // The changed seed with --restart: new instances.
    std::fs::write(&config, config_text(6, 2, 0.1)).unwrap();
    ok(ffsweep(&[
        "sweep",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--restart",
    ]));
    assert_ne!(table(&out), reference);
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn truncated_bit_flipped_and_swapped_chunks_are_found_and_redone() {
    let dir = temp_dir("int-damage");
    let config = write_config("damage", &config_text(7, 2, 0.1));
    let reference = dir.join("reference");
    ok(sweep_into(&config, &reference));
    let out = dir.join("out");
    ok(sweep_into(&config, &out));

    // Chunk 1 truncated, chunk 2 with one bit flipped in its middle, chunk 0 copied over 4.
    let c1 = std::fs::read(chunk(&out, 1)).unwrap();
    std::fs::write(chunk(&out, 1), &c1[..c1.len() / 2]).unwrap();
    let mut c2 = std::fs::read(chunk(&out, 2)).unwrap();
    let middle = c2.len() / 2;
    c2[middle] ^= 0x04;
    std::fs::write(chunk(&out, 2), &c2).unwrap();
    std::fs::copy(chunk(&out, 0), chunk(&out, 4)).unwrap();

    let o = ffsweep(&["status", out.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "status says the folder is not complete"
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("3 done, 0 missing, 3 damaged"), "{text}");
    for k in [1, 2, 4] {
        assert!(text.contains(&format!("chunk {k} (")), "chunk {k}: {text}");
    }
    assert!(
        text.contains("unreadable") && text.contains("holds chunk 0"),
        "{text}"
    );
    assert!(!text.contains("merged: yes"), "{text}");

    let o = ffsweep(&["merge", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "merge refuses: {}", stderr(&o));
    assert!(stderr(&o).contains("refusing to merge"), "{}", stderr(&o));

    let o = ok(sweep_into(&config, &out));
    let e = stderr(&o);
    for k in [1, 2, 4] {
        assert!(e.contains(&format!("running chunk {k} again")), "{e}");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("3 chunk files were damaged"), "{summary}");
    assert_eq!(table(&out), table(&reference));
    let o = ok(ffsweep(&["status", out.to_str().unwrap()]));
    assert!(String::from_utf8_lossy(&o.stdout).contains("6 done, 0 missing, 0 damaged"));
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_single_bit_flip_of_a_chunk_file_is_found() {
    use ffsweep::sweep::chunk::{verify_chunk, ChunkProblem};
    use ffsweep::sweep::manifest::read_manifest;
    let dir = temp_dir("int-flips");
    let config = write_config("flips", &config_text(8, 2, 0.1));
    let out = dir.join("out");
    ok(sweep_into(&config, &out));
    let manifest = read_manifest(&out).unwrap().unwrap();
    let spec = manifest.chunk_spec(3);
    let original = std::fs::read(chunk(&out, 3)).unwrap();
    let probe = dir.join("probe.parquet");
    let mut found = 0;
    for i in 0..97 {
        let at = original.len() * i / 97;
        let mut bytes = original.clone();
        bytes[at] ^= 1 << (i % 8);
        std::fs::write(&probe, &bytes).unwrap();
        match verify_chunk(&probe, &spec) {
            Ok(_) => panic!("a flip of bit {} of byte {at} went unnoticed", i % 8),
            Err(ChunkProblem::Missing) => panic!("the probe is there"),
            Err(_) => found += 1,
        }
    }
    assert_eq!(found, 97);
    std::fs::write(&probe, &original).unwrap();
    assert!(verify_chunk(&probe, &spec).is_ok());
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn output_names_that_leave_the_results_folder_are_refused() {
    let dir = temp_dir("int-names");
    let work = dir.join("work");
    std::fs::create_dir_all(&work).unwrap();
    let base = root().join("sweeps/paper.toml");
    let cases = [
        "\"../escaped\"",
        "\"/tmp/ffsweep-absolute-escape\"",
        "\"\"",
        "\".\"",
        "\"a\\n#SBATCH --wrap=evil\"",
    ];
    for (i, name) in cases.iter().enumerate() {
        let sweep_file = dir.join(format!("s{i}.toml"));
        std::fs::write(
            &sweep_file,
            format!(
                "[sweep]\nname = {name}\nbase = {:?}\n",
                base.display().to_string()
            ),
        )
        .unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
            .current_dir(&work)
            .args(["sweep", sweep_file.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("{}:2:", sweep_file.display()))
                && stderr(&o).contains("key `sweep.name`"),
            "{name}: {}",
            stderr(&o)
        );
        let scenario = dir.join(format!("r{i}.toml"));
        std::fs::write(&scenario, format!("[run]\nname = {name}\n")).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
            .current_dir(&work)
            .args(["run", scenario.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains("key `run.name`"), "{}", stderr(&o));
    }
    assert!(!dir.join("escaped").exists() && !Path::new("/tmp/ffsweep-absolute-escape").exists());
    assert_eq!(
        std::fs::read_dir(&work).unwrap().count(),
        0,
        "nothing was written, not even results/"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn restart_removes_only_the_files_the_engine_wrote() {
    let dir = temp_dir("int-restart");
    let config = write_config("restart", &config_text(9, 4, 0.1));
    let out = dir.join("out");
    std::fs::create_dir_all(out.join("heatmaps")).unwrap();
    std::fs::write(out.join("my-notes.txt"), "mine").unwrap();
    std::fs::write(out.join("heatmaps/my-figure.png"), "mine").unwrap();
    ok(sweep_into(&config, &out));
    std::fs::write(chunk(&out, 99), "a stray chunk name").unwrap();
    ok(ffsweep(&[
        "sweep",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--restart",
    ]));
    assert_eq!(
        std::fs::read_to_string(out.join("my-notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("heatmaps/my-figure.png")).unwrap(),
        "mine"
    );
    assert!(
        !chunk(&out, 99).exists(),
        "its own chunk names are the engine's"
    );
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_second_process_on_a_results_folder_is_refused_and_the_first_completes() {
    let dir = temp_dir("int-lock");
    // Slow enough (about 0.1 s per instance, one thread) for the second to start meanwhile.
    let config = write_config("lock", &config_text(10, 1, 2.0));
    let out = dir.join("out");
    let mut first = common::process::spawn("sweep", &config, &out, std::process::Stdio::piped());
    let pid = first.id();
    let lock = out.join(".locks/folder.lock");
    common::process::wait_until(Duration::from_secs(60), "no lock taken", || {
        std::fs::read_to_string(&lock).is_ok_and(|t| t.contains(&format!("pid {pid} ")))
    });
    let second = sweep_into(&config, &out);
    let still_running = first.try_wait().unwrap().is_none();
    assert!(
        still_running,
        "the first finished before the second was tried"
    );
    assert_eq!(second.status.code(), Some(2), "{}", stderr(&second));
    assert!(
        stderr(&second).contains(&format!("in use by pid {pid} ")),
        "{}",
        stderr(&second)
    );
    let status = first.wait().unwrap();
    assert!(status.success());
    let df = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    assert_eq!(df.height(), 12, "the first completed the full table");
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Mount a tmpfs of `kib` KiB at `dir`; false (said loudly; a failure under CI=true) where
/// mounting is not permitted.
fn mount_tmpfs(dir: &Path, kib: u32) -> bool {
    std::fs::create_dir_all(dir).unwrap();
    let o = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
        .arg(dir)
        .output();
    match o {
        Ok(o) if o.status.success() => true,
        other => {
            let why = match other {
                Ok(o) => stderr(&o),
                Err(e) => e.to_string(),
            };
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("CI=true and a tmpfs cannot be mounted (run the tests as root): {why}");
            }
            eprintln!(
                "\n*** FULL-DISK TEST SKIPPED: cannot mount a tmpfs ({}); run as root ***\n",
                why.trim()
            );
            false
        }
    }
}

#[test]
fn a_full_disk_is_named_and_a_resume_in_a_roomier_folder_completes_the_table() {
    let dir = temp_dir("int-full");
    let config = write_config("full", &config_text(11, 2, 0.1));
    let reference = dir.join("reference");
    ok(sweep_into(&config, &reference));
    let small = dir.join("small");
    if !mount_tmpfs(&small, 64) {
        let _ = std::fs::remove_file(&config);
        return;
    }
    let out = small.join("out");
    let o = sweep_into(&config, &out);
    let e = stderr(&o);
    let top: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n != ".locks")
        .collect();
    let listing: Vec<String> = std::fs::read_dir(out.join("chunks"))
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    // Copy what was written before unmounting.
    let roomy = dir.join("roomy");
    let copied = Command::new("cp")
        .args(["-r", out.to_str().unwrap(), roomy.to_str().unwrap()])
        .status()
        .unwrap();
    let _ = Command::new("umount").arg(&small).status();
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("the disk is full"), "{e}");
    assert!(
        e.contains(out.to_str().unwrap()),
        "the message names the output path: {e}"
    );
    assert!(!e.contains("thrift") && !e.contains("panicked"), "{e}");
    assert!(
        listing.iter().all(|n| !n.starts_with('.')) && top.is_empty(),
        "no temporary file is left: {listing:?} {top:?}"
    );
    assert!(!listing.is_empty() && listing.len() < 6, "{listing:?}");
    assert!(copied.success());
    ok(sweep_into(&config, &roomy));
    assert_eq!(table(&roomy), table(&reference));
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stray_chunk_outside_the_manifest_is_reported_by_status_and_resume_and_refused_by_merge() {
    let config = write_config("strays", &config_text(1, 4, 0.1));
    let out = std::env::temp_dir().join(format!("ffsweep-strays-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    ok(sweep_into(&config, &out));
    // 12 instances in 3 chunks; a copy numbered 9, and another file.
    std::fs::copy(chunk(&out, 0), chunk(&out, 9)).unwrap();
    std::fs::write(out.join("chunks").join("notes.parquet"), b"x").unwrap();
    let o = ffsweep(&["status", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        text.contains("chunk-000009.parquet") && text.contains("notes.parquet"),
        "{text}"
    );
    let o = ok(sweep_into(&config, &out));
    assert!(
        stderr(&o).contains("chunk-000009.parquet"),
        "{}",
        stderr(&o)
    );
    let o = ffsweep(&["merge", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("chunk-000009.parquet"),
        "{}",
        stderr(&o)
    );
    // Removed, the folder is whole again.
    std::fs::remove_file(chunk(&out, 9)).unwrap();
    std::fs::remove_file(out.join("chunks").join("notes.parquet")).unwrap();
    ok(ffsweep(&["status", out.to_str().unwrap()]));
    ok(ffsweep(&["merge", out.to_str().unwrap()]));
    std::fs::remove_file(&config).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}
