//! PNG figures of trace histories, after the paper's figures: revolute joint torques (Figure 4),
//! contact force (Figure 5) and base angular rates. Drawn with plotters' bitmap backend and the
//! embedded DejaVu Sans font (registered once, so no system fonts are needed). Panels of the
//! same quantity share their axes, the intervals in contact (penetration > 0) are shaded, and
//! legends stand in a strip beside the axes so that they cover no curve. Degenerate data
//! are drawn without panicking: an empty or constant series gets a padded axis range, and
//! non-finite samples are skipped (the line breaks there). Every figure of the engine is
//! written twice by [`write_figure`]: a PNG and, beside it, an SVG of the same drawing (for
//! papers), each under a temporary name and renamed into place.

use super::parquet::OutputError;
use crate::sim::trace::{Trace, TraceRow};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::full_palette::{GREEN_700, GREY_600};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Size of the side-by-side figures (joint torques, base rates) [px].
pub const PANELS_SIZE: (u32, u32) = (1600, 700);
/// Size of the contact force figure [px].
pub const SINGLE_SIZE: (u32, u32) = (1000, 600);

/// The family name plotters looks up for `"sans-serif"` text.
const FONT: &str = "sans-serif";

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Revolute joint torques vs time, one panel per trace side by side (like the paper's
/// Figure 4): a coloured line and legend entry per joint, the label as panel title. All panels
/// share one time axis and one symmetric y range (from the largest finite |torque| of all
/// traces), so controllers compare at a glance; each trace's contact intervals are shaded and
/// the legend stands beside the axes, never over a curve.
pub fn joint_torques(path: &Path, traces: &[(&str, &Trace)]) -> Result<(), OutputError> {
    struct F<'a>(&'a [(&'a str, &'a Trace)]);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_joint_torques(root, self.0)
        }
    }
    write_figure(path, PANELS_SIZE, &F(traces))
}

/// Contact force magnitude vs time, one line per trace on one axes with a legend (like the
/// paper's Figure 5). The y range runs from 0 (or the smallest value, if negative) to the
/// largest finite force; each trace's contact intervals are shaded in its colour.
pub fn contact_force(path: &Path, traces: &[(&str, &Trace)]) -> Result<(), OutputError> {
    struct F<'a>(&'a [(&'a str, &'a Trace)]);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_contact_force(root, self.0)
        }
    }
    write_figure(path, SINGLE_SIZE, &F(traces))
}

/// Base angular rate components x, y, z in I [deg/s] vs time, one panel per trace side by
/// side, on one time axis and one symmetric y range, contact intervals shaded.
pub fn base_rates(path: &Path, traces: &[(&str, &Trace)]) -> Result<(), OutputError> {
    struct F<'a>(&'a [(&'a str, &'a Trace)]);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_base_rates(root, self.0)
        }
    }
    write_figure(path, PANELS_SIZE, &F(traces))
}

/// The compliant stage vs time, one panel per trace side by side: the slider's position [mm]
/// (its stroke used: extended, softened, pushed in by the contact, held after the capture), on
/// one time axis and one y range, contact intervals shaded, the schedule's phases and the
/// capture marked.
pub fn slider(path: &Path, traces: &[(&str, &Trace)]) -> Result<(), OutputError> {
    struct F<'a>(&'a [(&'a str, &'a Trace)]);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            slider_panels(root, self.0).map(|_| ())
        }
    }
    write_figure(path, PANELS_SIZE, &F(traces))
}

/// The slider panels (see [`slider`]).
fn slider_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> GeometryResult<DB> {
    root.fill(&WHITE)?;
    let panels = split_panels(root, traces.len())?;
    let color = BLUE.to_rgba();
    let entries = vec![
        LegendEntry::line("λ (slider)".to_string(), color),
        LegendEntry::shade("contact", contact_shade()),
    ];
    let y = padded_range(
        finite_bounds(
            traces
                .iter()
                .flat_map(|(_, t)| t.rows.iter().map(|r| 1e3 * r.slider_position)),
        ),
        (-1.0, 1.0),
        0.05,
    );
    let x = shared_time_range(traces);
    let mut geometry = Vec::new();
    for (panel, (label, trace)) in panels.iter().zip(traces) {
        let (axes, strip) = split_legend(panel, &entries);
        let mut chart = panel_chart(&axes, label, x, y, "slider position [mm]")?;
        shade_contact(&mut chart, trace, y, contact_shade())?;
        mark_events(&mut chart, trace, y)?;
        let points = trace.rows.iter().map(|r| (r.time, 1e3 * r.slider_position));
        draw_line(&mut chart, points, color)?;
        draw_legend(&strip, &entries)?;
        geometry.push(panel_geometry(&chart, x, y));
    }
    Ok(geometry)
}

