//! Charts of design studies and sweeps: scatter plots of one metric against another (coloured
//! by group or by a value, Pareto-efficient points marked), convergence lines and bar charts
//! with error bars. Drawn with plotters' bitmap backend and the embedded font, like the other
//! figures; written to a temporary name and renamed. Log axes plot log10 of the data with
//! labels in data units. Degenerate data (no points, constant values, non-finite values) are
//! drawn without panicking; non-finite points are skipped.

use super::parquet::OutputError;
use super::plots::{write_figure, Figure};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::full_palette::{GREY_400, GREY_700};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

const FONT: &str = "sans-serif";
/// Size of a scatter plot or convergence plot [px].
pub const CHART_SIZE: (u32, u32) = (1100, 750);
/// The ring colour of Pareto-efficient points (used nowhere else in a chart).
pub const PARETO_COLOR: RGBColor = RGBColor(230, 0, 126);

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;
/// A chart on linear axes (log axes plot log10 of the data).
type AxesChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The colour of group `k` (a qualitative palette that leaves out black).
pub fn group_color(k: usize) -> RGBColor {
    const COLORS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    COLORS[k % COLORS.len()]
}

/// One group of points of a scatter plot.
#[derive(Clone, Debug, PartialEq)]
pub struct ScatterGroup {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Per point: Pareto-efficient (drawn larger, ringed, joined by the front line). Empty:
    /// none marked.
    pub efficient: Vec<bool>,
    /// Per point: a value that colours it on a viridis scale (empty: the group's colour).
    pub values: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ScatterSpec {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    /// The colour bar's label when the points are coloured by value.
    pub value_label: Option<String>,
    pub groups: Vec<ScatterGroup>,
}

/// A line series of a line chart.
#[derive(Clone, Debug, PartialEq)]
pub struct LineSeries {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Faint points drawn under the line (e.g. every evaluation), empty for none.
    pub scatter: Vec<(f64, f64)>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct LineSpec {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub y_log: bool,
    pub series: Vec<LineSeries>,
}

/// One panel of a bar chart: for each category, one bar per series with an error bar.
#[derive(Clone, Debug, PartialEq)]
pub struct BarPanel {
    pub title: String,
    /// `values[s][c]` and `errors[s][c]`: series s, category c (error: half-width, NaN none).
    pub values: Vec<Vec<f64>>,
    pub errors: Vec<Vec<f64>>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct BarSpec {
    pub title: String,
    pub y_label: String,
    pub categories: Vec<String>,
    pub series: Vec<String>,
    pub panels: Vec<BarPanel>,
}

/// One axis: its range in drawing coordinates (log10 on a log axis).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Range {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Range {
    fn of(values: impl Iterator<Item = f64>, log: bool, margin: f64) -> Range {
        let map = |v: f64| if log { v.log10() } else { v };
        let bounds = values
            .filter(|v| v.is_finite() && (!log || *v > 0.0))
            .map(map)
            .fold(None, |acc: Option<(f64, f64)>, v| match acc {
                None => Some((v, v)),
                Some((a, b)) => Some((a.min(v), b.max(v))),
            });
        let (lo, hi) = match bounds {
            None => (0.0, 1.0),
            Some((a, b)) if b - a > 0.0 && (b - a).is_finite() => {
                let pad = margin * (b - a);
                (a - pad, b + pad)
            }
            Some((a, _)) => {
                let pad = if a == 0.0 { 1.0 } else { 0.1 * a.abs() };
                (a - pad, a + pad)
            }
        };
        if lo.is_finite() && hi.is_finite() && hi > lo {
            Range { lo, hi, log }
        } else {
            Range {
                lo: 0.0,
                hi: 1.0,
                log,
            }
        }
    }

    fn map(&self, v: f64) -> Option<f64> {
        if !v.is_finite() || (self.log && v <= 0.0) {
            return None;
        }
        Some(if self.log { v.log10() } else { v })
    }

    fn label(&self, v: f64) -> String {
        let x = if self.log { 10f64.powf(v) } else { v };
        format_value(x, if self.log { x.abs() } else { self.hi - self.lo })
    }
}

/// A compact label for `v` on a scale of `span`.
fn format_value(v: f64, span: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        return s.replace(".00e", "e");
    }
    let decimals = if span > 0.0 && span.is_finite() {
        ((-(span / 10.0).log10()).ceil()).clamp(0.0, 6.0) as usize
    } else {
        2
    };
    let text = format!("{v:.decimals$}");
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => text,
    }
}

