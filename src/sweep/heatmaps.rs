//! A sweep's `[[heatmaps]]` from its rows: each heatmap bins the rows by its x and y (the grid
//! values of grid axes, equal bins of the range otherwise), by controller and by its facet
//! (one panel row per value or bin of a third parameter), keeps only the rows of its slice
//! (grid axes fixed at given values), and aggregates the metric per cell (mean, max or p95 of
//! the runs that went to their end); a cell whose runs all stopped early is drawn in the colour
//! of how they stopped. Comparisons (`compare`) become one panel per facet value. Titles and
//! axes are in words, with units; the base scenario's nominal (x, y) is marked; short grid
//! axes get ticks at their values, small grids the cell values. The drawing itself is
//! [`crate::output::heatmap`].

use super::config::{
    same_value, Aggregate, Compare, HeatmapConfig, Sampling, Spacing, SweepConfig,
};
use super::params;
use super::reservoir::Reservoir;
use crate::error::Error;
use crate::output::heatmap::{
    self, compact, ColorScale, Failure, HeatmapPanel, HeatmapSpec, Marker,
};
use crate::output::labels::{self, with_unit};
use crate::sim::metrics::Status;
use crate::sim::scenario::ControllerKind;
use polars::prelude::DataFrame;
use std::collections::BTreeMap;
use std::fmt::Write;

/// Statistics of one heatmap cell: the runs that went to their end, and how many stopped early
/// in each way.
#[derive(Clone, Debug)]
pub struct Cell {
    count: u64,
    /// Runs that went to their end with the metric true (not 0).
    hits: u64,
    sum: f64,
    max: f64,
    sample: Reservoir,
    failed: [u64; 3],
}

impl Cell {
    fn new() -> Self {
        Cell {
            count: 0,
            hits: 0,
            sum: 0.0,
            max: f64::NEG_INFINITY,
            sample: Reservoir::new(512),
            failed: [0; 3],
        }
    }

    fn push(&mut self, x: f64) {
        self.count += 1;
        self.hits += u64::from(x != 0.0);
        self.sum += x;
        self.max = self.max.max(x);
        self.sample.push(x);
    }

    fn fail(&mut self, f: Failure) {
        self.failed[Failure::ALL.iter().position(|&g| g == f).unwrap_or(0)] += 1;
    }

    /// The aggregate of the runs that went to their end (None: none did).
    pub fn value(&self, aggregate: Aggregate) -> Option<f64> {
        (self.count > 0).then(|| match aggregate {
            Aggregate::Mean => self.sum / self.count as f64,
            Aggregate::Max => self.max,
            Aggregate::P95 => self.sample.quantile(0.95),
            Aggregate::Share => {
                self.hits as f64 / (self.count + self.failed.iter().sum::<u64>()) as f64
            }
        })
    }

    /// How the runs of a cell without a value stopped: the most frequent way (None: the cell
    /// has a value, or no runs).
    pub fn failure(&self) -> Option<Failure> {
        if self.count > 0 {
            return None;
        }
        let (k, n) = self
            .failed
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))?;
        (*n > 0).then(|| Failure::ALL[k])
    }
}

/// The failure a status name stands for (None: the run went to its end).
fn failure_of(status: &str) -> Option<Failure> {
    [
        (Status::Diverged, Failure::Diverged),
        (Status::Singular, Failure::Singular),
        (Status::Invalid, Failure::Invalid),
    ]
    .iter()
    .find(|(s, _)| s.name() == status)
    .map(|(_, f)| *f)
}

/// Cell edges and log flag of a heatmap axis, and how a value maps to a cell.
#[derive(Clone, Debug)]
pub struct Binning {
    pub edges: Vec<f64>,
    pub log: bool,
    /// Grid values (cells are the grid points) or None (equal bins between the edges).
    pub grid: Option<Vec<f64>>,
}

impl Binning {
    pub fn cells(&self) -> usize {
        self.edges.len() - 1
    }

    pub fn index(&self, v: f64) -> Option<usize> {
        if !v.is_finite() {
            return None;
        }
        if let Some(g) = &self.grid {
            return g.iter().position(|&x| same_value(x, v));
        }
        let (lo, hi) = (self.edges[0], *self.edges.last().unwrap());
        let (t, a, b) = if self.log {
            (v.ln(), lo.ln(), hi.ln())
        } else {
            (v, lo, hi)
        };
        if t < a || t > b {
            return None;
        }
        Some(
            (((t - a) / (b - a)) * self.cells() as f64)
                .floor()
                .min(self.cells() as f64 - 1.0) as usize,
        )
    }
}

