//! Parquet tables: the runs table (one row per instance, columns from
//! [`RunMetrics::columns`](crate::sim::metrics::RunMetrics::columns)) and the traces table (one
//! long table, a row per trace sample, the label in the first column).
//!
//! Every file is readable by every common client with default settings: text columns are
//! Arrow `string` (not `string_view`), and the column units are stored twice, in the file's
//! key-value metadata and in the Arrow schema's metadata (what `pyarrow.parquet.read_table(..)
//! .schema.metadata` shows), as `ffsweep.unit.<column>` = unit. Files are written under a
//! hidden temporary name in the same folder (a leading `.`, which dataset readers skip),
//! synced, and renamed into place, so a crash never leaves a half-written file under the final
//! name; on failure the temporary file is removed. A full disk is reported as such, naming the
//! file.

use crate::model::MAX_REVOLUTE;
use crate::sim::metrics::{CellValue, Column};
use crate::sim::trace::{Trace, TraceRow};
use polars::prelude::{
    ArrowDataType, Column as PlColumn, CompatLevel, DataFrame, DataType, KeyValueMetadata,
    ParquetCompression, ParquetReader, ParquetWriter, PolarsError, SchemaExt, SerReader,
};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

// How an I/O error reads to a user is the errors' own (every command says it alike); named here
// too for the writers that report through this module.
pub use crate::error::{describe_io, is_disk_full};

/// Prefix of the key-value metadata keys that hold the column units.
pub const UNIT_KEY_PREFIX: &str = "ffsweep.unit.";

/// Why an output file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating, writing, syncing or renaming a file failed.
    #[error("{}: {}", path.display(), describe_io(source))]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Polars failed to build, write or read a table.
    #[error("{}: {source}", path.display())]
    Polars {
        path: PathBuf,
        #[source]
        source: PolarsError,
    },
    /// The data do not make one table (rows with different columns, a bad joint count).
    #[error("{}: {message}", path.display())]
    Schema { path: PathBuf, message: String },
    /// Plotters failed to draw or save a figure.
    #[error("{}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
}

impl OutputError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        OutputError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    fn polars(path: &Path, source: PolarsError) -> Self {
        OutputError::Polars {
            path: path.to_path_buf(),
            source,
        }
    }

    fn schema(path: &Path, message: impl Into<String>) -> Self {
        OutputError::Schema {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// The same error, naming `path` instead (the final name of a file written under a
    /// temporary one).
    pub fn for_path(self, path: &Path) -> Self {
        let path = path.to_path_buf();
        match self {
            OutputError::Io { source, .. } => OutputError::Io { path, source },
            OutputError::Polars { source, .. } => OutputError::Polars { path, source },
            OutputError::Schema { message, .. } => OutputError::Schema { path, message },
            OutputError::Plot { message, .. } => OutputError::Plot { path, message },
        }
    }

    /// Whether the failure was a full disk.
    pub fn is_disk_full(&self) -> bool {
        matches!(self, OutputError::Io { source, .. } if is_disk_full(source))
    }
}

/// The hidden temporary name that a file at `path` is written under before the rename: in the
/// same folder (so the rename is atomic), starting with `.` (so dataset readers such as
/// `pyarrow.dataset` and globs such as `chunks/*.parquet` skip it), unique to this process and
/// machine (shards on several machines may write into one folder).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    let host: String = hostname()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    path.with_file_name(format!(".{name}.{host}-{}.tmp", std::process::id()))
}

/// Whether `name` is a temporary name made by [`temp_path`] for the file `target`.
pub fn is_temp_name_for(name: &str, target: &str) -> bool {
    name.strip_prefix('.')
        .and_then(|n| n.strip_prefix(target))
        .is_some_and(|rest| rest.starts_with('.') && rest.ends_with(".tmp"))
}

/// This machine's name (for shard records and unique temporary names).
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "host".into())
}