/// Draw a scatter plot at `path`.
pub fn scatter(path: &Path, spec: &ScatterSpec) -> Result<(), OutputError> {
    struct F<'a>(&'a ScatterSpec);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_scatter(root, self.0)
        }
    }
    write_figure(path, CHART_SIZE, &F(spec))
}

/// Draw a line chart at `path`.
pub fn lines(path: &Path, spec: &LineSpec) -> Result<(), OutputError> {
    struct F<'a>(&'a LineSpec);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_lines(root, self.0)
        }
    }
    write_figure(path, CHART_SIZE, &F(spec))
}

/// Draw a bar chart at `path`: horizontal bars, the categories top to bottom, the panels
/// side by side.
pub fn bars(path: &Path, spec: &BarSpec) -> Result<(), OutputError> {
    let height = 160 + spec.categories.len().max(1) as u32 * 25 * spec.series.len().max(1) as u32;
    let size = (
        800 * spec.panels.len().max(1) as u32,
        height.clamp(450, 1400),
    );
    struct F<'a>(&'a BarSpec);
    impl Figure for F<'_> {
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
            draw_bars(root, self.0)
        }
    }
    write_figure(path, size, &F(spec))
}

/// A titled chart on `area` over the ranges `(xr, yr)`, its mesh drawn with the axes' labels
/// in data units (log axes too) and descriptions `(x_label, y_label)`: the frame the scatter
/// and line charts share.
fn axes_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    (xr, yr): (&Range, &Range),
    (x_label, y_label): (&str, &str),
) -> Result<AxesChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let title = if title.is_empty() { " " } else { title };
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 24))
        .margin(15)
        .margin_right(30)
        .x_label_area_size(60)
        .y_label_area_size(95)
        .build_cartesian_2d(xr.lo..xr.hi, yr.lo..yr.hi)?;
    let xl = |v: &f64| xr.label(*v);
    let yl = |v: &f64| yr.label(*v);
    chart
        .configure_mesh()
        .x_label_formatter(&xl)
        .y_label_formatter(&yl)
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 20))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .draw()?;
    Ok(chart)
}

/// Draw a scatter plot on `root` (exposed for tests that draw into memory).
pub fn draw_scatter<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &ScatterSpec,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let all = || spec.groups.iter().flat_map(|g| g.points.iter().copied());
    let xr = Range::of(all().map(|p| p.0), spec.x_log, 0.05);
    let yr = Range::of(all().map(|p| p.1), spec.y_log, 0.05);
    let values = || spec.groups.iter().flat_map(|g| g.values.iter().copied());
    let by_value = spec.value_label.is_some() && values().any(|v| v.is_finite());
    let vr = Range::of(values(), false, 0.0);
    let (plot_area, bar_area) = if by_value {
        let (w, _) = root.dim_in_pixel();
        let (a, b) = root.split_horizontally(w.saturating_sub(170));
        (a, Some(b))
    } else {
        (root.clone(), None)
    };
    let mut chart = axes_chart(
        &plot_area,
        &spec.title,
        (&xr, &yr),
        (&spec.x_label, &spec.y_label),
    )?;
    let mapped = |g: &ScatterGroup, i: usize| -> Option<(f64, f64)> {
        let (x, y) = g.points[i];
        Some((xr.map(x)?, yr.map(y)?))
    };
    for (k, g) in spec.groups.iter().enumerate() {
        let base = group_color(k);
        let color_of = |i: usize| -> RGBColor {
            match g.values.get(i) {
                Some(v) if by_value && v.is_finite() => {
                    ViridisRGB::get_color(((v - vr.lo) / (vr.hi - vr.lo)).clamp(0.0, 1.0))
                }
                Some(_) if by_value => GREY_400,
                _ => base,
            }
        };
        let points: Vec<(usize, (f64, f64))> = (0..g.points.len())
            .filter_map(|i| mapped(g, i).map(|p| (i, p)))
            .collect();
        chart
            .draw_series(
                points
                    .iter()
                    .map(|&(i, p)| Circle::new(p, 4, color_of(i).mix(0.75).filled())),
            )?
            .label(g.label.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, base.filled()));
        // The Pareto front: efficient points ringed and joined in order of x.
        let mut front: Vec<(f64, f64)> = points
            .iter()
            .filter(|(i, _)| g.efficient.get(*i).copied().unwrap_or(false))
            .map(|(_, p)| *p)
            .collect();
        if !front.is_empty() {
            front.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
            chart.draw_series(std::iter::once(PathElement::new(
                front.clone(),
                base.stroke_width(2),
            )))?;
            chart.draw_series(
                front
                    .iter()
                    .map(|&p| Circle::new(p, 7, PARETO_COLOR.stroke_width(2))),
            )?;
        }
    }
    if spec.groups.iter().any(|g| g.efficient.iter().any(|&e| e)) {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("Pareto-efficient")
            .legend(|(x, y)| Circle::new((x + 10, y), 7, PARETO_COLOR.stroke_width(2)));
    }
    if !spec.groups.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font((FONT, 16))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    if all().count() == 0 {
        let (w, h) = plot_area.dim_in_pixel();
        plot_area.draw(&Text::new(
            "no data",
            (w as i32 / 2, h as i32 / 2),
            (FONT, 28)
                .into_font()
                .color(&GREY_700)
                .pos(Pos::new(HPos::Center, VPos::Center)),
        ))?;
    }
    if let (Some(area), Some(label)) = (bar_area, &spec.value_label) {
        draw_value_bar(&area, vr, label)?;
    }
    Ok(())
}

