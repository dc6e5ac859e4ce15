//! Heatmaps of parameter sweeps: panels on a grid (e.g. one column per controller and one row
//! per value of a third parameter, or one panel per comparison), each cell a filled rectangle
//! in data coordinates (log10 space on a log axis), coloured on ONE scale shared by all panels
//! (viridis, or a diverging palette centred on "no change"; linear, or log10 where asked or
//! where the data are positive and span more than two decades, the colour bar's label saying
//! so), with a vertical colour bar on the right. Cells without data are light grey; cells whose
//! runs stopped early are drawn in the colour of how they stopped (diverged, singular,
//! invalid); the legend under the colour bar names each that occurs, and the base scenario's
//! nominal point when it is marked. Small grids get each cell's value printed in it, short
//! axes ticks at their sampled values. Drawn with plotters and the embedded DejaVu Sans font
//! (registered through [`plots`](super::plots)) as a PNG and an SVG beside it.
//!
//! [`log_edges`] and [`linear_edges`] turn the grid values of a sweep (cell centres) into the
//! cell edges [`HeatmapSpec`] wants.

use super::parquet::OutputError;
use super::plots::{write_figure, Figure};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::full_palette::{GREY_300, GREY_700};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Width of one panel [px].
pub const PANEL_WIDTH: u32 = 700;
/// Width of the colour bar column on the right [px].
pub const COLORBAR_WIDTH: u32 = 200;
/// Height of a figure of one row of panels [px].
pub const HEIGHT: u32 = 650;
/// Height of each further row of panels [px].
pub const ROW_HEIGHT: u32 = 600;

/// The family name plotters looks up for `"sans-serif"` text (registered by `plots`).
const FONT: &str = "sans-serif";
/// The colour of cells without data.
pub const MISSING: RGBColor = GREY_300;
/// The colour of the ring that marks the base scenario's nominal point.
pub const MARKER_COLOR: RGBColor = RGBColor(255, 0, 255);
/// Steps of the colour bar gradient.
const COLORBAR_STEPS: usize = 256;
/// Height of one legend entry under the colour bar [px].
const LEGEND_ROW: i32 = 24;

/// How the values map to colours.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ColorScale {
    /// Log where every value is positive and they span more than two decades, else linear.
    #[default]
    Auto,
    Linear,
    /// log10 of the values (linear, and the legend says why, where a value is not positive).
    Log,
}

/// How the runs of a cell without a value stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Failure {
    Diverged,
    Singular,
    Invalid,
}

impl Failure {
    pub const ALL: [Failure; 3] = [Failure::Diverged, Failure::Singular, Failure::Invalid];

    /// The status name, as the runs table writes it.
    pub fn name(self) -> &'static str {
        match self {
            Failure::Diverged => "diverged",
            Failure::Singular => "singular",
            Failure::Invalid => "invalid",
        }
    }

    /// The colour of its cells (none of them on the viridis or the diverging palette).
    pub fn color(self) -> RGBColor {
        match self {
            Failure::Diverged => RGBColor(0, 0, 0),
            Failure::Singular => RGBColor(150, 75, 0),
            Failure::Invalid => RGBColor(255, 140, 0),
        }
    }
}

/// One panel (e.g. one controller) of a heatmap; `values[iy][ix]`, None = no value in that
/// cell. NaN and infinite values count as None.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HeatmapPanel {
    /// Shown above the panel.
    pub title: String,
    /// `ny` rows of `nx` values; row `iy` spans `y_edges[iy]..y_edges[iy + 1]`, column `ix`
    /// spans `x_edges[ix]..x_edges[ix + 1]`.
    pub values: Vec<Vec<Option<f64>>>,
    /// How the runs of a cell without a value stopped (`failed[iy][ix]`), or empty: none did.
    pub failed: Vec<Vec<Option<Failure>>>,
}

/// A point marked on every panel (the base scenario's nominal point), named in the legend.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub x: f64,
    pub y: f64,
    pub label: String,
}

/// A figure of one or more heatmap panels on shared axes and one shared colour scale.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HeatmapSpec {
    /// Shown on top of the figure, e.g. "Peak base angular rate [deg/s], mean over 4
    /// replicates".
    pub title: String,
    /// E.g. "Slider stiffness E [N/m] (slider.stiffness)".
    pub x_label: String,
    pub y_label: String,
    /// `nx + 1` cell edges, strictly increasing and finite.
    pub x_edges: Vec<f64>,
    /// `ny + 1` cell edges, strictly increasing and finite.
    pub y_edges: Vec<f64>,
    /// A log10 x axis (then all `x_edges` must be > 0).
    pub x_log: bool,
    /// A log10 y axis (then all `y_edges` must be > 0).
    pub y_log: bool,
    /// Ticks at these values (e.g. the sampled ones) instead of round numbers.
    pub x_ticks: Option<Vec<f64>>,
    pub y_ticks: Option<Vec<f64>>,
    /// Beside the colour bar, e.g. "peak contact force [N]".
    pub colorbar_label: String,
    /// Drawn left to right, top to bottom, `columns` per row.
    pub panels: Vec<HeatmapPanel>,
    /// Panels per row (0: all in one row).
    pub columns: usize,
    /// A diverging colour scale (blue, near-white at the centre, red) centred on this value
    /// and symmetric about it, e.g. 0 for differences and 1 for ratios: "no change" is the
    /// middle colour. None: viridis over the data's range.
    pub diverging: Option<f64>,
    pub color_scale: ColorScale,
    /// Print each cell's value in it.
    pub cell_values: bool,
    pub marker: Option<Marker>,
    /// The colour scale's range, fixed (e.g. 0 to 1 for a share), instead of the data's.
    pub value_range: Option<(f64, f64)>,
    /// A colour scale (and bar) of its own for each row of panels (e.g. each facet value)
    /// instead of one for the figure, so that a row of large values does not wash out the
    /// others.
    pub row_scales: bool,
}

/// Columns and rows of the panel grid of `spec`.
pub fn panel_grid(spec: &HeatmapSpec) -> (usize, usize) {
    let n = spec.panels.len().max(1);
    let columns = if spec.columns == 0 {
        n
    } else {
        spec.columns.min(n)
    };
    (columns, n.div_ceil(columns))
}

/// Size of a figure of `n_panels` panels in one row [px]: [`PANEL_WIDTH`] per panel (at least
/// one) plus [`COLORBAR_WIDTH`], by [`HEIGHT`].
pub fn heatmap_size(n_panels: usize) -> (u32, u32) {
    grid_size(n_panels.max(1), 1)
}

/// Size of a figure of `columns` x `rows` panels [px].
pub fn grid_size(columns: usize, rows: usize) -> (u32, u32) {
    let c = u32::try_from(columns.max(1)).unwrap_or(u32::MAX);
    let r = u32::try_from(rows.max(1)).unwrap_or(u32::MAX);
    (
        PANEL_WIDTH.saturating_mul(c).saturating_add(COLORBAR_WIDTH),
        HEIGHT.saturating_add(ROW_HEIGHT.saturating_mul(r - 1)),
    )
}

