//! The command line as a user meets it: `ffsweep run` writes every output of the paper case,
//! and bad input is refused with the file, line, key and exit code 2, never a panic.

use crate::common::root;
use std::path::PathBuf;
use std::process::Command;

fn ffsweep() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ffsweep"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ffsweep-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn run_writes_summary_tables_and_plots() {
    let out = temp_dir("run");
    let status = ffsweep()
        .args([
            "run",
            root().join("sweeps/paper.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(
        stdout.contains("## Peak joint torques") && stdout.contains("prismatic vs model_based"),
        "{stdout}"
    );
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert_eq!(summary, stdout, "the printed summary is the written one");
    // Joints 5 to 7 of the paper case carry under 1 % of the largest peak under both
    // controllers: no relative change of two noise-level values (it printed +21818 %).
    for joint in 5..=7 {
        let row = summary
            .lines()
            .find(|l| l.starts_with(&format!("| {joint} |")))
            .unwrap();
        assert!(!row.contains('%') && row.ends_with("– |"), "{row}");
    }
    let runs = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    assert_eq!(runs.height(), 2);
    let status_column = runs.column("status").unwrap().str().unwrap().clone();
    assert!((0..2).all(|i| status_column.get(i) == Some("ok")));
    let traces = ffsweep::output::parquet::read_table(&out.join("traces.parquet")).unwrap();
    // 20 s at 200 Hz, plus the initial sample, per controller.
    assert_eq!(traces.height(), 2 * 4001);
    for png in [
        "joint_torques.png",
        "contact_force.png",
        "base_rates.png",
        "slider.png",
    ] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
            "{png}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_scenario_is_refused_with_file_line_key_and_exit_code_2() {
    let dir = temp_dir("bad");
    let file = dir.join("bad.toml");
    std::fs::write(&file, "[target]\nmass = -3.0\n[approach]\nspeed = 0.0\n").unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("{}:2:1: key `target.mass`", file.display())),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("{}:4:1: key `approach.speed`", file.display())),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");

    std::fs::write(&file, "[target]\nmass = \"heavy\"\n").unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("key `target.mass`") && stderr.contains(":2:"),
        "{stderr}"
    );

    std::fs::write(&file, "[robot]\nurdf = \"missing.urdf\"\n").unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.urdf"));

    // A malformed URDF: the message names the URDF and its line.
    let bad_urdf = dir.join("bad.urdf");
    std::fs::write(
        &bad_urdf,
        "<robot name=\"r\">\n  <link name=\"a\">\n</robot>\n",
    )
    .unwrap();
    std::fs::write(
        &file,
        format!("[robot]\nurdf = {:?}\n", bad_urdf.display().to_string()),
    )
    .unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("{}:3", bad_urdf.display())) && stderr.contains("malformed XML"),
        "{stderr}"
    );
    // An inertia that breaks the triangle inequality.
    let text = std::fs::read_to_string(root().join("sweeps/paper_arm.urdf"))
        .unwrap()
        .replacen("izz=\"7.4\"", "izz=\"70.4\"", 1);
    std::fs::write(&bad_urdf, text).unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("triangle inequality") && stderr.contains("bad.urdf:"),
        "{stderr}"
    );

    let urdf = root().join("sweeps/paper_arm.urdf");
    std::fs::write(
        &file,
        format!(
            "[robot]\nurdf = {:?}\njoint_angles_deg = [1.0, 2.0]\n",
            urdf.display().to_string()
        ),
    )
    .unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("robot.joint_angles_deg"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn devices_prints_no_runtime_dir_error_when_xdg_runtime_dir_is_unset_or_wrong() {
    // The Vulkan loader's window-system layers complain without a runtime directory, although
    // nothing here needs a display: the command gives itself one.
    for value in [None, Some("/nonexistent/ffsweep")] {
        let mut cmd = ffsweep();
        cmd.arg("devices");
        match value {
            None => cmd.env_remove("XDG_RUNTIME_DIR"),
            Some(v) => cmd.env("XDG_RUNTIME_DIR", v),
        };
        let out = cmd.output().unwrap();
        assert!(out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !stderr.contains("XDG_RUNTIME_DIR"),
            "XDG_RUNTIME_DIR={value:?}: {stderr}"
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("kernel memory per invocation"), "{stdout}");
        assert!(
            stdout.contains("floating-point operations per step"),
            "{stdout}"
        );
    }
}

#[test]
fn check_dump_shader_writes_the_kernel_for_the_sweeps_arm() {
    let out = temp_dir("dump-shader").join("kernel.wgsl");
    let status = ffsweep()
        .args([
            "check",
            root()
                .join("sweeps/approach_vs_mass.toml")
                .to_str()
                .unwrap(),
            "--dump-shader",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let source = std::fs::read_to_string(&out).unwrap();
    assert!(source.contains("const N_REVOLUTE: u32 = 7u;"));
    let module = naga::front::wgsl::parse_str(&source).expect("the dumped kernel parses");
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .expect("the dumped kernel validates");
}

#[test]
fn scenario_inputs_that_cannot_run_as_written_are_refused_with_their_line() {
    let dir = temp_dir("unintended");
    let file = dir.join("bad.toml");
    let urdf = format!(
        "[robot]\nurdf = {:?}\n",
        root().join("sweeps/paper_arm.urdf").display().to_string()
    );
    // (text after the [robot] table, key, line of the key)
    let cases = [
        ("[robot.links.9]\nmass = 2.0\n", "robot.links.9", 3),
        (
            "[actuators]\ntorque_limits = [1.0, 1.0, 1.0]\n",
            "actuators.torque_limits",
            4,
        ),
        (
            "[actuators]\ntorque_limit = 1.0\ntorque_limits = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n",
            "actuators.torque_limits",
            5,
        ),
        (
            "[[schedule]]\ntrigger = \"time\"\nat = 1e9\nstiffness = 10.0\n",
            "schedule[0].at",
            5,
        ),
        (
            "[[schedule]]\ntrigger = \"gap\"\ngap = -5.0\nstiffness = 10.0\n",
            "schedule[0].gap",
            5,
        ),
        (
            "[capture]\nenabled = true\nclosing_time = 1e300\n",
            "capture.closing_time",
            5,
        ),
        ("[integrator]\ndt = 0.5\n", "integrator.dt", 4),
    ];
    for (i, (rest, key, line)) in cases.iter().enumerate() {
        std::fs::write(&file, format!("{urdf}{rest}")).unwrap();
        let out = ffsweep()
            .args(["run", file.to_str().unwrap(), "--out"])
            .arg(dir.join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "case {i}: {stderr}");
        assert!(
            stderr.contains(&format!("{}:{line}:", file.display()))
                && stderr.contains(&format!("key `{key}`")),
            "case {i}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "case {i}: {stderr}");
    }
    // joint_angles_deg of the wrong length: named with its line.
    std::fs::write(&file, format!("{urdf}joint_angles_deg = [1.0, 2.0, 3.0]\n")).unwrap();
    let out = ffsweep()
        .args(["run", file.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("{}:3:", file.display()))
            && stderr.contains("robot.joint_angles_deg"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_stdout_ends_the_command_quietly_with_its_results_written() {
    let dir = temp_dir("closed-stdout");
    let out_dir = dir.join("out");
    let mut child = ffsweep()
        .args(["run", "--out"])
        .arg(&out_dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before the command prints its summary.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for f in ["runs.parquet", "summary.md", "traces.parquet"] {
        assert!(out_dir.join(f).exists(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn docs_writes_the_reference_that_docs_holds() {
    let dir = temp_dir("docs-command");
    let out = dir.join("reference");
    let o = ffsweep()
        .args(["docs", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["config.md", "tables.md", "metrics.md"] {
        let written = std::fs::read_to_string(out.join(name)).unwrap();
        let committed = std::fs::read_to_string(root().join("docs").join(name)).unwrap();
        assert!(
            written == committed,
            "docs/{name} differs from `ffsweep docs`"
        );
    }
    // A folder that cannot be made is bad input, named, with exit code 2.
    let file = dir.join("a_file");
    std::fs::write(&file, "x").unwrap();
    let o = ffsweep()
        .args(["docs", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--out") && !stderr.contains("panicked"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
