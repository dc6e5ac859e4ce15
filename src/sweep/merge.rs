//! The merge: from the chunk files alone, write `runs.parquet` (one input chunk in memory at a
//! time), the heatmaps and `summary.md`. Aggregates are streaming: counts, sums and maxima are
//! exact; p95 and medians are exact up to a reservoir of samples per cell (512) or per
//! controller (4096) and estimated from a uniform reservoir beyond.

use super::chunk::{self, float_column, text_column, ChunkProblem};
/// The file names of heatmaps are the config's (it refuses two of one name).
pub use super::config::heatmap_file;
use super::config::{Sampling, SweepConfig};
use super::heatmaps::HeatmapBuilder;
use super::manifest::Manifest;
use super::params;
use super::reservoir::Reservoir;
use super::runner::{
    RunStats, CONTROLLER, INSTANCE_ID, TIMING_BACKEND_KEY, TIMING_SECONDS_KEY, TIMING_STEPS_KEY,
};
use crate::error::Error;
use crate::output::heatmap;
use crate::output::parquet;
use crate::sim::metrics::{RunMetrics, Status, LARGEST_JOINT_TORQUE_COLUMN};
use crate::sim::scenario::ControllerKind;
use polars::prelude::DataFrame;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The name of the metric column that `set` changes on a blank row of the one schema
/// ([`RunMetrics::columns`]), so the merge never spells a column name again.
fn column_set_by(set: fn(&mut RunMetrics), n_revolute: usize) -> String {
    let blank = crate::backend::cpu::invalid(String::new());
    let mut probe = blank.clone();
    set(&mut probe);
    blank
        .columns(n_revolute)
        .into_iter()
        .zip(probe.columns(n_revolute))
        .find(|(a, b)| format!("{:?}", a.value) != format!("{:?}", b.value))
        .map(|(_, b)| b.name)
        .expect("the probe changes one column")
}

/// The labels of the main metrics of the top-line tables.
const LARGEST_TORQUE: &str = "largest peak joint torque [N m]";
const MAIN_LABELS: [&str; 4] = [
    LARGEST_TORQUE,
    "peak contact force [N]",
    "contact time [s]",
    "peak base angular rate [deg/s]",
];