/// Size of the figure of `spec` [px].
pub fn figure_size(spec: &HeatmapSpec) -> (u32, u32) {
    let (c, r) = panel_grid(spec);
    grid_size(c, r)
}

/// Draw `spec` as a PNG at `path`, with an SVG beside it (see the module docs for the layout).
///
/// Degenerate data are drawn without panicking: all cells without data give grey panels with
/// a "no data" note, constant values get a padded colour range, no panels give a note. Edges
/// that are not finite and strictly increasing, non-positive edges on a log axis, or a panel
/// whose `values` (or `failed`, if not empty) do not have `y_edges.len() - 1` rows of
/// `x_edges.len() - 1` cells are an [`OutputError::Plot`], and nothing is written.
pub fn heatmap(path: &Path, spec: &HeatmapSpec) -> Result<(), OutputError> {
    let plot_error = |message: String| OutputError::Plot {
        path: path.to_path_buf(),
        message,
    };
    let prepared = prepare(spec).map_err(plot_error)?;
    struct F<'a>(&'a HeatmapSpec, &'a Prepared);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_heatmap(root, self.0, self.1)
        }
    }
    write_figure(path, figure_size(spec), &F(spec, &prepared))
}

/// The colour range `spec` is drawn with, in data units (None: no cell has data), or why it
/// cannot be drawn.
pub fn colour_range(spec: &HeatmapSpec) -> Result<Option<(f64, f64)>, String> {
    prepare(spec).map(|p| p.scale.map(|s| (p.unmap(s.0), p.unmap(s.1))))
}

/// Whether `spec` is drawn on a log colour scale, and the colour bar's label as drawn.
pub fn colour_scale(spec: &HeatmapSpec) -> Result<(bool, String), String> {
    prepare(spec).map(|p| (p.log, p.colorbar_label))
}

/// The colour a cell of value `v` gets in `spec` (None: `v` is not finite, or no cell has
/// data), for tests and legends.
pub fn cell_colour(spec: &HeatmapSpec, v: f64) -> Result<Option<RGBColor>, String> {
    let p = prepare(spec)?;
    Ok(v.is_finite().then(|| p.color_of(v)).flatten())
}

/// Cell edges for grid values `values` (cell centres, increasing, all > 0) on a log axis:
/// geometric midpoints between neighbours, the outer edges mirrored (in log space) about the
/// outer values; `value / 1.5` and `value * 1.5` for a single value; empty for no values.
pub fn log_edges(values: &[f64]) -> Vec<f64> {
    match values {
        [] => Vec::new(),
        [v] => vec![v / 1.5, v * 1.5],
        _ => {
            // sqrt(a) * sqrt(b) rather than sqrt(a * b), which can overflow.
            let mids: Vec<f64> = values
                .windows(2)
                .map(|w| w[0].sqrt() * w[1].sqrt())
                .collect();
            let (first, last) = (values[0], values[values.len() - 1]);
            let mut edges = Vec::with_capacity(values.len() + 1);
            edges.push(first * (first / mids[0]));
            edges.extend_from_slice(&mids);
            edges.push(last * (last / mids[mids.len() - 1]));
            edges
        }
    }
}

