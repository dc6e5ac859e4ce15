//! Chunk files: the rows of one chunk of instances in one Parquet file, carrying their own
//! provenance in the file's key-value metadata, so that a chunk proves what it holds without
//! the manifest beside it.
//!
//! Provenance (keys under [`PROVENANCE_PREFIX`]): the engine version, the config hash (the one
//! of the manifest), the chunk index, the instance-id range, the row count and a checksum of
//! the content (every column's name, type and values, and the units). [`read_chunk`] checks all
//! of it against what the chunk must be (a [`ChunkSpec`]), so a chunk of another config, seed,
//! chunk size or engine, a chunk copied over another, a truncated or bit-flipped file is found
//! and named, never used.
//!
//! This is the writing that any producer of rows can reuse: a sweep's chunk, a generation of an
//! optimiser. Write with [`write_chunk`], verify with [`verify_chunk`] or [`read_chunk`].

use crate::output::parquet::{self, OutputError};
use crate::sim::metrics::Column;
use polars::prelude::DataFrame;
use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The engine version written into manifests and chunks: results of another version are not
/// mixed in.
pub const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Prefix of the provenance keys in a chunk file's key-value metadata.
pub const PROVENANCE_PREFIX: &str = "ffsweep.chunk.";

/// The folder of chunk files of the results folder `out`.
pub fn chunk_dir(out: &Path) -> PathBuf {
    out.join("chunks")
}

/// The file name of chunk `k`: `chunk-NNNNNN.parquet`.
pub fn chunk_file_name(k: u64) -> String {
    format!("chunk-{k:06}.parquet")
}

/// The chunk index of a file named by [`chunk_file_name`], or None for any other name.
pub fn parse_chunk_file_name(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("chunk-")?.strip_suffix(".parquet")?;
    if digits.len() < 6 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let k: u64 = digits.parse().ok()?;
    (chunk_file_name(k) == name).then_some(k)
}

/// The file of chunk `k` of the results folder `out`.
pub fn chunk_path(out: &Path, k: u64) -> PathBuf {
    chunk_dir(out).join(chunk_file_name(k))
}

/// What a chunk must be: made by this engine for the config with hash `config_hash`, chunk
/// `index`, holding the instances `ids` in order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkSpec {
    pub config_hash: String,
    pub index: u64,
    pub ids: Range<u64>,
}

/// What a chunk file says about itself.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Provenance {
    pub engine_version: String,
    pub config_hash: String,
    pub index: u64,
    /// Instance ids, first to one past the last.
    pub ids: Range<u64>,
    pub rows: u64,
    /// [`parquet::table_checksum`] of the content with the units folded in, as 16 hex digits.
    pub checksum: String,
}

/// The metadata key of the checksum of the file's bytes (every byte, this value's own 16
/// bytes read as [`FILE_CHECKSUM_PLACEHOLDER`]): any changed byte, harmless or not, shows.
pub const FILE_CHECKSUM_KEY: &str = "ffsweep.chunk.file_checksum";
/// What the file checksum's 16 bytes read as while it is computed.
const FILE_CHECKSUM_PLACEHOLDER: &[u8; 16] = b"ffsweep-checksum";

/// The byte range of `value` in the footer of the Parquet file `bytes` (its last occurrence).
fn footer_position(bytes: &[u8], value: &[u8]) -> Option<usize> {
    let n = bytes.len();
    if n < 12 || &bytes[n - 4..] != b"PAR1" {
        return None;
    }
    let footer = u32::from_le_bytes(bytes[n - 8..n - 4].try_into().ok()?) as usize;
    let start = n.checked_sub(8 + footer)?;
    bytes[start..n - 8]
        .windows(value.len())
        .rposition(|w| w == value)
        .map(|i| start + i)
}

/// 16 hex digits of the [`parquet::Checksum`] of `bytes` with the 16 bytes at `at` read as the placeholder.
fn file_checksum(bytes: &[u8], at: usize) -> String {
    let mut h = parquet::Checksum::new();
    h.write(&bytes[..at]);
    h.write(FILE_CHECKSUM_PLACEHOLDER);
    h.write(&bytes[at + 16..]);
    format!("{:016x}", h.finish())
}

