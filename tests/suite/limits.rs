//! Limits and checks before anything runs: each refusal exits with code 2, names the file, line
//! and key (or the option), gives the number and the limit, and writes nothing.

use crate::common::{root, temp_dir};
use std::path::PathBuf;
use std::process::{Command, Output};

/// A config beside the shipped ones (so `base = "paper.toml"` resolves).
fn write_config(name: &str, text: &str) -> PathBuf {
    let path = root()
        .join("sweeps")
        .join(format!("lim-{name}-{}.test.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

const HEAD: &str = "[sweep]\nbase = \"paper.toml\"\ncontrollers = [\"prismatic\"]\n";

const SHORT: &str = "\n[scenario.approach]\ngap = 0.0005\nspeed = 2.0e-3\nhold_time = 0.1\n";

/// Run `ffsweep sweep CONFIG --out DIR EXTRA...`; (code, stderr), and whether DIR was made.
fn sweep(name: &str, text: &str, extra: &[&str]) -> (Option<i32>, String, String, bool) {
    let config = write_config(name, text);
    let out = temp_dir(&format!("lim-{name}")).join("out");
    let mut args = vec![
        "sweep".to_string(),
        config.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o: Output = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(&args)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&config);
    let written = out.exists();
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!e.contains("panicked"), "{e}");
    (o.status.code(), e, config.display().to_string(), written)
}

/// Refused with exit 2, nothing written, and every `expected` text in the message.
fn refused(name: &str, text: &str, extra: &[&str], expected: &[&str]) {
    let (code, e, file, written) = sweep(name, text, extra);
    assert_eq!(code, Some(2), "{name}: {e}");
    assert!(!written, "{name}: the output folder was made: {e}");
    for x in expected {
        let x = x.replace("{file}", &file);
        assert!(e.contains(&x), "{name}: no `{x}` in: {e}");
    }
}

#[test]
fn a_time_step_of_a_picosecond_is_refused_with_the_steps_and_the_limit() {
    refused(
        "dt",
        &format!("{HEAD}\n[scenario.integrator]\ndt = 1e-12\n"),
        &[],
        &["{file}", "integrator.dt", "2.000e13 steps", "at most 1e10"],
    );
    // As an axis value, and a hold time of 1e300 s.
    refused(
        "dt-axis",
        &format!(
            "{HEAD}{SHORT}\n[[axes]]\nparameter = \"integrator.dt\"\nvalues = [1e-4, 1e-12]\n"
        ),
        &[],
        &[
            "{file}",
            "key `sweep`",
            "steps per instance",
            "at most 1e10",
        ],
    );
    refused(
        "hold",
        &format!("{HEAD}\n[scenario.approach]\nhold_time = 1e300\n"),
        &[],
        &["scenario.approach.hold_time", "at most 1e10"],
    );
}

#[test]
fn a_run_of_zero_steps_is_invalid() {
    refused(
        "zero",
        &format!("{HEAD}\n[scenario.approach]\ngap = 0.0\novershoot = 1e-9\nspeed = 1.0\nhold_time = 0.0\n"),
        &[],
        &["scenario.approach", "0 steps"],
    );
    // And `ffsweep run` of such a scenario.
    let dir = temp_dir("lim-zero-run");
    let file = dir.join("zero.toml");
    std::fs::write(
        &file,
        "[approach]\ngap = 0.0\novershoot = 1e-9\nspeed = 1.0\nhold_time = 0.0\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["run", file.to_str().unwrap(), "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 steps"));
    assert!(!dir.join("out").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn heatmap_bins_threads_and_memory_are_limited() {
    let axes = "\n[[axes]]\nparameter = \"slider.damping\"\nmin = 100.0\nmax = 1000.0\n\n[[axes]]\nparameter = \"slider.stiffness\"\nmin = 10.0\nmax = 100.0\n";
    let random = "[sweep]\nbase = \"paper.toml\"\ncontrollers = [\"prismatic\"]\nsampling = \"random\"\nsamples = 4\n";
    refused(
        "bins",
        &format!("{random}{SHORT}{axes}\n[[heatmaps]]\nx = \"slider.damping\"\ny = \"slider.stiffness\"\nmetric = \"peak_contact_force_N\"\nbins = 4000\n"),
        &[],
        &["{file}:26:", "key `heatmaps[0].bins`", "at most 1000 bins", "got 4000"],
    );
    refused(
        "threads",
        &format!("{HEAD}{SHORT}"),
        &["--threads", "100000"],
        &["--threads", "100000 worker threads", "expected at most"],
    );
    refused(
        "chunk",
        &format!("{random}chunk_size = 100000000\n{SHORT}{axes}"),
        &[],
        &["key `sweep.chunk_size`", "1 to 1000000", "got 100000000"],
    );
    // A memory estimate past what an address-space limit allows (bash's ulimit -v, KiB).
    let config = write_config(
        "memory",
        &format!("{random}chunk_size = 1000000\n{SHORT}{axes}")
            .replace("samples = 4", "samples = 2000000"),
    );
    let out = temp_dir("lim-memory").join("out");
    let o = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "ulimit -v 2000000 && exec {} sweep {} --out {}",
            env!("CARGO_BIN_EXE_ffsweep"),
            config.display(),
            out.display()
        ))
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&config);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("estimated") && e.contains("address-space limit") && e.contains("2.05 GB"),
        "{e}"
    );
    assert!(!out.exists());
}

#[test]
fn values_outside_a_parameters_domain_or_the_model_are_refused_before_the_run() {
    refused(
        "mass",
        &format!("{HEAD}{SHORT}\n[[axes]]\nparameter = \"target.mass\"\nvalues = [100.0, -5.0]\n"),
        &[],
        &[
            "{file}:12:",
            "key `axes[0].values`",
            "`target.mass` must be a finite number > 0, got -5",
        ],
    );
    refused(
        "dt0",
        &format!("{HEAD}{SHORT}\n[[axes]]\nparameter = \"integrator.dt\"\nmin = 0.0\nmax = 1e-4\ncount = 3\n"),
        &[],
        &["key `axes[0].min`", "`integrator.dt` must be a finite number > 0, got 0"],
    );
    refused(
        "joint",
        &format!(
            "{HEAD}{SHORT}\n[[axes]]\nparameter = \"robot.joint_angle.9\"\nvalues = [1.0, 2.0]\n"
        ),
        &[],
        &[
            "{file}:11:",
            "key `axes[0].parameter`",
            "names joint 9, but the robot model has 7 revolute joints",
        ],
    );
    refused(
        "disp-domain",
        &format!("{HEAD}{SHORT}\n[[dispersions]]\nparameter = \"target.mass\"\ndistribution = \"normal\"\nstd = 500.0\n"),
        &[],
        &["key `dispersions[0].std`", "`target.mass` must be a finite number > 0", "give `bounds`"],
    );
    refused(
        "disp-nan",
        &format!("{HEAD}{SHORT}\n[[dispersions]]\nparameter = \"target.velocity.x\"\ndistribution = \"normal\"\nmean = nan\nstd = 0.1\n"),
        &[],
        &["{file}:13:", "key `dispersions[0].mean`", "expected a finite number, got NaN"],
    );
    refused(
        "override-nan",
        &format!("{HEAD}{SHORT}\n[scenario.target]\nvelocity = [nan, 0.0, 0.0]\n"),
        &[],
        &["key `scenario.target.velocity`", "finite"],
    );
}

#[test]
fn duplicates_are_refused() {
    refused(
        "dup-controllers",
        "[sweep]\nbase = \"paper.toml\"\ncontrollers = [\"prismatic\", \"prismatic\"]\n",
        &[],
        &["{file}:3:", "key `sweep.controllers`", "listed twice"],
    );
    refused(
        "dup-dispersions",
        &format!("{HEAD}{SHORT}\n[[dispersions]]\nparameter = \"target.velocity.x\"\ndistribution = \"normal\"\nstd = 0.1\n\n[[dispersions]]\nparameter = \"target.velocity.x\"\ndistribution = \"normal\"\nstd = 0.2\n"),
        &[],
        &["key `dispersions[1].parameter`", "has two dispersions"],
    );
    refused(
        "dup-values",
        &format!("{HEAD}{SHORT}\n[[axes]]\nparameter = \"slider.damping\"\nvalues = [100.0, 200.0, 100.0]\n"),
        &[],
        &["key `axes[0].values`", "the value 100 is listed twice"],
    );
    refused(
        "x-is-y",
        &format!("{HEAD}{SHORT}\n[[axes]]\nparameter = \"slider.damping\"\nvalues = [100.0, 200.0]\n\n[[heatmaps]]\nx = \"slider.damping\"\ny = \"slider.damping\"\nmetric = \"peak_contact_force_N\"\n"),
        &[],
        &["key `heatmaps[0].y`", "needs two parameters"],
    );
}

#[test]
fn bad_options_are_refused_before_any_file_is_written() {
    let text = format!(
        "{HEAD}{SHORT}\n[[axes]]\nparameter = \"slider.damping\"\nvalues = [100.0, 200.0]\n"
    );
    refused(
        "trace",
        &text,
        &["--trace", "5000"],
        &[
            "--trace",
            "instance 5000 does not exist: the sweep has 2 instances",
        ],
    );
    refused("trace-twice", &text, &["--trace", "1,1"], &["listed twice"]);
    refused(
        "backend",
        &text,
        &["--backend", "foo"],
        &["invalid value 'foo' for '--backend"],
    );
    refused(
        "limit",
        &text,
        &["--limit", "0"],
        &["--limit", "expected at least 1 instance, got 0"],
    );
    refused(
        "shard",
        &text,
        &["--shard", "4/3"],
        &["--shard", "1 <= K <= N"],
    );
}

#[test]
fn slurm_values_cannot_add_lines_to_a_script() {
    let config = write_config("slurm", &format!("{HEAD}{SHORT}"));
    let out = temp_dir("lim-slurm").join("out");
    for (option, value) in [
        ("--partition", "gpu\n#SBATCH --wrap=evil"),
        ("--time", "02:00:00\nrm -rf ~"),
        ("--account", "a b"),
        ("--mem", "4G;x"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_ffsweep"))
            .args(["slurm", config.to_str().unwrap(), "--shards", "2", "--out"])
            .arg(&out)
            .args([option, value])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{option}: {e}");
        assert!(e.contains(option), "{option}: {e}");
        assert!(!out.exists(), "{option}: nothing is written");
    }
    let _ = std::fs::remove_file(&config);
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
}