/// Cell edges for grid values `values` (cell centres, increasing) on a linear axis: arithmetic
/// midpoints between neighbours, the outer edges mirrored about the outer values;
/// `value - 0.5` and `value + 0.5` for a single value; empty for no values.
pub fn linear_edges(values: &[f64]) -> Vec<f64> {
    match values {
        [] => Vec::new(),
        [v] => vec![v - 0.5, v + 0.5],
        _ => {
            // a + (b - a) / 2 rather than (a + b) / 2, which can overflow.
            let mids: Vec<f64> = values
                .windows(2)
                .map(|w| w[0] + (w[1] - w[0]) / 2.0)
                .collect();
            let (first, last) = (values[0], values[values.len() - 1]);
            let mut edges = Vec::with_capacity(values.len() + 1);
            edges.push(first - (mids[0] - first));
            edges.extend_from_slice(&mids);
            edges.push(last + (last - mids[mids.len() - 1]));
            edges
        }
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A linear f64 coordinate with our own tick positions (plotters' `WithKeyPoints` over
/// `RangedCoordf64` has no label formatter, so the mesh cannot be drawn with it).
#[derive(Clone)]
struct Ticked {
    inner: RangedCoordf64,
    ticks: Vec<f64>,
}

impl Ticked {
    fn new(lo: f64, hi: f64, ticks: Vec<f64>) -> Self {
        Ticked {
            inner: (lo..hi).into(),
            ticks,
        }
    }
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// One axis in drawing coordinates (log10 of the data on a log axis).
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    log: bool,
    /// The outer edges, in drawing coordinates.
    lo: f64,
    hi: f64,
    /// Tick positions in drawing coordinates and their labels.
    ticks: Vec<f64>,
    labels: Vec<String>,
}

impl Axis {
    /// The axis of `edges` (`name` for messages), checked: at least two, finite, strictly
    /// increasing, and > 0 on a log axis. Ticks at `at` (those inside the edges) where given,
    /// else at round values.
    fn new(
        name: &str,
        edges: &[f64],
        log: bool,
        target_ticks: usize,
        at: Option<&[f64]>,
    ) -> Result<Axis, String> {
        if edges.len() < 2 {
            return Err(format!(
                "{name}: need at least 2 cell edges, got {}",
                edges.len()
            ));
        }
        if let Some(v) = edges.iter().find(|v| !v.is_finite()) {
            return Err(format!("{name}: edge {v} is not finite"));
        }
        if log {
            if let Some(v) = edges.iter().find(|v| **v <= 0.0) {
                return Err(format!("{name}: edge {v} is not > 0 on a log axis"));
            }
        }
        if let Some(w) = edges.windows(2).find(|w| w[1] <= w[0]) {
            return Err(format!(
                "{name}: edges are not strictly increasing ({} then {})",
                w[0], w[1]
            ));
        }
        let map = |v: f64| if log { v.log10() } else { v };
        let (lo, hi) = (map(edges[0]), map(edges[edges.len() - 1]));
        if !(hi - lo).is_finite() || hi <= lo {
            return Err(format!(
                "{name}: the edges span {} to {}, too wide or too narrow to draw",
                edges[0],
                edges[edges.len() - 1]
            ));
        }
        let given: Option<Vec<f64>> = at.map(|values| {
            values
                .iter()
                .copied()
                .filter(|v| v.is_finite() && (!log || *v > 0.0))
                .filter(|v| (lo..=hi).contains(&map(*v)))
                .collect()
        });
        let (ticks, labels) = match given.filter(|g| !g.is_empty()) {
            Some(values) => {
                let labels = values.iter().map(|&v| compact(v)).collect();
                (values.iter().map(|&v| map(v)).collect(), labels)
            }
            None if log => log_ticks(lo, hi, target_ticks),
            None => {
                let ticks = linear_ticks(lo, hi, target_ticks);
                let labels = format_ticks(&ticks);
                (ticks.iter().map(|t| t.0).collect(), labels)
            }
        };
        Ok(Axis {
            log,
            lo,
            hi,
            ticks,
            labels,
        })
    }

    /// `v` in drawing coordinates.
    fn map(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }

    /// The coordinate spec for plotters: the range with our ticks.
    fn coord(&self) -> Ticked {
        Ticked::new(self.lo, self.hi, self.ticks.clone())
    }

    /// The label of tick `v` (a value plotters hands back from `ticks`).
    fn label(&self, v: f64) -> String {
        match self.ticks.iter().position(|t| *t == v) {
            Some(i) => self.labels[i].clone(),
            None => format_ticks(&[(self.unmap(v), 0.0)]).remove(0),
        }
    }

    fn unmap(&self, v: f64) -> f64 {
        if self.log {
            10f64.powf(v)
        } else {
            v
        }
    }
}

/// What drawing needs besides the spec, checked.
#[derive(Debug, Clone, PartialEq)]
struct Prepared {
    x: Axis,
    y: Axis,
    /// The shared colour range in colour coordinates (log10 of the values on a log scale);
    /// None when no cell has data.
    scale: Option<(f64, f64)>,
    /// A log10 colour scale.
    log: bool,
    /// Colour bar ticks (colour coordinates) and labels.
    scale_ticks: Vec<f64>,
    scale_labels: Vec<String>,
    /// The colour bar's label as drawn (the scale said).
    colorbar_label: String,
    /// Whether any cell has neither a value nor a failure.
    any_missing: bool,
    /// The failures some cell shows, in order.
    failures: Vec<Failure>,
    /// The diverging scale's centre, in colour coordinates, if any.
    diverging: Option<f64>,
    /// Panel grid: columns, rows.
    columns: usize,
    rows: usize,
}

impl Prepared {
    /// `v` in colour coordinates.
    fn map(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }

    fn unmap(&self, t: f64) -> f64 {
        if self.log {
            10f64.powf(t)
        } else {
            t
        }
    }

    /// The colour of value `v` (None: no colour range, or not drawable on a log scale).
    fn color_of(&self, v: f64) -> Option<RGBColor> {
        let t = self.map(v);
        if !t.is_finite() {
            return None;
        }
        self.scale
            .map(|scale| color_at(t, scale, self.diverging.is_some()))
    }
}

/// The value of a cell if it has a finite one.
fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|v| v.is_finite())
}

/// Check `spec` and work out its axes and colour scale.
fn prepare(spec: &HeatmapSpec) -> Result<Prepared, String> {
    let x = Axis::new(
        "x_edges",
        &spec.x_edges,
        spec.x_log,
        6,
        spec.x_ticks.as_deref(),
    )?;
    let y = Axis::new(
        "y_edges",
        &spec.y_edges,
        spec.y_log,
        6,
        spec.y_ticks.as_deref(),
    )?;
    let (nx, ny) = (spec.x_edges.len() - 1, spec.y_edges.len() - 1);
    for panel in &spec.panels {
        let check = |what: &str, rows: Vec<usize>| -> Result<(), String> {
            if rows.len() != ny {
                return Err(format!(
                    "panel {:?}: {} rows of {what} for {ny} y cells",
                    panel.title,
                    rows.len()
                ));
            }
            if let Some((iy, n)) = rows.iter().enumerate().find(|(_, n)| **n != nx) {
                return Err(format!(
                    "panel {:?}: row {iy} of {what} has {n} cells for {nx} x cells",
                    panel.title
                ));
            }
            Ok(())
        };
        check("values", panel.values.iter().map(Vec::len).collect())?;
        if !panel.failed.is_empty() {
            check("failures", panel.failed.iter().map(Vec::len).collect())?;
        }
    }
    let cells = || {
        spec.panels
            .iter()
            .flat_map(|p| p.values.iter().flatten().copied())
    };
    let failure_at = |p: &HeatmapPanel, iy: usize, ix: usize| -> Option<Failure> {
        p.failed.get(iy).and_then(|r| r.get(ix)).copied().flatten()
    };
    let mut any_missing = false;
    let mut failures = Vec::new();
    for p in &spec.panels {
        for (iy, row) in p.values.iter().enumerate() {
            for (ix, v) in row.iter().enumerate() {
                if finite(*v).is_some() {
                    continue;
                }
                match failure_at(p, iy, ix) {
                    Some(f) if !failures.contains(&f) => failures.push(f),
                    Some(_) => {}
                    None => any_missing = true,
                }
            }
        }
    }
    failures.sort();
    let bounds = |values: &mut dyn Iterator<Item = f64>| {
        values.fold(None, |acc: Option<(f64, f64)>, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
    };
    let data = bounds(&mut cells().filter_map(finite));
    let positive = data.is_some_and(|(lo, _)| lo > 0.0) && spec.diverging.is_none_or(|c| c > 0.0);
    let wide = data.is_some_and(|(lo, hi)| hi / lo > 100.0);
    let (log, note) = match spec.color_scale {
        ColorScale::Linear => (false, None),
        ColorScale::Auto => (positive && wide, None),
        ColorScale::Log if positive || data.is_none() => (data.is_some(), None),
        ColorScale::Log => (
            false,
            Some("linear scale: not every value is positive".to_string()),
        ),
    };
    let map = |v: f64| if log { v.log10() } else { v };
    let centre = spec.diverging.map(map);
    let scale = match spec.value_range {
        Some((lo, hi)) if data.is_some() && !log && lo < hi => Some((lo, hi)),
        _ => data.map(|(lo, hi)| {
            let range = (map(lo), map(hi));
            match centre {
                None => padded_scale(range),
                Some(c) => centred_scale(c, range),
            }
        }),
    };
    let (scale_ticks, scale_labels) = match scale {
        Some((lo, hi)) if log => log_ticks(lo, hi, 7),
        Some((lo, hi)) => {
            let ticks = linear_ticks(lo, hi, 7);
            let labels = format_ticks(&ticks);
            (ticks.into_iter().map(|t| t.0).collect(), labels)
        }
        None => (Vec::new(), Vec::new()),
    };
    let colorbar_label = match (&note, log) {
        (Some(n), _) => format!("{} ({n})", spec.colorbar_label),
        (None, true) => format!("{}, log scale", spec.colorbar_label),
        (None, false) => spec.colorbar_label.clone(),
    };
    let (columns, rows) = panel_grid(spec);
    Ok(Prepared {
        x,
        y,
        scale,
        log,
        scale_ticks,
        scale_labels,
        colorbar_label,
        any_missing,
        failures,
        diverging: centre,
        columns,
        rows,
    })
}

/// The colour range for finite data bounds: the bounds, padded when they coincide (by 10 % of
/// the value, or 1 at zero) or when their span overflows (halved towards zero).
fn padded_scale((lo, hi): (f64, f64)) -> (f64, f64) {
    if hi > lo {
        if (hi - lo).is_finite() {
            (lo, hi)
        } else {
            (lo / 2.0, hi / 2.0)
        }
    } else {
        let pad = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        let (a, b) = (lo - pad, hi + pad);
        if a.is_finite() && b.is_finite() {
            (a, b)
        } else {
            (lo - pad / 2.0, hi)
        }
    }
}

/// The colour range symmetric about `centre` that holds `(lo, hi)`: centre -+ the largest
/// distance; centre -+ 1 (or 10 % of a non-zero centre) when every value is the centre.
fn centred_scale(centre: f64, (lo, hi): (f64, f64)) -> (f64, f64) {
    let h = (lo - centre).abs().max((hi - centre).abs());
    let h = if h > 0.0 && h.is_finite() {
        h
    } else if centre == 0.0 {
        1.0
    } else {
        0.1 * centre.abs()
    };
    (centre - h, centre + h)
}

/// The diverging palette (ColorBrewer RdBu, reversed: blue low, red high) at `t` in 0..=1;
/// t = 0.5 is the near-white centre (247, 247, 247).
pub fn diverging_color(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 11] = [
        (5, 48, 97),
        (33, 102, 172),
        (67, 147, 195),
        (146, 197, 222),
        (209, 229, 240),
        (247, 247, 247),
        (253, 219, 199),
        (244, 165, 130),
        (214, 96, 77),
        (178, 24, 43),
        (103, 0, 31),
    ];
    let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Where `v` lies on the colour range `(lo, hi)`, clamped to 0..=1 (0.5 if undefined).
fn scale_fraction(v: f64, (lo, hi): (f64, f64)) -> f64 {
    // Halved so that neither difference can overflow.
    let t = (v / 2.0 - lo / 2.0) / (hi / 2.0 - lo / 2.0);
    if t.is_nan() {
        0.5
    } else {
        t.clamp(0.0, 1.0)
    }
}

/// The colour of `t` (in colour coordinates) on the colour range `scale`: viridis, or the
/// diverging palette.
fn color_at(t: f64, scale: (f64, f64), diverging: bool) -> RGBColor {
    if diverging {
        diverging_color(scale_fraction(t, scale))
    } else {
        ViridisRGB::get_color(scale_fraction(t, scale))
    }
}

/// "Nice" ticks in `lo..=hi`, about `target` of them, at multiples of 1, 2 or 5 times a power
/// of ten: (value, step) pairs. Just the two ends where no such step fits (a span too small or
/// too large for f64).
fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<(f64, f64)> {
    let span = hi - lo;
    let ends = vec![(lo, span), (hi, span)];
    if !(span.is_finite() && span > 0.0) {
        return ends;
    }
    let raw = span / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let Some(step) = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= raw * (1.0 - 1e-9))
    else {
        return ends;
    };
    if !(step.is_finite() && step > 0.0) {
        return ends;
    }
    let eps = 1e-9 * step;
    let (first, last) = (((lo - eps) / step).ceil(), ((hi + eps) / step).floor());
    if !(first.is_finite() && last.is_finite()) || last < first || last - first > 100.0 {
        return ends;
    }
    let mut ticks = Vec::new();
    let mut k = first;
    while k <= last {
        let v = k * step;
        ticks.push((v.clamp(lo, hi), step));
        k += 1.0;
    }
    ticks
}

/// Ticks for a log axis spanning `lo..=hi` decades (log10 values): at decades (every few if
/// there are many) when it spans at least 2 decades, else at 1, 2 and 5 times powers of ten,
/// else (fewer than 3 of those fit) at nice linear steps. Positions (log10) and labels.
fn log_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, Vec<String>) {
    const EPS: f64 = 1e-9;
    let mut ticks: Vec<(f64, f64)> = Vec::new(); // (value, step) of the labels
    if hi - lo >= 2.0 {
        let (first, last) = ((lo - EPS).ceil(), (hi + EPS).floor());
        let count = last - first + 1.0;
        let stride = (count / target.max(1) as f64).ceil().max(1.0);
        let mut d = first;
        while d <= last {
            let v = 10f64.powf(d);
            ticks.push((v, v));
            d += stride;
        }
    } else {
        let mut d = lo.floor() - 1.0;
        while d <= hi.ceil() {
            let step = 10f64.powf(d);
            for m in [1.0, 2.0, 5.0] {
                let v = m * step;
                let lv = v.log10();
                if lv >= lo - EPS && lv <= hi + EPS {
                    ticks.push((v, step));
                }
            }
            d += 1.0;
        }
        if ticks.len() < 3 {
            let linear = linear_ticks(10f64.powf(lo), 10f64.powf(hi), target);
            if linear.len() > ticks.len() && linear.iter().all(|(v, _)| *v > 0.0) {
                ticks = linear;
            }
        }
    }
    let labels = format_ticks(&ticks);
    let positions = ticks.iter().map(|(v, _)| v.log10().clamp(lo, hi)).collect();
    (positions, labels)
}

