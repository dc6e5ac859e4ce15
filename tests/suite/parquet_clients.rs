//! The Parquet files read and filter in other clients at default settings: the checks of
//! `tests/parquet_clients.py` (pyarrow, and pandas where installed) on a sweep's results,
//! read while a chunk is being written (its temporary file sits in `chunks/`); and the `seed`
//! column holds each instance's full seed. Python with pyarrow is needed for the first part:
//! where it is missing the test says so loudly, and under CI=true it fails (`.ci/run`
//! installs pyarrow).

use crate::common::{root, temp_dir};
use ffsweep::sweep::chunk::chunk_path;
use ffsweep::sweep::design::Design;
use ffsweep::sweep::job::{run_sweep, SweepRequest};
use ffsweep::sweep::load::load_sweep;
use std::process::Command;

const CONFIG: &str = r#"
[sweep]
base = "paper.toml"
controllers = ["model_based", "prismatic"]
sampling = "random"
samples = 5
seed = 12345678901234
chunk_size = 4

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.1

[[axes]]
parameter = "slider.damping"
min = 100.0
max = 1000.0
"#;

fn pyarrow_available() -> bool {
    Command::new("python3")
        .args(["-c", "import pyarrow"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn pyarrow_reads_filters_and_finds_units_while_a_chunk_is_written() {
    let dir = temp_dir("clients");
    let config = root()
        .join("sweeps")
        .join(format!("clients-{}.test.toml", std::process::id()));
    std::fs::write(&config, CONFIG).unwrap();
    let out = dir.join("out");
    let result = run_sweep(&SweepRequest {
        out: Some(out.clone()),
        ..SweepRequest::new(&config)
    });
    let loaded = load_sweep(&config).unwrap();
    let _ = std::fs::remove_file(&config);
    result.unwrap();

    // The seed column is each instance's full 64-bit seed.
    let df = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    let seeds = df.column("seed").unwrap().u64().unwrap().clone();
    let design = Design::new(&loaded.config);
    assert_eq!(df.height(), 10);
    let mut high_bit = false;
    for i in 0..df.height() {
        let seed = design.instance(i as u64).seed;
        high_bit |= seed >> 63 == 1;
        assert_eq!(seeds.get(i), Some(seed), "row {i}");
    }
    assert!(
        high_bit,
        "some seed uses the top bit, which an i64 column would lose"
    );

    // A chunk being written: the writer's temporary file, half written.
    let tmp = ffsweep::output::parquet::temp_path(&chunk_path(&out, 7));
    let bytes = std::fs::read(chunk_path(&out, 0)).unwrap();
    std::fs::write(&tmp, &bytes[..bytes.len() / 3]).unwrap();

    if !pyarrow_available() {
        if std::env::var("CI").as_deref() == Ok("true") {
            panic!("CI=true and python3 with pyarrow is missing (`pip install pyarrow`)");
        }
        eprintln!("\n*** PYARROW CHECKS SKIPPED: python3 with pyarrow not found (pip install pyarrow) ***\n");
        let _ = std::fs::remove_dir_all(&dir);
        return;
    }
    let o = Command::new("python3")
        .arg(root().join("tests/parquet_clients.py"))
        .arg(&out)
        .arg("10")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "ok");
    let _ = std::fs::remove_dir_all(&dir);
}