/// Write `bytes` to `path` through [`temp_path`] and a rename; the temporary file is removed
/// on failure, and a full disk is named as such.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut file = File::create(&tmp).map_err(|e| OutputError::io(path, e))?;
        file.write_all(bytes)
            .and_then(|()| file.sync_all())
            .map_err(|e| OutputError::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Write the traces of several instances as one long table at `path`: a row per sample, first
/// column `controller` (the label), then `time_s`, `joint{k}_angle_deg`, `joint{k}_rate_degps`,
/// `joint{k}_torque_Nm` (k = 1..=n_revolute; all angles, then all rates, then all torques),
/// slider, contact, base and target columns, all f64.
///
/// The joint columns run to the largest `n_revolute` of the traces; a trace with fewer joints
/// gets NaN in the columns it lacks. A trace with `n_revolute` above
/// [`MAX_REVOLUTE`] is an error.
pub fn write_traces(path: &Path, traces: &[(&str, &Trace)]) -> Result<(), OutputError> {
    trace_table(path, traces, None)
}

/// The traces of sweep instances as one long table at `path`: the columns of
/// [`write_traces`], after an integer `instance_id` column (the first) and the controller.
pub fn write_instance_traces(
    path: &Path,
    traces: &[(u64, &str, &Trace)],
) -> Result<(), OutputError> {
    let labelled: Vec<(&str, &Trace)> = traces.iter().map(|(_, c, t)| (*c, *t)).collect();
    let ids: Vec<i64> = traces
        .iter()
        .flat_map(|(id, _, t)| std::iter::repeat_n(*id as i64, t.rows.len()))
        .collect();
    trace_table(path, &labelled, Some(ids))
}

fn trace_table(
    path: &Path,
    traces: &[(&str, &Trace)],
    ids: Option<Vec<i64>>,
) -> Result<(), OutputError> {
    let n_joints = traces.iter().map(|(_, t)| t.n_revolute).max().unwrap_or(0);
    if n_joints > MAX_REVOLUTE {
        return Err(OutputError::schema(
            path,
            format!("trace with {n_joints} revolute joints (at most {MAX_REVOLUTE})"),
        ));
    }
    let height: usize = traces.iter().map(|(_, t)| t.rows.len()).sum();

    let mut table = Table::default();
    if let Some(ids) = ids {
        table.push(
            "instance_id".into(),
            "",
            PlColumn::new("instance_id".into(), ids),
        );
    }
    let labels: Vec<&str> = traces
        .iter()
        .flat_map(|(label, t)| std::iter::repeat_n(*label, t.rows.len()))
        .collect();
    table.push(
        "controller".into(),
        "",
        PlColumn::new("controller".into(), labels),
    );

    // One f64 column from a getter on the rows.
    let floats = |get: &dyn Fn(&TraceRow) -> f64| -> Vec<f64> {
        traces
            .iter()
            .flat_map(|(_, t)| t.rows.iter().map(get))
            .collect()
    };
    // One joint column: NaN where a trace has fewer joints than the widest one.
    let joints = |k: usize, get: fn(&TraceRow, usize) -> f64| -> Vec<f64> {
        traces
            .iter()
            .flat_map(|(_, t)| {
                t.rows.iter().map(move |r| {
                    if k < t.n_revolute {
                        get(r, k)
                    } else {
                        f64::NAN
                    }
                })
            })
            .collect()
    };

    table.float("time_s".into(), "s", floats(&|r| r.time));
    for k in 0..n_joints {
        let name = format!("joint{}_angle_deg", k + 1);
        table.float(name, "deg", joints(k, |r, k| r.joint_angle_deg[k]));
    }
    for k in 0..n_joints {
        let name = format!("joint{}_rate_degps", k + 1);
        table.float(name, "deg/s", joints(k, |r, k| r.joint_rate_deg_s[k]));
    }
    for k in 0..n_joints {
        let name = format!("joint{}_torque_Nm", k + 1);
        table.float(name, "N m", joints(k, |r, k| r.joint_torque[k]));
    }
    table.float(
        "slider_position_m".into(),
        "m",
        floats(&|r| r.slider_position),
    );
    table.float("slider_rate_mps".into(), "m/s", floats(&|r| r.slider_rate));
    table.float("slider_force_N".into(), "N", floats(&|r| r.slider_force));
    table.float("contact_force_N".into(), "N", floats(&|r| r.contact_force));
    table.float("penetration_m".into(), "m", floats(&|r| r.penetration));
    let xyz = ["x", "y", "z"];
    for (k, axis) in xyz.iter().enumerate() {
        let name = format!("base_position_{axis}_m");
        table.float(name, "m", floats(&|r| r.base_position[k]));
    }
    for (k, axis) in ["w", "x", "y", "z"].iter().enumerate() {
        let name = format!("base_attitude_{axis}");
        table.float(name, "", floats(&|r| r.base_attitude[k]));
    }
    for (k, axis) in xyz.iter().enumerate() {
        let name = format!("base_velocity_{axis}_mps");
        table.float(name, "m/s", floats(&|r| r.base_velocity[k]));
    }
    for (k, axis) in xyz.iter().enumerate() {
        let name = format!("base_rate_{axis}_degps");
        table.float(name, "deg/s", floats(&|r| r.base_rate_deg_s[k]));
    }
    for (k, axis) in xyz.iter().enumerate() {
        let name = format!("target_position_{axis}_m");
        table.float(name, "m", floats(&|r| r.target_position[k]));
    }
    for (k, axis) in xyz.iter().enumerate() {
        let name = format!("target_velocity_{axis}_mps");
        table.float(name, "m/s", floats(&|r| r.target_velocity[k]));
    }

    let Table { columns, units } = table;
    let mut df = DataFrame::new(height, columns).map_err(|e| OutputError::polars(path, e))?;
    write_frame(path, &mut df, &metadata_of(&units, &[]))
}

/// Write the runs table at `path`: one row per instance, one column per [`Column`] name, typed
/// from its [`CellValue`] (f64, i64, u64, bool, string). Every row must have the same column
/// names in the same order, with the same value kind in each column; otherwise nothing is
/// written and the error says where the rows differ. The units go into the metadata.
pub fn write_runs(path: &Path, rows: &[Vec<Column>]) -> Result<(), OutputError> {
    write_runs_with_metadata(path, rows, &[])
}

/// [`write_runs`] with extra key-value metadata (file and Arrow schema) besides the units.
pub fn write_runs_with_metadata(
    path: &Path,
    rows: &[Vec<Column>],
    extra: &[(String, String)],
) -> Result<(), OutputError> {
    let (mut df, units) = runs_frame(path, rows)?;
    write_frame(path, &mut df, &metadata_of(&units, extra))
}

/// (column name, unit) of each column of a table, in order.
pub type Units = Vec<(String, &'static str)>;

/// The data frame of runs-table rows, and the units of its columns (checked as in
/// [`write_runs`]).
pub fn runs_frame(path: &Path, rows: &[Vec<Column>]) -> Result<(DataFrame, Units), OutputError> {
    let Some(first) = rows.first() else {
        let df = DataFrame::new(0, Vec::new()).map_err(|e| OutputError::polars(path, e))?;
        return Ok((df, Vec::new()));
    };
    let mut seen = std::collections::HashSet::new();
    for c in first {
        if !seen.insert(c.name.as_str()) {
            return Err(OutputError::schema(
                path,
                format!("column `{}` appears twice in a row", c.name),
            ));
        }
    }
    for (i, row) in rows.iter().enumerate().skip(1) {
        if row.len() != first.len() {
            return Err(OutputError::schema(
                path,
                format!(
                    "row {i} has {} columns, row 0 has {}",
                    row.len(),
                    first.len()
                ),
            ));
        }
        for (j, (a, b)) in first.iter().zip(row).enumerate() {
            if a.name != b.name {
                return Err(OutputError::schema(
                    path,
                    format!(
                        "row {i} column {j} is `{}`, row 0 has `{}` there",
                        b.name, a.name
                    ),
                ));
            }
            if kind(&a.value) != kind(&b.value) {
                return Err(OutputError::schema(
                    path,
                    format!(
                        "column `{}` is {} in row 0 but {} in row {i}",
                        a.name,
                        kind(&a.value),
                        kind(&b.value)
                    ),
                ));
            }
        }
    }

    let columns: Vec<PlColumn> = first
        .iter()
        .enumerate()
        .map(|(j, c)| {
            let name = c.name.as_str().into();
            let cells = rows.iter().map(|r| &r[j].value);
            // The kinds were checked above, so the `unreachable!` arms cannot be hit.
            match c.value {
                CellValue::Float(_) => PlColumn::new(
                    name,
                    cells
                        .map(|v| match v {
                            CellValue::Float(x) => *x,
                            _ => unreachable!(),
                        })
                        .collect::<Vec<f64>>(),
                ),
                CellValue::Int(_) => PlColumn::new(
                    name,
                    cells
                        .map(|v| match v {
                            CellValue::Int(x) => *x,
                            _ => unreachable!(),
                        })
                        .collect::<Vec<i64>>(),
                ),
                CellValue::UInt(_) => PlColumn::new(
                    name,
                    cells
                        .map(|v| match v {
                            CellValue::UInt(x) => *x,
                            _ => unreachable!(),
                        })
                        .collect::<Vec<u64>>(),
                ),
                CellValue::Bool(_) => PlColumn::new(
                    name,
                    cells
                        .map(|v| match v {
                            CellValue::Bool(x) => *x,
                            _ => unreachable!(),
                        })
                        .collect::<Vec<bool>>(),
                ),
                CellValue::Text(_) => PlColumn::new(
                    name,
                    cells
                        .map(|v| match v {
                            CellValue::Text(x) => x.as_str(),
                            _ => unreachable!(),
                        })
                        .collect::<Vec<&str>>(),
                ),
            }
        })
        .collect();
    let units: Vec<(String, &'static str)> =
        first.iter().map(|c| (c.name.clone(), c.unit)).collect();
    let df = DataFrame::new(rows.len(), columns).map_err(|e| OutputError::polars(path, e))?;
    Ok((df, units))
}

/// The key-value metadata of a table: the units, then `extra`.
fn metadata_of(
    units: &[(String, &'static str)],
    extra: &[(String, String)],
) -> Vec<(String, String)> {
    units
        .iter()
        .map(|(name, unit)| (format!("{UNIT_KEY_PREFIX}{name}"), unit.to_string()))
        .chain(extra.iter().cloned())
        .collect()
}

/// Column `name` of `df` as f64 (integers and booleans converted; missing values NaN); the
/// error names the column.
pub fn float_column(df: &DataFrame, name: &str) -> Result<Vec<f64>, String> {
    let c = df
        .column(name)
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| format!("column {name}: {e}"))?;
    let ca = c.f64().map_err(|e| e.to_string())?;
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect())
}

/// Column `name` of `df` as text (missing values empty); the error names the column.
pub fn text_column(df: &DataFrame, name: &str) -> Result<Vec<String>, String> {
    let c = df.column(name).map_err(|e| format!("column {name}: {e}"))?;
    let ca = c.str().map_err(|e| e.to_string())?;
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or("").to_string())
        .collect())
}

/// Read a Parquet table written by [`write_runs`] or [`write_traces`] (or any Parquet file).
pub fn read_table(path: &Path) -> Result<DataFrame, OutputError> {
    Ok(read_table_and_metadata(path)?.0)
}

/// Read a Parquet table and its file key-value metadata (the Arrow schema entry left out).
pub fn read_table_and_metadata(
    path: &Path,
) -> Result<(DataFrame, BTreeMap<String, String>), OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    // The Parquet reader panics on some corrupted footers: a panic is a read error here.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut reader = ParquetReader::new(file);
        let metadata = key_values(&mut reader, path)?;
        let df = reader.finish().map_err(|e| OutputError::polars(path, e))?;
        Ok((df, metadata))
    }))
    .unwrap_or_else(|_| {
        Err(OutputError::schema(
            path,
            "the Parquet reader failed on this file (corrupted?)",
        ))
    })
}