/// Register the embedded DejaVu Sans as plotters' `"sans-serif"` family, once per process.
pub(crate) fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font could not be loaded".to_string())
        })
        .clone()
}

/// The temporary name a figure is drawn under before the rename (the bitmap backend picks the
/// image format from the extension, so it must stay `.png`).
pub(crate) fn temp_path(path: &Path) -> PathBuf {
    path.with_extension("tmp.png")
}

/// A figure that draws the same way on any plotters backend (the bitmap for PNG, SVG).
pub(crate) trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// The SVG written beside the PNG figure `png`: the same name with `.svg`.
pub fn svg_path(png: &Path) -> PathBuf {
    png.with_extension("svg")
}

/// The files a figure at `png` is written to (its PNG and its SVG), as names relative to the
/// figure's folder joined to `prefix` (e.g. `heatmaps/`): for the list of a folder's outputs.
pub fn figure_files(prefix: &str, png: &str) -> [String; 2] {
    let svg = svg_path(Path::new(png));
    [
        format!("{prefix}{png}"),
        format!("{prefix}{}", svg.display()),
    ]
}

/// Draw `figure` at `size` as the PNG `path` and as the SVG beside it ([`svg_path`]), each
/// under a temporary name, then renamed into place; nothing is left behind on failure.
pub(crate) fn write_figure(
    path: &Path,
    size: (u32, u32),
    figure: &impl Figure,
) -> Result<(), OutputError> {
    write_png(path, size, |root| figure.draw(root))?;
    write_svg(&svg_path(path), size, |root| figure.draw(root))
}

/// Draw a figure with `draw` onto a `size` SVG document saved at a temporary name, then rename
/// it to `path`. The temporary file is removed when any step fails.
pub(crate) fn write_svg<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), OutputError>
where
    F: for<'b> FnOnce(&DrawingArea<SVGBackend<'b>, Shift>) -> DrawResult<SVGBackend<'b>>,
{
    let plot_error = |message: String| OutputError::Plot {
        path: path.to_path_buf(),
        message,
    };
    register_font().map_err(plot_error)?;
    let tmp = path.with_extension("tmp.svg");
    let result = (|| {
        let root = SVGBackend::new(&tmp, size).into_drawing_area();
        draw(&root).map_err(|e| plot_error(e.to_string()))?;
        root.present().map_err(|e| plot_error(e.to_string()))?;
        drop(root);
        std::fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Draw a figure with `draw` onto a `size` bitmap saved at the temporary name, then rename it
/// to `path`. The temporary file is removed when any step fails.
pub(crate) fn write_png<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), OutputError>
where
    F: for<'b> FnOnce(&DrawingArea<BitMapBackend<'b>, Shift>) -> DrawResult<BitMapBackend<'b>>,
{
    let plot_error = |message: String| OutputError::Plot {
        path: path.to_path_buf(),
        message,
    };
    register_font().map_err(plot_error)?;
    let tmp = temp_path(path);
    let result = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        draw(&root).map_err(|e| plot_error(e.to_string()))?;
        root.present().map_err(|e| plot_error(e.to_string()))?;
        drop(root);
        std::fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Where one panel's data went: the plotting area in pixels and the value ranges it shows
/// (for the tests, which check scales, legends and shading on the decoded drawing).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PanelGeometry {
    /// Pixel columns and rows of the plotting area (inside the axes).
    pub pixels: (std::ops::Range<i32>, std::ops::Range<i32>),
    /// Time range [s].
    pub x: (f64, f64),
    /// Value range of the y axis.
    pub y: (f64, f64),
}

type GeometryResult<DB> =
    Result<Vec<PanelGeometry>, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Shade of the contact intervals on the panels of one trace.
fn contact_shade() -> RGBAColor {
    BLACK.mix(0.1)
}

/// The time axis shared by the panels of `traces`: their first to last finite sample time.
fn shared_time_range(traces: &[(&str, &Trace)]) -> (f64, f64) {
    nonnegative_range(
        finite_bounds(
            traces
                .iter()
                .flat_map(|(_, t)| t.rows.iter().map(|r: &TraceRow| r.time)),
        ),
        0.0,
    )
}

fn draw_joint_torques<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> DrawResult<DB> {
    joint_torques_panels(root, traces, true).map(|_| ())
}

/// The joint torque panels; every panel has the same axes (one symmetric y range from the
/// largest finite |torque| of all traces, one time range), the contact intervals shaded and
/// the legend (drawn where `legend`) in a strip to the right of the axes.
fn joint_torques_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
    legend: bool,
) -> GeometryResult<DB> {
    root.fill(&WHITE)?;
    let panels = split_panels(root, traces.len())?;
    let joints = |t: &Trace| t.n_revolute.min(crate::model::MAX_REVOLUTE);
    let y = symmetric_range(traces.iter().flat_map(|(_, t)| {
        let n = joints(t);
        t.rows
            .iter()
            .flat_map(move |r| r.joint_torque[..n].iter().copied())
    }));
    let x = shared_time_range(traces);
    let mut geometry = Vec::new();
    for (panel, (label, trace)) in panels.iter().zip(traces) {
        let n = joints(trace);
        let entries: Vec<LegendEntry> = (0..n)
            .map(|k| LegendEntry::line(format!("joint{}", k + 1), Palette99::pick(k).to_rgba()))
            .chain(std::iter::once(LegendEntry::shade(
                "contact",
                contact_shade(),
            )))
            .collect();
        let (axes, strip) = split_legend(panel, &entries);
        let mut chart = panel_chart(&axes, label, x, y, "torque [N m]")?;
        shade_contact(&mut chart, trace, y, contact_shade())?;
        mark_events(&mut chart, trace, y)?;
        for (k, entry) in entries.iter().take(n).enumerate() {
            let points = trace.rows.iter().map(|r| (r.time, r.joint_torque[k]));
            draw_line(&mut chart, points, entry.color)?;
        }
        if legend {
            draw_legend(&strip, &entries)?;
        }
        geometry.push(panel_geometry(&chart, x, y));
    }
    Ok(geometry)
}

