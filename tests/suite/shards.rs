//! Sharding: for N in {1, 3, 7} the shards' chunks are exactly the instance set with no overlap,
//! and N shards run as separate processes into one folder, then merged, give the table of a
//! single-machine run row for row.

use crate::common::{root, table, temp_dir};
use ffsweep::sweep::manifest::Manifest;
use ffsweep::sweep::shard::shard_chunks;

use std::process::Command;

/// 14 short instances, one per chunk, both controllers.
pub const CONFIG: &str = r#"
[sweep]
base = "paper.toml"
controllers = ["model_based", "prismatic"]
sampling = "sobol"
samples = 7
seed = 8
chunk_size = 1

[scenario.approach]
gap = 0.0005
speed = 2.0e-3
hold_time = 0.2

[[axes]]
parameter = "slider.damping"
min = 100.0
max = 1000.0
spacing = "log"

[[axes]]
parameter = "target.mass"
min = 100.0
max = 1000.0
"#;

fn ffsweep(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success() || args[0] == "status",
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn shards_partition_the_instances() {
    for instances in [1u64, 14, 100, 1001] {
        for chunk_size in [1u64, 7, 64] {
            let m = Manifest::new("x", "0", instances, chunk_size);
            for n in [1u64, 3, 7] {
                let mut ids: Vec<u64> = (1..=n)
                    .flat_map(|k| shard_chunks(&m, k, n))
                    .flat_map(|c| m.chunk_range(c))
                    .collect();
                ids.sort();
                assert_eq!(
                    ids,
                    (0..instances).collect::<Vec<_>>(),
                    "{instances} instances, chunks of {chunk_size}, {n} shards"
                );
            }
        }
    }
}

#[test]
fn merged_shards_equal_a_single_machine_run() {
    let dir = temp_dir("merge");
    let config = root()
        .join("sweeps")
        .join(format!("shards-{}.test.toml", std::process::id()));
    std::fs::write(&config, CONFIG).unwrap();
    let c = config.to_str().unwrap();
    let single = dir.join("single");
    ffsweep(&["sweep", c, "--out", single.to_str().unwrap()]);
    for n in [1u64, 3, 7] {
        let out = dir.join(format!("n{n}"));
        let o = out.to_str().unwrap();
        for k in 1..=n {
            ffsweep(&[
                "sweep",
                c,
                "--out",
                o,
                "--shard",
                &format!("{k}/{n}"),
                "--threads",
                "1",
            ]);
            if k == 1 && n > 1 {
                // Part-way: status says what is missing, merge refuses.
                let status = ffsweep(&["status", o]);
                assert_eq!(status.status.code(), Some(1));
                let text = String::from_utf8_lossy(&status.stdout);
                assert!(
                    text.contains(&format!("shard 1/{n}")) && text.contains("missing"),
                    "{text}"
                );
                let merge = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
                    .args(["merge", o])
                    .output()
                    .unwrap();
                assert!(!merge.status.success());
                assert!(String::from_utf8_lossy(&merge.stderr).contains("missing"));
            }
        }
        let status = ffsweep(&["status", o]);
        assert_eq!(
            status.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&status.stdout)
        );
        ffsweep(&["merge", o]);
        assert_eq!(table(&out), table(&single), "{n} shards");
        assert!(
            out.join("summary.md").exists()
                && out.join("heatmaps").exists() == single.join("heatmaps").exists()
        );
    }
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}
