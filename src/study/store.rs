//! Where a study's results go on disk: chunk files of instance rows, written through a
//! temporary name and renamed when complete, tied to the config by a manifest, kept across
//! invocations so that a rerun resumes. This is the one place the studies use the sweep
//! engine's chunk functions ([`crate::sweep::runner`]), so that a change of that API touches
//! only this file.

use crate::error::Error;
use crate::output::parquet;
use crate::sim::metrics::Column;
use crate::sweep::runner::{self, Manifest, ENGINE_VERSION};
use polars::prelude::{DataFrame, DataType};
use std::path::{Path, PathBuf};

/// A results folder of chunk files.
#[derive(Clone, Debug)]
pub struct Store {
    pub out: PathBuf,
}

fn runtime(e: impl std::fmt::Display) -> Error {
    Error::Runtime(e.to_string())
}

impl Store {
    /// Open (or create) `out` for a study `name` whose inputs hash to `parts`: a folder made by
    /// other inputs or another engine version is refused unless `restart` (which deletes its
    /// chunks). `instances` and `chunk_size` describe the layout (0 where it is not fixed).
    pub fn open(
        out: &Path,
        name: &str,
        parts: &[&[u8]],
        instances: u64,
        chunk_size: u64,
        restart: bool,
    ) -> Result<Store, Error> {
        let hash = runner::fnv1a(parts);
        let manifest = Manifest {
            name: name.to_string(),
            engine_version: ENGINE_VERSION.into(),
            config_hash: format!("{hash:016x}"),
            instances,
            chunk_size,
            chunks: if chunk_size > 0 {
                instances.div_ceil(chunk_size)
            } else {
                0
            },
        };
        runner::prepare_folder(out, &manifest, restart)?;
        Ok(Store {
            out: out.to_path_buf(),
        })
    }

    pub fn chunk_path(&self, k: u64) -> PathBuf {
        runner::chunk_path(&self.out, k)
    }

    /// Whether chunk `k` is complete on disk.
    pub fn has(&self, k: u64) -> bool {
        self.chunk_path(k).exists()
    }

    /// Write chunk `k` (temporary name, then rename).
    pub fn write(&self, k: u64, rows: &[Vec<Column>]) -> Result<(), Error> {
        parquet::write_runs(&self.chunk_path(k), rows).map_err(runtime)
    }

    pub fn read(&self, k: u64) -> Result<DataFrame, Error> {
        parquet::read_table(&self.chunk_path(k)).map_err(runtime)
    }

    /// Write a text file of the folder atomically.
    pub fn write_text(&self, name: &str, text: &str) -> Result<(), Error> {
        let path = self.out.join(name);
        runner::write_atomically(&path, text)
            .map_err(|e| Error::Runtime(format!("{}: {e}", path.display())))
    }

    /// Concatenate chunks `ks` into `name` (e.g. runs.parquet), one chunk in memory at a time.
    pub fn concat(&self, name: &str, ks: &[u64]) -> Result<(), Error> {
        let paths: Vec<PathBuf> = ks.iter().map(|&k| self.chunk_path(k)).collect();
        parquet::concat_tables(&self.out.join(name), &paths, |_| Ok(())).map_err(runtime)
    }
}

/// Column `name` of `df` as f64 (integers and booleans converted; missing values NaN).
pub fn float_column(df: &DataFrame, name: &str) -> Result<Vec<f64>, Error> {
    let c = df
        .column(name)
        .map_err(|e| Error::Runtime(format!("column {name}: {e}")))?
        .cast(&DataType::Float64)
        .map_err(|e| Error::Runtime(format!("column {name}: {e}")))?;
    let ca = c.f64().map_err(runtime)?;
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect())
}

/// Column `name` of `df` as text.
pub fn text_column(df: &DataFrame, name: &str) -> Result<Vec<String>, Error> {
    let c = df
        .column(name)
        .map_err(|e| Error::Runtime(format!("column {name}: {e}")))?;
    let ca = c.str().map_err(runtime)?;
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or("").to_string())
        .collect())
}