/// The file key-value metadata of a Parquet file, without reading its data.
pub fn read_metadata(path: &Path) -> Result<BTreeMap<String, String>, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        key_values(&mut ParquetReader::new(file), path)
    }))
    .unwrap_or_else(|_| {
        Err(OutputError::schema(
            path,
            "the Parquet reader failed on this file (corrupted?)",
        ))
    })
}

fn key_values(
    reader: &mut ParquetReader<File>,
    path: &Path,
) -> Result<BTreeMap<String, String>, OutputError> {
    let metadata = reader
        .get_metadata()
        .map_err(|e| OutputError::polars(path, e))?;
    Ok(metadata
        .key_value_metadata()
        .iter()
        .flatten()
        .filter(|kv| kv.key != ARROW_SCHEMA_KEY)
        .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
        .collect())
}

/// The column units stored in a table's key-value metadata (column name -> unit; an empty unit
/// for dimensionless and text columns). Empty for files without them.
pub fn read_units(path: &Path) -> Result<BTreeMap<String, String>, OutputError> {
    Ok(units_in(&read_metadata(path)?))
}

/// The units among key-value metadata.
pub fn units_in(metadata: &BTreeMap<String, String>) -> BTreeMap<String, String> {
    metadata
        .iter()
        .filter_map(|(k, v)| Some((k.strip_prefix(UNIT_KEY_PREFIX)?.to_string(), v.clone())))
        .collect()
}