/// Fill in the file checksum of a chunk file written with the placeholder.
fn seal(path: &Path) -> std::io::Result<()> {
    use std::io::{Seek, SeekFrom, Write};
    let bytes = std::fs::read(path)?;
    let at = footer_position(&bytes, FILE_CHECKSUM_PLACEHOLDER).ok_or_else(|| {
        std::io::Error::other("the file checksum's place was not found in the footer")
    })?;
    let sum = file_checksum(&bytes, at);
    let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
    f.seek(SeekFrom::Start(at as u64))?;
    f.write_all(sum.as_bytes())?;
    f.sync_all()
}

/// The file checksum a chunk file's footer holds, read from its bytes (the value that follows
/// [`FILE_CHECKSUM_KEY`] in the thrift encoding of the key-value metadata: a field header, the
/// length 16, then the 16 digits), without parsing the footer: a damaged footer is found
/// before any Parquet reader sees it.
fn stored_file_checksum(bytes: &[u8]) -> Option<(usize, String)> {
    let key = FILE_CHECKSUM_KEY.as_bytes();
    let at = footer_position(bytes, key)? + key.len();
    let value = bytes.get(at + 2..at + 18)?;
    (bytes.get(at + 1) == Some(&16)).then(|| (at + 2, String::from_utf8_lossy(value).into_owned()))
}

/// Whether a chunk file's bytes match their checksum: Ok(None) for a file without one.
fn check_file_bytes(bytes: &[u8]) -> Option<bool> {
    let (at, expected) = stored_file_checksum(bytes)?;
    Some(file_checksum(bytes, at) == expected)
}

impl Provenance {
    fn to_metadata(&self) -> Vec<(String, String)> {
        let key = |k: &str| format!("{PROVENANCE_PREFIX}{k}");
        vec![
            (key("engine_version"), self.engine_version.clone()),
            (key("config_hash"), self.config_hash.clone()),
            (key("index"), self.index.to_string()),
            (key("first_instance_id"), self.ids.start.to_string()),
            (key("end_instance_id"), self.ids.end.to_string()),
            (key("rows"), self.rows.to_string()),
            (key("checksum"), self.checksum.clone()),
        ]
    }

    fn from_metadata(metadata: &BTreeMap<String, String>) -> Option<Provenance> {
        let get = |k: &str| metadata.get(&format!("{PROVENANCE_PREFIX}{k}"));
        let number = |k: &str| get(k)?.parse::<u64>().ok();
        Some(Provenance {
            engine_version: get("engine_version")?.clone(),
            config_hash: get("config_hash")?.clone(),
            index: number("index")?,
            ids: number("first_instance_id")?..number("end_instance_id")?,
            rows: number("rows")?,
            checksum: get("checksum")?.clone(),
        })
    }
}

/// Why a chunk file cannot be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ChunkProblem {
    /// There is no file.
    Missing,
    /// The file cannot be read as Parquet (truncated, corrupted, not Parquet).
    Unreadable(String),
    /// A readable file of another sweep, config or engine version, or without provenance.
    OtherSweep(String),
    /// A file of this sweep that does not hold what it should (copied over another chunk, rows
    /// changed): its content does not match its provenance or its place.
    Damaged(String),
}

impl ChunkProblem {
    /// Whether the file holds results of something else (rather than being missing or damaged).
    pub fn is_foreign(&self) -> bool {
        matches!(self, ChunkProblem::OtherSweep(_))
    }
}

impl fmt::Display for ChunkProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ChunkProblem::Missing => write!(f, "missing"),
            ChunkProblem::Unreadable(why) => write!(f, "unreadable ({why})"),
            ChunkProblem::OtherSweep(why) => write!(f, "not of this sweep ({why})"),
            ChunkProblem::Damaged(why) => write!(f, "damaged ({why})"),
        }
    }
}

