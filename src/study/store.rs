//! Where a study's results go on disk: a results folder as a sweep's, with the same guarantees.
//! One process writes it at a time (the folder lock); `manifest.toml` ties it to the study's
//! inputs (a folder of other inputs or another engine version is refused unless `--restart`,
//! and a lost manifest is rebuilt only from chunk files that prove to be of this study); each
//! chunk file carries its provenance and is verified before it is kept on resume, so a
//! truncated, bit-flipped, swapped or foreign chunk is named and run again, never used. This is
//! the one place the studies use the sweep engine's chunk and manifest functions
//! ([`crate::sweep::chunk`], [`crate::sweep::manifest`], [`crate::sweep::lock`]), so that a
//! change of that API touches only this file.

use crate::error::Error;
use crate::output::parquet;
use crate::sim::metrics::Column;
use crate::sweep::chunk::{self, ChunkProblem, ChunkSpec};
/// The studies read their chunks' columns as the sweeps' merge does.
pub use crate::sweep::chunk::{float_column, text_column};
use crate::sweep::lock::{lock_folder, FolderLock, LockPurpose};
use crate::sweep::manifest::{self, fnv1a, Manifest, Prepared};
use polars::prelude::DataFrame;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// How a study lays out its chunks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// `instances` instances in chunks of `chunk_size` (a sensitivity design): chunk k holds
    /// instances k * chunk_size onwards.
    Fixed { instances: u64, chunk_size: u64 },
    /// Chunks whose instances are known only as the study runs (an optimisation's
    /// controller-generations): each chunk's instance ids are given when it is written or
    /// read.
    Open,
}

/// An open results folder of chunk files, locked for this process while the value lives.
#[derive(Debug)]
pub struct Store {
    pub out: PathBuf,
    pub manifest: Manifest,
    /// What opening the folder found (a rebuilt manifest, files removed by `--restart`).
    pub prepared: Prepared,
    _lock: FolderLock,
}

fn runtime(e: impl std::fmt::Display) -> Error {
    Error::Runtime(e.to_string())
}

impl Store {
    /// Open (or create) `out` for the study `command` (`optimize`, `sensitivity`) named `name`
    /// whose inputs hash to `parts`: lock it, then check it as a sweep's folder is checked
    /// ([`manifest::prepare_folder`]); `restart` removes the files the engine wrote there
    /// first.
    pub fn open(
        out: &Path,
        command: &'static str,
        name: &str,
        parts: &[&[u8]],
        layout: Layout,
        restart: bool,
    ) -> Result<Store, Error> {
        let hash = format!("{:016x}", fnv1a(parts));
        let manifest = match layout {
            Layout::Fixed {
                instances,
                chunk_size,
            } => Manifest::new(name, &hash, instances, chunk_size),
            Layout::Open => Manifest::new(name, &hash, 0, 0),
        };
        std::fs::create_dir_all(out).map_err(|e| Error::cannot_write_folder(out, &e))?;
        let lock = lock_folder(out, LockPurpose::Study(command))?;
        let prepared = match layout {
            Layout::Fixed { .. } => manifest::prepare_folder(out, &manifest, restart)?,
            // Which instances a chunk holds is known only on replay: a lost manifest is rebuilt
            // where every chunk file was made by this engine for these inputs.
            Layout::Open => manifest::prepare_folder_with(out, &manifest, restart, &|_, path| {
                chunk::foreign_problem(path, &manifest.config_hash)
            })?,
        };
        Ok(Store {
            out: out.to_path_buf(),
            manifest,
            prepared,
            _lock: lock,
        })
    }

    /// A notice for the user about what opening the folder found, if anything.
    pub fn notice(&self) -> Vec<String> {
        self.prepared
            .rebuilt_from
            .map(|n| {
                format!(
                    "{} was missing: rebuilt it from {n} chunk files that proved to be of this study",
                    manifest::MANIFEST_FILE
                )
            })
            .into_iter()
            .chain(self.prepared.stray_notice())
            .collect()
    }

    /// The files in chunks/ that are not among `used` (the chunks a finished run accounts
    /// for).
    pub fn strays(&self, used: &[ChunkSpec]) -> Vec<PathBuf> {
        chunk::stray_files(&self.out, &|k| used.iter().any(|s| s.index == k))
    }