/// Labels for ticks given as (value, step): as many digits as the step needs, all in
/// scientific notation (like `2e5`, `1.5e-4`) when any tick is at least 1e5 or below 1e-3 in
/// magnitude, else plain (like `100`, `0.05`); never "-0". A step of 0 means "as needed".
fn format_ticks(ticks: &[(f64, f64)]) -> Vec<String> {
    // Rounding noise about zero (far below the step) is zero.
    let ticks: Vec<(f64, f64)> = ticks
        .iter()
        .map(|&(v, step)| {
            if step > 0.0 && v.abs() < 1e-9 * step {
                (0.0, step)
            } else {
                (v, step)
            }
        })
        .collect();
    let scientific = ticks.iter().any(|(v, _)| {
        let a = v.abs();
        a >= 1e5 || (a > 0.0 && a < 1e-3)
    });
    ticks
        .iter()
        .map(|&(v, step)| {
            if v == 0.0 && (scientific || !(step > 0.0 && step.is_finite())) {
                "0".to_string()
            } else if !(step > 0.0 && step.is_finite()) {
                let v = round_significant(v, 6);
                if scientific {
                    format!("{v:e}")
                } else {
                    format!("{v}")
                }
            } else if scientific {
                let digits = (v.abs().log10().floor() - step.log10().floor()).clamp(0.0, 12.0);
                trim_mantissa(&format!("{v:.prec$e}", prec = digits as usize))
            } else {
                // `+ 0.0` turns -0 into 0.
                let decimals = (-(step.log10() + 1e-9).floor()).clamp(0.0, 12.0) as usize;
                format!("{:.decimals$}", v + 0.0)
            }
        })
        .collect()
}

/// `v` rounded to `digits` significant digits.
fn round_significant(v: f64, digits: usize) -> f64 {
    format!("{v:.prec$e}", prec = digits.saturating_sub(1))
        .parse()
        .unwrap_or(v)
}

/// "2.50e5" -> "2.5e5", "2.00e5" -> "2e5".
fn trim_mantissa(text: &str) -> String {
    match text.split_once('e') {
        Some((mantissa, exponent)) if mantissa.contains('.') => {
            let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
            format!("{mantissa}e{exponent}")
        }
        _ => text.to_string(),
    }
}

/// Text style of `size` px, anchored at its centre.
fn centered(size: u32, color: &RGBColor) -> TextStyle<'static> {
    (FONT, size)
        .into_font()
        .color(color)
        .pos(Pos::new(HPos::Center, VPos::Center))
}