/// The checksum of a chunk's table and units, as 16 hex digits.
fn content_checksum(
    df: &DataFrame,
    units: &BTreeMap<String, String>,
) -> Result<String, polars::prelude::PolarsError> {
    let mut h = parquet::Checksum::new();
    h.write(&parquet::table_checksum(df)?.to_le_bytes());
    for (name, unit) in units {
        h.write(name.as_bytes());
        h.write(&[0xff]);
        h.write(unit.as_bytes());
        h.write(&[0xff]);
    }
    Ok(format!("{:016x}", h.finish()))
}

/// Write the rows of chunk `spec` (one per instance of `spec.ids`, in order, each starting with
/// an `instance_id` column) to `path`, with their units and provenance, atomically (a hidden
/// temporary name, then a rename; removed on failure).
pub fn write_chunk(
    path: &Path,
    spec: &ChunkSpec,
    rows: &[Vec<Column>],
) -> Result<Provenance, OutputError> {
    write_chunk_with(path, spec, rows, &[])
}

/// [`write_chunk`] with `extra` key-value metadata that is not part of the provenance (the
/// chunk's run time, say).
pub fn write_chunk_with(
    path: &Path,
    spec: &ChunkSpec,
    rows: &[Vec<Column>],
    extra: &[(String, String)],
) -> Result<Provenance, OutputError> {
    let expected = spec.ids.end - spec.ids.start;
    if rows.len() as u64 != expected {
        return Err(OutputError::Schema {
            path: path.to_path_buf(),
            message: format!(
                "chunk {} has {} rows for {expected} instances",
                spec.index,
                rows.len()
            ),
        });
    }
    let (mut df, units) = parquet::runs_frame(path, rows)?;
    let unit_map: BTreeMap<String, String> = units
        .iter()
        .map(|(n, u)| (n.clone(), u.to_string()))
        .collect();
    let checksum = content_checksum(&df, &unit_map).map_err(|e| OutputError::Schema {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let provenance = Provenance {
        engine_version: ENGINE_VERSION.into(),
        config_hash: spec.config_hash.clone(),
        index: spec.index,
        ids: spec.ids.clone(),
        rows: rows.len() as u64,
        checksum,
    };
    let mut metadata: Vec<(String, String)> = unit_map
        .iter()
        .map(|(n, u)| (format!("{}{n}", parquet::UNIT_KEY_PREFIX), u.clone()))
        .collect();
    metadata.extend(provenance.to_metadata());
    metadata.extend(extra.iter().cloned());
    metadata.push((
        FILE_CHECKSUM_KEY.to_string(),
        String::from_utf8_lossy(FILE_CHECKSUM_PLACEHOLDER).into_owned(),
    ));
    // Written under a hidden name, sealed with the checksum of its bytes, then renamed.
    let sealing = parquet::temp_path(path);
    let result = parquet::write_frame(&sealing, &mut df, &metadata)
        .map_err(|e| e.for_path(path))
        .and_then(|()| {
            seal(&sealing).map_err(|e| OutputError::io(path, e))?;
            std::fs::rename(&sealing, path).map_err(|e| OutputError::io(path, e))
        });
    if result.is_err() {
        let _ = std::fs::remove_file(&sealing);
    }
    result.map(|()| provenance)
}

/// Read chunk `spec` at `path` and check it: readable, made by this engine for this config,
/// the right index and instance ids, the row count and the content checksum of its provenance,
/// and an `instance_id` column that holds exactly `spec.ids` in order.
pub fn read_chunk(path: &Path, spec: &ChunkSpec) -> Result<(DataFrame, Provenance), ChunkProblem> {
    read_chunk_and_metadata(path, spec).map(|(df, p, _)| (df, p))
}

/// [`read_chunk`], with the file's whole key-value metadata (units, provenance and any extra
/// keys).
#[allow(clippy::type_complexity)]
pub fn read_chunk_and_metadata(
    path: &Path,
    spec: &ChunkSpec,
) -> Result<(DataFrame, Provenance, BTreeMap<String, String>), ChunkProblem> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(ChunkProblem::Missing),
        Err(e) => return Err(ChunkProblem::Unreadable(parquet::describe_io(&e))),
    };
    if bytes.len() < 12 || &bytes[bytes.len() - 4..] != b"PAR1" || &bytes[..4] != b"PAR1" {
        return Err(ChunkProblem::Unreadable(format!(
            "not a complete Parquet file ({} bytes; truncated?)",
            bytes.len()
        )));
    }
    if check_file_bytes(&bytes) == Some(false) {
        return Err(ChunkProblem::Damaged(
            "its bytes do not match their checksum: the file was changed after it was written"
                .into(),
        ));
    }
    drop(bytes);
    let (df, metadata) = match parquet::read_table_and_metadata(path) {
        Ok(read) => read,
        Err(OutputError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            return Err(ChunkProblem::Missing)
        }
        Err(e) => return Err(ChunkProblem::Unreadable(error_text(&e))),
    };
    let Some(p) = Provenance::from_metadata(&metadata) else {
        return Err(ChunkProblem::OtherSweep(
            "the file carries no provenance of this engine".into(),
        ));
    };
    if p.engine_version != ENGINE_VERSION {
        return Err(ChunkProblem::OtherSweep(format!(
            "made by engine version {}, this is {ENGINE_VERSION}",
            p.engine_version
        )));
    }
    if p.config_hash != spec.config_hash {
        return Err(ChunkProblem::OtherSweep(format!(
            "made by a config with hash {}, this sweep's is {}",
            p.config_hash, spec.config_hash
        )));
    }
    if p.index != spec.index || p.ids != spec.ids {
        return Err(ChunkProblem::Damaged(format!(
            "it holds chunk {} (instances {}..{}), not chunk {} (instances {}..{})",
            p.index, p.ids.start, p.ids.end, spec.index, spec.ids.start, spec.ids.end
        )));
    }
    if !metadata.contains_key(FILE_CHECKSUM_KEY) {
        return Err(ChunkProblem::Damaged(
            "the file carries no checksum of its bytes".into(),
        ));
    }
    if df.height() as u64 != p.rows {
        return Err(ChunkProblem::Damaged(format!(
            "{} rows, its provenance says {}",
            df.height(),
            p.rows
        )));
    }
    let units = parquet::units_in(&metadata);
    match content_checksum(&df, &units) {
        Ok(sum) if sum == p.checksum => {}
        Ok(sum) => {
            return Err(ChunkProblem::Damaged(format!(
                "content checksum {sum}, its provenance says {}",
                p.checksum
            )))
        }
        Err(e) => return Err(ChunkProblem::Unreadable(e.to_string())),
    }
    let ids_match = df
        .column("instance_id")
        .ok()
        .and_then(|c| c.i64().ok().cloned())
        .is_some_and(|ids| {
            ids.len() as u64 == spec.ids.end - spec.ids.start
                && ids
                    .iter()
                    .zip(spec.ids.clone())
                    .all(|(a, b)| a == Some(b as i64))
        });
    if !ids_match {
        return Err(ChunkProblem::Damaged(format!(
            "its instance_id column is not {}..{} in order",
            spec.ids.start, spec.ids.end
        )));
    }
    Ok((df, p, metadata))
}