fn draw_contact_force<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> DrawResult<DB> {
    contact_force_panel(root, traces, true).map(|_| ())
}

/// The contact force figure: one line per trace, each trace's contact intervals shaded in
/// its own colour, the legend (drawn where `legend`) to the right of the axes.
fn contact_force_panel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
    legend: bool,
) -> GeometryResult<DB> {
    root.fill(&WHITE)?;
    let x = shared_time_range(traces);
    let y = nonnegative_range(
        finite_bounds(
            traces
                .iter()
                .flat_map(|(_, t)| t.rows.iter().map(|r| r.contact_force))
                .chain(std::iter::once(0.0)),
        ),
        0.05,
    );
    let mut entries: Vec<LegendEntry> = traces
        .iter()
        .enumerate()
        .map(|(k, (label, _))| LegendEntry::line(label.to_string(), Palette99::pick(k).to_rgba()))
        .collect();
    if !traces.is_empty() {
        entries.push(LegendEntry::shade("shaded: in contact", contact_shade()));
    }
    let (axes, strip) = split_legend(root, &entries);
    let mut chart = panel_chart(&axes, "contact force", x, y, "contact force [N]")?;
    for (entry, (_, trace)) in entries.iter().zip(traces) {
        shade_contact(&mut chart, trace, y, entry.color.mix(0.12))?;
    }
    for (entry, (_, trace)) in entries.iter().zip(traces) {
        let points = trace.rows.iter().map(|r| (r.time, r.contact_force));
        draw_line(&mut chart, points, entry.color)?;
    }
    if legend {
        draw_legend(&strip, &entries)?;
    }
    Ok(vec![panel_geometry(&chart, x, y)])
}

fn draw_base_rates<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> DrawResult<DB> {
    base_rates_panels(root, traces, true).map(|_| ())
}

/// The base rate panels: the same axes on every panel (one symmetric y range over all traces,
/// one time range), the contact intervals shaded, the legend (where `legend`) beside the axes.
fn base_rates_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
    legend: bool,
) -> GeometryResult<DB> {
    root.fill(&WHITE)?;
    let panels = split_panels(root, traces.len())?;
    let colors = [RED.to_rgba(), GREEN_700.to_rgba(), BLUE.to_rgba()];
    let entries: Vec<LegendEntry> = ["x", "y", "z"]
        .iter()
        .zip(colors)
        .map(|(axis, c)| LegendEntry::line(format!("ω_{axis}"), c))
        .chain(std::iter::once(LegendEntry::shade(
            "contact",
            contact_shade(),
        )))
        .collect();
    let y = symmetric_range(
        traces
            .iter()
            .flat_map(|(_, t)| t.rows.iter().flat_map(|r| r.base_rate_deg_s)),
    );
    let x = shared_time_range(traces);
    let mut geometry = Vec::new();
    for (panel, (label, trace)) in panels.iter().zip(traces) {
        let (axes, strip) = split_legend(panel, &entries);
        let mut chart = panel_chart(&axes, label, x, y, "base rate [deg/s]")?;
        shade_contact(&mut chart, trace, y, contact_shade())?;
        mark_events(&mut chart, trace, y)?;
        for (k, color) in colors.iter().enumerate() {
            let points = trace.rows.iter().map(|r| (r.time, r.base_rate_deg_s[k]));
            draw_line(&mut chart, points, *color)?;
        }
        if legend {
            draw_legend(&strip, &entries)?;
        }
        geometry.push(panel_geometry(&chart, x, y));
    }
    Ok(geometry)
}

