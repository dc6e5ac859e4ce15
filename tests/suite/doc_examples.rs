//! Every TOML example of README.md and docs/*.md is a complete file that ffsweep takes: each
//! ```toml block is parsed by the command its sections name (`[sweep]`: a sweep, `[optimize]`:
//! an optimisation, `[sensitivity]`: a sensitivity study, otherwise a scenario) and run small:
//! a scenario runs, a sweep runs its first 2 instances, an optimisation one generation, a
//! sensitivity study its design (the examples are small on purpose); every column of the
//! tables they write is one docs/tables.md documents. Examples must be fenced
//! blocks: a TOML table header in an indented block fails the test, so that no example is
//! skipped silently.

use crate::common::{copy_dir, root, temp_dir};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The documents whose examples are held.
fn documents() -> Vec<PathBuf> {
    let mut docs = vec![root().join("README.md")];
    let mut more: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    more.sort();
    docs.extend(more);
    docs
}

/// The ```toml blocks of `text`: (line of the fence, content).
fn toml_blocks(text: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(usize, String)> = None;
    let mut other_fence = false;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if let Some((start, body)) = current.as_mut() {
            if trimmed.starts_with("```") {
                blocks.push((*start, std::mem::take(body)));
                current = None;
            } else {
                body.push_str(line);
                body.push('\n');
            }
        } else if other_fence {
            other_fence = !trimmed.starts_with("```");
        } else if trimmed.starts_with("```toml") {
            current = Some((i + 1, String::new()));
        } else if trimmed.starts_with("```") {
            other_fence = true;
        }
    }
    assert!(current.is_none(), "an unclosed ```toml block");
    blocks
}

/// Lines of indented code blocks (outside fences) that are TOML table headers.
fn indented_toml(text: &str) -> Vec<usize> {
    let mut lines = Vec::new();
    let mut fenced = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        if let Some(code) = line.strip_prefix("    ") {
            let code = code.trim();
            if code.starts_with('[') && code.ends_with(']') && !code.contains(' ') {
                lines.push(i + 1);
            }
        }
    }
    lines
}

/// What a block is, from its table headers.
fn kind(block: &str) -> &'static str {
    let has = |header: &str| block.lines().any(|l| l.trim() == header);
    if has("[sweep]") {
        "sweep"
    } else if has("[optimize]") {
        "optimize"
    } else if has("[sensitivity]") {
        "sensitivity"
    } else {
        "run"
    }
}

#[test]
fn every_toml_example_parses_and_runs_small() {
    let mut ran = 0;
    let mut checked = std::collections::BTreeSet::new();
    let mut problems = Vec::new();
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap();
        let name = doc.strip_prefix(root()).unwrap().display().to_string();
        let indented = indented_toml(&text);
        assert!(
            indented.is_empty(),
            "{name}: TOML in indented blocks at lines {indented:?}: write examples as ```toml \
             blocks, which this test runs"
        );
        for (line, block) in toml_blocks(&text) {
            let dir = temp_dir("doc-example");
            copy_dir(&root().join("sweeps"), &dir.join("sweeps"));
            let file = dir.join("sweeps").join("example.toml");
            std::fs::write(&file, &block).unwrap();
            let command = kind(&block);
            let mut args = vec![command.to_string(), "sweeps/example.toml".to_string()];
            match command {
                "sweep" => args.extend(["--limit", "2"].map(String::from)),
                "optimize" => args.extend(["--budget", "4"].map(String::from)),
                _ => {}
            }
            let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
                .current_dir(&dir)
                .args(&args)
                .env("XDG_RUNTIME_DIR", &dir)
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert!(
                o.status.success() && !stderr.contains("panicked"),
                "{name}:{line}: `ffsweep {}` on the example failed: {stderr}",
                args.join(" ")
            );
            let results: Vec<_> = std::fs::read_dir(dir.join("results"))
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect();
            assert!(!results.is_empty(), "{name}:{line}: wrote no results");
            for folder in &results {
                checked.extend(undocumented_columns(folder, &mut problems));
            }
            ran += 1;
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    // README's scenario, sweep, optimisation and sensitivity examples at least, and through
    // them the output tables of docs/tables.md.
    assert!(ran >= 4, "{ran} examples");
    assert!(
        problems.is_empty(),
        "columns that docs/tables.md does not document: {problems:?}"
    );
    let tables = [
        "runs.parquet",
        "traces.parquet",
        "history.parquet",
        "sensitivity.parquet",
    ];
    for t in tables {
        assert!(checked.contains(t), "no example wrote {t}: {checked:?}");
    }
}

/// The output tables in `folder`, each column checked against docs/tables.md (problems
/// pushed); the tables checked.
fn undocumented_columns(folder: &Path, problems: &mut Vec<String>) -> Vec<&'static str> {
    let tables = [
        "runs.parquet",
        "traces.parquet",
        "history.parquet",
        "pareto.parquet",
        "sensitivity.parquet",
    ];
    let mut checked = Vec::new();
    for t in tables {
        let path = folder.join(t);
        if !path.exists() {
            continue;
        }
        let df = ffsweep::output::parquet::read_table(&path).unwrap();
        for c in df.get_column_names() {
            if !ffsweep::docs::documents_column(t, c.as_str()) {
                problems.push(format!("{t}: `{c}`"));
            }
        }
        checked.push(t);
    }
    checked
}

#[test]
fn blocks_are_found_and_classified() {
    let text = "a\n```toml\n[sweep]\nx = 1\n```\n```text\n[not]\n```\n    [[axes]]\n";
    let blocks = toml_blocks(text);
    assert_eq!(blocks, vec![(2, "[sweep]\nx = 1\n".to_string())]);
    assert_eq!(kind(&blocks[0].1), "sweep");
    assert_eq!(kind("[slider]\n"), "run");
    assert_eq!(indented_toml(text), vec![9]);
}