/// Whether the chunk file at `path` is foreign: made by another engine version or for another
/// config than the one with hash `config_hash`, or carrying no provenance (read from its
/// metadata alone). None where it is of this config, or cannot be read (a damaged file is not
/// foreign: it is run again).
pub fn foreign_problem(path: &Path, config_hash: &str) -> Option<ChunkProblem> {
    let metadata = parquet::read_metadata(path).ok()?;
    let Some(p) = Provenance::from_metadata(&metadata) else {
        return Some(ChunkProblem::OtherSweep(
            "the file carries no provenance of this engine".into(),
        ));
    };
    if p.engine_version != ENGINE_VERSION {
        return Some(ChunkProblem::OtherSweep(format!(
            "made by engine version {}, this is {ENGINE_VERSION}",
            p.engine_version
        )));
    }
    (p.config_hash != config_hash).then(|| {
        ChunkProblem::OtherSweep(format!(
            "made by a config with hash {}, this one's is {config_hash}",
            p.config_hash
        ))
    })
}

/// The provenance a chunk file carries in its metadata (None: unreadable or none).
pub fn provenance_of(path: &Path) -> Option<Provenance> {
    Provenance::from_metadata(&parquet::read_metadata(path).ok()?)
}

/// [`read_chunk`] without keeping the table.
pub fn verify_chunk(path: &Path, spec: &ChunkSpec) -> Result<Provenance, ChunkProblem> {
    read_chunk(path, spec).map(|(_, p)| p)
}