fn draw_value_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    vr: Range,
    label: &str,
) -> DrawResult<DB> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(75)
        .margin_left(10)
        .margin_right(45)
        .x_label_area_size(0)
        .y_label_area_size(0)
        .right_y_label_area_size(75)
        .build_cartesian_2d(0.0..1.0, vr.lo..vr.hi)?;
    let vl = |v: &f64| vr.label(*v);
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&vl)
        .label_style((FONT, 15))
        .draw()?;
    let steps = 200;
    let step = (vr.hi - vr.lo) / steps as f64;
    chart.draw_series((0..steps).map(|i| {
        let y0 = vr.lo + step * i as f64;
        Rectangle::new(
            [(0.0, y0), (1.0, y0 + step)],
            ViridisRGB::get_color((i as f64 + 0.5) / steps as f64).filled(),
        )
    }))?;
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        label,
        (w as i32 - 20, h as i32 / 2),
        (FONT, 18)
            .into_font()
            .transform(FontTransform::Rotate270)
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))?;
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &LineSpec,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let all = || {
        spec.series
            .iter()
            .flat_map(|s| s.points.iter().chain(&s.scatter).copied())
    };
    let xr = Range::of(all().map(|p| p.0), false, 0.02);
    let yr = Range::of(all().map(|p| p.1), spec.y_log, 0.05);
    let mut chart = axes_chart(
        root,
        &spec.title,
        (&xr, &yr),
        (&spec.x_label, &spec.y_label),
    )?;
    for (k, s) in spec.series.iter().enumerate() {
        let color = group_color(k);
        let map = |&(x, y): &(f64, f64)| Some((xr.map(x)?, yr.map(y)?));
        chart.draw_series(
            s.scatter
                .iter()
                .filter_map(map)
                .map(|p| Circle::new(p, 3, color.mix(0.25).filled())),
        )?;
        let line: Vec<(f64, f64)> = s.points.iter().filter_map(map).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                line,
                color.stroke_width(3),
            )))?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 25, y)], color.stroke_width(3))
            });
    }
    if !spec.series.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font((FONT, 16))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