/// `v` in few characters: four significant digits at most, trailing zeros dropped, e-notation
/// for large and small magnitudes (`0.005`, `40`, `1e8`, `2.5e-4`).
pub fn compact(v: f64) -> String {
    let r: f64 = format!("{v:.3e}").parse().unwrap_or(v);
    let a = r.abs();
    if r != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{r:e}")
    } else {
        format!("{}", r + 0.0)
    }
}

/// A cell value as printed in its cell: three significant digits, scientific notation for
/// very large or small magnitudes.
pub fn format_cell_value(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        trim_mantissa(&format!("{v:.2e}"))
    } else {
        let decimals = (2 - a.log10().floor() as i32).clamp(0, 5) as usize;
        format!("{v:.decimals$}")
    }
}

/// Black or white, whichever reads better on `background`.
fn text_color_on(background: RGBColor) -> RGBColor {
    let RGBColor(r, g, b) = background;
    let luminance = 0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64;
    if luminance > 140.0 {
        BLACK
    } else {
        WHITE
    }
}

/// The lines and font size [px] of a figure title that fits in `max_width` px: one line at
/// 26 px down to 18 px, else two lines broken at the comma nearest the middle, down to 14 px.
fn fit_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    max_width: u32,
) -> (Vec<String>, u32) {
    let width = |text: &str, size: u32| {
        root.estimate_text_size(text, &TextStyle::from((FONT, size).into_font()))
            .map_or(0, |(w, _)| w)
    };
    if title.is_empty() {
        return (Vec::new(), 26);
    }
    for size in [26, 24, 22, 20, 18] {
        if width(title, size) <= max_width {
            return (vec![title.to_string()], size);
        }
    }
    let middle = title.len() / 2;
    let split = title
        .match_indices(", ")
        .map(|(i, _)| i)
        .min_by_key(|i| i.abs_diff(middle));
    let lines = match split {
        Some(i) => vec![title[..i + 1].to_string(), title[i + 2..].to_string()],
        None => vec![title.to_string()],
    };
    for size in [22, 20, 18, 16] {
        if lines.iter().all(|l| width(l, size) <= max_width) {
            return (lines, size);
        }
    }
    (lines, 14)
}

/// Draw the whole figure on `root` (sized by [`figure_size`]).
fn draw_heatmap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &HeatmapSpec,
    prepared: &Prepared,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (width, _) = root.dim_in_pixel();
    let (lines, size) = fit_title(root, &spec.title, width.saturating_sub(20));
    let line_height = (size as f64 * 1.25).ceil() as i32;
    for (k, line) in lines.iter().enumerate() {
        root.draw(&Text::new(
            line.as_str(),
            (
                width as i32 / 2,
                8 + line_height * k as i32 + line_height / 2,
            ),
            centered(size, &BLACK),
        ))?;
    }
    let top = 8 + line_height * lines.len().max(1) as i32 + 4;
    let body = root.margin(top as u32, 0, 0, 0);
    let (w, _) = body.dim_in_pixel();
    let (panels_area, bar_area) = body.split_horizontally(w.saturating_sub(COLORBAR_WIDTH));

    // The pixel rows of the plotting areas, to line the colour bar up with them.
    let mut plot_rows: Option<std::ops::Range<i32>> = None;
    if spec.panels.is_empty() {
        let (pw, ph) = panels_area.dim_in_pixel();
        panels_area.draw(&Text::new(
            "no panels",
            (pw as i32 / 2, ph as i32 / 2),
            centered(28, &GREY_700),
        ))?;
    }
    let areas = panels_area.split_evenly((prepared.rows, prepared.columns));
    if spec.row_scales && prepared.rows > 1 {
        // Each row of panels on its own scale, its bar beside it.
        let bars = bar_area.split_evenly((prepared.rows, 1));
        for (r, bar) in bars.iter().enumerate() {
            let first = r * prepared.columns;
            let last = ((r + 1) * prepared.columns).min(spec.panels.len());
            if first >= last {
                break;
            }
            let row_spec = HeatmapSpec {
                panels: spec.panels[first..last].to_vec(),
                ..spec.clone()
            };
            let row_prepared = match prepare(&row_spec) {
                Ok(p) => Prepared {
                    rows: prepared.rows,
                    columns: prepared.columns,
                    ..p
                },
                Err(_) => prepared.clone(),
            };
            let mut row_plot: Option<std::ops::Range<i32>> = None;
            for (area, panel) in areas[first..last].iter().zip(&spec.panels[first..last]) {
                let rows = draw_panel(area, spec, panel, &row_prepared)?;
                row_plot = Some(match row_plot {
                    None => rows,
                    Some(p) => p.start.min(rows.start)..p.end.max(rows.end),
                });
            }
            draw_colorbar(bar, spec, &row_prepared, row_plot)?;
        }
        return Ok(());
    }
    for (area, panel) in areas.iter().zip(&spec.panels) {
        let rows = draw_panel(area, spec, panel, prepared)?;
        plot_rows = Some(match plot_rows {
            None => rows,
            Some(r) => r.start.min(rows.start)..r.end.max(rows.end),
        });
    }
    draw_colorbar(&bar_area, spec, prepared, plot_rows)
}