/// The binning of `parameter` in `config`: its grid values on a grid axis, else `bins` equal
/// bins (log-spaced on a log axis) of its range (the axis's, or the `observed` one).
pub fn binning(
    config: &SweepConfig,
    parameter: &str,
    bins: usize,
    observed: (f64, f64),
) -> Binning {
    let axis = config.file.axes.iter().find(|a| a.parameter == parameter);
    let log = axis.is_some_and(|a| a.spacing == Spacing::Log);
    if let (Some(a), Sampling::Grid) = (axis, config.file.sweep.sampling) {
        let mut values = a.grid_values();
        values.sort_by(f64::total_cmp);
        values.dedup();
        let edges = if log {
            heatmap::log_edges(&values)
        } else {
            heatmap::linear_edges(&values)
        };
        return Binning {
            edges,
            log,
            grid: Some(values),
        };
    }
    let (mut lo, mut hi) = axis.map_or(observed, |a| a.range());
    if !lo.is_finite() || !hi.is_finite() {
        // No finite value was seen (every instance invalid, say): an arbitrary unit range.
        (lo, hi) = (0.0, 1.0);
    }
    if lo >= hi {
        let pad = if lo == 0.0 { 0.5 } else { lo.abs() * 0.5 };
        lo -= pad;
        hi += pad;
    }
    let log = log && lo > 0.0;
    let edges = (0..=bins)
        .map(|i| {
            let u = i as f64 / bins as f64;
            if log {
                (lo.ln() + u * (hi.ln() - lo.ln())).exp()
            } else {
                lo + u * (hi - lo)
            }
        })
        .collect();
    Binning {
        edges,
        log,
        grid: None,
    }
}

/// The unit of parameter `p` (empty where it has none or is not a parameter).
fn unit_of(p: &str) -> &'static str {
    params::find(p).map_or("", |p| p.unit)
}

/// A value of parameter `p` as a panel title or slice note shows it, e.g. `0.005 m/s`.
fn value_text(p: &str, v: f64) -> String {
    let t = compact(v);
    match unit_of(p) {
        "" => t,
        u => format!("{t} {u}"),
    }
}

/// The overrides a sweep applies to its base scenario (`[scenario.*]`), flattened into
/// `key = value` with units, e.g. `approach.speed = 0.05 m/s, target.mass = 500 kg` (empty:
/// none).
pub fn scenario_overrides(config: &SweepConfig) -> String {
    fn walk(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in table {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => walk(t, &path, out),
                toml::Value::Float(x) => out.push(format!("{path} = {}", value_text(&path, *x))),
                toml::Value::Integer(x) => {
                    out.push(format!("{path} = {}", value_text(&path, *x as f64)))
                }
                toml::Value::Array(_) => out.push(format!("{path} = [...]")),
                other => out.push(format!("{path} = {other}")),
            }
        }
    }
    let mut out = Vec::new();
    if let Some(t) = &config.file.scenario {
        walk(t, "", &mut out);
    }
    // An axis or a dispersion sets its parameter per instance, whatever the override says.
    let varied: Vec<&str> = config
        .file
        .axes
        .iter()
        .map(|a| a.parameter.as_str())
        .chain(config.file.dispersions.iter().map(|d| d.parameter.as_str()))
        .collect();
    out.retain(|o| {
        let key = o.split(" = ").next().unwrap_or("");
        !varied.contains(&key)
    });
    const SHOWN: usize = 4;
    if out.len() > SHOWN {
        let more = out.len() - SHOWN;
        out.truncate(SHOWN);
        out.push(format!("{more} more (base_scenario.toml)"));
    }
    out.join(", ")
}

/// The two controllers a comparison heatmap compares (validated: two of the sweep's).
pub fn compared(h: &HeatmapConfig, controllers: &[ControllerKind]) -> Option<(usize, usize)> {
    h.compare?;
    let pick = |k: ControllerKind| controllers.iter().position(|&c| c == k);
    match &h.controllers {
        Some(pair) if pair.len() == 2 => Some((pick(pair[0])?, pick(pair[1])?)),
        Some(_) => None,
        None if controllers.len() >= 2 => Some((0, 1)),
        None => None,
    }
}

