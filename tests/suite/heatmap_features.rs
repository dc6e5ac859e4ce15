//! Heatmaps that answer a three-parameter, two-controller question, checked on the decoded
//! PNGs and on the SVGs' text: a facet gives one row of panels per value of a third parameter
//! (a comparison: one panel per value) on one colour scale; a slice keeps only the rows of
//! given grid values (the printed cell values are the means of those rows, computed here from
//! runs.parquet); a log colour scale (asked, or automatic past two decades) is said in the
//! legend and puts the geometric middle at the middle colour; diverged, singular and invalid
//! cells are drawn in their own colours, distinct from "no data", the legend naming each; the
//! base scenario's nominal point is marked; short axes get ticks at their sampled values;
//! titles are in words with the aggregation; bad facet and slice settings are refused with
//! file, line and key.

use crate::common::{root, temp_dir};
use ffsweep::output::heatmap::{
    self, cell_colour, colour_scale, grid_size, ColorScale, Failure, HeatmapPanel, HeatmapSpec,
    Marker, MARKER_COLOR, MISSING,
};
use ffsweep::output::parquet::read_table;
use ffsweep::sweep::job::{run_sweep, SweepRequest};
use std::path::{Path, PathBuf};

fn decode(path: &Path) -> (usize, usize, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let pixels = buf[..info.buffer_size()]
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width as usize, info.height as usize, pixels)
}

fn rgb(c: plotters::style::RGBColor) -> [u8; 3] {
    [c.0, c.1, c.2]
}

fn count(pixels: &[[u8; 3]], c: [u8; 3]) -> usize {
    pixels.iter().filter(|p| **p == c).count()
}

/// The texts of an SVG (the contents of its `<text>` elements, trimmed).
fn svg_texts(png: &Path) -> Vec<String> {
    let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = t.split_once('>')?.1;
            Some(body.split_once("</text>")?.0.trim().to_string())
        })
        .collect()
}

/// A 3 x 1 grid of cells on x = 1, 2, 3 (linear) and one y cell, one panel.
fn row_spec(values: Vec<Option<f64>>) -> HeatmapSpec {
    HeatmapSpec {
        title: "t".into(),
        x_edges: heatmap::linear_edges(&[1.0, 2.0, 3.0]),
        y_edges: vec![0.0, 1.0],
        colorbar_label: "value".into(),
        panels: vec![HeatmapPanel {
            title: "p".into(),
            values: vec![values],
            failed: Vec::new(),
        }],
        ..HeatmapSpec::default()
    }
}

/// The colour at the centre of cell `ix` of the first panel of the one-row spec drawn at
/// `path` (the panel's plotting area found from the black frame around it).
fn cell_pixel(path: &Path, ix: usize, nx: usize) -> [u8; 3] {
    let (w, h, px) = decode(path);
    // The frame: the first and last black pixels on the middle row of the first panel.
    let y = h / 2;
    let row: Vec<usize> = (0..heatmap::PANEL_WIDTH as usize)
        .filter(|&x| px[y * w + x] == [0, 0, 0])
        .collect();
    let (left, right) = (row[0], *row.last().unwrap());
    let x = left + (right - left) * (2 * ix + 1) / (2 * nx);
    px[y * w + x]
}