/// The columns of the runs table the merge reads, derived from the one schema.
struct Names {
    status: String,
    failure: String,
    steps: String,
    /// The column of each of [`MAIN_LABELS`].
    main: Vec<(String, &'static str)>,
}

impl Names {
    fn new(n_revolute: usize) -> Names {
        let by = |set: fn(&mut RunMetrics)| column_set_by(set, n_revolute);
        Names {
            status: column_set_by(|m| m.status = Status::Ok, n_revolute),
            failure: column_set_by(|m| m.failure = "x".into(), n_revolute),
            steps: column_set_by(|m| m.steps = 1, n_revolute),
            main: vec![
                (LARGEST_JOINT_TORQUE_COLUMN.to_string(), MAIN_LABELS[0]),
                (by(|m| m.peak_contact_force = 1.0), MAIN_LABELS[1]),
                (by(|m| m.contact_time = 1.0), MAIN_LABELS[2]),
                (by(|m| m.peak_base_rate = 1.0), MAIN_LABELS[3]),
            ],
        }
    }
}

#[derive(Clone, Debug)]
struct Extreme {
    value: f64,
    id: i64,
    controller: String,
    parameters: String,
}

/// Everything the first pass gathers.
struct Overview {
    rows: u64,
    steps: u64,
    status: BTreeMap<(String, String), u64>,
    bad: Vec<String>,
    best: BTreeMap<&'static str, Extreme>,
    worst: BTreeMap<&'static str, Extreme>,
    medians: BTreeMap<(String, &'static str), Reservoir>,
    ranges: BTreeMap<String, (f64, f64)>,
    /// Per controller: runs that captured the target, runs in all, and their capture times.
    captures: BTreeMap<String, (u64, u64, Reservoir)>,
}

fn good(status: &str) -> bool {
    status == Status::Ok.name() || status == Status::StrokeLimit.name()
}

fn observe(
    o: &mut Overview,
    df: &DataFrame,
    parameter_columns: &[String],
    names: &Names,
) -> Result<(), Error> {
    let ids = float_column(df, INSTANCE_ID)?;
    let controllers = text_column(df, CONTROLLER)?;
    let status = text_column(df, &names.status)?;
    let failure = text_column(df, &names.failure)?;
    let steps = float_column(df, &names.steps)?;
    // The parameters that can affect each controller (the others are left out of the
    // descriptions of its rows).
    let felt: BTreeMap<String, Vec<bool>> = ControllerKind::all()
        .iter()
        .map(|c| {
            (
                c.name().to_string(),
                parameter_columns
                    .iter()
                    .map(|p| !params::inert_under(p).0.contains(c))
                    .collect(),
            )
        })
        .collect();
    let params: Vec<Vec<f64>> = parameter_columns
        .iter()
        .map(|p| float_column(df, p))
        .collect::<Result<_, _>>()?;
    let mut metric_values: Vec<(&'static str, Vec<f64>)> = Vec::new();
    for (column, label) in &names.main {
        metric_values.push((label, float_column(df, column)?));
    }
    for (name, values) in parameter_columns.iter().zip(&params) {
        let r = o
            .ranges
            .entry(name.clone())
            .or_insert((f64::INFINITY, f64::NEG_INFINITY));
        for &v in values.iter().filter(|v| v.is_finite()) {
            r.0 = r.0.min(v);
            r.1 = r.1.max(v);
        }
    }
    // Captures, where the rows say (a sweep with capture on somewhere).
    let captured = float_column(df, CAPTURED).ok();
    let capture_time = float_column(df, CAPTURE_TIME).ok();
    for i in 0..df.height() {
        if let (Some(c), Some(t)) = (&captured, &capture_time) {
            let entry = o
                .captures
                .entry(controllers[i].clone())
                .or_insert_with(|| (0, 0, Reservoir::new(4096)));
            entry.1 += 1;
            if c[i] == 1.0 {
                entry.0 += 1;
                if t[i].is_finite() {
                    entry.2.push(t[i]);
                }
            }
        }
        o.rows += 1;
        o.steps += steps[i] as u64;
        *o.status
            .entry((controllers[i].clone(), status[i].clone()))
            .or_insert(0) += 1;
        let describe = || {
            let felt = felt.get(&controllers[i]);
            parameter_columns
                .iter()
                .zip(&params)
                .enumerate()
                .filter(|(k, _)| felt.is_none_or(|f| f[*k]))
                .map(|(_, (n, v))| format!("{n} = {:.4e}", v[i]))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if !good(&status[i]) {
            if o.bad.len() < 10 {
                o.bad.push(format!(
                    "| {} | {} | {} | {} | {} |",
                    ids[i] as i64,
                    controllers[i],
                    status[i],
                    failure[i].replace('|', "/"),
                    describe()
                ));
            }
            continue;
        }
        for (name, values) in &metric_values {
            let v = values[i];
            if !v.is_finite() {
                continue;
            }
            let e = || Extreme {
                value: v,
                id: ids[i] as i64,
                controller: controllers[i].clone(),
                parameters: describe(),
            };
            if o.best.get(name).is_none_or(|b| v < b.value) {
                o.best.insert(name, e());
            }
            if o.worst.get(name).is_none_or(|w| v > w.value) {
                o.worst.insert(name, e());
            }
            o.medians
                .entry((controllers[i].clone(), name))
                .or_insert_with(|| Reservoir::new(4096))
                .push(v);
        }
    }
    Ok(())
}

/// The Captures section of a summary.md: per controller (name, runs that captured, runs in
/// all, median capture time [s], NaN for none), a table of the counts and shares.
pub fn captures_table<'a>(rows: impl Iterator<Item = (&'a str, u64, u64, f64)>) -> String {
    let mut t = String::from(
        "## Captures\n\n| controller | captured | of runs | share | median capture time [s] |\n|---|---:|---:|---:|---:|\n",
    );
    for (name, n, of, median) in rows {
        let median = if median.is_nan() {
            "–".to_string()
        } else {
            format!("{median:.3}")
        };
        let _ = writeln!(
            t,
            "| {name} | {n} | {of} | {:.1} % | {median} |",
            100.0 * n as f64 / of.max(1) as f64
        );
    }
    t
}

/// The captured flag and the capture time columns.
const CAPTURED: &str = "captured";
const CAPTURE_TIME: &str = "capture_time_s";

/// Whether any instance of the sweep can capture: capture on in the base scenario, or swept or
/// dispersed.
fn capture_on(config: &SweepConfig) -> bool {
    config.base.capture.enabled
        || config
            .file
            .axes
            .iter()
            .map(|a| &a.parameter)
            .chain(config.file.dispersions.iter().map(|d| &d.parameter))
            .any(|p| p.starts_with("capture."))
}

/// runs.parquet's metadata key of the config hash (the manifest's).
pub const CONFIG_HASH_KEY: &str = "ffsweep.config_hash";
/// runs.parquet's metadata key of the hash of the resolved base scenario (base_scenario.toml).
pub const SCENARIO_HASH_KEY: &str = "ffsweep.scenario_hash";

/// What the chunk files say about the runs that made them.
#[derive(Clone, Debug, Default)]
pub struct ComputeRecord {
    /// Wall time of every chunk, summed [s].
    pub seconds: f64,
    pub steps: u64,
    /// The backends that ran the chunks.
    pub backends: Vec<String>,
}

/// What a merge wrote.
#[derive(Clone, Debug)]
pub struct Merged {
    /// The text of summary.md.
    pub summary: String,
    /// The files written, relative to the results folder.
    pub outputs: Vec<String>,
}

/// Write runs.parquet, the heatmaps and summary.md of a finished sweep from its chunk files,
/// each verified against the config: a missing chunk is a runtime error, a chunk that is
/// damaged or not of this sweep refuses the merge (exit code 2) naming the file.
pub fn merge(
    config: &SweepConfig,
    manifest: &Manifest,
    out: &Path,
    n_revolute: usize,
    stats: Option<&RunStats>,
) -> Result<Merged, Error> {
    let chunks: Vec<PathBuf> = (0..manifest.chunks)
        .map(|k| chunk::chunk_path(out, k))
        .collect();
    let missing: Vec<String> = chunks
        .iter()
        .filter(|p| !p.exists())
        .map(|p| p.display().to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Error::Runtime(format!(
            "{} of {} chunks are missing (first: {}); run the sweep again to finish them",
            missing.len(),
            chunks.len(),
            missing[0]
        )));
    }
    let design = super::design::Design::new(config);
    let parameter_columns: Vec<String> = design
        .columns()
        .iter()
        .map(|p| p.path.to_string())
        .collect();
    let units: BTreeMap<String, String> = super::runner::schema(&design, n_revolute)
        .into_iter()
        .map(|(n, u)| (n, u.to_string()))
        .collect();
    let names = Names::new(n_revolute);
    let mut overview = Overview {
        rows: 0,
        steps: 0,
        status: BTreeMap::new(),
        bad: Vec::new(),
        best: BTreeMap::new(),
        worst: BTreeMap::new(),
        medians: BTreeMap::new(),
        ranges: BTreeMap::new(),
        captures: BTreeMap::new(),
    };
    let runtime = |e: crate::output::OutputError| Error::Runtime(e.to_string());
    let refuse = |path: &Path, problem: ChunkProblem| {
        Error::input(
            path.display().to_string(),
            None,
            format!("refusing to merge: the chunk file is {problem}; run the sweep (or its shard) again to recompute it"),
        )
    };
    let mut metadata: Vec<(String, String)> = units
        .iter()
        .map(|(name, unit)| (format!("{}{name}", parquet::UNIT_KEY_PREFIX), unit.clone()))
        .collect();
    metadata.push((CONFIG_HASH_KEY.into(), manifest.config_hash.clone()));
    metadata.push((SCENARIO_HASH_KEY.into(), config.scenario_hash()));
    let mut compute = ComputeRecord::default();
    let mut table = parquet::TableWriter::create(&out.join("runs.parquet"), metadata);
    for (k, path) in chunks.iter().enumerate() {
        let (df, _, meta) = chunk::read_chunk_and_metadata(path, &manifest.chunk_spec(k as u64))
            .map_err(|p| refuse(path, p))?;
        compute.seconds += meta
            .get(TIMING_SECONDS_KEY)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(0.0);
        compute.steps += meta
            .get(TIMING_STEPS_KEY)
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap_or(0);
        if let Some(b) = meta.get(TIMING_BACKEND_KEY) {
            if !compute.backends.contains(b) {
                compute.backends.push(b.clone());
            }
        }
        observe(&mut overview, &df, &parameter_columns, &names)?;
        table.write(&df).map_err(runtime)?;
    }
    table.finish().map_err(runtime)?;
    let mut outputs = vec!["runs.parquet".to_string()];