/// An error's text without the file name (the caller names the chunk).
fn error_text(e: &OutputError) -> String {
    match e {
        OutputError::Io { source, .. } => parquet::describe_io(source),
        OutputError::Polars { source, .. } => source.to_string(),
        OutputError::Schema { message, .. } | OutputError::Plot { message, .. } => message.clone(),
    }
}

/// The chunk files (by index) and the temporary files of chunks found in `chunks`, a folder
/// of chunk files; other files are left out.
pub fn list_chunk_files(out: &Path) -> (Vec<u64>, Vec<PathBuf>) {
    let mut chunks = Vec::new();
    let mut temps = Vec::new();
    if let Ok(entries) = std::fs::read_dir(chunk_dir(out)) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(k) = parse_chunk_file_name(&name) {
                chunks.push(k);
            } else if is_chunk_temp_name(&name) {
                temps.push(e.path());
            }
        }
    }
    chunks.sort_unstable();
    (chunks, temps)
}

/// The files in the chunks folder of `out` that a folder of `chunks` chunks does not account
/// for: chunk files numbered `chunks` or more, and any other file but a chunk's temporary
/// (a reader of `chunks/` as one dataset would take them in). `accounted(k)` says whether
/// chunk file `k` belongs (for a folder whose chunk count is not fixed); sorted by name.
pub fn stray_files(out: &Path, accounted: &dyn Fn(u64) -> bool) -> Vec<PathBuf> {
    let mut strays = Vec::new();
    if let Ok(entries) = std::fs::read_dir(chunk_dir(out)) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let stray = match parse_chunk_file_name(&name) {
                Some(k) => !accounted(k),
                None => !is_chunk_temp_name(&name),
            };
            if stray {
                strays.push(e.path());
            }
        }
    }
    strays.sort();
    strays
}

/// Chunk `k` at `path` checked against what it says of itself: made by this engine for the
/// config with hash `config_hash`, numbered `k`, and its rows, ids and checksums those of its
/// provenance (for a folder whose chunks' instance ids are known only to the study that wrote
/// them).
pub fn verify_self_consistent(
    path: &Path,
    k: u64,
    config_hash: &str,
) -> Result<Provenance, ChunkProblem> {
    if !path.exists() {
        return Err(ChunkProblem::Missing);
    }
    if let Some(p) = foreign_problem(path, config_hash) {
        return Err(p);
    }
    let metadata =
        parquet::read_metadata(path).map_err(|e| ChunkProblem::Unreadable(error_text(&e)))?;
    let p = Provenance::from_metadata(&metadata).ok_or_else(|| {
        ChunkProblem::OtherSweep("the file carries no provenance of this engine".into())
    })?;
    verify_chunk(
        path,
        &ChunkSpec {
            config_hash: config_hash.into(),
            index: k,
            ids: p.ids,
        },
    )
}

/// Whether `name` is the temporary name of a chunk file being written.
pub fn is_chunk_temp_name(name: &str) -> bool {
    name.starts_with('.')
        .then(|| name.trim_start_matches('.'))
        .and_then(|n| n.split_once(".parquet."))
        .is_some_and(|(chunk, rest)| {
            parse_chunk_file_name(&format!("{chunk}.parquet")).is_some() && rest.ends_with(".tmp")
        })
}

/// Column `name` of a chunk's table as f64 ([`parquet::float_column`]), a runtime error where
/// it is missing or not numeric: for the merge and the studies' reports.
pub fn float_column(df: &DataFrame, name: &str) -> Result<Vec<f64>, crate::error::Error> {
    parquet::float_column(df, name).map_err(crate::error::Error::Runtime)
}