/// The comparison panel of heatmap `h` from the per-controller cell values (and how the runs
/// of cells without a value stopped, per controller, or an empty slice: none did), and the
/// centre of its diverging scale (0 or 1). A cell without a comparison shows the failure of a
/// side that has no value.
pub fn comparison_panel(
    h: &HeatmapConfig,
    controllers: &[ControllerKind],
    values: &[Vec<Vec<Option<f64>>>],
    failed: &[Vec<Vec<Option<Failure>>>],
) -> (HeatmapPanel, f64) {
    let (a, b) = compared(h, controllers).expect("validated comparison");
    let compare = h.compare.expect("a comparison");
    let cell = |iy: usize, ix: usize| match (values[a][iy][ix], values[b][iy][ix]) {
        (Some(va), Some(vb)) => match compare {
            Compare::Difference => Some(vb - va),
            Compare::Ratio => Some(vb / va).filter(|r| r.is_finite()),
        },
        _ => None,
    };
    let ny = values[a].len();
    let nx = values[a].first().map_or(0, Vec::len);
    let (op, centre) = match compare {
        Compare::Difference => ("-", 0.0),
        Compare::Ratio => ("/", 1.0),
    };
    (
        HeatmapPanel {
            title: format!("{} {op} {}", controllers[b].name(), controllers[a].name()),
            values: (0..ny)
                .map(|iy| (0..nx).map(|ix| cell(iy, ix)).collect())
                .collect(),
            failed: if failed.is_empty() {
                Vec::new()
            } else {
                let side = |k: usize, iy: usize, ix: usize| {
                    failed
                        .get(k)
                        .and_then(|g| g.get(iy))
                        .and_then(|r| r.get(ix))
                        .copied()
                        .flatten()
                };
                (0..ny)
                    .map(|iy| {
                        (0..nx)
                            .map(|ix| side(a, iy, ix).or(side(b, iy, ix)))
                            .collect()
                    })
                    .collect()
            },
        },
        centre,
    )
}

/// Reads a column of a chunk as f64.
pub type FloatColumn = dyn Fn(&DataFrame, &str) -> Result<Vec<f64>, Error>;

/// One heatmap while the rows stream by.
pub struct HeatmapBuilder<'a> {
    config: &'a SweepConfig,
    h: &'a HeatmapConfig,
    bx: Binning,
    by: Binning,
    /// The facet's binning (None: no facet: one facet cell).
    bf: Option<Binning>,
    slice: Vec<(String, f64)>,
    /// cells[controller][facet][iy][ix]
    cells: Vec<Vec<Vec<Vec<Cell>>>>,
}

impl<'a> HeatmapBuilder<'a> {
    /// The heatmap `h` of `config`, the ranges of the parameters as observed in the rows (for
    /// axes that are not grid axes).
    pub fn new(
        config: &'a SweepConfig,
        h: &'a HeatmapConfig,
        ranges: &BTreeMap<String, (f64, f64)>,
    ) -> Self {
        let bins = h.bins.unwrap_or(super::config::DEFAULT_BINS);
        let range = |p: &str| ranges.get(p).copied().unwrap_or((0.0, 1.0));
        let bx = binning(config, &h.x, bins, range(&h.x));
        let by = binning(config, &h.y, bins, range(&h.y));
        let bf = h.facet.as_ref().map(|f| {
            binning(
                config,
                f,
                h.facet_bins.unwrap_or(super::config::DEFAULT_FACET_BINS),
                range(f),
            )
        });
        let facets = bf.as_ref().map_or(1, Binning::cells);
        let cells = vec![
            vec![vec![vec![Cell::new(); bx.cells()]; by.cells()]; facets];
            config.controllers.len()
        ];
        HeatmapBuilder {
            config,
            h,
            bx,
            by,
            bf,
            slice: h.slice_entries().unwrap_or_default(),
            cells,
        }
    }