    pub fn chunk_path(&self, k: u64) -> PathBuf {
        chunk::chunk_path(&self.out, k)
    }

    /// What chunk `k` of a [`Layout::Fixed`] study must be.
    pub fn fixed_spec(&self, k: u64) -> ChunkSpec {
        self.manifest.chunk_spec(k)
    }

    /// What chunk `k` holding instances `ids` must be.
    pub fn spec(&self, k: u64, ids: Range<u64>) -> ChunkSpec {
        ChunkSpec {
            config_hash: self.manifest.config_hash.clone(),
            index: k,
            ids,
        }
    }

    /// Whether chunk `spec` is on disk and proves to hold what it must: Ok, or why not
    /// ([`ChunkProblem::Missing`] where there is no file).
    pub fn verify(&self, spec: &ChunkSpec) -> Result<(), ChunkProblem> {
        chunk::verify_chunk(&self.chunk_path(spec.index), spec).map(|_| ())
    }

    /// Whether chunk `spec` is complete on disk and verified (its provenance, row count,
    /// checksums and instance ids); a damaged or foreign file is not.
    pub fn has(&self, spec: &ChunkSpec) -> bool {
        self.verify(spec).is_ok()
    }

    /// Whether chunk `spec` can be kept; a file that is there but fails verification is
    /// reported on stderr (it will be run again and overwritten).
    pub fn keep(&self, spec: &ChunkSpec) -> bool {
        match self.verify(spec) {
            Ok(()) => true,
            Err(ChunkProblem::Missing) => false,
            Err(problem) => {
                eprintln!(
                    "warning: {} is {problem}: running chunk {} again",
                    self.chunk_path(spec.index).display(),
                    spec.index
                );
                false
            }
        }
    }

    /// Write chunk `spec` (one row per instance of `spec.ids`, in order, each starting with
    /// `instance_id`), with its provenance, atomically.
    pub fn write(&self, spec: &ChunkSpec, rows: &[Vec<Column>]) -> Result<(), Error> {
        chunk::write_chunk(&self.chunk_path(spec.index), spec, rows)
            .map(|_| ())
            .map_err(runtime)
    }

    /// Read chunk `spec`, verified: a chunk that does not prove to be `spec` is an input error
    /// naming the file.
    pub fn read(&self, spec: &ChunkSpec) -> Result<DataFrame, Error> {
        let path = self.chunk_path(spec.index);
        chunk::read_chunk(&path, spec)
            .map(|(df, _)| df)
            .map_err(|problem| {
                Error::input(
                    path.display().to_string(),
                    None,
                    format!("the chunk file is {problem}; run the study again to recompute it"),
                )
            })
    }

    /// Write a text file of the folder atomically.
    pub fn write_text(&self, name: &str, text: &str) -> Result<(), Error> {
        manifest::write_text(&self.out.join(name), text)
    }

    /// Concatenate chunks `specs` (each verified) into `name` (e.g. runs.parquet), one chunk
    /// in memory at a time, with the units of the first.
    pub fn concat(&self, name: &str, specs: &[ChunkSpec]) -> Result<(), Error> {
        let mut writer: Option<parquet::TableWriter> = None;
        for spec in specs {
            let path = self.chunk_path(spec.index);
            let (df, _, metadata) =
                chunk::read_chunk_and_metadata(&path, spec).map_err(|problem| {
                    Error::input(
                        path.display().to_string(),
                        None,
                        format!("the chunk file is {problem}; run the study again to recompute it"),
                    )
                })?;
            let w = writer.get_or_insert_with(|| {
                let units = parquet::units_in(&metadata)
                    .into_iter()
                    .map(|(n, u)| (format!("{}{n}", parquet::UNIT_KEY_PREFIX), u))
                    .collect();
                parquet::TableWriter::create(&self.out.join(name), units)
            });
            w.write(&df).map_err(runtime)?;
        }
        match writer {
            Some(w) => w.finish().map_err(runtime),
            None => Ok(()),
        }
    }

    /// Record the files a study wrote (relative to the folder) in its manifest, so that
    /// `--restart` removes them and nothing else.
    pub fn record_outputs(&self, outputs: &[String]) -> Result<(), Error> {
        manifest::record_outputs(&self.out, outputs)
    }
}
