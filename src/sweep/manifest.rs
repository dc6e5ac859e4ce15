//! The manifest of a results folder (`manifest.toml`): which sweep made it (name, engine
//! version, config hash, instance count, chunking) and which derived outputs were written, and
//! `origin.toml`, where the config lives. A rerun checks the folder against the config before
//! it runs anything: a folder of another sweep is refused; a folder whose manifest was lost is
//! rebuilt from its chunk files where every one of them proves (by its own provenance) to be of
//! this sweep, and refused otherwise. `--restart` removes only the files the engine wrote.

use super::chunk::{self, ChunkProblem, ChunkSpec, ENGINE_VERSION};
use super::config::SweepConfig;
use crate::error::Error;
/// The hash of manifests, configs and scenarios, at home in [`crate::hash`] (below the config
/// that hashes its scenario); here for the callers that name it here.
pub use crate::hash::fnv1a;
use crate::output::parquet;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The manifest's file name in a results folder.
pub const MANIFEST_FILE: &str = "manifest.toml";
/// Where the config of a results folder lives.
pub const ORIGIN_FILE: &str = "origin.toml";

/// The files a sweep writes at the top of its results folder (besides those the manifest
/// lists): these, the chunk files and the shard records are what `--restart` may remove.
pub const TOP_LEVEL_FILES: [&str; 7] = [
    MANIFEST_FILE,
    ORIGIN_FILE,
    "config.toml",
    "base_scenario.toml",
    "runs.parquet",
    "summary.md",
    "traces.parquet",
];

/// What ties a results folder to the sweep that made it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub name: String,
    pub engine_version: String,
    /// FNV-1a hash of the sweep file, its base scenario, the URDF and the instance limit: the
    /// hash every chunk file of the sweep carries.
    pub config_hash: String,
    pub instances: u64,
    pub chunk_size: u64,
    pub chunks: u64,
    /// Derived outputs written into the folder (relative paths), e.g. the heatmaps.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outputs: Vec<String>,
}

impl Manifest {
    /// A manifest of `instances` instances in chunks of `chunk_size`.
    pub fn new(name: &str, config_hash: &str, instances: u64, chunk_size: u64) -> Manifest {
        Manifest {
            name: name.into(),
            engine_version: ENGINE_VERSION.into(),
            config_hash: config_hash.into(),
            instances,
            chunk_size,
            chunks: instances.div_ceil(chunk_size.max(1)),
            outputs: Vec::new(),
        }
    }

    /// Whether `other` describes the same sweep (the outputs aside).
    pub fn same_sweep(&self, other: &Manifest) -> bool {
        (
            &self.name,
            &self.engine_version,
            &self.config_hash,
            self.instances,
            self.chunk_size,
            self.chunks,
        ) == (
            &other.name,
            &other.engine_version,
            &other.config_hash,
            other.instances,
            other.chunk_size,
            other.chunks,
        )
    }

    /// Instance ids of chunk `k`.
    pub fn chunk_range(&self, k: u64) -> std::ops::Range<u64> {
        let start = k * self.chunk_size;
        start..(start + self.chunk_size).min(self.instances)
    }

    /// What chunk `k` must be.
    pub fn chunk_spec(&self, k: u64) -> ChunkSpec {
        ChunkSpec {
            config_hash: self.config_hash.clone(),
            index: k,
            ids: self.chunk_range(k),
        }
    }
}

/// The manifest this config and limit make.
pub fn manifest_for(config: &SweepConfig, urdf_text: &str, limit: Option<u64>) -> Manifest {
    let instances = limit.map_or(config.instances(), |l| l.min(config.instances()));
    let limit_text = format!("{limit:?}");
    let hash = fnv1a(&[
        config.text.as_bytes(),
        config.base_text.as_bytes(),
        urdf_text.as_bytes(),
        limit_text.as_bytes(),
    ]);
    Manifest::new(
        &config.name,
        &format!("{hash:016x}"),
        instances,
        config.file.sweep.chunk_size,
    )
}

/// Where the sweep came from, so that `ffsweep merge` and `ffsweep status` find the config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    /// Absolute path of the sweep config.
    pub config: PathBuf,
    pub limit: Option<u64>,
}

fn runtime(e: impl std::fmt::Display) -> Error {
    Error::Runtime(e.to_string())
}

/// Write `text` to `path` atomically, as a runtime error naming the file (and a full disk).
pub fn write_text(path: &Path, text: &str) -> Result<(), Error> {
    parquet::write_atomically(path, text.as_bytes()).map_err(runtime)
}