fn panel_geometry<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    x: (f64, f64),
    y: (f64, f64),
) -> PanelGeometry {
    PanelGeometry {
        pixels: chart.plotting_area().get_pixel_range(),
        x,
        y,
    }
}

/// The time intervals during which `trace` is in contact (penetration > 0), each from midway
/// before its first in-contact sample to midway after its last one (clamped to the trace), so
/// that a contact seen at a single sample still shows.
pub(crate) fn contact_intervals(trace: &Trace) -> Vec<(f64, f64)> {
    let rows = &trace.rows;
    let touching = |i: usize| rows[i].penetration > 0.0 && rows[i].time.is_finite();
    let time_or = |i: usize, fallback: f64| {
        let t = rows[i].time;
        if t.is_finite() {
            t
        } else {
            fallback
        }
    };
    let mut intervals = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        if !touching(i) {
            i += 1;
            continue;
        }
        let first = i;
        while i + 1 < rows.len() && touching(i + 1) {
            i += 1;
        }
        let (t0, t1) = (rows[first].time, rows[i].time);
        let start = if first > 0 {
            0.5 * (time_or(first - 1, t0) + t0)
        } else {
            t0
        };
        let end = if i + 1 < rows.len() {
            0.5 * (t1 + time_or(i + 1, t1))
        } else {
            t1
        };
        intervals.push((start, end));
        i += 1;
    }
    intervals
}

/// Shade `trace`'s contact intervals over the full height `y` of `chart` in `color`.
fn shade_contact<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    trace: &Trace,
    y: (f64, f64),
    color: RGBAColor,
) -> DrawResult<DB> {
    chart.draw_series(
        contact_intervals(trace)
            .into_iter()
            .map(|(a, b)| Rectangle::new([(a, y.0), (b, y.1)], color.filled())),
    )?;
    Ok(())
}

/// Mark `trace`'s events (the capture, the schedule's phases) as thin vertical lines over the
/// height `y` of `chart`, each named at its top.
fn mark_events<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    trace: &Trace,
    y: (f64, f64),
) -> DrawResult<DB> {
    let color = RGBColor(90, 90, 90);
    for (k, (t, what)) in trace.events.iter().enumerate() {
        // Names staggered down the panel, so that events close in time stay readable.
        let down = 0.04 + 0.04 * (k % 3) as f64;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(*t, y.0), (*t, y.1)],
            color.stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            what.clone(),
            (*t, y.1 - down * (y.1 - y.0)),
            ("sans-serif", 11).into_font().color(&color),
        )))?;
    }
    Ok(())
}

/// One entry of a legend: a line sample or a shaded square, and its text.
struct LegendEntry {
    label: String,
    color: RGBAColor,
    shaded: bool,
}

impl LegendEntry {
    fn line(label: String, color: RGBAColor) -> Self {
        Self {
            label,
            color,
            shaded: false,
        }
    }
    fn shade(label: &str, color: RGBAColor) -> Self {
        Self {
            label: label.to_string(),
            color,
            shaded: true,
        }
    }
}

/// Font size of legend text [px].
const LEGEND_FONT: u32 = 18;

/// Split `area` into the axes (left) and a strip to their right wide enough for the legend
/// `entries` (at most a third of the area), so that no legend covers a curve.
fn split_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let longest = entries
        .iter()
        .map(|e| e.label.chars().count())
        .max()
        .unwrap_or(0) as u32;
    // About 0.6 em per character, the 25 px sample and margins.
    let width = if entries.is_empty() {
        0
    } else {
        longest * LEGEND_FONT * 6 / 10 + 50
    };
    let total = area.dim_in_pixel().0;
    area.split_horizontally(total - width.min(total / 3))
}

