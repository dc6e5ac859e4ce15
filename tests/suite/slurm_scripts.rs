//! The Slurm scripts as written (no cluster needed; `slurm` runs them on one): one task per
//! array element with `--ntasks=1` beside `--gpus-per-task`, logs named by array job and task
//! (`%A_%a`), the merge job with its own partition and time, `--account` and `--mem`, the
//! `sbatch` commands printed without `--submit`, a warning for more shards than chunks, and
//! `ffsweep status` on a folder whose shards have not started.

use crate::common::{root, temp_dir};
use std::process::Command;

#[test]
fn slurm_scripts_carry_every_option_and_status_knows_nothing_started() {
    let dir = temp_dir("slurm-scripts");
    let config = root()
        .join("sweeps")
        .join(format!("slurm-scripts-{}.test.toml", std::process::id()));
    // 3 chunks.
    std::fs::write(
        &config,
        "[sweep]\nbase = \"paper.toml\"\ncontrollers = [\"prismatic\"]\nchunk_size = 2\n\n[[axes]]\nparameter = \"slider.damping\"\nvalues = [100.0, 200.0, 300.0, 400.0, 500.0]\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["slurm", config.to_str().unwrap(), "--shards", "8", "--out"])
        .arg(&out)
        .args([
            "--partition",
            "gpu",
            "--gpus-per-task",
            "1",
            "--time",
            "02:00:00",
            "--account",
            "proj_1",
            "--mem",
            "4G",
            "--merge-partition",
            "cpu",
            "--merge-time",
            "00:20:00",
            "--backend",
            "auto",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning: 8 shards for 3 chunks: 5 array tasks will have nothing to do"),
        "{stderr}"
    );
    let shards = std::fs::read_to_string(out.join("slurm/shards.sbatch")).unwrap();
    let merge = std::fs::read_to_string(out.join("slurm/merge.sbatch")).unwrap();
    let out_abs = std::fs::canonicalize(&out).unwrap().display().to_string();
    for line in [
        "#SBATCH --array=1-8".to_string(),
        format!("#SBATCH --output={out_abs}/slurm/shard-%A_%a.log"),
        "#SBATCH --partition=gpu".into(),
        "#SBATCH --time=02:00:00".into(),
        "#SBATCH --ntasks=1".into(),
        "#SBATCH --gpus-per-task=1".into(),
        "#SBATCH --account=proj_1".into(),
        "#SBATCH --mem=4G".into(),
        "--backend auto".into(),
    ] {
        assert!(shards.contains(&line), "no `{line}` in:\n{shards}");
    }
    for line in [
        "#SBATCH --partition=cpu",
        "#SBATCH --time=00:20:00",
        "#SBATCH --account=proj_1",
        "#SBATCH --ntasks=1",
    ] {
        assert!(merge.contains(line), "no `{line}` in:\n{merge}");
    }
    assert!(
        !merge.contains("gpus") && !merge.contains("partition=gpu"),
        "{merge}"
    );
    assert!(
        stdout.contains("sbatch --parsable '")
            && stdout.contains("shards.sbatch'")
            && stdout.contains("sbatch --dependency=afterok:<array job id> '"),
        "{stdout}"
    );
    assert!(!out.join("chunks").exists(), "nothing ran");

    let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["status", out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("nothing has run yet") && text.contains("0 done, 3 missing"),
        "{text}"
    );
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(&dir);
}
