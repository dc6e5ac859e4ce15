//! Every plot the engine draws is written twice: a PNG and, beside it, an SVG of the same
//! drawing (same size, the same text), for papers. Checked for `ffsweep run`, a sweep's
//! heatmaps, scatter plots and trace plots, and a study's charts; `--restart` removes the SVGs
//! with the PNGs.

use crate::common::{root, temp_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ffsweep(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The PNG's width and height from its header.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG", "{}", path.display());
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

/// Check the SVG beside `png`: an SVG document of the PNG's size holding every text of
/// `texts`; returns its text.
fn check_svg(png: &Path, texts: &[&str]) -> String {
    let svg = png.with_extension("svg");
    let text = std::fs::read_to_string(&svg).unwrap_or_else(|e| panic!("{}: {e}", svg.display()));
    let (w, h) = png_size(png);
    assert!(
        text.starts_with(&format!("<svg width=\"{w}\" height=\"{h}\"")),
        "{}: {}",
        svg.display(),
        &text[..text.len().min(120)]
    );
    assert!(text.trim_end().ends_with("</svg>"), "{}", svg.display());
    for t in texts {
        assert!(text.contains(t), "{}: no text {t:?}", svg.display());
    }
    assert!(
        !svg.with_extension("tmp.svg").exists(),
        "a temporary file is left"
    );
    text
}

fn pngs(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    out.sort();
    out
}

#[test]
fn every_plot_has_an_svg_beside_its_png() {
    let dir = temp_dir("figures-svg");
    let paper = root().join("sweeps/paper.toml");

    // ffsweep run: the three trace plots.
    let run = dir.join("run");
    let scenario = dir.join("short.toml");
    std::fs::write(
        &scenario,
        format!(
            "[robot]\nurdf = \"{}\"\n\n[approach]\ngap = 0.0005\nspeed = 5.0e-3\nhold_time = 0.2\n",
            root().join("sweeps/paper_arm.urdf").display()
        ),
    )
    .unwrap();
    ffsweep(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    let run_pngs = pngs(&run);
    assert_eq!(run_pngs.len(), 4, "{run_pngs:?}");
    for png in &run_pngs {
        check_svg(png, &["model_based", "prismatic", "time [s]"]);
    }

    // A sweep: a heatmap (3 x 2 cells, two controllers), a scatter plot and trace plots.
    let config = dir.join("sweep.toml");
    std::fs::write(
        &config,
        format!(
            r#"
[sweep]
name = "svg"
base = "{}"
controllers = ["model_based", "prismatic"]
chunk_size = 4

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
values = [4.0e-3, 6.0e-3]

[[heatmaps]]
x = "slider.stiffness"
y = "approach.speed"
metric = "peak_contact_force_N"

[[scatter]]
x = "peak_contact_force_N"
y = "peak_base_rate_degps"
"#,
            paper.display()
        ),
    )
    .unwrap();
    let out = dir.join("sweep");
    ffsweep(&[
        "sweep",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--trace",
        "0,1",
    ]);
    let heatmaps = pngs(&out.join("heatmaps"));
    assert_eq!(heatmaps.len(), 1);
    let svg = check_svg(
        &heatmaps[0],
        &["model_based", "prismatic", "slider.stiffness"],
    );
    // Every cell of both panels is a rectangle of the drawing.
    assert!(
        svg.matches("<rect").count() >= 2 * 3 * 2,
        "too few rectangles"
    );
    for png in pngs(&out.join("figures")) {
        check_svg(&png, &["peak_base_rate_degps"]);
    }
    let traces = pngs(&out);
    assert_eq!(traces.len(), 4, "{traces:?}");
    for png in &traces {
        check_svg(png, &["instance 0", "instance 1"]);
    }
    // --restart removes the SVGs the sweep wrote, with the PNGs.
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    for f in [
        "heatmaps/peak_contact_force_N__approach.speed_vs_slider.stiffness__mean.svg",
        "joint_torques.svg",
    ] {
        assert!(manifest.contains(f), "{f} is not recorded: {manifest}");
    }
    ffsweep(&[
        "sweep",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--restart",
        "--limit",
        "2",
    ]);
    assert!(!out.join("joint_torques.svg").exists());

    // A study's chart.
    let sens = dir.join("sens.toml");
    std::fs::write(
        &sens,
        format!(
            r#"
[sensitivity]
name = "svg_sens"
base = "{}"
controllers = ["prismatic"]
method = "morris"
samples = 3
metrics = ["peak_contact_force_N"]

[scenario.approach]
gap = 0.0005
speed = 5.0e-3
hold_time = 0.1

[[factors]]
parameter = "slider.damping"
min = 50.0
max = 2000.0
"#,
            paper.display()
        ),
    )
    .unwrap();
    let study = dir.join("study");
    ffsweep(&[
        "sensitivity",
        sens.to_str().unwrap(),
        "--out",
        study.to_str().unwrap(),
    ]);
    let charts = pngs(&study);
    assert_eq!(charts.len(), 1);
    check_svg(&charts[0], &["Morris", "slider.damping"]);
    std::fs::remove_dir_all(&dir).unwrap();
}