/// A checksum of a table's content: every column's name, type and values, in order (floats by
/// their bits), through [`Checksum`]. Equal tables give equal checksums; any one changed value
/// changes it, and several changes go unnoticed with a chance of about 2^-64.
pub fn table_checksum(df: &DataFrame) -> Result<u64, PolarsError> {
    let mut h = Checksum::new();
    h.write(&(df.height() as u64).to_le_bytes());
    for c in df.columns() {
        h.write(c.name().as_bytes());
        h.write(&[0xff]);
        h.write(format!("{}", c.dtype()).as_bytes());
        h.write(&[0xff]);
        let s = c.as_materialized_series();
        match s.dtype() {
            DataType::Float64 => {
                for v in s.f64()?.iter() {
                    h.write(&v.map_or(u64::MAX ^ 1, f64::to_bits).to_le_bytes());
                }
            }
            DataType::Int64 => {
                for v in s.i64()?.iter() {
                    h.write(&v.map_or(i64::MIN, |x| x).to_le_bytes());
                }
            }
            DataType::UInt64 => {
                for v in s.u64()?.iter() {
                    h.write(&v.map_or(u64::MAX, |x| x).to_le_bytes());
                }
            }
            DataType::Boolean => {
                for v in s.bool()?.iter() {
                    h.write(&[v.map_or(2, u8::from)]);
                }
            }
            DataType::String => {
                for v in s.str()?.iter() {
                    match v {
                        Some(t) => {
                            h.write(&(t.len() as u64).to_le_bytes());
                            h.write(t.as_bytes());
                        }
                        None => h.write(&u64::MAX.to_le_bytes()),
                    }
                }
            }
            _ => {
                for i in 0..s.len() {
                    h.write(format!("{}", s.get(i)?).as_bytes());
                    h.write(&[0xfe]);
                }
            }
        }
    }
    Ok(h.finish())
}

/// A fast 64-bit checksum of a byte stream for finding changed data: FNV-1a's step
/// `h = (h ^ x) * p` taken over 8-byte words (then the last bytes one by one), about eight
/// times fewer multiplications than byte-wise FNV-1a. Each step is a bijection of the state
/// for a given input and injective in the input for a given state, so any single changed
/// word always changes the checksum.
#[derive(Clone, Copy, Debug)]
pub struct Checksum(u64);

impl Default for Checksum {
    fn default() -> Self {
        Self::new()
    }
}

impl Checksum {
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    pub fn new() -> Self {
        Checksum(0xcbf2_9ce4_8422_2325)
    }

