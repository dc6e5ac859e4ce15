//! The names of the shard records in a results folder (`shards/shard-KKKK-of-NNNN.toml`): the
//! shards write them, and the manifest's `--restart` clean-up removes them, so both read the
//! names here rather than one reading the other.

use std::path::{Path, PathBuf};

/// The folder of shard records.
pub fn shard_dir(out: &Path) -> PathBuf {
    out.join("shards")
}

/// The file name of the record of shard `shard` of `shards`.
pub fn record_name(shard: u64, shards: u64) -> String {
    format!("shard-{shard:04}-of-{shards:04}.toml")
}

/// (shard, shards) of a file named by [`record_name`], or None for any other name.
pub fn parse_record_name(name: &str) -> Option<(u64, u64)> {
    let rest = name.strip_prefix("shard-")?.strip_suffix(".toml")?;
    let (k, n) = rest.split_once("-of-")?;
    let (k, n): (u64, u64) = (k.parse().ok()?, n.parse().ok()?);
    (record_name(k, n) == name).then_some((k, n))
}

/// The record file of shard `shard` of `shards`.
pub fn shard_path(out: &Path, shard: u64, shards: u64) -> PathBuf {
    shard_dir(out).join(record_name(shard, shards))
}