/// Read the manifest of `out`, if there is one.
pub fn read_manifest(out: &Path) -> Result<Option<Manifest>, Error> {
    let path = out.join(MANIFEST_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(Error::input(
                path.display().to_string(),
                None,
                e.to_string(),
            ))
        }
    };
    toml::from_str(&text).map(Some).map_err(|e| {
        Error::input(
            path.display().to_string(),
            None,
            format!(
                "not a manifest of this engine ({}); use --restart to start over",
                e.message().trim()
            ),
        )
    })
}

/// What [`prepare_folder`] found.
#[derive(Clone, Debug, Default)]
pub struct Prepared {
    /// The manifest was missing and was rebuilt from this many verified chunk files.
    pub rebuilt_from: Option<usize>,
    /// Files removed by `--restart`.
    pub removed: usize,
    /// Files in chunks/ that the manifest does not account for ([`chunk::stray_files`]):
    /// left alone, reported.
    pub strays: Vec<PathBuf>,
}

impl Prepared {
    /// A notice about the stray files in chunks/, if there are any.
    pub fn stray_notice(&self) -> Option<String> {
        stray_notice(&self.strays)
    }
}

/// A notice naming files in chunks/ that the manifest does not account for (None: none).
pub fn stray_notice(strays: &[PathBuf]) -> Option<String> {
    if strays.is_empty() {
        return None;
    }
    let shown: Vec<String> = strays
        .iter()
        .take(10)
        .map(|p| p.display().to_string())
        .collect();
    Some(format!(
        "{} files in chunks/ are not of this run's chunks and were left alone (remove them before reading chunks/ as one dataset): {}{}",
        strays.len(),
        shown.join(", "),
        if strays.len() > 10 { ", ..." } else { "" }
    ))
}

/// Check (or create) the manifest of `out` for a run of `manifest`: a folder made by another
/// config or engine version is refused unless `restart`, which removes the files the engine
/// wrote there (and nothing else) first. A missing manifest is rebuilt where every chunk file
/// in the folder proves to be of this sweep; a chunk of another sweep refuses the folder.
/// Damaged chunks are left for the run to find and redo.
pub fn prepare_folder(out: &Path, manifest: &Manifest, restart: bool) -> Result<Prepared, Error> {
    let mut prepared = prepare_folder_with(out, manifest, restart, &|k, path| {
        if k >= manifest.chunks {
            Some(ChunkProblem::OtherSweep(format!(
                "this sweep has {} chunks",
                manifest.chunks
            )))
        } else {
            chunk::verify_chunk(path, &manifest.chunk_spec(k)).err()
        }
    })?;
    prepared.strays = chunk::stray_files(out, &|k| k < manifest.chunks);
    Ok(prepared)
}

/// [`prepare_folder`] where what a chunk file must hold is known only to the caller:
/// `problem(k, path)` says what is wrong with chunk file `k` at `path` (None: nothing), and a
/// missing manifest is rebuilt only where no chunk file is foreign
/// ([`ChunkProblem::is_foreign`]).
pub fn prepare_folder_with(
    out: &Path,
    manifest: &Manifest,
    restart: bool,
    problem: &dyn Fn(u64, &Path) -> Option<ChunkProblem>,
) -> Result<Prepared, Error> {
    let cannot = |e: std::io::Error| Error::cannot_write_folder(out, &e);
    std::fs::create_dir_all(chunk::chunk_dir(out)).map_err(cannot)?;
    let mut prepared = Prepared::default();
    if restart {
        prepared.removed = remove_written_files(out);
        std::fs::create_dir_all(chunk::chunk_dir(out)).map_err(cannot)?;
    } else if let Some(existing) = read_manifest(out)? {
        if !existing.same_sweep(manifest) {
            let what = if existing.engine_version != manifest.engine_version {
                format!(
                    "engine version {} (this is {})",
                    existing.engine_version, manifest.engine_version
                )
            } else {
                "a different config (or base scenario, URDF or --limit)".to_string()
            };
            return Err(Error::input(
                out.display().to_string(),
                None,
                format!("these results were made by {what}; refusing to mix them: use --restart to start over, or --out for another folder"),
            ));
        }
        return Ok(prepared);
    } else {
        let (present, _) = chunk::list_chunk_files(out);
        if !present.is_empty() {
            for &k in &present {
                let path = chunk::chunk_path(out, k);
                if let Some(p) = problem(k, &path).filter(ChunkProblem::is_foreign) {
                    return Err(Error::input(
                        out.display().to_string(),
                        None,
                        format!(
                            "{MANIFEST_FILE} is missing and {} is {p}; refusing to mix results: use --restart to start over, or --out for another folder",
                            path.display()
                        ),
                    ));
                }
            }
            prepared.rebuilt_from = Some(present.len());
        }
    }
    write_text(
        &out.join(MANIFEST_FILE),
        &toml::to_string(manifest).map_err(runtime)?,
    )?;
    Ok(prepared)
}

