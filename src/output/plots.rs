//! PNG figures of trace histories, after the paper's figures: revolute joint torques (Figure 4),
//! contact force (Figure 5) and base angular rates. Drawn with plotters' bitmap backend and the
//! embedded DejaVu Sans font (registered once, so no system fonts are needed). Degenerate data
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
/// Figure 4): a coloured line and legend entry per joint, the label as panel title. Each panel
/// has its own symmetric y range, from its largest finite |torque|.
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
/// largest finite force.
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
/// side, each with its own symmetric y range.
pub fn base_rates(path: &Path, traces: &[(&str, &Trace)]) -> Result<(), OutputError> {
    struct F<'a>(&'a [(&'a str, &'a Trace)]);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_base_rates(root, self.0)
        }
    }
    write_figure(path, PANELS_SIZE, &F(traces))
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

fn draw_joint_torques<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let panels = split_panels(root, traces.len())?;
    for (panel, (label, trace)) in panels.iter().zip(traces) {
        let n = trace.n_revolute.min(crate::model::MAX_REVOLUTE);
        let y = symmetric_range(
            trace
                .rows
                .iter()
                .flat_map(|r| r.joint_torque[..n].iter().copied()),
        );
        let mut chart = panel_chart(panel, label, time_range(trace), y, "torque [N m]")?;
        for k in 0..n {
            let color = Palette99::pick(k).to_rgba();
            let points = trace.rows.iter().map(|r| (r.time, r.joint_torque[k]));
            draw_line(&mut chart, points, color, &format!("joint{}", k + 1))?;
        }
        draw_legend(&mut chart, n > 0)?;
    }
    Ok(())
}

fn draw_contact_force<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let x = nonnegative_range(
        finite_bounds(
            traces
                .iter()
                .flat_map(|(_, t)| t.rows.iter().map(|r| r.time)),
        ),
        0.0,
    );
    let y = nonnegative_range(
        finite_bounds(
            traces
                .iter()
                .flat_map(|(_, t)| t.rows.iter().map(|r| r.contact_force))
                .chain(std::iter::once(0.0)),
        ),
        0.05,
    );
    let mut chart = panel_chart(root, "contact force", x, y, "contact force [N]")?;
    for (k, (label, trace)) in traces.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let points = trace.rows.iter().map(|r| (r.time, r.contact_force));
        draw_line(&mut chart, points, color, label)?;
    }
    draw_legend(&mut chart, !traces.is_empty())
}

fn draw_base_rates<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    traces: &[(&str, &Trace)],
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let panels = split_panels(root, traces.len())?;
    let colors = [RED.to_rgba(), GREEN_700.to_rgba(), BLUE.to_rgba()];
    for (panel, (label, trace)) in panels.iter().zip(traces) {
        let y = symmetric_range(trace.rows.iter().flat_map(|r| r.base_rate_deg_s));
        let mut chart = panel_chart(panel, label, time_range(trace), y, "base rate [deg/s]")?;
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let points = trace.rows.iter().map(|r| (r.time, r.base_rate_deg_s[k]));
            draw_line(&mut chart, points, colors[k], &format!("ω_{axis}"))?;
        }
        draw_legend(&mut chart, true)?;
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
/// lone sample), breaking it at
/// non-finite samples, with a legend entry `label`.
fn draw_line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: impl Iterator<Item = (f64, f64)>,
    color: RGBAColor,
    label: &str,
) -> DrawResult<DB> {
    let style = color.stroke_width(2);
    chart
        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 25, y)], style));
    for segment in finite_segments(points) {
        if segment.iter().all(|p| *p == segment[0]) {
            chart.draw_series(std::iter::once(Circle::new(segment[0], 3, style.filled())))?;
        } else {
            chart.draw_series(std::iter::once(PathElement::new(segment, style)))?;
        }
    }
    Ok(())
}

fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    any: bool,
) -> DrawResult<DB> {
    if !any {
        return Ok(());
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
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

/// The time axis of one trace: its first to last finite sample time.
fn time_range(trace: &Trace) -> (f64, f64) {
    nonnegative_range(
        finite_bounds(trace.rows.iter().map(|r: &TraceRow| r.time)),
        0.0,
    )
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
        }
    }

    const FIGURES: [(&str, PlotFn, Figure, (u32, u32)); 3] = [
        ("joint_torques", joint_torques, Figure::Torques, PANELS_SIZE),
        ("contact_force", contact_force, Figure::Contact, SINGLE_SIZE),
        ("base_rates", base_rates, Figure::Rates, PANELS_SIZE),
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
            every: 1,
            n_revolute: 7,
            rows: vec![TraceRow::default(); 10],
        };
        let single = synthetic(7, 1);
        let empty = Trace {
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