    /// Take in the rows of one chunk (`status` and `controller` read already).
    pub fn observe(
        &mut self,
        df: &DataFrame,
        status: &[String],
        controller: &[String],
        column: &FloatColumn,
    ) -> Result<(), Error> {
        let xs = column(df, &self.h.x)?;
        let ys = column(df, &self.h.y)?;
        let ms = column(df, &self.h.metric)?;
        let fs = match &self.h.facet {
            Some(f) => Some(column(df, f)?),
            None => None,
        };
        let slices: Vec<(Vec<f64>, f64)> = self
            .slice
            .iter()
            .map(|(p, v)| Ok((column(df, p)?, *v)))
            .collect::<Result<_, Error>>()?;
        let condition = match self.h.condition() {
            Some(c) => Some((column(df, &c.column)?, c)),
            None => None,
        };
        for i in 0..df.height() {
            if slices.iter().any(|(col, v)| !same_value(col[i], *v)) {
                continue;
            }
            if condition.as_ref().is_some_and(|(col, c)| !c.holds(col[i])) {
                continue;
            }
            let Some(c) = self
                .config
                .controllers
                .iter()
                .position(|k| k.name() == controller[i])
            else {
                continue;
            };
            let f = match (&self.bf, &fs) {
                (Some(b), Some(col)) => match b.index(col[i]) {
                    Some(f) => f,
                    None => continue,
                },
                _ => 0,
            };
            let (Some(ix), Some(iy)) = (self.bx.index(xs[i]), self.by.index(ys[i])) else {
                continue;
            };
            let cell = &mut self.cells[c][f][iy][ix];
            match failure_of(&status[i]) {
                Some(failure) => cell.fail(failure),
                None if ms[i].is_finite() => cell.push(ms[i]),
                None => {}
            }
        }
        Ok(())
    }

    /// The title of a facet panel: the facet's value or bin (empty without a facet).
    fn facet_text(&self, f: usize) -> String {
        let (Some(b), Some(p)) = (&self.bf, &self.h.facet) else {
            return String::new();
        };
        match &b.grid {
            Some(values) => format!("{p} = {}", value_text(p, values[f])),
            None => format!(
                "{p} in [{}, {}]",
                compact(b.edges[f]),
                value_text(p, b.edges[f + 1])
            ),
        }
    }