/// Column `name` of a chunk's table as text ([`parquet::text_column`]), a runtime error where
/// it is missing or not text.
pub fn text_column(df: &DataFrame, name: &str) -> Result<Vec<String>, crate::error::Error> {
    parquet::text_column(df, name).map_err(crate::error::Error::Runtime)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::metrics::CellValue;

    fn rows(ids: Range<u64>, value: f64) -> Vec<Vec<Column>> {
        ids.map(|id| {
            vec![
                Column {
                    name: "instance_id".into(),
                    unit: "",
                    value: CellValue::Int(id as i64),
                },
                Column {
                    name: "controller".into(),
                    unit: "",
                    value: CellValue::Text("prismatic".into()),
                },
                Column {
                    name: "peak_contact_force_N".into(),
                    unit: "N",
                    value: CellValue::Float(value * id as f64),
                },
            ]
        })
        .collect()
    }

    fn spec(index: u64, ids: Range<u64>) -> ChunkSpec {
        ChunkSpec {
            config_hash: "00000000deadbeef".into(),
            index,
            ids,
        }
    }

    #[test]
    fn chunk_names_round_trip_and_others_are_not_chunks() {
        assert_eq!(parse_chunk_file_name(&chunk_file_name(42)), Some(42));
        assert_eq!(
            parse_chunk_file_name(&chunk_file_name(12_345_678)),
            Some(12_345_678)
        );
        for other in [
            "chunk-42.parquet",
            "chunk-0000001.parquet",
            "chunk-000001.parquet.tmp",
            "notes.txt",
            "chunk-00000a.parquet",
        ] {
            assert_eq!(parse_chunk_file_name(other), None, "{other}");
        }
        let tmp = parquet::temp_path(&PathBuf::from("/x/chunks/chunk-000003.parquet"));
        let name = tmp.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with('.') && is_chunk_temp_name(&name), "{name}");
        assert!(!is_chunk_temp_name(".notes.parquet.x.tmp"));
    }

    #[test]
    fn a_written_chunk_verifies_and_a_wrong_one_is_named() {
        let dir = crate::output::test_dir("chunk");
        let path = dir.join(chunk_file_name(1));
        let s = spec(1, 3..6);
        let p = write_chunk(&path, &s, &rows(3..6, 1.5)).unwrap();
        assert_eq!(p.rows, 3);
        assert_eq!(verify_chunk(&path, &s).unwrap(), p);
        let meta = parquet::read_metadata(&path).unwrap();
        assert_eq!(meta["ffsweep.chunk.first_instance_id"], "3");
        assert_eq!(meta["ffsweep.unit.peak_contact_force_N"], "N");

        // Another config, another place, another id range.
        let other = ChunkSpec {
            config_hash: "1111111111111111".into(),
            ..s.clone()
        };
        assert!(verify_chunk(&path, &other).unwrap_err().is_foreign());
        assert!(matches!(
            verify_chunk(&path, &spec(2, 6..9)).unwrap_err(),
            ChunkProblem::Damaged(_)
        ));
        assert!(matches!(
            verify_chunk(&path, &spec(1, 3..7)).unwrap_err(),
            ChunkProblem::Damaged(_)
        ));
        assert_eq!(
            verify_chunk(&dir.join("none.parquet"), &s).unwrap_err(),
            ChunkProblem::Missing
        );

        // Truncated: unreadable.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        assert!(matches!(
            verify_chunk(&path, &s).unwrap_err(),
            ChunkProblem::Unreadable(_)
        ));
        // Rows written by something else under the same provenance: the checksum differs.
        let (mut df, _) = parquet::runs_frame(&path, &rows(3..6, 2.5)).unwrap();
        let forged: Vec<(String, String)> = p
            .to_metadata()
            .into_iter()
            .chain([(
                "ffsweep.unit.peak_contact_force_N".to_string(),
                "N".to_string(),
            )])
            .collect();
        parquet::write_frame(&path, &mut df, &forged).unwrap();
        let e = verify_chunk(&path, &s).unwrap_err();
        assert!(
            matches!(&e, ChunkProblem::Damaged(w) if w.contains("checksum")),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