/// The legend `entries` in `strip`, one per row from the top of the axes.
fn draw_legend<DB: DrawingBackend>(
    strip: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> DrawResult<DB> {
    let row = LEGEND_FONT as i32 + 8;
    // Level with the top of the axes, below the panel title.
    let top = 75;
    for (i, e) in entries.iter().enumerate() {
        let y = top + i as i32 * row;
        if e.shaded {
            strip.draw(&Rectangle::new([(0, y - 8), (25, y + 8)], e.color.filled()))?;
        } else {
            strip.draw(&PathElement::new(
                vec![(0, y), (25, y)],
                e.color.stroke_width(2),
            ))?;
        }
        strip.draw(&Text::new(
            e.label.clone(),
            (31, y - LEGEND_FONT as i32 / 2),
            (FONT, LEGEND_FONT).into_font().color(&BLACK),
        ))?;
    }
    Ok(())
}

/// One panel per trace side by side; with no traces, one panel saying so.
fn split_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    n: usize,
) -> Result<Vec<DrawingArea<DB, Shift>>, DrawingAreaErrorKind<DB::ErrorType>> {
    if n == 0 {
        let (w, h) = root.dim_in_pixel();
        root.draw(&Text::new(
            "no traces",
            (w as i32 / 2 - 60, h as i32 / 2),
            (FONT, 32).into_font().color(&GREY_600),
        ))?;
    }
    Ok(root.split_evenly((1, n.max(1))))
}

/// A chart on `area` titled `title`, time [s] on x, `y_desc` on y, with a light mesh.
fn panel_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    x: (f64, f64),
    y: (f64, f64),
    y_desc: &str,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 30))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    let x_label = |v: &f64| tick_label(*v, x);
    let y_label = |v: &f64| tick_label(*v, y);
    chart
        .configure_mesh()
        .x_labels((area.dim_in_pixel().0 as usize / 110).clamp(2, 10))
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .x_desc("time [s]")
        .y_desc(y_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 20))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.1))
        .draw()?;
    Ok(chart)
}

/// Draw one series as a line (a marker where the finite samples of a run all coincide, e.g. a
/// lone sample), breaking it at non-finite samples.
fn draw_line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: impl Iterator<Item = (f64, f64)>,
    color: RGBAColor,
) -> DrawResult<DB> {
    let style = color.stroke_width(2);
    for segment in finite_segments(points) {
        if segment.iter().all(|p| *p == segment[0]) {
            chart.draw_series(std::iter::once(Circle::new(segment[0], 3, style.filled())))?;
        } else {
            chart.draw_series(std::iter::once(PathElement::new(segment, style)))?;
        }
    }
    Ok(())
}

/// The runs of consecutive finite points.
fn finite_segments(points: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut segments = Vec::new();
    let mut current = Vec::new();
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            current.push((x, y));
        } else if !current.is_empty() {
            segments.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

/// Smallest and largest finite value, if any.
fn finite_bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// An axis range from `bounds` widened by `margin` of its span on each side; `default` when
/// there are no bounds or the span is not finite; padded around the value when it is constant.
fn padded_range(bounds: Option<(f64, f64)>, default: (f64, f64), margin: f64) -> (f64, f64) {
    let Some((lo, hi)) = bounds else {
        return default;
    };
    let span = hi - lo;
    let range = if !span.is_finite() {
        default
    } else if span > 0.0 {
        (lo - margin * span, hi + margin * span)
    } else {
        let pad = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - pad, hi + pad)
    };
    if range.0.is_finite() && range.1.is_finite() && range.1 > range.0 {
        range
    } else {
        default
    }
}

/// A range symmetric about zero that holds every finite value with a 5 % margin; (-1, 1) when
/// all values are zero or none is finite.
fn symmetric_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let a = values
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()))
        * 1.05;
    if a > 0.0 && a.is_finite() && (2.0 * a).is_finite() {
        (-a, a)
    } else {
        (-1.0, 1.0)
    }
}

/// Like [`padded_range`] with default (0, 1), but not below 0 when no value is negative (times,
/// force magnitudes).
fn nonnegative_range(bounds: Option<(f64, f64)>, margin: f64) -> (f64, f64) {
    let (lo, hi) = padded_range(bounds, (0.0, 1.0), margin);
    match bounds {
        Some((min, _)) if min >= 0.0 && lo < 0.0 => (0.0, hi),
        _ => (lo, hi),
    }
}

