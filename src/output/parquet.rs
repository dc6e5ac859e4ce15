//! Parquet tables: the runs table (one row per instance, columns from
//! [`RunMetrics::columns`](crate::sim::metrics::RunMetrics::columns)) and the traces table (one
//! long table, a row per trace sample, the controller label in the first column). Files are
//! written to `<name>.parquet.tmp` and renamed into place, so a crash never leaves a half-written
//! file under the final name. The units of the columns (also in the column-name suffixes) go into
//! the file's key-value metadata as `ffsweep.unit.<column>` = unit.

use crate::model::MAX_REVOLUTE;
use crate::sim::metrics::{CellValue, Column};
use crate::sim::trace::{Trace, TraceRow};
use polars::prelude::{
    Column as PlColumn, DataFrame, KeyValueMetadata, ParquetCompression, ParquetReader,
    ParquetWriter, PolarsError, SerReader,
};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Prefix of the key-value metadata keys that hold the column units.
pub const UNIT_KEY_PREFIX: &str = "ffsweep.unit.";

/// Why an output file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating, writing, syncing or renaming a file failed.
    #[error("{}: {source}", path.display())]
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
    let n_joints = traces.iter().map(|(_, t)| t.n_revolute).max().unwrap_or(0);
    if n_joints > MAX_REVOLUTE {
        return Err(OutputError::schema(
            path,
            format!("trace with {n_joints} revolute joints (at most {MAX_REVOLUTE})"),
        ));
    }
    let height: usize = traces.iter().map(|(_, t)| t.rows.len()).sum();

    let mut table = Table::default();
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
    write_frame(path, &mut df, &units)
}

/// Write the runs table at `path`: one row per instance, one column per [`Column`] name, typed
/// from its [`CellValue`] (f64, i64, bool, string). Every row must have the same column names
/// in the same order, with the same value kind in each column; otherwise nothing is written and
/// the error says where the rows differ. The units go into the key-value metadata.
pub fn write_runs(path: &Path, rows: &[Vec<Column>]) -> Result<(), OutputError> {
    let Some(first) = rows.first() else {
        let mut df = DataFrame::new(0, Vec::new()).map_err(|e| OutputError::polars(path, e))?;
        return write_frame(path, &mut df, &[]);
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
    let mut df = DataFrame::new(rows.len(), columns).map_err(|e| OutputError::polars(path, e))?;
    write_frame(path, &mut df, &units)
}

/// Read a Parquet table written by [`write_runs`] or [`write_traces`] (or any Parquet file).
pub fn read_table(path: &Path) -> Result<DataFrame, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| OutputError::polars(path, e))
}

/// The column units stored in a table's key-value metadata (column name -> unit; an empty unit
/// for dimensionless and text columns). Empty for files without them.
pub fn read_units(path: &Path) -> Result<BTreeMap<String, String>, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    let mut reader = ParquetReader::new(file);
    let metadata = reader
        .get_metadata()
        .map_err(|e| OutputError::polars(path, e))?;
    let mut units = BTreeMap::new();
    for kv in metadata.key_value_metadata().iter().flatten() {
        if let Some(name) = kv.key.strip_prefix(UNIT_KEY_PREFIX) {
            units.insert(name.to_string(), kv.value.clone().unwrap_or_default());
        }
    }
    Ok(units)
}

/// Concatenate tables with the same schema into one file at `path` (written to a temporary
/// name, then renamed), one input in memory at a time; `each` sees every input table in order.
/// The units metadata of the first input is kept.
pub fn concat_tables(
    path: &Path,
    inputs: &[PathBuf],
    mut each: impl FnMut(&DataFrame) -> Result<(), OutputError>,
) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let result = (|| {
        let units = match inputs.first() {
            Some(first) => read_units(first)?,
            None => BTreeMap::new(),
        };
        let file = File::create(&tmp).map_err(|e| OutputError::io(&tmp, e))?;
        let mut out = BufWriter::new(file);
        let metadata = KeyValueMetadata::from_static(
            units
                .iter()
                .map(|(name, unit)| (format!("{UNIT_KEY_PREFIX}{name}"), unit.clone()))
                .collect(),
        );
        let mut writer = None;
        for input in inputs {
            let df = read_table(input)?;
            if writer.is_none() {
                writer = Some(
                    ParquetWriter::new(&mut out)
                        .with_compression(ParquetCompression::Zstd(None))
                        .with_key_value_metadata(Some(metadata.clone()))
                        .batched(df.schema())
                        .map_err(|e| OutputError::polars(path, e))?,
                );
            }
            writer
                .as_mut()
                .expect("writer made above")
                .write_batch(&df)
                .map_err(|e| OutputError::polars(input, e))?;
            each(&df)?;
        }
        if let Some(w) = writer {
            w.finish().map_err(|e| OutputError::polars(path, e))?;
        }
        out.flush().map_err(|e| OutputError::io(&tmp, e))?;
        out.get_ref()
            .sync_all()
            .map_err(|e| OutputError::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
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
        CellValue::Bool(_) => "bool",
        CellValue::Text(_) => "text",
    }
}

/// The temporary name a table is written under before the rename.
fn temp_path(path: &Path) -> PathBuf {
    path.with_extension("parquet.tmp")
}

/// Write `df` (Zstd) with the units as key-value metadata to the temporary name, sync it, and
/// rename it to `path`. The temporary file is removed when any step fails.
fn write_frame(
    path: &Path,
    df: &mut DataFrame,
    units: &[(String, &'static str)],
) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let result = write_and_sync(&tmp, path, df, units)
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn write_and_sync(
    tmp: &Path,
    path: &Path,
    df: &mut DataFrame,
    units: &[(String, &'static str)],
) -> Result<(), OutputError> {
    let file = File::create(tmp).map_err(|e| OutputError::io(tmp, e))?;
    let mut out = BufWriter::new(file);
    let metadata = KeyValueMetadata::from_static(
        units
            .iter()
            .map(|(name, unit)| (format!("{UNIT_KEY_PREFIX}{name}"), unit.to_string()))
            .collect(),
    );
    ParquetWriter::new(&mut out)
        .with_compression(ParquetCompression::Zstd(None))
        .with_key_value_metadata(Some(metadata))
        .finish(df)
        .map_err(|e| OutputError::polars(path, e))?;
    out.flush().map_err(|e| OutputError::io(tmp, e))?;
    out.get_ref()
        .sync_all()
        .map_err(|e| OutputError::io(tmp, e))?;
    Ok(())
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