    pub fn write(&mut self, bytes: &[u8]) {
        let mut words = bytes.chunks_exact(8);
        for w in &mut words {
            let x = u64::from_le_bytes(w.try_into().expect("8 bytes"));
            self.0 = (self.0 ^ x).wrapping_mul(Self::PRIME);
        }
        for &b in words.remainder() {
            self.0 = (self.0 ^ b as u64).wrapping_mul(Self::PRIME);
        }
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// Columns under construction, with their units.
#[derive(Default)]
struct Table {
    columns: Vec<PlColumn>,
    units: Vec<(String, &'static str)>,
}

impl Table {
    fn push(&mut self, name: String, unit: &'static str, column: PlColumn) {
        self.units.push((name, unit));
        self.columns.push(column);
    }

    fn float(&mut self, name: String, unit: &'static str, values: Vec<f64>) {
        let column = PlColumn::new(name.as_str().into(), values);
        self.push(name, unit, column);
    }
}

fn kind(v: &CellValue) -> &'static str {
    match v {
        CellValue::Float(_) => "float",
        CellValue::Int(_) => "int",
        CellValue::UInt(_) => "unsigned int",
        CellValue::Bool(_) => "bool",
        CellValue::Text(_) => "text",
    }
}

/// Write `df` (Zstd) with key-value `metadata` (file and Arrow schema) under the temporary
/// name, sync it, and rename it to `path`. The temporary file is removed when any step fails.
pub fn write_frame(
    path: &Path,
    df: &mut DataFrame,
    metadata: &[(String, String)],
) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| OutputError::io(path, e))?;
        let sink = RecordingWriter::new(file);
        ParquetWriter::new(sink.clone())
            .with_compression(ParquetCompression::Zstd(None))
            .with_key_value_metadata(Some(key_value_metadata(df, metadata)))
            .finish(df)
            .map_err(|e| sink.error_or(path, e))?;
        sink.flush_and_sync()
            .map_err(|e| OutputError::io(path, e))?;
        drop(sink);
        std::fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Concatenate tables with the same schema into one file at `path` (a temporary name, then
/// renamed), one input in memory at a time; `each` sees every input table in order. The
/// units of the first input are kept (file and Arrow schema metadata).
pub fn concat_tables(
    path: &Path,
    inputs: &[PathBuf],
    mut each: impl FnMut(&DataFrame) -> Result<(), OutputError>,
) -> Result<(), OutputError> {
    let units = match inputs.first() {
        Some(first) => read_units(first)?,
        None => BTreeMap::new(),
    };
    let metadata = units
        .iter()
        .map(|(name, unit)| (format!("{UNIT_KEY_PREFIX}{name}"), unit.clone()))
        .collect();
    let mut writer = TableWriter::create(path, metadata);
    for input in inputs {
        let df = read_table(input)?;
        writer.write(&df)?;
        each(&df)?;
    }
    writer.finish()
}

/// A Parquet file written one table at a time (tables of one schema), under a temporary name
/// until [`TableWriter::finish`] renames it into place; dropped unfinished, it removes the
/// temporary file. Memory holds one table at a time.
pub struct TableWriter {
    path: PathBuf,
    tmp: PathBuf,
    metadata: Vec<(String, String)>,
    sink: Option<RecordingWriter>,
    writer: Option<polars::prelude::BatchedWriter<RecordingWriter>>,
    finished: bool,
}

impl TableWriter {
    /// A writer of `path` with key-value `metadata` (the units as [`UNIT_KEY_PREFIX`]`<column>`
    /// and any other keys), stored in the file and in the Arrow schema.
    pub fn create(path: &Path, metadata: Vec<(String, String)>) -> TableWriter {
        TableWriter {
            path: path.to_path_buf(),
            tmp: temp_path(path),
            metadata,
            sink: None,
            writer: None,
            finished: false,
        }
    }

    /// Append the rows of `df` (every table must have the schema of the first).
    pub fn write(&mut self, df: &DataFrame) -> Result<(), OutputError> {
        if self.writer.is_none() {
            let file = File::create(&self.tmp).map_err(|e| OutputError::io(&self.path, e))?;
            let sink = RecordingWriter::new(file);
            let writer = ParquetWriter::new(sink.clone())
                .with_compression(ParquetCompression::Zstd(None))
                .with_key_value_metadata(Some(key_value_metadata(df, &self.metadata)))
                .batched(df.schema())
                .map_err(|e| OutputError::polars(&self.path, e))?;
            self.sink = Some(sink);
            self.writer = Some(writer);
        }
        let writer = self.writer.as_mut().expect("made above");
        let sink = self.sink.as_ref().expect("made above");
        writer
            .write_batch(df)
            .map_err(|e| sink.error_or(&self.path, e))
    }

    /// Write the footer, sync, and rename into place. A writer that saw no table writes an
    /// empty table.
    pub fn finish(mut self) -> Result<(), OutputError> {
        let (Some(writer), Some(sink)) = (self.writer.take(), self.sink.take()) else {
            let mut df =
                DataFrame::new(0, Vec::new()).map_err(|e| OutputError::polars(&self.path, e))?;
            self.finished = true;
            return write_frame(&self.path, &mut df, &self.metadata);
        };
        writer.finish().map_err(|e| sink.error_or(&self.path, e))?;
        drop(writer);
        sink.flush_and_sync()
            .map_err(|e| OutputError::io(&self.path, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| OutputError::io(&self.path, e))?;
        self.finished = true;
        Ok(())
    }
}

impl Drop for TableWriter {
    fn drop(&mut self) {
        if !self.finished {
            self.writer = None;
            self.sink = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The key of the Arrow schema entry of a Parquet file's key-value metadata.
const ARROW_SCHEMA_KEY: &str = "ARROW:schema";

/// The key-value metadata of a table written from `df`: `metadata`, and an Arrow schema entry
/// of our own in place of the one polars would write: text columns as plain `string` (polars
/// writes `string_view`, which several pyarrow kernels do not support), and `metadata` as the
/// schema's metadata too (readers show the schema's, not the file's).
fn key_value_metadata(df: &DataFrame, metadata: &[(String, String)]) -> KeyValueMetadata {
    let mut schema = df.schema().to_arrow(CompatLevel::newest());
    for (_, field) in schema.iter_mut() {
        field.dtype = match &field.dtype {
            ArrowDataType::Utf8View | ArrowDataType::LargeUtf8 => ArrowDataType::Utf8,
            ArrowDataType::BinaryView | ArrowDataType::LargeBinary => ArrowDataType::Binary,
            other => other.clone(),
        };
    }
    let schema_metadata = schema.metadata_mut();
    for (k, v) in metadata {
        schema_metadata.insert(k.as_str().into(), v.as_str().into());
    }
    let entry = polars_parquet::write::schema_to_metadata_key(&schema);
    let mut kv = metadata.to_vec();
    kv.push((entry.key, entry.value.unwrap_or_default()));
    KeyValueMetadata::from_static(kv)
}

/// The file under a writer, shared with the code that syncs it, remembering the first I/O
/// error (polars reports a failed write of the footer as a thrift error, losing the cause).
#[derive(Clone)]
struct RecordingWriter(std::sync::Arc<std::sync::Mutex<Recording>>);

struct Recording {
    out: BufWriter<File>,
    /// The first I/O error: kind, OS error number and message.
    error: Option<(std::io::ErrorKind, Option<i32>, String)>,
}

impl RecordingWriter {
    fn new(file: File) -> Self {
        RecordingWriter(std::sync::Arc::new(std::sync::Mutex::new(Recording {
            out: BufWriter::with_capacity(1 << 20, file),
            error: None,
        })))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Recording> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn record<T>(&self, result: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &result {
            let mut r = self.lock();
            if r.error.is_none() {
                r.error = Some((e.kind(), e.raw_os_error(), e.to_string()));
            }
        }
        result
    }

    /// The I/O error behind a polars failure, if there was one; else the polars error.
    fn error_or(&self, path: &Path, e: PolarsError) -> OutputError {
        match &self.lock().error {
            Some((kind, raw, message)) => OutputError::io(
                path,
                raw.map_or_else(
                    || std::io::Error::new(*kind, message.clone()),
                    std::io::Error::from_raw_os_error,
                ),
            ),
            None => OutputError::polars(path, e),
        }
    }

    fn flush_and_sync(&self) -> std::io::Result<()> {
        let result = {
            let mut r = self.lock();
            r.out.flush().and_then(|()| r.out.get_ref().sync_all())
        };
        self.record(result)
    }
}

impl Write for RecordingWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let result = self.lock().out.write(buf);
        self.record(result)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let result = self.lock().out.flush();
        self.record(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars::prelude::DataType;

    /// A fresh, empty folder under the system temp dir for one test.
    fn test_dir(name: &str) -> PathBuf {
        crate::output::test_dir(&format!("output-{name}"))
    }

    fn col(name: &str, unit: &'static str, value: CellValue) -> Column {
        Column {
            name: name.into(),
            unit,
            value,
        }
    }

    fn run_row(status: &str, steps: i64, torque: f64, contact: bool) -> Vec<Column> {
        vec![
            col("status", "", CellValue::Text(status.into())),
            col("steps", "", CellValue::Int(steps)),
            col("peak_torque_joint1_Nm", "N m", CellValue::Float(torque)),
            col("in_contact_at_end", "", CellValue::Bool(contact)),
        ]
    }

    #[test]
    fn runs_round_trip() {
        let dir = test_dir("runs");
        let path = dir.join("runs.parquet");
        let rows = vec![
            run_row("ok", 1000, 1.5, true),
            run_row("diverged", 42, f64::NAN, false),
        ];
        write_runs(&path, &rows).unwrap();
        assert!(path.exists());
        assert!(!temp_path(&path).exists());

        let df = read_table(&path).unwrap();
        assert_eq!(df.height(), 2);
        let names: Vec<String> = df
            .get_column_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(
            names,
            [
                "status",
                "steps",
                "peak_torque_joint1_Nm",
                "in_contact_at_end"
            ]
        );
        assert_eq!(
            df.dtypes(),
            [
                DataType::String,
                DataType::Int64,
                DataType::Float64,
                DataType::Boolean
            ]
        );
        let status = df.column("status").unwrap().str().unwrap();
        assert_eq!(status.get(0), Some("ok"));
        assert_eq!(status.get(1), Some("diverged"));
        let steps = df.column("steps").unwrap().i64().unwrap();
        assert_eq!(steps.get(0), Some(1000));
        assert_eq!(steps.get(1), Some(42));
        let torque = df.column("peak_torque_joint1_Nm").unwrap().f64().unwrap();
        assert_eq!(torque.get(0), Some(1.5));
        assert!(torque.get(1).unwrap().is_nan());
        let contact = df.column("in_contact_at_end").unwrap().bool().unwrap();
        assert_eq!(contact.get(0), Some(true));
        assert_eq!(contact.get(1), Some(false));

        let units = read_units(&path).unwrap();
        assert_eq!(units.len(), 4);
        assert_eq!(units["peak_torque_joint1_Nm"], "N m");
        assert_eq!(units["status"], "");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn concatenated_tables_keep_the_rows_and_units_and_leave_no_temporary_file() {
        let dir = test_dir("concat");
        let (a, b) = (dir.join("a.parquet"), dir.join("b.parquet"));
        write_runs(&a, &[run_row("ok", 1, 1.0, true)]).unwrap();
        write_runs(
            &b,
            &[
                run_row("diverged", 2, 2.0, false),
                run_row("ok", 3, 3.0, true),
            ],
        )
        .unwrap();
        let out = dir.join("all.parquet");
        let mut seen = 0;
        concat_tables(&out, &[a, b], |df| {
            seen += df.height();
            Ok(())
        })
        .unwrap();
        assert_eq!(seen, 3);
        let df = read_table(&out).unwrap();
        let steps = df.column("steps").unwrap().i64().unwrap();
        assert_eq!(steps.iter().flatten().collect::<Vec<_>>(), [1, 2, 3]);
        assert_eq!(read_units(&out).unwrap()["peak_torque_joint1_Nm"], "N m");
        assert!(!temp_path(&out).exists());
        // A writer dropped unfinished leaves nothing behind.
        let mut w = TableWriter::create(&dir.join("unfinished.parquet"), Vec::new());
        w.write(&df).unwrap();
        assert!(temp_path(&dir.join("unfinished.parquet")).exists());
        drop(w);
        assert!(!temp_path(&dir.join("unfinished.parquet")).exists());
        assert!(!dir.join("unfinished.parquet").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file() {
        let dir = test_dir("atomic");
        // The rename onto an existing folder fails after the temporary file was written.
        let target = dir.join("manifest.toml");
        std::fs::create_dir_all(&target).unwrap();
        assert!(write_atomically(&target, b"name = \"x\"\n").is_err());
        let left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left, ["manifest.toml"], "only the folder that was there");
        write_atomically(&dir.join("ok.toml"), b"x").unwrap();
        assert_eq!(std::fs::read(dir.join("ok.toml")).unwrap(), b"x");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn runs_with_different_columns_are_refused() {
        let dir = test_dir("runs-bad");
        let path = dir.join("runs.parquet");
        let mut other = run_row("ok", 1, 2.0, true);
        other.swap(1, 2);
        let err = write_runs(&path, &[run_row("ok", 1, 2.0, true), other]).unwrap_err();
        assert!(matches!(err, OutputError::Schema { .. }), "{err}");
        let mut other = run_row("ok", 1, 2.0, true);
        other[1].value = CellValue::Float(1.0);
        let err = write_runs(&path, &[run_row("ok", 1, 2.0, true), other]).unwrap_err();
        assert!(matches!(err, OutputError::Schema { .. }), "{err}");
        let mut short = run_row("ok", 1, 2.0, true);
        short.pop();
        let err = write_runs(&path, &[run_row("ok", 1, 2.0, true), short]).unwrap_err();
        assert!(matches!(err, OutputError::Schema { .. }), "{err}");
        assert!(!path.exists());
        assert!(!temp_path(&path).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn runs_from_metrics_columns() {
        let dir = test_dir("runs-metrics");
        let path = dir.join("runs.parquet");
        let m = crate::sim::metrics::RunMetrics::empty(0.1);
        let rows = vec![m.columns(7), m.columns(7)];
        write_runs(&path, &rows).unwrap();
        let df = read_table(&path).unwrap();
        assert_eq!(df.height(), 2);
        assert_eq!(df.width(), rows[0].len());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A small hand-made trace: `n` rows, values that identify row and joint.
    fn sample_trace(n_revolute: usize, n: usize) -> Trace {
        let rows = (0..n)
            .map(|i| {
                let t = i as f64 * 0.01;
                let mut r = TraceRow {
                    time: t,
                    slider_position: 0.1 + t,
                    slider_rate: 1.0,
                    slider_force: -2.0 * t,
                    contact_force: if i == 1 { 5.0 } else { 0.0 },
                    penetration: -0.01 + t,
                    base_position: [1.0, 2.0, 3.0],
                    base_attitude: [1.0, 0.0, 0.0, 0.0],
                    base_velocity: [0.1, 0.2, 0.3],
                    base_rate_deg_s: [t, -t, 2.0 * t],
                    target_position: [4.0, 5.0, 6.0],
                    target_velocity: [-0.1, 0.0, 0.1],
                    ..TraceRow::default()
                };
                for k in 0..n_revolute {
                    r.joint_angle_deg[k] = 10.0 * k as f64 + i as f64;
                    r.joint_rate_deg_s[k] = -(k as f64);
                    r.joint_torque[k] = (k as f64 + 1.0) * (1.0 + t).sin();
                }
                r
            })
            .collect();
        Trace {
            events: Vec::new(),
            every: 1,
            n_revolute,
            rows,
        }
    }

    #[test]
    fn traces_round_trip() {
        let dir = test_dir("traces");
        let path = dir.join("traces.parquet");
        let a = sample_trace(7, 3);
        let b = sample_trace(7, 3);
        write_traces(&path, &[("model_based", &a), ("prismatic", &b)]).unwrap();
        assert!(!temp_path(&path).exists());

        let df = read_table(&path).unwrap();
        assert_eq!(df.height(), 6);
        // controller, time, 3 x 7 joints, 5 slider/contact, 3 + 4 + 3 + 3 base, 3 + 3 target.
        assert_eq!(df.width(), 1 + 1 + 21 + 5 + 13 + 6);
        let names: Vec<String> = df
            .get_column_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(names[0], "controller");
        assert_eq!(names[1], "time_s");
        assert_eq!(names[2], "joint1_angle_deg");
        assert_eq!(names[8], "joint7_angle_deg");
        assert_eq!(names[9], "joint1_rate_degps");
        assert_eq!(names[16], "joint1_torque_Nm");
        assert_eq!(names[23], "slider_position_m");
        assert_eq!(names.last().unwrap(), "target_velocity_z_mps");
        assert!(names.contains(&"base_attitude_w".to_string()));
        assert!(names.contains(&"base_rate_y_degps".to_string()));
        for (name, dtype) in names.iter().zip(df.dtypes()) {
            let expected = if name == "controller" {
                DataType::String
            } else {
                DataType::Float64
            };
            assert_eq!(dtype, expected, "{name}");
        }

        let controller = df.column("controller").unwrap().str().unwrap();
        assert_eq!(controller.get(0), Some("model_based"));
        assert_eq!(controller.get(3), Some("prismatic"));
        let time = df.column("time_s").unwrap().f64().unwrap();
        assert_eq!(time.get(2), Some(0.02));
        assert_eq!(time.get(3), Some(0.0));
        let angle = df.column("joint7_angle_deg").unwrap().f64().unwrap();
        assert_eq!(angle.get(2), Some(62.0));
        let torque = df.column("joint3_torque_Nm").unwrap().f64().unwrap();
        assert_eq!(torque.get(1), Some(3.0 * 1.01f64.sin()));
        let contact = df.column("contact_force_N").unwrap().f64().unwrap();
        assert_eq!(contact.get(4), Some(5.0));
        let rate = df.column("base_rate_z_degps").unwrap().f64().unwrap();
        assert_eq!(rate.get(5), Some(0.04));

        let units = read_units(&path).unwrap();
        assert_eq!(units["joint1_torque_Nm"], "N m");
        assert_eq!(units["base_rate_x_degps"], "deg/s");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn empty_tables() {
        let dir = test_dir("empty");
        let runs = dir.join("runs.parquet");
        write_runs(&runs, &[]).unwrap();
        let df = read_table(&runs).unwrap();
        assert_eq!((df.height(), df.width()), (0, 0));
        let traces = dir.join("traces.parquet");
        write_traces(&traces, &[]).unwrap();
        let df = read_table(&traces).unwrap();
        assert_eq!(df.height(), 0);
        assert_eq!(df.get_column_names()[0].as_str(), "controller");
        let t = Trace::new(100.0, 1e-3, 7);
        write_traces(&traces, &[("model_based", &t)]).unwrap();
        let df = read_table(&traces).unwrap();
        assert_eq!(df.height(), 0);
        assert_eq!(df.width(), 1 + 1 + 21 + 5 + 13 + 6);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn traces_with_fewer_joints_get_nan() {
        let dir = test_dir("traces-mixed");
        let path = dir.join("traces.parquet");
        let a = sample_trace(7, 2);
        let b = sample_trace(6, 1);
        write_traces(&path, &[("a", &a), ("b", &b)]).unwrap();
        let df = read_table(&path).unwrap();
        assert_eq!(df.height(), 3);
        let t7 = df.column("joint7_torque_Nm").unwrap().f64().unwrap();
        assert!(t7.get(1).unwrap().is_finite());
        assert!(t7.get(2).unwrap().is_nan());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