/// Draw one panel on `area`; returns the absolute pixel rows of its plotting area.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    spec: &HeatmapSpec,
    panel: &HeatmapPanel,
    prepared: &Prepared,
) -> Result<std::ops::Range<i32>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (x, y) = (&prepared.x, &prepared.y);
    let title = if panel.title.is_empty() {
        " "
    } else {
        &panel.title
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 22))
        .margin(15)
        .margin_right(30)
        .x_label_area_size(60)
        .y_label_area_size(85)
        .build_cartesian_2d(x.coord(), y.coord())?;
    let x_label = |v: &f64| x.label(*v);
    let y_label = |v: &f64| y.label(*v);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .x_desc(spec.x_label.as_str())
        .y_desc(spec.y_label.as_str())
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 20))
        .draw()?;

    let xe: Vec<f64> = spec.x_edges.iter().map(|v| x.map(*v)).collect();
    let ye: Vec<f64> = spec.y_edges.iter().map(|v| y.map(*v)).collect();
    let failed = |iy: usize, ix: usize| {
        panel
            .failed
            .get(iy)
            .and_then(|r| r.get(ix))
            .copied()
            .flatten()
    };
    let colour = |iy: usize, ix: usize, v: Option<f64>| match finite(v) {
        Some(v) => prepared.color_of(v).unwrap_or(MISSING),
        None => failed(iy, ix).map_or(MISSING, Failure::color),
    };
    let cells = panel.values.iter().enumerate().flat_map(|(iy, row)| {
        let (xe, ye) = (&xe, &ye);
        row.iter().enumerate().map(move |(ix, v)| {
            Rectangle::new(
                [(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])],
                colour(iy, ix, *v).filled(),
            )
        })
    });
    chart.draw_series(cells)?;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(x.lo, y.lo), (x.hi, y.hi)],
        BLACK.stroke_width(1),
    )))?;

    if spec.cell_values {
        // At the sampled value where the ticks give one per cell (grid axes), else mid-cell.
        let centres = |edges: &[f64], ticks: &Option<Vec<f64>>, axis: &Axis| -> Vec<f64> {
            match ticks {
                Some(t) if t.len() + 1 == edges.len() => t.iter().map(|v| axis.map(*v)).collect(),
                _ => edges.windows(2).map(|w| (w[0] + w[1]) / 2.0).collect(),
            }
        };
        let (cx, cy) = (
            centres(&xe, &spec.x_ticks, x),
            centres(&ye, &spec.y_ticks, y),
        );
        for (iy, row) in panel.values.iter().enumerate() {
            for (ix, v) in row.iter().enumerate() {
                let Some(v) = finite(*v) else { continue };
                let (x0, y0) = chart.backend_coord(&(xe[ix], ye[iy]));
                let (x1, y1) = chart.backend_coord(&(xe[ix + 1], ye[iy + 1]));
                let (px, py) = chart.backend_coord(&(cx[ix], cy[iy]));
                let (cw, ch) = ((x1 - x0).abs(), (y1 - y0).abs());
                let text = format_cell_value(v);
                let size = (ch as f64 * 0.4)
                    .min(cw as f64 * 0.9 / (0.6 * text.chars().count() as f64))
                    .min(18.0);
                if size < 8.0 {
                    continue;
                }
                let style = (FONT, size as u32)
                    .into_font()
                    .color(&text_color_on(colour(iy, ix, Some(v))))
                    .pos(Pos::new(HPos::Center, VPos::Center));
                area.draw(&Text::new(
                    text,
                    (px - area.get_base_pixel().0, py - area.get_base_pixel().1),
                    style,
                ))?;
            }
        }
    }

    if let Some(m) = &spec.marker {
        let (mx, my) = (x.map(m.x), y.map(m.y));
        if mx.is_finite()
            && my.is_finite()
            && (x.lo..=x.hi).contains(&mx)
            && (y.lo..=y.hi).contains(&my)
        {
            chart.draw_series([
                Circle::new((mx, my), 11, BLACK.stroke_width(1)),
                Circle::new((mx, my), 9, MARKER_COLOR.stroke_width(4)),
                Circle::new((mx, my), 6, BLACK.stroke_width(1)),
            ])?;
        }
    }

    let plotting = chart.plotting_area();
    let any_value = panel.values.iter().flatten().any(|v| finite(*v).is_some());
    let any_failed = panel.failed.iter().flatten().any(Option::is_some);
    if !any_value && !any_failed {
        let (pw, ph) = plotting.dim_in_pixel();
        plotting.strip_coord_spec().draw(&Text::new(
            "no data",
            (pw as i32 / 2, ph as i32 / 2),
            centered(26, &GREY_700),
        ))?;
    }
    Ok(plotting.get_pixel_range().1)
}

/// The legend entries under the colour bar: what each colour outside the scale means.
fn legend_entries(spec: &HeatmapSpec, prepared: &Prepared) -> Vec<(RGBColor, String, bool)> {
    let mut entries = Vec::new();
    if prepared.any_missing {
        entries.push((MISSING, "no data".to_string(), false));
    }
    for f in &prepared.failures {
        entries.push((f.color(), f.name().to_string(), false));
    }
    if let Some(m) = &spec.marker {
        entries.push((MARKER_COLOR, m.label.clone(), true));
    }
    entries
}

