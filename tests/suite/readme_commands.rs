//! README's examples run as written: every command line of README's code blocks that starts
//! with `ffsweep` (or `cargo run --release --`) is listed here with how this test runs it, and
//! the list must match README exactly, so a command added to README, changed or removed there
//! fails this test until it is listed. Synopses lose their optional `[...]` groups (and the
//! lines of the layering diagram, `ffsweep run: ... -> ...`, are not commands). Each
//! command runs in a fresh folder holding a copy of `sweeps/`, with the exit code README
//! promises. The documented subset: commands that take minutes (a full 1024-instance sweep)
//! run with a `--limit` added or a smaller `--budget` to stay fast on CI, a command that reads
//! what the one before it wrote runs in that one's folder; commands that need
//! a real GPU, a Slurm cluster or a sweep spread over machines are not run here, each with the
//! test that covers it instead.

use crate::common::{copy_dir, root, temp_dir};
use std::process::Command;

/// How a README command is run.
enum Plan {
    /// As written plus these arguments (README's own options), expecting this exit code.
    Run(&'static [&'static str], i32),
    /// This smaller command line instead (the same command on the same file, a smaller option
    /// value), expecting this exit code.
    Instead(&'static str, i32),
    /// As written, in the folder of the command before it (which wrote what this one reads).
    After(i32),
    /// Not run here, and why (the test that covers it).
    Skip(&'static str),
}

/// Every `ffsweep` command of README, as [`readme_commands`] normalises it.
const PLANS: &[(&str, Plan)] = &[
    ("ffsweep run sweeps/paper.toml", Plan::Run(&[], 0)),
    (
        "ffsweep sweep sweeps/approach_vs_mass.toml",
        Plan::Run(&["--limit", "4"], 0),
    ),
    (
        "ffsweep optimize sweeps/optimize_paper.toml --budget 40",
        Plan::Instead("ffsweep optimize sweeps/optimize_paper.toml --budget 6", 0),
    ),
    (
        "ffsweep run results/optimize_paper/best_prismatic.toml",
        Plan::After(0),
    ),
    ("ffsweep run sweeps/capture_paper.toml", Plan::Run(&[], 0)),
    (
        "ffsweep sweep sweeps/capture_map.toml",
        Plan::Run(&["--limit", "2"], 0),
    ),
    (
        "ffsweep sweep sweeps/capture_envelope.toml",
        Plan::Run(&["--limit", "3"], 0),
    ),
    (
        "ffsweep sweep sweeps/monte_carlo.toml --backend gpu",
        Plan::Skip("the GPU backend on lavapipe; tests/suite/gpu_equivalence.rs runs it"),
    ),
    (
        "ffsweep sweep sweeps/monte_carlo.toml --backend auto",
        Plan::Run(&["--limit", "2"], 0),
    ),
    (
        "ffsweep check sweeps/approach_vs_mass.toml --instances 101",
        Plan::Skip("101 instances on the GPU backend; tests/suite/gpu_equivalence.rs compares backends"),
    ),
    ("ffsweep devices", Plan::Run(&[], 0)),
    (
        "ffsweep sweep sweeps/monte_carlo.toml --shard 3/8 --out /shared/results/monte_carlo",
        Plan::Skip("one shard of a sweep spread over machines; tests/suite/shards.rs runs shards"),
    ),
    (
        "ffsweep status /shared/results/monte_carlo",
        Plan::Skip("the folder of a sharded sweep; tests/suite/shards.rs runs status on one"),
    ),
    (
        "ffsweep merge /shared/results/monte_carlo",
        Plan::Skip("the folder of a sharded sweep; tests/suite/shards.rs merges one"),
    ),
    (
        "ffsweep slurm sweeps/impedance_map.toml --shards 8 --partition gpu --gpus-per-task 1 --time 02:00:00 --merge-partition cpu --merge-time 00:30:00 --backend auto --submit",
        Plan::Skip("--submit needs a Slurm cluster; tests/suite/slurm_scripts.rs writes the scripts and tests/suite/slurm.rs submits them on CI"),
    ),
];

/// The command lines of README's indented code blocks that start with `ffsweep` or `cargo run
/// --release --` (turned into `ffsweep`), without trailing `# comments` and optional `[...]`
/// groups, with single spaces.
fn readme_commands(readme: &str) -> Vec<String> {
    let mut commands = Vec::new();
    for line in readme.lines() {
        let Some(code) = line.strip_prefix("    ") else {
            continue;
        };
        let code = code.trim();
        let code = match code.strip_prefix("cargo run --release -- ") {
            Some(rest) => format!("ffsweep {rest}"),
            None if code.starts_with("ffsweep ") || code == "ffsweep" => code.to_string(),
            None => continue,
        };
        let code = code.split(" #").next().unwrap_or_default();
        if code
            .split_whitespace()
            .nth(1)
            .is_some_and(|w| w.ends_with(':'))
        {
            // A diagram line ("ffsweep run: scenario -> ..."), not a command.
            continue;
        }
        let mut plain = String::new();
        let mut depth = 0usize;
        for c in code.chars() {
            match c {
                '[' => depth += 1,
                ']' => depth = depth.saturating_sub(1),
                _ if depth == 0 => plain.push(c),
                _ => {}
            }
        }
        commands.push(plain.split_whitespace().collect::<Vec<_>>().join(" "));
    }
    commands
}

#[test]
fn readme_commands_are_listed_and_the_listed_ones_run_as_written() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let commands = readme_commands(&readme);
    let listed: Vec<&str> = PLANS.iter().map(|(c, _)| *c).collect();
    assert_eq!(
        commands, listed,
        "README's ffsweep commands (left) differ from this test's list (right)"
    );
    let mut ran = 0;
    let mut previous: Option<std::path::PathBuf> = None;
    for (command, plan) in PLANS {
        let (args, code, dir): (Vec<&str>, i32, _) = match plan {
            Plan::Run(extra, code) => {
                let args = command.split(' ').skip(1).chain(extra.iter().copied());
                (args.collect(), *code, None)
            }
            Plan::Instead(smaller, code) => {
                // The same command on the same file, only an option's value smaller.
                fn same(c: &str) -> Vec<&str> {
                    c.split(' ').take(3).collect()
                }
                assert_eq!(
                    same(smaller),
                    same(command),
                    "`{command}` against `{smaller}`"
                );
                (smaller.split(' ').skip(1).collect(), *code, None)
            }
            Plan::After(code) => {
                let dir = previous.clone().expect("a command before it");
                (command.split(' ').skip(1).collect(), *code, Some(dir))
            }
            Plan::Skip(why) => {
                // The test named instead exists.
                let covering = why
                    .split_whitespace()
                    .find(|w| w.starts_with("tests/"))
                    .unwrap_or_else(|| panic!("`{command}`: no covering test named in `{why}`"));
                assert!(root().join(covering).exists(), "`{command}`: {covering}");
                eprintln!("not run here: `{command}`: {why}");
                continue;
            }
        };
        let dir = dir.unwrap_or_else(|| {
            if let Some(old) = previous.take() {
                let _ = std::fs::remove_dir_all(old);
            }
            let dir = temp_dir("readme-command");
            copy_dir(&root().join("sweeps"), &dir.join("sweeps"));
            dir
        });
        let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
            .current_dir(&dir)
            .args(&args)
            .env("XDG_RUNTIME_DIR", &dir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!stderr.contains("panicked"), "`{command}`: {stderr}");
        assert_eq!(o.status.code(), Some(code), "`{command}`: {stderr}");
        if args[0] != "devices" {
            // Every command that runs something writes its results folder.
            let results: Vec<_> = std::fs::read_dir(dir.join("results")).unwrap().collect();
            assert!(!results.is_empty(), "`{command}` wrote no results");
        }
        ran += 1;
        previous = Some(dir);
    }
    if let Some(old) = previous {
        let _ = std::fs::remove_dir_all(old);
    }
    assert_eq!(ran, 9);
}

#[test]
fn readme_commands_are_read_from_code_blocks_only() {
    let text = "Run `ffsweep run` (prose).\n\n    cargo run --release -- sweep a.toml [--threads N] [--out DIR]   # note\n    ffsweep devices                # adapters\n    error: ffsweep said\n    ffsweep run: scenario -> step\n";
    assert_eq!(
        readme_commands(text),
        vec!["ffsweep sweep a.toml", "ffsweep devices"]
    );
}
