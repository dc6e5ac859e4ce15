//! Comparison heatmaps and scatter plots of sweeps, checked on the decoded PNGs: a metric that
//! does not depend on the controller (the simulated time, fixed by the scenario) compared
//! between the two controllers is zero in every cell, drawn in the diverging scale's centre
//! colour, on a scale symmetric about zero; a metric that does depend on it is not; scatter
//! plots ring the Pareto-efficient instances in their own colour only when asked, and colour
//! the points by controller.

use crate::common::{root, temp_dir};
use ffsweep::output::charts::{group_color, PARETO_COLOR};
use ffsweep::output::heatmap::PANEL_WIDTH;
use ffsweep::sweep::job::{run_sweep, SweepRequest};
use std::path::Path;

fn decode(path: &Path) -> (usize, usize, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    let pixels = buf[..info.buffer_size()]
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width as usize, info.height as usize, pixels)
}

/// Pixels with x < `max_x` whose colour is saturated (far from any grey): diverging-scale
/// colours other than its near-white centre. The ring that marks the base scenario (and 4
/// pixels around its extent) is left out.
fn saturated(width: usize, pixels: &[[u8; 3]], max_x: usize) -> usize {
    let ring = ffsweep::output::heatmap::MARKER_COLOR;
    let marked: Vec<(usize, usize)> = pixels
        .iter()
        .enumerate()
        .filter(|(i, p)| **p == [ring.0, ring.1, ring.2] && i % width < max_x)
        .map(|(i, _)| (i % width, i / width))
        .collect();
    let near_ring = |x: usize, y: usize| {
        let within = |a: usize, lo: usize, hi: usize| a + 4 >= lo && a <= hi + 4;
        let (x0, x1) = marked
            .iter()
            .fold((usize::MAX, 0), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = marked
            .iter()
            .fold((usize::MAX, 0), |(a, b), p| (a.min(p.1), b.max(p.1)));
        !marked.is_empty() && within(x, x0, x1) && within(y, y0, y1)
    };
    pixels
        .iter()
        .enumerate()
        .filter(|(i, p)| {
            let (lo, hi) = (p.iter().min().unwrap(), p.iter().max().unwrap());
            i % width < max_x && hi - lo > 40 && !near_ring(i % width, i / width)
        })
        .count()
}

fn count(pixels: &[[u8; 3]], c: [u8; 3]) -> usize {
    pixels.iter().filter(|p| **p == c).count()
}

#[test]
fn comparison_heatmaps_and_scatter_plots() {
    let dir = temp_dir("sweep-figures");
    let config = dir.join("figures.toml");
    std::fs::write(
        &config,
        format!(
            r#"
[sweep]
name = "figures"
base = "{}"
controllers = ["model_based", "prismatic"]
sampling = "grid"
chunk_size = 8

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.2

[[axes]]
parameter = "slider.stiffness"
values = [10.0, 100.0, 1000.0]
spacing = "log"

[[axes]]
parameter = "approach.speed"
values = [3.0e-3, 5.0e-3, 8.0e-3]

[[heatmaps]]
x = "slider.stiffness"
y = "approach.speed"
metric = "simulated_time_s"
compare = "difference"

[[heatmaps]]
x = "slider.stiffness"
y = "approach.speed"
metric = "peak_base_rate_degps"
compare = "difference"

[[heatmaps]]
x = "slider.stiffness"
y = "approach.speed"
metric = "simulated_time_s"
compare = "ratio"

[[scatter]]
x = "peak_torque_joint2_Nm"
y = "peak_base_rate_degps"

[[scatter]]
x = "peak_contact_force_N"
y = "peak_base_rate_degps"
color = "approach.speed"
pareto = false
"#,
            root().join("sweeps/paper.toml").display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    run_sweep(&SweepRequest {
        out: Some(out.clone()),
        ..SweepRequest::new(&config)
    })
    .unwrap();
    let heatmaps = out.join("heatmaps");
    // Identical on both sides: every cell is the centre colour, nothing saturated in the panel.
    let (w, h, px) = decode(
        &heatmaps
            .join("simulated_time_s__approach.speed_vs_slider.stiffness__mean__difference.png"),
    );
    assert_eq!((w, h), (PANEL_WIDTH as usize + 200, 650));
    assert_eq!(saturated(w, &px, PANEL_WIDTH as usize), 0);
    let centre = count(&px, [247, 247, 247]);
    assert!(
        centre > 100_000,
        "only {centre} pixels of the centre colour"
    );
    // The ratio is 1 everywhere: the same.
    let (w, _, px) = decode(
        &heatmaps.join("simulated_time_s__approach.speed_vs_slider.stiffness__mean__ratio.png"),
    );
    assert_eq!(saturated(w, &px, PANEL_WIDTH as usize), 0);
    assert!(count(&px, [247, 247, 247]) > 100_000);
    // The controllers differ in the base rate: saturated cells.
    let (w, _, px) = decode(
        &heatmaps
            .join("peak_base_rate_degps__approach.speed_vs_slider.stiffness__mean__difference.png"),
    );
    assert!(saturated(w, &px, PANEL_WIDTH as usize) > 10_000);

    // The scale is centred on no change: the comparison panels and their colour ranges.
    let loaded = ffsweep::sweep::load::load_sweep(&config).unwrap();
    let h = &loaded.config.file.heatmaps[0];
    let zeros = vec![vec![Some(2.5); 3]; 3];
    let (panel, c) = ffsweep::sweep::figures::comparison_panel(
        h,
        &loaded.config.controllers,
        &[zeros.clone(), zeros],
        &[],
    );
    assert_eq!(c, 0.0);
    assert_eq!(panel.title, "prismatic - model_based");
    assert!(panel.values.iter().flatten().all(|v| *v == Some(0.0)));
    let spec = |values: Vec<Vec<Option<f64>>>, centre: f64| ffsweep::output::heatmap::HeatmapSpec {
        title: String::new(),
        x_label: String::new(),
        y_label: String::new(),
        x_edges: vec![0.0, 1.0, 2.0],
        y_edges: vec![0.0, 1.0],
        x_log: false,
        y_log: false,
        colorbar_label: String::new(),
        panels: vec![ffsweep::output::heatmap::HeatmapPanel {
            title: String::new(),
            values,
            failed: Vec::new(),
        }],
        diverging: Some(centre),
        ..Default::default()
    };
    let range =
        |values, centre| ffsweep::output::heatmap::colour_range(&spec(values, centre)).unwrap();
    assert_eq!(
        range(vec![vec![Some(-0.5), Some(2.0)]], 0.0),
        Some((-2.0, 2.0))
    );
    assert_eq!(
        range(vec![vec![Some(0.5), Some(1.25)]], 1.0),
        Some((0.5, 1.5))
    );
    assert_eq!(
        range(vec![vec![Some(0.0), Some(0.0)]], 0.0),
        Some((-1.0, 1.0))
    );

    // Scatter plots: by controller with the Pareto-efficient instances ringed; by a parameter
    // without.
    let figures = out.join("figures");
    let (_, _, px) =
        decode(&figures.join("peak_base_rate_degps_vs_peak_torque_joint2_Nm__by_controller.png"));
    let ring = [PARETO_COLOR.0, PARETO_COLOR.1, PARETO_COLOR.2];
    assert!(count(&px, ring) > 50, "no Pareto rings");
    for k in 0..2 {
        let c = group_color(k);
        assert!(
            count(&px, [c.0, c.1, c.2]) > 20,
            "no points of controller {k}"
        );
    }
    let (_, _, px) = decode(
        &figures.join("peak_base_rate_degps_vs_peak_contact_force_N__by_approach.speed.png"),
    );
    assert_eq!(count(&px, ring), 0, "rings drawn with pareto = false");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("## Scatter plots"), "{summary}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn comparison_and_scatter_settings_are_validated() {
    let dir = temp_dir("sweep-figures-errors");
    let base = format!(
        "[sweep]\nbase = \"{}\"\ncontrollers = [\"prismatic\"]\n\n[[axes]]\nparameter = \"slider.stiffness\"\nvalues = [10.0]\n",
        root().join("sweeps/paper.toml").display()
    );
    let cases = [
        ("[[heatmaps]]\nx = \"slider.stiffness\"\ny = \"slider.stiffness\"\nmetric = \"steps\"\ncompare = \"difference\"\n", "heatmaps[0].compare"),
        ("[[heatmaps]]\nx = \"slider.stiffness\"\ny = \"slider.stiffness\"\nmetric = \"steps\"\ncontrollers = [\"prismatic\", \"passive\"]\n", "heatmaps[0].controllers"),
        ("[[scatter]]\nx = \"steps\"\ny = \"peak_base_rat\"\n", "scatter[0].y"),
        ("[[scatter]]\nx = \"steps\"\ny = \"steps\"\ncolor = \"target.mass\"\n", "scatter[0].color"),
    ];
    for (i, (extra, key)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, format!("{base}\n{extra}")).unwrap();
        let err = match ffsweep::sweep::load::load_sweep(&path) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("case {i} was accepted"),
        };
        assert!(err.contains(&format!("key `{key}`")), "case {i}: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
