//! Shards: a sweep split into N parts that run anywhere into one shared results folder. Shard
//! K of N runs every N-th chunk (chunks K-1, K-1+N, ...), so shards are deterministic,
//! disjoint, cover every chunk and get a similar mix of the design. Each shard keeps a record
//! (`shards/shard-KKKK-of-NNNN.toml`) of what it ran, where and how long.

use super::manifest::{write_text, Manifest};
// The record names are the folder's layout, which the manifest's clean-up reads too.
pub use super::naming::{parse_record_name, record_name, shard_dir, shard_path};
use crate::error::Error;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One shard's record: what it ran, where, how long.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardRecord {
    pub shard: u64,
    pub shards: u64,
    /// "running" while it runs, "done" when all its chunks are written.
    pub state: String,
    pub host: String,
    pub backend: String,
    pub chunks: u64,
    pub chunks_run: u64,
    pub instances_run: u64,
    pub steps_run: u64,
    pub seconds: f64,
}

/// Write a shard record.
pub fn write_record(out: &Path, record: &ShardRecord) -> Result<(), Error> {
    std::fs::create_dir_all(shard_dir(out)).map_err(|e| {
        Error::Runtime(format!(
            "{}: {}",
            shard_dir(out).display(),
            crate::output::parquet::describe_io(&e)
        ))
    })?;
    write_text(
        &shard_path(out, record.shard, record.shards),
        &toml::to_string(record).map_err(|e| Error::Runtime(e.to_string()))?,
    )
}

/// Every readable shard record of `out`, ordered by (shards, shard).
pub fn read_records(out: &Path) -> Vec<ShardRecord> {
    let mut records: Vec<ShardRecord> = std::fs::read_dir(shard_dir(out))
        .map(|d| {
            d.flatten()
                .filter(|e| parse_record_name(&e.file_name().to_string_lossy()).is_some())
                .filter_map(|e| toml::from_str(&std::fs::read_to_string(e.path()).ok()?).ok())
                .collect()
        })
        .unwrap_or_default();
    records.sort_by_key(|r| (r.shards, r.shard));
    records
}

/// The chunks of shard `shard` (1-based) of `shards`: every shards-th chunk, so that shards
/// are disjoint, cover every chunk, and each gets a similar mix of the design.
pub fn shard_chunks(manifest: &Manifest, shard: u64, shards: u64) -> Vec<u64> {
    (0..manifest.chunks)
        .filter(|k| k % shards == shard - 1)
        .collect()
}

/// Parse `K/N` (1 <= K <= N).
pub fn parse_shard(text: &str) -> Result<(u64, u64), String> {
    let (k, n) = text
        .split_once('/')
        .ok_or_else(|| format!("expected K/N, got `{text}`"))?;
    let k: u64 = k
        .trim()
        .parse()
        .map_err(|_| format!("expected a shard number K in K/N, got `{k}`"))?;
    let n: u64 = n
        .trim()
        .parse()
        .map_err(|_| format!("expected a shard count N in K/N, got `{n}`"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("expected 1 <= K <= N in K/N, got {k}/{n}"));
    }
    Ok((k, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_names_round_trip() {
        assert_eq!(parse_record_name(&record_name(3, 12)), Some((3, 12)));
        assert_eq!(parse_record_name("shard-3-of-12.toml"), None);
        assert_eq!(parse_record_name("plan.toml"), None);
    }

    #[test]
    fn shard_text_is_checked() {
        assert_eq!(parse_shard("2/8"), Ok((2, 8)));
        for bad in ["0/3", "4/3", "1/0", "x/2", "3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}