    // Heatmaps: a second pass over the chunks.
    let mut maps: Vec<HeatmapBuilder> = config
        .file
        .heatmaps
        .iter()
        .map(|h| HeatmapBuilder::new(config, h, &overview.ranges))
        .collect();
    if !maps.is_empty() {
        for (k, path) in chunks.iter().enumerate() {
            let (df, _) = chunk::read_chunk(path, &manifest.chunk_spec(k as u64))
                .map_err(|p| refuse(path, p))?;
            let controller = text_column(&df, CONTROLLER)?;
            let status = text_column(&df, &names.status)?;
            for map in &mut maps {
                map.observe(&df, &status, &controller, &float_column)?;
            }
        }
    }
    let heatmap_dir = out.join("heatmaps");
    if !maps.is_empty() {
        std::fs::create_dir_all(&heatmap_dir)
            .map_err(|e| Error::Runtime(format!("{}: {e}", heatmap_dir.display())))?;
    }
    let mut heatmap_lines = Vec::new();
    for (map, h) in maps.iter().zip(&config.file.heatmaps) {
        let spec = map.spec(&units);
        let file = heatmap_file(h);
        heatmap::heatmap(&heatmap_dir.join(&file), &spec).map_err(runtime)?;
        outputs.extend(crate::output::plots::figure_files("heatmaps/", &file));
        heatmap_lines.push(format!("- `heatmaps/{file}`: {}", spec.title));
    }

