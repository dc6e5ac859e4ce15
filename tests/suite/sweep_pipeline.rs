//! The sweep pipeline end to end on the CPU backend: bit-identical rows for any thread count,
//! the runs table's schema through polars, heatmap PNGs that decode, and physics trends on a
//! small sweep that nobody tuned.

use crate::common;
use crate::common::root;
use ffsweep::backend::cpu::{run_one, CpuBackend};
use ffsweep::backend::Backend;
use ffsweep::sim::metrics::{CellValue, RunMetrics};
use ffsweep::sweep::config::SweepConfig;
use ffsweep::sweep::design::Design;
use ffsweep::sweep::job::{run_sweep, SweepRequest};
use ffsweep::sweep::load::model_facts;
use std::path::PathBuf;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ffsweep-pipeline-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every metric as bits, so NaN compares equal to NaN and -0 differs from +0.
fn bits(m: &RunMetrics) -> Vec<(String, String)> {
    m.columns(7)
        .into_iter()
        .map(|c| {
            let v = match c.value {
                CellValue::Float(x) => format!("{:016x}", x.to_bits()),
                other => format!("{other:?}"),
            };
            (c.name, v)
        })
        .collect()
}

/// A small sweep around the paper case: short runs, both controllers, one diverging corner.
const SMALL: &str = r#"
[sweep]
name = "small"
base = "paper.toml"
controllers = ["model_based", "prismatic"]
sampling = "random"
samples = 5
seed = 21
chunk_size = 3

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.5

[[axes]]
parameter = "slider.damping"
min = 100.0
max = 2000.0
spacing = "log"

[[axes]]
parameter = "target.lateral_offset.x"
min = -0.01
max = 0.01

[[heatmaps]]
x = "slider.damping"
y = "target.lateral_offset.x"
metric = "peak_contact_force_N"
aggregate = "max"
bins = 4
"#;

fn write_config(dir: &std::path::Path, text: &str) -> PathBuf {
    // The config refers to paper.toml by a relative path: put it beside the shipped one.
    let path = root().join("sweeps").join(format!(
        "{}.test.toml",
        dir.file_name().unwrap().to_string_lossy()
    ));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn rayon_batch_is_bit_identical_to_one_by_one_for_any_thread_count() {
    let dir = temp_dir("threads");
    let path = write_config(&dir, SMALL);
    let config = SweepConfig::load(&path, &model_facts).unwrap();
    let _ = std::fs::remove_file(&path);
    let model = common::model();
    let design = Design::new(&config);
    let instances: Vec<_> = (0..design.len()).map(|i| design.instance(i)).collect();
    let one_by_one: Vec<_> = instances
        .iter()
        .map(|i| bits(&run_one(&model, i)))
        .collect();
    for threads in [1, 2, 3] {
        let batch = CpuBackend::new(threads).run(&model, &instances);
        let batch: Vec<_> = batch.iter().map(bits).collect();
        assert_eq!(batch, one_by_one, "{threads} threads");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn runs_table_has_the_documented_schema_and_heatmaps_decode() {
    let dir = temp_dir("schema");
    let path = write_config(&dir, SMALL);
    let out = dir.join("out");
    let result = run_sweep(&SweepRequest {
        out: Some(out.clone()),
        threads: 2,
        ..SweepRequest::new(&path)
    });
    let _ = std::fs::remove_file(&path);
    result.unwrap();
    let df = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    assert_eq!(df.height(), 10);
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    // Ids, the controller, the swept parameters (dotted paths), then every metric column.
    let ids = [
        "instance_id",
        "seed",
        "sample",
        "replicate",
        "controller",
        "slider.damping",
        "target.lateral_offset.x",
    ];
    assert_eq!(&names[..7], &ids.map(String::from)[..]);
    let metrics: Vec<String> = ffsweep::backend::cpu::invalid(String::new())
        .columns(7)
        .into_iter()
        .map(|c| c.name)
        .collect();
    assert_eq!(&names[7..], &metrics[..]);
    use polars::prelude::DataType;
    assert_eq!(df.column("instance_id").unwrap().dtype(), &DataType::Int64);
    assert_eq!(
        df.column("slider.damping").unwrap().dtype(),
        &DataType::Float64
    );
    assert_eq!(df.column("controller").unwrap().dtype(), &DataType::String);
    assert_eq!(
        df.column("in_contact_at_end").unwrap().dtype(),
        &DataType::Boolean
    );
    let ids = df.column("instance_id").unwrap().i64().unwrap().clone();
    assert!(
        (0..10).all(|i| ids.get(i) == Some(i as i64)),
        "rows in instance order"
    );
    let units = ffsweep::output::parquet::read_units(&out.join("runs.parquet")).unwrap();
    assert_eq!(
        units.get("slider.damping").map(String::as_str),
        Some("N s/m")
    );
    assert_eq!(
        units.get("peak_contact_force_N").map(String::as_str),
        Some("N")
    );
    for f in ["summary.md", "config.toml", "manifest.toml"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("instance-steps/s") && summary.contains("## Instances by status"),
        "{summary}"
    );

    let png = out
        .join("heatmaps")
        .join("peak_contact_force_N__target.lateral_offset.x_vs_slider.damping__max.png");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w, h) = ffsweep::output::heatmap::heatmap_size(2);
    assert_eq!((info.width, info.height), (w, h));
    let px = info.color_type.samples();
    let mut colours: Vec<&[u8]> = buf[..info.buffer_size()].chunks(px).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 1, "the heatmap has more than one colour");
    let _ = std::fs::remove_dir_all(&dir);
}