/// Draw the colour bar on `area`, its gradient spanning the absolute pixel rows `rows` (those
/// of the panels) less the room of the legend, with ticks, the label and the legend.
fn draw_colorbar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    spec: &HeatmapSpec,
    prepared: &Prepared,
    rows: Option<std::ops::Range<i32>>,
) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let top0 = area.get_base_pixel().1;
    let rows = rows.unwrap_or(top0 + 60..top0 + h as i32 - 75);
    let entries = legend_entries(spec, prepared);
    let legend_height = LEGEND_ROW * entries.len() as i32 + 20;
    let top = (rows.start - top0).max(0);
    let below = (top0 + h as i32 - rows.end).max(0);
    // Raise the bar's bottom where the legend needs more room than there is below it.
    let bottom = below.max(legend_height).min(h as i32 - top - 40);
    let label_strip = 50;
    let (lo, hi) = prepared.scale.unwrap_or((0.0, 1.0));
    let key_points = prepared.scale_ticks.clone();
    let mut chart = ChartBuilder::on(area)
        .margin_top(top)
        .margin_bottom(bottom)
        .margin_left(15)
        .margin_right(label_strip)
        .x_label_area_size(0)
        .y_label_area_size(0)
        .right_y_label_area_size(85)
        .build_cartesian_2d(0.0..1.0, Ticked::new(lo, hi, key_points))?;
    let labels = |v: &f64| {
        prepared
            .scale_ticks
            .iter()
            .position(|t| t == v)
            .map(|i| prepared.scale_labels[i].clone())
            .unwrap_or_default()
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&labels)
        .label_style((FONT, 16))
        .draw()?;
    match prepared.scale {
        Some(scale) => {
            let step = (hi - lo) / COLORBAR_STEPS as f64;
            chart.draw_series((0..COLORBAR_STEPS).map(|i| {
                let y0 = lo + step * i as f64;
                let color = color_at(y0 + step / 2.0, scale, prepared.diverging.is_some());
                Rectangle::new([(0.0, y0), (1.0, y0 + step)], color.filled())
            }))?;
        }
        None => {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(0.0, lo), (1.0, hi)],
                MISSING.filled(),
            )))?;
        }
    }
    chart.draw_series(std::iter::once(Rectangle::new(
        [(0.0, lo), (1.0, hi)],
        BLACK.stroke_width(1),
    )))?;

    let middle = top + (h as i32 - top - bottom) / 2;
    let label_style = (FONT, 20)
        .into_font()
        .transform(FontTransform::Rotate270)
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(
        prepared.colorbar_label.as_str(),
        (w as i32 - label_strip / 2, middle),
        label_style,
    ))?;

    let left = (15, 33);
    for (k, (color, text, ring)) in entries.iter().enumerate() {
        let y = h as i32 - bottom + 20 + LEGEND_ROW * k as i32;
        if *ring {
            let c = ((left.0 + left.1) / 2, y);
            area.draw(&Circle::new(c, 9, MARKER_COLOR.stroke_width(4)))?;
            area.draw(&Circle::new(c, 11, BLACK.stroke_width(1)))?;
        } else {
            area.draw(&Rectangle::new(
                [(left.0, y - 9), (left.1, y + 9)],
                color.filled(),
            ))?;
            area.draw(&Rectangle::new(
                [(left.0, y - 9), (left.1, y + 9)],
                BLACK.stroke_width(1),
            ))?;
        }
        area.draw(&Text::new(
            text.as_str(),
            (left.1 + 7, y),
            (FONT, 16)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::plots::{register_font, temp_path};
    use std::path::PathBuf;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

    fn test_dir(name: &str) -> PathBuf {
        crate::output::test_dir(&format!("heatmap-{name}"))
    }

    /// A spec on a log x (1e2..1e5) and linear y (0..1) grid of nx by ny cells.
    fn spec(nx: usize, ny: usize, panels: Vec<HeatmapPanel>) -> HeatmapSpec {
        let xs: Vec<f64> = (0..nx)
            .map(|i| 100.0 * 1000f64.powf(i as f64 / (nx.max(2) - 1) as f64))
            .collect();
        let ys: Vec<f64> = (0..ny).map(|i| i as f64 / (ny.max(2) - 1) as f64).collect();
        HeatmapSpec {
            title: "peak_contact_force_N (mean over 4 samples per cell)".into(),
            x_label: "slider.stiffness [N/m]".into(),
            y_label: "slider.damping ratio [-]".into(),
            x_edges: log_edges(&xs),
            y_edges: linear_edges(&ys),
            x_log: true,
            y_log: false,
            colorbar_label: "peak contact force [N]".into(),
            panels,
            diverging: None,
            color_scale: ColorScale::Linear,
            ..HeatmapSpec::default()
        }
    }

    /// A smooth field with a few holes (None, NaN, inf) when `holes`.
    fn field(nx: usize, ny: usize, phase: f64, holes: bool) -> Vec<Vec<Option<f64>>> {
        (0..ny)
            .map(|iy| {
                (0..nx)
                    .map(|ix| {
                        let v = 50.0
                            + 40.0 * ((ix as f64 * 0.2 + phase).sin() * (iy as f64 * 0.15).cos());
                        match (holes, (ix * 7 + iy * 3) % 41) {
                            (true, 0) => None,
                            (true, 1) => Some(f64::NAN),
                            (true, 2) => Some(f64::INFINITY),
                            _ => Some(v),
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Draw `spec` into a memory buffer; the buffer's number of distinct colours.
    fn render(spec: &HeatmapSpec) -> usize {
        register_font().unwrap();
        let prepared = prepare(spec).unwrap();
        let (w, h) = figure_size(spec);
        let mut buffer = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
            assert_eq!(root.dim_in_pixel(), (w, h));
            draw_heatmap(&root, spec, &prepared).unwrap();
            root.present().unwrap();
        }
        assert_eq!(buffer.len(), (w * h * 3) as usize);
        let distinct: std::collections::HashSet<&[u8]> = buffer.chunks_exact(3).collect();
        distinct.len()
    }

    /// Write `spec` to `dir/name.png` and check the file.
    fn write(dir: &Path, name: &str, spec: &HeatmapSpec) {
        let path = dir.join(format!("{name}.png"));
        heatmap(&path, spec).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes[..8], PNG_SIGNATURE, "{name}");
        assert!(!temp_path(&path).exists(), "{name}");
    }

    #[test]
    fn heatmap_two_panels_log_x() {
        let dir = test_dir("two");
        let spec = spec(
            32,
            32,
            vec![
                HeatmapPanel {
                    title: "model_based".into(),
                    values: field(32, 32, 0.0, true),
                    ..HeatmapPanel::default()
                },
                HeatmapPanel {
                    title: "prismatic".into(),
                    values: field(32, 32, 1.0, false),
                    ..HeatmapPanel::default()
                },
            ],
        );
        assert_eq!(heatmap_size(2), (2 * PANEL_WIDTH + COLORBAR_WIDTH, HEIGHT));
        write(&dir, "two", &spec);
        let bytes = std::fs::read(dir.join("two.png")).unwrap();
        assert!(bytes.len() > 10_000, "only {} bytes", bytes.len());
        let colours = render(&spec);
        assert!(colours > 50, "only {colours} colours");

        let prepared = prepare(&spec).unwrap();
        assert!(prepared.any_missing);
        let (lo, hi) = prepared.scale.unwrap();
        assert!(lo >= 10.0 && hi <= 90.0 && hi > lo, "{lo} {hi}");
        // The x axis spans 3+ decades: ticks at decades.
        assert_eq!(prepared.x.labels, ["1e2", "1e3", "1e4", "1e5"]);
        for (t, l) in prepared.x.ticks.iter().zip(&prepared.x.labels) {
            assert_eq!(prepared.x.label(*t), *l);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_row_of_panels_on_its_own_scale_gets_its_own_colour_bar() {
        let dir = test_dir("row-scales");
        let panel = |title: &str, scale: f64| HeatmapPanel {
            title: title.into(),
            values: field(4, 4, 0.0, false)
                .into_iter()
                .map(|row| row.into_iter().map(|v| v.map(|v| v * scale)).collect())
                .collect(),
            ..HeatmapPanel::default()
        };
        // Two rows of two panels: the second row's values 1000 times the first's.
        let mut spec = spec(
            4,
            4,
            vec![
                panel("a, small", 1.0),
                panel("b, small", 1.0),
                panel("a, large", 1000.0),
                panel("b, large", 1000.0),
            ],
        );
        spec.columns = 2;
        let bars = |spec: &HeatmapSpec, name: &str| {
            write(&dir, name, spec);
            let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
            svg.matches("peak contact force [N]").count()
        };
        assert_eq!(bars(&spec, "shared"), 1);
        spec.row_scales = true;
        assert_eq!(bars(&spec, "per-row"), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn degenerate_heatmaps_do_not_panic() {
        let dir = test_dir("degenerate");
        let panel = |title: &str, values: Vec<Vec<Option<f64>>>| HeatmapPanel {
            title: title.into(),
            values,
            ..HeatmapPanel::default()
        };
        let cases = [
            (
                "all_none",
                spec(4, 3, vec![panel("a", vec![vec![None; 4]; 3])]),
            ),
            (
                "all_nan",
                spec(
                    4,
                    3,
                    vec![
                        panel("a", vec![vec![Some(f64::NAN); 4]; 3]),
                        panel("b", vec![vec![Some(f64::NEG_INFINITY); 4]; 3]),
                    ],
                ),
            ),
            (
                "one_cell",
                spec(1, 1, vec![panel("a", vec![vec![Some(2.0)]])]),
            ),
            (
                "constant",
                spec(5, 5, vec![panel("a", vec![vec![Some(7.0); 5]; 5]); 3]),
            ),
            (
                "zeros",
                spec(5, 2, vec![panel("", vec![vec![Some(0.0); 5]; 2])]),
            ),
            (
                "row",
                spec(
                    6,
                    1,
                    vec![panel(
                        "a",
                        vec![vec![
                            Some(1.0),
                            None,
                            Some(2.0),
                            Some(3.0),
                            Some(-1.0),
                            Some(1e9),
                        ]],
                    )],
                ),
            ),
            (
                "column",
                spec(
                    1,
                    6,
                    vec![panel(
                        "a",
                        vec![
                            vec![Some(1.0)],
                            vec![None],
                            vec![Some(2.0)],
                            vec![Some(3.0)],
                            vec![Some(4.0)],
                            vec![Some(5.0)],
                        ],
                    )],
                ),
            ),
            (
                "huge",
                spec(
                    2,
                    1,
                    vec![panel("a", vec![vec![Some(-f64::MAX), Some(f64::MAX)]])],
                ),
            ),
            ("no_panels", spec(3, 3, vec![])),
        ];
        for (name, spec) in &cases {
            write(&dir, name, spec);
            assert!(render(spec) > 2, "{name}");
        }
        let one = prepare(&cases[2].1).unwrap();
        assert_eq!(one.scale, Some((1.8, 2.2)));
        assert!(!one.any_missing);
        assert_eq!(prepare(&cases[0].1).unwrap().scale, None);
        assert_eq!(prepare(&cases[4].1).unwrap().scale, Some((-1.0, 1.0)));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn invalid_edges_are_errors() {
        let dir = test_dir("invalid");
        let good = spec(
            3,
            2,
            vec![HeatmapPanel {
                title: "a".into(),
                values: vec![vec![Some(1.0); 3]; 2],
                ..HeatmapPanel::default()
            }],
        );
        let mut cases = Vec::new();
        let mut s = good.clone();
        s.x_edges[0] = 0.0; // not > 0 on the log x axis
        cases.push(s);
        let mut s = good.clone();
        s.x_edges[0] = -10.0;
        cases.push(s);
        let mut s = good.clone();
        s.x_edges[2] = s.x_edges[1]; // not increasing
        cases.push(s);
        let mut s = good.clone();
        s.y_edges.reverse();
        cases.push(s);
        let mut s = good.clone();
        s.y_edges[1] = f64::NAN;
        cases.push(s);
        let mut s = good.clone();
        s.y_log = true; // y edges start below 0
        cases.push(s);
        let mut s = good.clone();
        s.x_edges.truncate(1);
        cases.push(s);
        let mut s = good.clone();
        s.panels[0].values[1].pop(); // ragged
        cases.push(s);
        let mut s = good.clone();
        s.panels[0].values.pop(); // too few rows
        cases.push(s);
        let mut s = good.clone();
        s.y_edges = vec![-f64::MAX, 0.0, f64::MAX]; // span overflows
        cases.push(s);
        for (i, s) in cases.iter().enumerate() {
            let path = dir.join(format!("bad{i}.png"));
            match heatmap(&path, s) {
                Err(OutputError::Plot { message, .. }) => assert!(!message.is_empty()),
                other => panic!("case {i}: {other:?}"),
            }
            assert!(!path.exists() && !temp_path(&path).exists(), "case {i}");
        }
        write(&dir, "good", &good);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0))
    }

    #[test]
    fn edges_from_grid_values() {
        assert!(linear_edges(&[]).is_empty());
        assert!(log_edges(&[]).is_empty());
        assert_eq!(linear_edges(&[2.0]), [1.5, 2.5]);
        assert!(close(&log_edges(&[3.0]), &[2.0, 4.5]));
        assert!(close(
            &linear_edges(&[0.0, 1.0, 3.0]),
            &[-0.5, 0.5, 2.0, 4.0]
        ));
        assert!(close(
            &log_edges(&[1.0, 100.0, 10000.0]),
            &[0.1, 10.0, 1000.0, 100000.0]
        ));
        assert!(close(&log_edges(&[1.0, 4.0]), &[0.5, 2.0, 8.0]));
        // Edges bracket each value and are increasing.
        let values = [1e3, 2e3, 5e3, 1e4, 3e4];
        let edges = log_edges(&values);
        for (i, v) in values.iter().enumerate() {
            assert!(edges[i] < *v && *v < edges[i + 1]);
        }
        assert!(prepare_axis_ok(&edges, true));
        assert_eq!(
            linear_edges(&[f64::MAX / 2.0, f64::MAX])[1],
            0.75 * f64::MAX
        );
    }

    fn prepare_axis_ok(edges: &[f64], log: bool) -> bool {
        Axis::new("x", edges, log, 6, None).is_ok()
    }

    #[test]
    fn ticks() {
        // Decades over 3 decades; 1-2-5 below 2 decades; linear within one.
        let (t, l) = log_ticks(2.0, 5.0, 6);
        assert!(close(&t, &[2.0, 3.0, 4.0, 5.0]));
        assert_eq!(l, ["1e2", "1e3", "1e4", "1e5"]);
        let (_, l) = log_ticks(-0.2, 3.2, 6);
        assert_eq!(l, ["1", "10", "100", "1000"]);
        let (_, l) = log_ticks(-0.5, 1.2, 6);
        assert_eq!(l, ["0.5", "1", "2", "5", "10"]);
        let (_, l) = log_ticks(2.0, 2.3, 6);
        assert_eq!(l, ["100", "120", "140", "160", "180"]);
        // Many decades: every few.
        let (t, l) = log_ticks(-12.0, 12.0, 6);
        assert!(t.len() <= 7 && t.len() >= 4, "{l:?}");
        assert_eq!(l[0], "1e-12");
        // Linear ticks and labels.
        let ticks = linear_ticks(-0.1, 1.0, 6);
        assert_eq!(
            format_ticks(&ticks),
            ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]
        );
        let ticks = linear_ticks(0.0, 250000.0, 6);
        assert_eq!(
            format_ticks(&ticks),
            ["0", "5e4", "1e5", "1.5e5", "2e5", "2.5e5"]
        );
        assert_eq!(format_ticks(&[(-1e-17, 0.1), (0.1, 0.1)]), ["0.0", "0.1"]);
        assert_eq!(format_ticks(&[(-0.0, 1.0), (5.0, 1.0)]), ["0", "5"]);
        assert_eq!(linear_ticks(0.0, f64::INFINITY, 6).len(), 2);
        assert_eq!(linear_ticks(1.0, 1.0 + 1e-300, 6).len(), 2);
        assert_eq!(trim_mantissa("2.50e5"), "2.5e5");
        assert_eq!(trim_mantissa("2e5"), "2e5");
        // The colour range and fractions.
        assert_eq!(padded_scale((2.0, 2.0)), (1.8, 2.2));
        assert_eq!(scale_fraction(5.0, (0.0, 10.0)), 0.5);
        assert_eq!(scale_fraction(-5.0, (0.0, 10.0)), 0.0);
        assert_eq!(scale_fraction(f64::MAX, (-f64::MAX, f64::MAX)), 1.0);
        assert_eq!(color_at(0.0, (0.0, 1.0), false), RGBColor(68, 1, 84));
        assert_eq!(color_at(1.0, (0.0, 1.0), false), RGBColor(254, 232, 37));
        // The diverging scale: symmetric about its centre, near-white there.
        assert_eq!(centred_scale(0.0, (-1.0, 3.0)), (-3.0, 3.0));
        assert_eq!(centred_scale(1.0, (1.0, 1.0)), (0.9, 1.1));
        assert_eq!(centred_scale(0.0, (0.0, 0.0)), (-1.0, 1.0));
        assert_eq!(color_at(0.0, (-3.0, 3.0), true), RGBColor(247, 247, 247));
        assert_eq!(diverging_color(0.0), RGBColor(5, 48, 97));
        assert_eq!(diverging_color(1.0), RGBColor(103, 0, 31));
    }
}