    let scatters = super::figures::draw_scatters(config, &chunks, &out.join("figures"), &units)
        .map_err(Error::Runtime)?;
    let scatter_lines: Vec<String> = scatters.iter().map(|(_, line)| line.clone()).collect();
    for (file, _) in scatters {
        outputs.extend(crate::output::plots::figure_files("", &file));
    }
    let text = summary(
        config,
        manifest,
        &overview,
        stats,
        &compute,
        &heatmap_lines,
        &scatter_lines,
    );
    parquet::write_atomically(&out.join("summary.md"), text.as_bytes()).map_err(runtime)?;
    outputs.push("summary.md".into());
    Ok(Merged {
        summary: text,
        outputs,
    })
}

fn summary(
    config: &SweepConfig,
    manifest: &Manifest,
    o: &Overview,
    stats: Option<&RunStats>,
    compute: &ComputeRecord,
    heatmaps: &[String],
    scatters: &[String],
) -> String {
    let f = &config.file;
    let mut s = String::new();
    let _ = writeln!(s, "# ffsweep sweep: {}\n", config.name);
    let _ = writeln!(
        s,
        "Config `{}` (as it ran: `config.toml` beside this file).\n",
        config.path.display()
    );
    let _ = writeln!(
        s,
        "- sampling: {:?}, {} design points x {} replicates x {} controllers ({}) = {} instances{}",
        f.sweep.sampling,
        config.points(),
        f.sweep.replicates,
        config.controllers.len(),
        config
            .controllers
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(", "),
        config.instances(),
        if manifest.instances < config.instances() {
            format!(" (limited to the first {})", manifest.instances)
        } else {
            String::new()
        }
    );
    for a in &f.axes {
        let (lo, hi) = a.range();
        let _ = writeln!(
            s,
            "- axis `{}`: {:?} from {lo:e} to {hi:e}{}",
            a.parameter,
            a.spacing,
            if f.sweep.sampling == Sampling::Grid {
                format!(", {} values", a.grid_values().len())
            } else {
                String::new()
            }
        );
    }
    for d in &f.dispersions {
        let _ = writeln!(
            s,
            "- dispersion `{}`: {:?}{}",
            d.parameter,
            d.distribution,
            if d.relative { " (relative)" } else { "" }
        );
    }
    let _ = writeln!(
        s,
        "- seed {}, {} chunks of up to {} instances; resolved base scenario hash {} (`base_scenario.toml`)\n",
        f.sweep.seed,
        manifest.chunks,
        manifest.chunk_size,
        config.scenario_hash()
    );
    for w in &config.warnings {
        let _ = writeln!(s, "Note: {w}.\n");
    }
    if compute.seconds > 0.0 {
        let _ = writeln!(
            s,
            "The {} chunks took {:.1} s in all (summed over chunks, whichever run made them) on {}: {:.3e} instance-steps/s, {:.1} instances/s.\n",
            manifest.chunks,
            compute.seconds,
            compute.backends.join(", "),
            compute.steps as f64 / compute.seconds.max(1e-9),
            manifest.instances as f64 / compute.seconds.max(1e-9),
        );
    }
    if let Some(st) = stats {
        let _ = writeln!(
            s,
            "This invocation ran {} chunks ({} instances, {} steps) in {:.1} s on {}: {:.3e} instance-steps/s, {:.1} instances/s{}.\n",
            st.chunks_run,
            st.instances_run,
            st.steps_run,
            st.seconds,
            st.backend,
            st.steps_run as f64 / st.seconds.max(1e-9),
            st.instances_run as f64 / st.seconds.max(1e-9),
            if st.chunks_skipped > 0 { format!("; {} chunks were already done and were kept", st.chunks_skipped) } else { String::new() }
        );
        if !st.chunks_redone.is_empty() {
            let _ = writeln!(
                s,
                "{} chunk files were damaged or not of this sweep and were run again: {}.\n",
                st.chunks_redone.len(),
                st.chunks_redone
                    .iter()
                    .take(10)
                    .map(|(k, why)| format!("chunk {k} ({why})"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let _ = writeln!(s, "## Instances by status\n");
    let statuses: Vec<&str> = Status::ALL.iter().map(|s| s.name()).collect();
    let _ = writeln!(s, "| controller | {} | total |", statuses.join(" | "));
    let _ = writeln!(s, "|---|{}---:|", "---:|".repeat(statuses.len()));
    for c in &config.controllers {
        let counts: Vec<u64> = statuses
            .iter()
            .map(|st| {
                o.status
                    .get(&(c.name().to_string(), st.to_string()))
                    .copied()
                    .unwrap_or(0)
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            c.name(),
            counts
                .iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(" | "),
            counts.iter().sum::<u64>()
        );
    }
    let _ = writeln!(
        s,
        "\n{} rows, {} integration steps in all.\n",
        o.rows, o.steps
    );
    if capture_on(config) && !o.captures.is_empty() {
        let rows = config.controllers.iter().filter_map(|c| {
            let (n, of, times) = o.captures.get(c.name())?;
            Some((c.name(), *n, *of, times.quantile(0.5)))
        });
        let _ = writeln!(s, "{}", captures_table(rows));
    }
    if !o.bad.is_empty() {
        let _ = writeln!(s, "First instances that did not finish normally:\n");
        let _ = writeln!(
            s,
            "| id | controller | status | why | parameters |\n|---:|---|---|---|---|"
        );
        for b in &o.bad {
            let _ = writeln!(s, "{b}");
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "## Best and worst instances (status ok or stroke_limit)\n"
    );
    let _ = writeln!(s, "| metric | lowest | id (controller) | highest | id (controller) | parameters of the highest |\n|---|---:|---|---:|---|---|");
    for label in MAIN_LABELS {
        if let (Some(b), Some(w)) = (o.best.get(label), o.worst.get(label)) {
            let _ = writeln!(
                s,
                "| {label} | {:.4e} | {} ({}) | {:.4e} | {} ({}) | {} |",
                b.value, b.id, b.controller, w.value, w.id, w.controller, w.parameters
            );
        }
    }
    let _ = writeln!(s, "\n## Medians by controller\n");
    let _ = writeln!(
        s,
        "| metric | {} |",
        config
            .controllers
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(" | ")
    );
    let _ = writeln!(s, "|---|{}", "---:|".repeat(config.controllers.len()));
    let mut estimated = false;
    for label in MAIN_LABELS {
        let cells: Vec<String> = config
            .controllers
            .iter()
            .map(|c| match o.medians.get(&(c.name().to_string(), label)) {
                Some(r) => {
                    estimated |= !r.is_exact();
                    format!("{:.4e}", r.quantile(0.5))
                }
                None => "n/a".into(),
            })
            .collect();
        let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
    }
    if estimated {
        let _ = writeln!(s, "\n(Medians over more than 4096 instances are estimated from a uniform sample of 4096.)");
    }
    if !heatmaps.is_empty() {
        let _ = writeln!(s, "\n## Heatmaps\n");
        for h in heatmaps {
            let _ = writeln!(s, "{h}");
        }
        let _ = writeln!(
            s,
            "\nCells aggregate the instances with status ok or stroke_limit; grey cells have none."
        );
    }
    if !scatters.is_empty() {
        let _ = writeln!(s, "\n## Scatter plots\n");
        for line in scatters {
            let _ = writeln!(s, "{line}");
        }
        let _ = writeln!(
            s,
            "\nPoints are the instances with status ok or stroke_limit."
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_columns_the_merge_reads_come_from_the_one_schema() {
        for n in [6, 7, 9] {
            let schema: Vec<String> = crate::backend::cpu::invalid(String::new())
                .columns(n)
                .into_iter()
                .map(|c| c.name)
                .collect();
            let names = Names::new(n);
            let mut read = vec![&names.status, &names.failure, &names.steps];
            read.extend(names.main.iter().map(|(c, _)| c));
            for name in read {
                assert!(
                    schema.contains(name),
                    "{name} is not a column of the schema"
                );
            }
            let mut distinct: Vec<&String> = names.main.iter().map(|(c, _)| c).collect();
            distinct.sort();
            distinct.dedup();
            assert_eq!(distinct.len(), names.main.len(), "one column per label");
            assert_eq!(names.main.len(), MAIN_LABELS.len());
        }
    }
}