/// A tick label for `v` on an axis spanning `range`: as many decimals as a tenth of the span
/// needs, scientific notation for very large or very small spans, and never "-0".
fn tick_label(v: f64, range: (f64, f64)) -> String {
    let step = (range.1 - range.0) / 10.0;
    let magnitude = range.0.abs().max(range.1.abs());
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        1
    };
    let text = if magnitude >= 1e5 || decimals > 6 {
        format!("{v:.2e}")
    } else {
        format!("{v:.decimals$}")
    };
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::trace::TraceRow;

    fn test_dir(name: &str) -> PathBuf {
        crate::output::test_dir(&format!("plots-{name}"))
    }

    /// A synthetic trace: sinusoidal torques and rates, a contact pulse.
    fn synthetic(n_revolute: usize, n: usize) -> Trace {
        let rows = (0..n)
            .map(|i| {
                let t = i as f64 * 0.05;
                let mut r = TraceRow {
                    time: t,
                    contact_force: if (1.0..1.5).contains(&t) { 20.0 } else { 0.0 },
                    penetration: if (1.0..1.5).contains(&t) { 1e-3 } else { -1e-3 },
                    base_rate_deg_s: [t.sin(), 0.5 * t.cos(), -0.2 * t],
                    ..TraceRow::default()
                };
                for k in 0..n_revolute {
                    r.joint_torque[k] = (k as f64 + 1.0) * (t + k as f64).sin();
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

    type PlotFn = fn(&Path, &[(&str, &Trace)]) -> Result<(), OutputError>;
    #[derive(Clone, Copy)]
    enum Figure {
        Torques,
        Contact,
        Rates,
        Slider,
    }

    fn draw<DB: DrawingBackend>(
        figure: Figure,
        root: &DrawingArea<DB, Shift>,
        traces: &[(&str, &Trace)],
    ) -> DrawResult<DB> {
        match figure {
            Figure::Torques => draw_joint_torques(root, traces),
            Figure::Contact => draw_contact_force(root, traces),
            Figure::Rates => draw_base_rates(root, traces),
            Figure::Slider => slider_panels(root, traces).map(|_| ()),
        }
    }

    const FIGURES: [(&str, PlotFn, Figure, (u32, u32)); 4] = [
        ("joint_torques", joint_torques, Figure::Torques, PANELS_SIZE),
        ("contact_force", contact_force, Figure::Contact, SINGLE_SIZE),
        ("base_rates", base_rates, Figure::Rates, PANELS_SIZE),
        ("slider", slider, Figure::Slider, PANELS_SIZE),
    ];

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

    /// Write every figure for `traces` and check each file; draw each into a memory buffer too
    /// (the same drawing code) and return the number of distinct colours of each.
    fn check_figures(dir: &Path, traces: &[(&str, &Trace)]) -> Vec<usize> {
        let mut colours = Vec::new();
        for (name, plot, figure, (w, h)) in FIGURES {
            let path = dir.join(format!("{name}.png"));
            plot(&path, traces).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(bytes[..8], PNG_SIGNATURE, "{name}");
            assert!(bytes.len() > 5_000, "{name}: only {} bytes", bytes.len());
            assert!(!temp_path(&path).exists());

            register_font().unwrap();
            let mut buffer = vec![0u8; (w * h * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
                draw(figure, &root, traces).unwrap();
                root.present().unwrap();
            }
            let distinct: std::collections::HashSet<&[u8]> = buffer.chunks_exact(3).collect();
            colours.push(distinct.len());
        }
        colours
    }

    #[test]
    fn figures_of_two_traces() {
        let dir = test_dir("two");
        let a = synthetic(7, 60);
        let b = synthetic(7, 40);
        let colours = check_figures(&dir, &[("model_based", &a), ("prismatic", &b)]);
        for c in colours {
            // Background, text, mesh and several line colours (antialiased text adds more).
            assert!(c > 5, "only {c} colours");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn degenerate_traces_do_not_panic() {
        let dir = test_dir("degenerate");
        let zeros = Trace {
            events: Vec::new(),
            every: 1,
            n_revolute: 7,
            rows: vec![TraceRow::default(); 10],
        };
        let single = synthetic(7, 1);
        let empty = Trace {
            events: Vec::new(),
            every: 1,
            n_revolute: 7,
            rows: Vec::new(),
        };
        let mut nan = synthetic(7, 20);
        for (i, r) in nan.rows.iter_mut().enumerate() {
            if i % 3 == 0 {
                r.joint_torque[0] = f64::NAN;
                r.contact_force = f64::INFINITY;
                r.base_rate_deg_s[1] = f64::NAN;
            }
        }
        nan.rows[5].time = f64::NAN;
        let mut all_nan = synthetic(7, 5);
        for r in &mut all_nan.rows {
            r.time = f64::NAN;
        }
        let constant_time = Trace {
            events: Vec::new(),
            every: 1,
            n_revolute: 2,
            rows: vec![
                TraceRow {
                    time: 3.0,
                    ..TraceRow::default()
                };
                4
            ],
        };
        let traces: [(&str, &Trace); 6] = [
            ("zeros", &zeros),
            ("single", &single),
            ("empty", &empty),
            ("nan", &nan),
            ("all_nan", &all_nan),
            ("constant_time", &constant_time),
        ];
        for c in check_figures(&dir, &traces) {
            assert!(c > 1, "only {c} colours");
        }
        // One trace at a time, and none at all.
        for t in traces {
            check_figures(&dir, &[t]);
        }
        for c in check_figures(&dir, &[]) {
            assert!(c > 1, "only {c} colours");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Draw `figure` into a memory buffer (with or without its legends): the RGB pixels, the
    /// width and each panel's geometry.
    fn render(
        figure: Figure,
        traces: &[(&str, &Trace)],
        legend: bool,
    ) -> (Vec<u8>, u32, Vec<PanelGeometry>) {
        register_font().unwrap();
        let (w, h) = match figure {
            Figure::Contact => SINGLE_SIZE,
            _ => PANELS_SIZE,
        };
        let mut buffer = vec![0u8; (w * h * 3) as usize];
        let geometry = {
            let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
            let g = match figure {
                Figure::Torques => joint_torques_panels(&root, traces, legend),
                Figure::Contact => contact_force_panel(&root, traces, legend),
                Figure::Rates => base_rates_panels(&root, traces, legend),
                Figure::Slider => slider_panels(&root, traces),
            }
            .unwrap();
            root.present().unwrap();
            g
        };
        (buffer, w, geometry)
    }

    #[test]
    fn the_schedule_and_capture_events_are_marked() {
        let mut t = synthetic(7, 60);
        // Off the time axis's ticks (0.5 s apart), where a grid line would share the column.
        t.events = vec![(0.7, "phase 1".into()), (2.2, "capture".into())];
        let plain = synthetic(7, 60);
        for figure in [Figure::Torques, Figure::Rates, Figure::Slider] {
            let (marked, w, g) = render(figure, &[("prismatic", &t)], true);
            let (unmarked, _, _) = render(figure, &[("prismatic", &plain)], true);
            let p = &g[0];
            let column = |time: f64| {
                let (px, x) = (&p.pixels.0, p.x);
                let f = (time - x.0) / (x.1 - x.0);
                px.start + (f * (px.end - px.start) as f64).round() as i32
            };
            let grey = |buffer: &[u8], x: i32| {
                let rows = p.pixels.1.clone();
                let n = rows.len();
                rows.filter(|&y| pixel(buffer, w, x, y) == [90, 90, 90])
                    .count() as f64
                    / n as f64
            };
            for time in [0.7, 2.2] {
                let x = column(time);
                // Within 3 px: the tick labels' widths shift the mapping by a pixel or two.
                let on = (x - 3..=x + 3)
                    .map(|x| grey(&marked, x))
                    .fold(0.0, f64::max);
                assert!(
                    on > 0.5,
                    "figure {}, {time} s: {on} of the column is the event's grey",
                    figure as usize
                );
                let off = (x - 1..=x + 1)
                    .map(|x| grey(&unmarked, x))
                    .fold(0.0, f64::max);
                assert!(off < 0.05, "{time} s without the event: {off}");
            }
        }
    }

    fn pixel(buffer: &[u8], w: u32, x: i32, y: i32) -> [u8; 3] {
        let i = 3 * (y as usize * w as usize + x as usize);
        [buffer[i], buffer[i + 1], buffer[i + 2]]
    }

    /// A trace like [`synthetic`] with every torque and rate scaled by `factor`.
    fn scaled(n: usize, factor: f64) -> Trace {
        let mut t = synthetic(7, n);
        for r in &mut t.rows {
            r.joint_torque.iter_mut().for_each(|v| *v *= factor);
            r.base_rate_deg_s.iter_mut().for_each(|v| *v *= factor);
        }
        t
    }

    #[test]
    fn controller_panels_share_one_y_scale_and_time_axis() {
        let small = scaled(60, 1.0);
        let large = scaled(40, 10.0);
        let traces = [("model_based", &small), ("prismatic", &large)];
        for figure in [Figure::Torques, Figure::Rates] {
            let (_, _, g) = render(figure, &traces, true);
            assert_eq!(g.len(), 2);
            assert_eq!(g[0].y, g[1].y, "one y scale across the panels");
            assert_eq!(g[0].x, g[1].x, "one time axis across the panels");
            let largest = traces
                .iter()
                .flat_map(|(_, t)| t.rows.iter())
                .flat_map(|r| match figure {
                    Figure::Torques => r.joint_torque[..7].to_vec(),
                    _ => r.base_rate_deg_s.to_vec(),
                })
                .fold(0.0f64, |m, v| m.max(v.abs()));
            assert_eq!(g[0].y, (-1.05 * largest, 1.05 * largest));
            // The longer trace's last sample sets the shared time axis.
            assert_eq!(g[0].x, (0.0, 59.0 * 0.05));
        }
    }

    #[test]
    fn legends_do_not_cover_curves() {
        // Curves that fill the whole plotting area, top right corner included.
        let a = scaled(60, 1.0);
        let b = scaled(60, -1.0);
        let traces = [("model_based", &a), ("prismatic", &b)];
        for figure in [Figure::Torques, Figure::Contact, Figure::Rates] {
            let (with, w, g) = render(figure, &traces, true);
            let (without, _, g2) = render(figure, &traces, false);
            assert_eq!(g, g2);
            assert_ne!(with, without, "the legend is drawn");
            for p in &g {
                for y in p.pixels.1.clone() {
                    for x in p.pixels.0.clone() {
                        assert_eq!(
                            pixel(&with, w, x, y),
                            pixel(&without, w, x, y),
                            "legend pixel inside the axes at ({x}, {y})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_contact_interval_is_shaded() {
        let t = synthetic(7, 60);
        // Samples every 0.05 s; penetration > 0 at t = 1.0 ..= 1.45.
        let intervals = contact_intervals(&t);
        assert_eq!(intervals.len(), 1);
        let (a, b) = intervals[0];
        assert!(
            (a - 0.975).abs() < 1e-12 && (b - 1.475).abs() < 1e-12,
            "{a} {b}"
        );
        let traces = [("model_based", &t)];
        for figure in [Figure::Torques, Figure::Contact, Figure::Rates] {
            let (buffer, w, g) = render(figure, &traces, true);
            let p = &g[0];
            let column = |time: f64| {
                let (px, x) = (&p.pixels.0, p.x);
                let f = (time - x.0) / (x.1 - x.0);
                px.start + (f * (px.end - px.start) as f64).round() as i32
            };
            let white_fraction = |x: i32| {
                let rows = p.pixels.1.clone();
                let n = rows.len();
                rows.filter(|&y| pixel(&buffer, w, x, y) == [255, 255, 255])
                    .count() as f64
                    / n as f64
            };
            let inside = white_fraction(column(1.2));
            let outside = white_fraction(column(0.5));
            assert!(inside < 0.02, "{inside} of the contact column is white");
            assert!(outside > 0.8, "only {outside} of a free column is white");
        }
        // Contact at the first and at a single sample.
        let mut edge = synthetic(1, 5);
        for (r, p) in edge.rows.iter_mut().zip([1.0, -1.0, -1.0, 1.0, -1.0]) {
            r.penetration = p;
        }
        let t = |i: usize| edge.rows[i].time;
        assert_eq!(
            contact_intervals(&edge),
            vec![
                (t(0), 0.5 * (t(0) + t(1))),
                (0.5 * (t(2) + t(3)), 0.5 * (t(3) + t(4)))
            ]
        );
    }

    #[test]
    fn ranges() {
        assert_eq!(padded_range(None, (0.0, 1.0), 0.0), (0.0, 1.0));
        assert_eq!(padded_range(Some((0.0, 0.0)), (0.0, 1.0), 0.0), (-1.0, 1.0));
        assert_eq!(padded_range(Some((2.0, 2.0)), (0.0, 1.0), 0.0), (1.8, 2.2));
        assert_eq!(padded_range(Some((0.0, 2.0)), (0.0, 1.0), 0.5), (-1.0, 3.0));
        assert_eq!(
            padded_range(Some((-f64::MAX, f64::MAX)), (0.0, 1.0), 0.0),
            (0.0, 1.0)
        );
        assert_eq!(nonnegative_range(Some((0.0, 0.0)), 0.0), (0.0, 1.0));
        assert_eq!(nonnegative_range(Some((0.0, 20.0)), 0.05), (0.0, 21.0));
        assert_eq!(nonnegative_range(Some((-1.0, 1.0)), 0.0), (-1.0, 1.0));
        assert_eq!(tick_label(-0.0001, (-1.0, 1.0)), "0.0");
        assert_eq!(tick_label(0.25, (0.0, 3.0)), "0.2");
        assert_eq!(tick_label(-6.0, (-7.0, 7.0)), "-6");
        assert_eq!(tick_label(2.0e6, (0.0, 3.0e6)), "2.00e6");
        assert_eq!(symmetric_range([0.0, f64::NAN].into_iter()), (-1.0, 1.0));
        assert_eq!(symmetric_range([-2.0, 1.0].into_iter()), (-2.1, 2.1));
        assert_eq!(
            finite_segments([(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0), (3.0, 4.0)].into_iter()),
            vec![vec![(0.0, 1.0)], vec![(2.0, 3.0), (3.0, 4.0)]]
        );
    }
}