#[test]
fn log_colour_scale_is_automatic_past_two_decades_and_said_in_the_legend() {
    let dir = temp_dir("heatmap-log");
    // Geometric values: on a log scale the middle one gets the middle colour.
    let spec = row_spec(vec![Some(1.0), Some(31.622776601683793), Some(1000.0)]);
    let (log, label) = colour_scale(&spec).unwrap();
    assert!(log, "three decades: log automatically");
    assert_eq!(label, "value, log scale");
    let path = dir.join("log.png");
    heatmap::heatmap(&path, &spec).unwrap();
    let middle = cell_colour(&spec, 31.622776601683793).unwrap().unwrap();
    assert_eq!(
        middle,
        plotters::style::colors::colormaps::ViridisRGB::get_color(0.5)
    );
    assert_eq!(cell_pixel(&path, 1, 3), rgb(middle));
    assert!(svg_texts(&path).iter().any(|t| t == "value, log scale"));

    // Linear when asked, and when the span is under two decades.
    let mut linear = spec.clone();
    linear.color_scale = ColorScale::Linear;
    assert_eq!(colour_scale(&linear).unwrap(), (false, "value".into()));
    let path = dir.join("linear.png");
    heatmap::heatmap(&path, &linear).unwrap();
    assert_ne!(cell_pixel(&path, 1, 3), rgb(middle));
    let narrow = row_spec(vec![Some(1.0), Some(5.0), Some(90.0)]);
    assert!(!colour_scale(&narrow).unwrap().0);
    let mut asked = narrow.clone();
    asked.color_scale = ColorScale::Log;
    assert!(colour_scale(&asked).unwrap().0, "log when asked");
    // Asked for log with a negative value: linear, and the legend says why.
    let mut negative = row_spec(vec![Some(-1.0), Some(5.0), Some(900.0)]);
    negative.color_scale = ColorScale::Log;
    let (log, label) = colour_scale(&negative).unwrap();
    assert!(!log);
    assert!(label.contains("not every value is positive"), "{label}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn failed_cells_markers_ticks_and_values_are_drawn_and_named() {
    let dir = temp_dir("heatmap-cells");
    let mut spec = row_spec(vec![Some(2.0), None, None]);
    // Cell 1 diverged, cell 2 no data; a second panel with singular and invalid cells.
    spec.panels[0].failed = vec![vec![None, Some(Failure::Diverged), None]];
    spec.panels.push(HeatmapPanel {
        title: "q".into(),
        values: vec![vec![None, None, Some(4.0)]],
        failed: vec![vec![Some(Failure::Singular), Some(Failure::Invalid), None]],
    });
    spec.x_ticks = Some(vec![1.0, 2.0, 3.0]);
    spec.cell_values = true;
    spec.marker = Some(Marker {
        x: 1.0,
        y: 0.5,
        label: "base scenario".into(),
    });
    let path = dir.join("cells.png");
    heatmap::heatmap(&path, &spec).unwrap();
    let (w, h, px) = decode(&path);
    assert_eq!((w as u32, h as u32), grid_size(2, 1));
    assert_eq!(cell_pixel(&path, 1, 3), rgb(Failure::Diverged.color()));
    assert_eq!(cell_pixel(&path, 2, 3), rgb(MISSING));
    for f in Failure::ALL {
        assert!(count(&px, rgb(f.color())) > 1000, "{} cells", f.name());
    }
    assert!(count(&px, rgb(MARKER_COLOR)) > 100, "the marker");
    let texts = svg_texts(&path);
    for t in [
        "diverged",
        "singular",
        "invalid",
        "no data",
        "base scenario",
        "2.00",
        "4.00",
    ] {
        assert!(texts.iter().any(|x| x == t), "no text {t:?} in {texts:?}");
    }
    // The ticks are the sampled values.
    for t in ["1", "2", "3"] {
        assert!(texts.iter().any(|x| x == t), "no tick {t}");
    }
    // Without the marker, values and failures: none of their pixels or words.
    let plain = row_spec(vec![Some(2.0), Some(3.0), Some(4.0)]);
    let path = dir.join("plain.png");
    heatmap::heatmap(&path, &plain).unwrap();
    let (_, _, px) = decode(&path);
    assert_eq!(count(&px, rgb(MARKER_COLOR)), 0);
    for ix in 0..3 {
        let c = cell_pixel(&path, ix, 3);
        assert_eq!(
            Some(c),
            cell_colour(&plain, [2.0, 3.0, 4.0][ix]).unwrap().map(rgb),
            "cell {ix}"
        );
    }
    let texts = svg_texts(&path);
    for t in ["no data", "diverged", "singular", "invalid", "3.00"] {
        assert!(!texts.iter().any(|x| x == t), "{t} in {texts:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A grid sweep of 3 stiffness x 3 time steps x 2 approach speeds, 2 replicates of a dispersed
/// target mass, both controllers; E = 1e8 at dt = 5e-3 diverges under `prismatic`.
fn sweep_config(dir: &Path, heatmaps: &str) -> PathBuf {
    let path = dir.join("facets.toml");
    std::fs::write(
        &path,
        format!(
            r#"
[sweep]
name = "facets"
base = "{}"
controllers = ["model_based", "prismatic"]
replicates = 2
chunk_size = 16

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.15

[[axes]]
parameter = "slider.stiffness"
values = [40.0, 400.0, 1.0e8]
spacing = "log"

[[axes]]
parameter = "integrator.dt"
values = [1.0e-4, 2.0e-4, 5.0e-3]
spacing = "log"

[[axes]]
parameter = "approach.speed"
values = [3.0e-3, 6.0e-3]

[[dispersions]]
parameter = "target.mass"
distribution = "uniform"
min = -0.2
max = 0.2
relative = true
{heatmaps}"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    path
}

#[test]
fn facets_slices_and_failed_cells_of_a_sweep() {
    let dir = temp_dir("heatmap-facets");
    let config = sweep_config(
        &dir,
        r#"
[[heatmaps]]
x = "slider.stiffness"
y = "integrator.dt"
metric = "peak_slider_force_N"
facet = "approach.speed"

[[heatmaps]]
x = "slider.stiffness"
y = "approach.speed"
metric = "peak_slider_force_N"
slice = { integrator.dt = 1.0e-4 }

[[heatmaps]]
x = "slider.stiffness"
y = "integrator.dt"
metric = "peak_base_rate_degps"
compare = "difference"
facet = "approach.speed"
"#,
    );
    let out = dir.join("out");
    run_sweep(&SweepRequest {
        out: Some(out.clone()),
        ..SweepRequest::new(&config)
    })
    .unwrap();
    let maps = out.join("heatmaps");

    // The facet: two rows of two panels, one colour scale; the diverged cells black.
    let faceted = maps.join(
        "peak_slider_force_N__integrator.dt_vs_slider.stiffness__mean__by_approach.speed.png",
    );
    let (w, h, px) = decode(&faceted);
    assert_eq!((w as u32, h as u32), grid_size(2, 2));
    let texts = svg_texts(&faceted);
    // The title, with the scenario's overrides after it.
    assert!(
        texts.iter().any(|x| x.starts_with(
            "Peak slider force [N], mean over 2 replicates; scenario: approach.gap = 5e-4 m"
        )),
        "{texts:?}"
    );
    for t in [
        "model_based, approach.speed = 0.003 m/s",
        "prismatic, approach.speed = 0.006 m/s",
        "diverged",
        "base scenario",
        "Slider stiffness E [N/m] (slider.stiffness)",
    ] {
        assert!(texts.iter().any(|x| x == t), "no text {t:?} in {texts:?}");
    }
    // Ticks at the sampled stiffness values.
    for t in ["40", "400", "1e8"] {
        assert!(texts.iter().any(|x| x == t), "no tick {t} in {texts:?}");
    }
    // Diverged: (E = 1e8, dt = 5e-3) under prismatic, in both facet panels.
    let black = count(&px, [0, 0, 0]);
    assert!(black > 2 * 20_000, "only {black} black pixels");
    // The base scenario's point (E = 40, dt = 1e-4) is inside: marked in every panel.
    assert!(count(&px, rgb(MARKER_COLOR)) > 4 * 100);

    // The slice: the cells' values are the means of the rows with dt = 1e-4, computed here.
    let sliced = maps.join(
        "peak_slider_force_N__approach.speed_vs_slider.stiffness__mean__at_integrator.dt=0.0001.png",
    );
    let texts = svg_texts(&sliced);
    assert!(
        texts
            .iter()
            .any(|t| t.contains("at integrator.dt = 1e-4 s")),
        "{texts:?}"
    );
    let df = read_table(&out.join("runs.parquet")).unwrap();
    let col = |n: &str| ffsweep::study::store::float_column(&df, n).unwrap();
    let ctrl = ffsweep::study::store::text_column(&df, "controller").unwrap();
    let (e, dt, speed, force) = (
        col("slider.stiffness"),
        col("integrator.dt"),
        col("approach.speed"),
        col("peak_slider_force_N"),
    );
    let mut checked = 0;
    for &ev in &[40.0, 400.0, 1.0e8] {
        for &sv in &[3.0e-3, 6.0e-3] {
            let rows: Vec<f64> = (0..df.height())
                .filter(|&i| {
                    ctrl[i] == "prismatic" && e[i] == ev && speed[i] == sv && dt[i] == 1.0e-4
                })
                .map(|i| force[i])
                .collect();
            assert_eq!(rows.len(), 2, "two replicates");
            let mean = rows.iter().sum::<f64>() / 2.0;
            let text = heatmap::format_cell_value(mean);
            assert!(texts.contains(&text), "no cell value {text} in {texts:?}");
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
    // Without the slice the rows of dt = 5e-3, diverged at E = 1e8, would enter: the sliced
    // map has no failed cell.
    assert!(!texts.iter().any(|t| t == "diverged"), "{texts:?}");

    // The faceted comparison: one panel per facet value.
    let compared = maps.join(
        "peak_base_rate_degps__integrator.dt_vs_slider.stiffness__mean__by_approach.speed__difference.png",
    );
    let (w, h, _) = decode(&compared);
    assert_eq!((w as u32, h as u32), grid_size(2, 1));
    let texts = svg_texts(&compared);
    for t in [
        "prismatic - model_based, approach.speed = 0.003 m/s",
        "prismatic - model_based, approach.speed = 0.006 m/s",
    ] {
        assert!(texts.iter().any(|x| x == t), "no text {t:?} in {texts:?}");
    }
    assert!(
        texts.iter().any(|t| t.starts_with(
            "Difference in peak base angular rate [deg/s], prismatic minus model_based"
        )),
        "{texts:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_facets_and_slices_are_refused_with_file_line_and_key() {
    let dir = temp_dir("heatmap-errors");
    let cases = [
        (
            "facet = \"target.radius\"",
            "heatmaps[0].facet",
            "not an axis",
        ),
        (
            "facet = \"slider.stiffness\"",
            "heatmaps[0].facet",
            "already",
        ),
        (
            "facet = \"approach.speed\"\nfacet_bins = 3",
            "heatmaps[0].facet_bins",
            "grid axis",
        ),
        ("facet_bins = 3", "heatmaps[0].facet_bins", "add `facet`"),
        (
            "slice = { \"approach.speed\" = 4.0e-3 }",
            "heatmaps[0].slice.approach.speed",
            "expected one of",
        ),
        (
            "slice = { target.mass = 900.0 }",
            "heatmaps[0].slice.target.mass",
            "not an axis of a grid sweep",
        ),
        (
            "slice = { contact.friction = 0.1 }",
            "heatmaps[0].slice.contact.friction",
            "not an axis of this sweep",
        ),
        (
            "slice = { integrator.dt = \"small\" }",
            "heatmaps[0].slice",
            "expected a number",
        ),
        (
            "scale = \"logarithmic\"",
            "heatmaps[0].scale",
            "unknown variant",
        ),
    ];
    for (i, (extra, key, says)) in cases.iter().enumerate() {
        let text = format!(
            "\n[[heatmaps]]\nx = \"slider.stiffness\"\ny = \"integrator.dt\"\nmetric = \"peak_slider_force_N\"\n{extra}\n"
        );
        let path = sweep_config(&dir, &text);
        let moved = dir.join(format!("bad{i}.toml"));
        std::fs::rename(&path, &moved).unwrap();
        let err = match ffsweep::sweep::load::load_sweep(&moved) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("case {i} was accepted"),
        };
        let written = std::fs::read_to_string(&moved).unwrap();
        let first = extra.lines().next().unwrap();
        let line = written.lines().position(|l| l == first).unwrap() + 1;
        let named = if key.ends_with("facet_bins") && extra.contains('\n') {
            written
                .lines()
                .position(|l| l.starts_with("facet_bins"))
                .unwrap()
                + 1
        } else {
            line
        };
        assert!(
            err.contains(&format!("bad{i}.toml:{named}:"))
                && err.contains(&format!("key `{key}`"))
                && err.contains(says),
            "case {i}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_facet_of_a_sampled_parameter_is_binned() {
    let dir = temp_dir("heatmap-binned-facet");
    let path = dir.join("lhs.toml");
    std::fs::write(
        &path,
        format!(
            r#"
[sweep]
name = "lhs_facet"
base = "{}"
controllers = ["prismatic"]
sampling = "lhs"
samples = 12
chunk_size = 16

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.1

[[axes]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0
spacing = "log"

[[axes]]
parameter = "slider.damping"
min = 100.0
max = 1000.0

[[axes]]
parameter = "approach.speed"
min = 3.0e-3
max = 7.0e-3

[[heatmaps]]
x = "slider.stiffness"
y = "slider.damping"
metric = "peak_contact_force_N"
bins = 4
facet = "approach.speed"
facet_bins = 2
"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    run_sweep(&SweepRequest {
        out: Some(out.clone()),
        ..SweepRequest::new(&path)
    })
    .unwrap();
    let png = out.join(
        "heatmaps/peak_contact_force_N__slider.damping_vs_slider.stiffness__mean__by_approach.speed.png",
    );
    let (w, h, _) = decode(&png);
    // One controller: one column, a row per facet bin.
    assert_eq!((w as u32, h as u32), grid_size(1, 2));
    let texts = svg_texts(&png);
    for t in [
        "prismatic, approach.speed in [0.003, 0.005 m/s]",
        "prismatic, approach.speed in [0.005, 0.007 m/s]",
    ] {
        assert!(texts.iter().any(|x| x == t), "no text {t:?} in {texts:?}");
    }
    assert!(
        texts.join(" ").contains(
            "Peak contact force [N], mean over up to 2 runs per cell, binned onto a 4 x 4 grid"
        ),
        "{texts:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