fn draw_bars<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, spec: &BarSpec) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let body = root.margin(8, 0, 0, 0).titled(
        if spec.title.is_empty() {
            " "
        } else {
            &spec.title
        },
        (FONT, 24),
    )?;
    let panels = body.split_evenly((1, spec.panels.len().max(1)));
    let n_cat = spec.categories.len().max(1);
    let n_ser = spec.series.len().max(1);
    let longest = spec.categories.iter().map(|c| c.len()).max().unwrap_or(1) as u32;
    for (area, panel) in panels.iter().zip(&spec.panels) {
        let ends = panel.values.iter().zip(&panel.errors).flat_map(|(v, e)| {
            v.iter().zip(e).flat_map(|(a, b)| {
                let b = if b.is_finite() { *b } else { 0.0 };
                [a - b, a + b]
            })
        });
        let mut xr = Range::of(ends.chain([0.0]), false, 0.05);
        // Room on the right for the legend, clear of the bars.
        xr.hi += 0.3 * (xr.hi - xr.lo);
        // Categories top to bottom: category c spans y in [n - c - 1, n - c].
        let cats = spec.categories.clone();
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title.as_str(), (FONT, 20))
            .margin(15)
            .margin_right(25)
            .x_label_area_size(55)
            .y_label_area_size((longest * 9 + 20).clamp(60, 320))
            .build_cartesian_2d(xr.lo..xr.hi, 0.0..n_cat as f64)?;
        let yl = move |v: &f64| {
            let k = v.floor();
            if (v - k - 0.5).abs() < 1e-9 && k >= 0.0 {
                cats.get(n_cat - 1 - k as usize)
                    .cloned()
                    .unwrap_or_default()
            } else {
                String::new()
            }
        };
        let xl = |v: &f64| xr.label(*v);
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(n_cat * 2 + 1)
            .y_label_formatter(&yl)
            .x_label_formatter(&xl)
            .x_desc(spec.y_label.as_str())
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 18))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.0, n_cat as f64)],
            BLACK.mix(0.5).stroke_width(1),
        )))?;
        let height = 0.8 / n_ser as f64;
        for (s, (values, errors)) in panel.values.iter().zip(&panel.errors).enumerate() {
            let color = group_color(s);
            let label = spec.series.get(s).cloned().unwrap_or_default();
            let top = |c: usize| (n_cat - c) as f64 - 0.1 - s as f64 * height;
            chart
                .draw_series(
                    values
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .map(|(c, &v)| {
                            let y0 = top(c);
                            Rectangle::new([(0.0, y0), (v, y0 - height * 0.9)], color.filled())
                        }),
                )?
                .label(label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.filled())
                });
            for (c, (&v, &e)) in values.iter().zip(errors).enumerate() {
                if !(v.is_finite() && e.is_finite()) {
                    continue;
                }
                let y = top(c) - height * 0.45;
                let cap = height * 0.25;
                let style = BLACK.stroke_width(2);
                chart.draw_series([
                    PathElement::new(vec![(v - e, y), (v + e, y)], style),
                    PathElement::new(vec![(v - e, y - cap), (v - e, y + cap)], style),
                    PathElement::new(vec![(v + e, y - cap), (v + e, y + cap)], style),
                ])?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font((FONT, 16))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degenerate_charts_do_not_panic() {
        let dir = crate::output::test_dir("charts");
        let empty = ScatterSpec {
            title: String::new(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_log: true,
            y_log: false,
            value_label: Some("v".into()),
            groups: vec![ScatterGroup {
                label: "a".into(),
                points: vec![(0.0, f64::NAN), (-1.0, 2.0)],
                efficient: vec![true, true],
                values: vec![f64::NAN, 1.0],
            }],
        };
        scatter(&dir.join("s.png"), &empty).unwrap();
        lines(
            &dir.join("l.png"),
            &LineSpec {
                title: "t".into(),
                x_label: "x".into(),
                y_label: "y".into(),
                y_log: true,
                series: vec![LineSeries {
                    label: "a".into(),
                    points: vec![(1.0, 0.0)],
                    scatter: vec![],
                }],
            },
        )
        .unwrap();
        bars(
            &dir.join("b.png"),
            &BarSpec {
                title: "t".into(),
                y_label: "index".into(),
                categories: vec!["a".into(), "b".into()],
                series: vec!["S1".into(), "ST".into()],
                panels: vec![BarPanel {
                    title: "p".into(),
                    values: vec![vec![0.5, f64::NAN], vec![0.7, -0.1]],
                    errors: vec![vec![0.1, 0.1], vec![f64::NAN, 0.05]],
                }],
            },
        )
        .unwrap();
        for f in ["s.png", "l.png", "b.png"] {
            assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000);
        }
        assert_eq!(format_value(-0.0001, 1.0), "-1e-4");
        assert_eq!(format_value(2.5e6, 1.0), "2.50e6");
        assert_eq!(format_value(0.25, 0.5), "0.25");
        assert_eq!(format_value(0.25, 1.0), "0.2");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