/// Record derived outputs (relative paths) in the manifest of `out`.
pub fn record_outputs(out: &Path, outputs: &[String]) -> Result<(), Error> {
    let Some(mut m) = read_manifest(out)? else {
        return Ok(());
    };
    for o in outputs {
        if !m.outputs.contains(o) {
            m.outputs.push(o.clone());
        }
    }
    write_text(
        &out.join(MANIFEST_FILE),
        &toml::to_string(&m).map_err(runtime)?,
    )
}

/// Whether `name` is a plain file name that the engine may have written under a folder (no
/// separators, not `.` or `..`).
fn plain(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains(['/', '\\'])
}

/// Remove the files the engine wrote into `out`: the top-level files, the outputs its
/// manifest lists, the chunk files and their temporary files, the shard records; then the
/// folders left empty. Anything else (a user's file) stays. Returns how many files went.
pub fn remove_written_files(out: &Path) -> usize {
    let mut removed = 0;
    let mut remove = |p: PathBuf| {
        if p.is_file() && std::fs::remove_file(&p).is_ok() {
            removed += 1;
        }
    };
    // Listed outputs first (the manifest goes with the top-level files). A manifest that
    // cannot be read lists nothing.
    let listed = std::fs::read_to_string(out.join(MANIFEST_FILE))
        .ok()
        .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
        .and_then(|t| t.get("outputs").and_then(|o| o.as_array()).cloned())
        .unwrap_or_default();
    for o in listed.iter().filter_map(|o| o.as_str()) {
        let parts: Vec<&str> = o.split('/').collect();
        if parts.len() <= 2 && parts.iter().all(|p| plain(p)) {
            remove(out.join(o));
        }
    }
    if let Ok(entries) = std::fs::read_dir(out) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if TOP_LEVEL_FILES.contains(&name.as_str())
                || TOP_LEVEL_FILES
                    .iter()
                    .any(|t| parquet::is_temp_name_for(&name, t))
            {
                remove(e.path());
            }
        }
    }
    let (chunks, temps) = chunk::list_chunk_files(out);
    for k in chunks {
        remove(chunk::chunk_path(out, k));
    }
    for t in temps {
        remove(t);
    }
    if let Ok(entries) = std::fs::read_dir(super::naming::shard_dir(out)) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if super::naming::parse_record_name(&name).is_some() {
                remove(e.path());
            }
        }
    }
    for dir in ["chunks", "heatmaps", "figures", "shards"] {
        // Only removes a folder that is empty.
        let _ = std::fs::remove_dir(out.join(dir));
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restart_removes_only_what_the_engine_wrote() {
        let root = crate::output::test_dir("restart");
        let out = root.join("out");
        std::fs::create_dir_all(out.join("chunks")).unwrap();
        std::fs::create_dir_all(out.join("heatmaps")).unwrap();
        std::fs::create_dir_all(out.join("shards")).unwrap();
        let mut m = Manifest::new("x", "0", 4, 2);
        m.outputs = vec!["heatmaps/a.png".into(), "../escape.txt".into()];
        std::fs::write(out.join(MANIFEST_FILE), toml::to_string(&m).unwrap()).unwrap();
        for f in [
            "summary.md",
            "runs.parquet",
            "chunks/chunk-000000.parquet",
            "chunks/.chunk-000001.parquet.h-1.tmp",
            "heatmaps/a.png",
            "shards/shard-0001-of-0002.toml",
            // A user's files:
            "notes.txt",
            "chunks/mine.parquet",
            "heatmaps/b.png",
            "shards/plan.toml",
        ] {
            std::fs::write(out.join(f), "x").unwrap();
        }
        std::fs::write(root.join("escape.txt"), "x").unwrap();
        assert_eq!(remove_written_files(&out), 7);
        for kept in [
            "notes.txt",
            "chunks/mine.parquet",
            "heatmaps/b.png",
            "shards/plan.toml",
        ] {
            assert!(out.join(kept).exists(), "{kept}");
        }
        assert!(root.join("escape.txt").exists());
        assert!(!out.join("summary.md").exists() && !out.join(MANIFEST_FILE).exists());
        std::fs::remove_dir_all(&root).unwrap();
    }
}