    /// The figure: panels, title, axes, scale, marker and ticks.
    pub fn spec(&self, units: &BTreeMap<String, String>) -> HeatmapSpec {
        let h = self.h;
        let config = self.config;
        let controllers: &[ControllerKind] = &config.controllers;
        let facets = self.bf.as_ref().map_or(1, Binning::cells);
        let values = |c: usize, f: usize| -> Vec<Vec<Option<f64>>> {
            self.cells[c][f]
                .iter()
                .map(|row| row.iter().map(|cell| cell.value(h.aggregate)).collect())
                .collect()
        };
        let failed = |c: usize, f: usize| -> Vec<Vec<Option<Failure>>> {
            self.cells[c][f]
                .iter()
                .map(|row| row.iter().map(Cell::failure).collect())
                .collect()
        };
        let with_facet = |title: String, f: usize| {
            let t = self.facet_text(f);
            if t.is_empty() {
                title
            } else {
                format!("{title}, {t}")
            }
        };
        let (panels, diverging, columns) = match h.compare {
            None => {
                let mut panels = Vec::new();
                for f in 0..facets {
                    for (c, k) in controllers.iter().enumerate() {
                        panels.push(HeatmapPanel {
                            title: with_facet(k.name().to_string(), f),
                            values: values(c, f),
                            failed: failed(c, f),
                        });
                    }
                }
                (panels, None, controllers.len())
            }
            Some(_) => {
                let mut panels = Vec::new();
                let mut centre = None;
                for f in 0..facets {
                    let all: Vec<_> = (0..controllers.len()).map(|c| values(c, f)).collect();
                    let fails: Vec<_> = (0..controllers.len()).map(|c| failed(c, f)).collect();
                    let (mut panel, c) = comparison_panel(h, controllers, &all, &fails);
                    panel.title = with_facet(panel.title, f);
                    panels.push(panel);
                    centre = Some(c);
                }
                (panels, centre, facets.min(4))
            }
        };

        // What a cell aggregates: exactly the replicates where every axis is x, y, the facet
        // or sliced on a grid; else up to the largest count of runs in a cell.
        let sweep = &config.file.sweep;
        let grid = sweep.sampling == Sampling::Grid;
        let placed = |p: &str| {
            p == h.x
                || p == h.y
                || h.facet.as_deref() == Some(p)
                || self.slice.iter().any(|(s, _)| s == p)
        };
        let only_replicates = grid
            && config.file.axes.iter().all(|a| placed(&a.parameter))
            && self.bx.grid.is_some()
            && self.by.grid.is_some()
            && self.bf.as_ref().is_none_or(|b| b.grid.is_some());
        let per_cell = self
            .cells
            .iter()
            .flatten()
            .flatten()
            .flatten()
            .map(|c| c.count + c.failed.iter().sum::<u64>())
            .max()
            .unwrap_or(0);
        let agg = h.aggregate.name();
        let what = if only_replicates {
            match sweep.replicates {
                1 => "one run per cell".to_string(),
                r => format!("{agg} over {r} replicates"),
            }
        } else {
            format!("{agg} over up to {per_cell} runs per cell")
        };
        let mut notes = String::new();
        if self.bx.grid.is_none() || self.by.grid.is_none() {
            let _ = write!(
                notes,
                ", binned onto a {} x {} grid",
                self.bx.cells(),
                self.by.cells()
            );
        }
        for (p, v) in &self.slice {
            let _ = write!(notes, ", at {p} = {}", value_text(p, *v));
        }
        if let Some(c) = h.condition() {
            let _ = write!(notes, ", where {}", c.describe());
        }
        let overrides = scenario_overrides(config);
        if !overrides.is_empty() {
            let _ = write!(notes, "; scenario: {overrides}");
        }
        let unit = units.get(&h.metric).cloned().unwrap_or_default();
        let human = labels::metric_name(&h.metric).unwrap_or_else(|| h.metric.clone());
        let metric_label = with_unit(&human, &unit);
        let pair =
            compared(h, controllers).map(|(a, b)| (controllers[a].name(), controllers[b].name()));
        let (title, colorbar_label) = match (h.compare, pair) {
            (Some(Compare::Difference), Some((a, b))) => (
                format!(
                    "Difference in {}, {b} minus {a}, {what}{notes}",
                    with_unit(&human.to_lowercase(), &unit)
                ),
                format!("difference in {}", with_unit(&human.to_lowercase(), &unit)),
            ),
            (Some(Compare::Ratio), Some((a, b))) => (
                format!(
                    "Ratio of {}, {b} over {a}, {what}{notes}",
                    human.to_lowercase()
                ),
                format!("ratio of {}", human.to_lowercase()),
            ),
            _ if h.aggregate == Aggregate::Share => (
                format!("Share of runs: {}, {what}{notes}", human.to_lowercase()),
                format!("share of runs: {}", human.to_lowercase()),
            ),
            _ => (
                format!("{metric_label}, {what}{notes}"),
                with_unit(&human.to_lowercase(), &unit),
            ),
        };
        let nominal = |p: &str| params::find(p).map(|q| (q.get)(&config.base));
        let marker = match (nominal(&h.x), nominal(&h.y)) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some(Marker {
                x,
                y,
                label: "base scenario".into(),
            }),
            _ => None,
        };
        let short = |b: &Binning| {
            b.grid
                .clone()
                .filter(|g| g.len() <= super::config::CELL_VALUES_UP_TO)
        };
        let (nx, ny) = (self.bx.cells(), self.by.cells());
        let small =
            nx <= super::config::CELL_VALUES_UP_TO && ny <= super::config::CELL_VALUES_UP_TO;
        HeatmapSpec {
            title,
            x_label: labels::axis_label(&h.x, unit_of(&h.x)),
            y_label: labels::axis_label(&h.y, unit_of(&h.y)),
            x_edges: self.bx.edges.clone(),
            y_edges: self.by.edges.clone(),
            x_log: self.bx.log,
            y_log: self.by.log,
            x_ticks: short(&self.bx),
            y_ticks: short(&self.by),
            colorbar_label,
            panels,
            columns,
            diverging,
            // A ratio's natural scale is logarithmic (twice and half are as far from 1).
            color_scale: match (h.scale, h.compare) {
                (ColorScale::Auto, Some(Compare::Ratio)) => ColorScale::Log,
                (ColorScale::Auto, None) if h.aggregate == Aggregate::Share => ColorScale::Linear,
                (s, _) => s,
            },
            cell_values: h.cell_values.unwrap_or(small),
            // A share's scale is the whole of 0 to 1, whatever the cells hold.
            value_range: (h.aggregate == Aggregate::Share && h.compare.is_none())
                .then_some((0.0, 1.0)),
            row_scales: h.facet_scale == super::config::FacetScale::PerFacet,
            marker,
        }
    }
}
