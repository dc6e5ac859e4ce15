//! What the GPU backend relies on in the driver, and its host-side safety nets: the compensated
//! sum survives the optimiser, lavapipe's silent loop cap is real and the canary catches it, a
//! dispatch past the cap is detected and the chunk reruns on the CPU, a failed chunk falls back,
//! chunking does not change results, invalid instances get the CPU's rows, adapters are listed.

use crate::common;

use ffsweep::backend::cpu::CpuBackend;
use ffsweep::backend::gpu::{self, budget, BackendChoice};
use ffsweep::backend::Backend;
use ffsweep::sim::metrics::Status;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sweep::instance::Instance;

fn short(paper: &Scenario, seconds: f64) -> Scenario {
    let mut s = paper.clone();
    let travel = s.approach.gap + s.approach.overshoot;
    s.approach.speed = travel / (0.75 * seconds);
    s.approach.hold_time = 0.25 * seconds;
    s
}

fn instances(paper: &Scenario, n: usize, seconds: f64) -> Vec<Instance> {
    (0..n)
        .map(|k| {
            let kind = [
                ControllerKind::ModelBased,
                ControllerKind::Prismatic,
                ControllerKind::Passive,
            ][k % 3];
            let mut s = short(paper, seconds);
            s.slider.stiffness = 20.0 + 10.0 * k as f64;
            let mut i = Instance::single(s, kind);
            i.id = k as u64;
            i
        })
        .collect()
}

#[test]
fn compensated_summation_survives_the_optimiser() {
    let Some(gpu) = gpu::testing::backend_for_tests() else {
        return;
    };
    let n = 60_000u32; // within the loop cap
    let term = 1e-4f32;
    let [naive, compensated, hi] = gpu.probe_compensated_sum(n, term).unwrap();
    let exact = n as f64 * term as f64;
    let err = |x: f32| (x as f64 - exact).abs() / exact;
    eprintln!(
        "sum of {n} x {term}: naive {naive} ({:.1e}), compensated {compensated} ({:.1e}), hi {hi}",
        err(naive),
        err(compensated)
    );
    assert!(
        err(naive) > 1e-5,
        "the naive f32 sum drifts (else the probe shows nothing)"
    );
    assert!(
        err(compensated) < 1e-7,
        "the compensation was optimised away"
    );
}

#[test]
fn the_loop_cap_is_real_on_lavapipe_and_the_canary_sees_it() {
    let Some(gpu) = gpu::testing::backend_for_tests() else {
        return;
    };
    let (small, canary_small) = gpu.probe_loop_cap(1000).unwrap();
    assert_eq!((small, canary_small), (1000, 2));
    let (big, canary_big) = gpu.probe_loop_cap(100_000).unwrap();
    eprintln!("a loop of 100000 ran {big} iterations, then the canary loop ran {canary_big} of 2");
    if gpu.is_lavapipe() {
        assert_eq!(
            big as u64,
            budget::LAVAPIPE_LOOP_CAP,
            "lavapipe's cap moved"
        );
        assert_eq!(canary_big, 1, "the canary must see the cap");
    } else {
        assert_eq!((big, canary_big), (100_000, 2));
    }
}

#[test]
fn a_dispatch_past_the_loop_cap_is_caught_and_the_chunk_reruns_on_the_cpu() {
    let Some(gpu) = gpu::testing::fresh_backend_for_tests() else {
        return;
    };
    let (model, paper) = common::paper();
    // 8 s at dt = 1e-4: 80,000 steps, more than the cap allows in one dispatch.
    let mut s = short(&paper, 8.0);
    s.target.enabled = false;
    let one = vec![Instance::single(s, ControllerKind::Prismatic)];
    // The host's count is tight: the largest dispatch it allows within 99 % of the cap runs
    // clean, and one 10 % longer than it allows within the whole cap is caught.
    let most = budget::steps_within(budget::LAVAPIPE_LOOP_CAP * 99 / 100, 100);
    gpu.set_steps_per_dispatch(most);
    gpu.run_checked(&model, &one)
        .expect("a dispatch within the counted budget runs clean");
    let past = budget::steps_within(budget::LAVAPIPE_LOOP_CAP, 100) * 11 / 10;
    eprintln!("clean at {most} steps per dispatch; trying {past}");
    // Past the cap: on lavapipe the kernel reports it, the host refuses the rows.
    gpu.set_steps_per_dispatch(past);
    match gpu.run_checked(&model, &one) {
        Err(e) if gpu.is_lavapipe() => eprintln!("caught as expected: {e}"),
        Err(e) => panic!("unexpected failure on {}: {e}", gpu.name()),
        Ok(_) if gpu.is_lavapipe() => panic!("a dispatch past lavapipe's loop cap went unnoticed"),
        Ok(_) => eprintln!("no loop cap on {}", gpu.name()),
    }
    // Through the Backend interface the chunk reruns on the CPU and is counted.
    let rows = gpu.run(&model, &one);
    let cpu = CpuBackend::new(1).run(&model, &one);
    if gpu.is_lavapipe() {
        assert_eq!(gpu.fallback_chunks(), 1);
        assert_eq!(
            format!("{rows:?}"),
            format!("{cpu:?}"),
            "the fallback rows are the CPU's"
        );
        assert!(gpu.fallback_notes()[0].contains("rerun on the CPU"));
    }
    gpu.set_steps_per_dispatch(0);
}

#[test]
fn a_failed_chunk_falls_back_to_the_cpu_and_is_counted() {
    let Some(gpu) = gpu::testing::fresh_backend_for_tests() else {
        return;
    };
    let (model, paper) = common::paper();
    let insts = instances(&paper, 7, 0.3);
    gpu.set_max_chunk(3);
    gpu.inject_failures(1);
    let rows = gpu.run(&model, &insts);
    assert_eq!(gpu.fallback_chunks(), 1);
    let cpu = CpuBackend::new(0).run(&model, &insts);
    // The first chunk (3 instances) is the CPU's, bit for bit; the others ran on the GPU (f32:
    // not the CPU's bits).
    assert_eq!(format!("{:?}", &rows[..3]), format!("{:?}", &cpu[..3]));
    for (g, c) in rows[3..].iter().zip(&cpu[3..]) {
        assert_ne!(format!("{g:?}"), format!("{c:?}"));
    }
    assert!(gpu.fallback_notes()[0].contains("injected"));
}

#[test]
fn chunking_does_not_change_the_results() {
    let Some(gpu) = gpu::testing::fresh_backend_for_tests() else {
        return;
    };
    let (model, paper) = common::paper();
    let insts = instances(&paper, 13, 0.3);
    let whole = gpu.run(&model, &insts);
    gpu.set_max_chunk(4);
    let chunked = gpu.run(&model, &insts);
    gpu.set_steps_per_dispatch(37);
    let short_dispatches = gpu.run(&model, &insts);
    assert_eq!(gpu.fallback_chunks(), 0);
    let key = |r: &ffsweep::sim::metrics::RunMetrics| {
        (
            r.status,
            r.steps,
            r.peak_joint_torque,
            r.final_base_velocity,
            r.contact_episodes,
        )
    };
    let largest = whole
        .iter()
        .map(|r| r.max_joint_torque())
        .fold(0.0, f64::max);
    let mut worst = 0.0f64;
    for ((a, b), c) in whole.iter().zip(&chunked).zip(&short_dispatches) {
        assert_eq!(key(a), key(b), "chunk size changed a row");
        // Another dispatch length re-bases the reference pose at other steps: f32 rounding-level
        // differences, which small torques (1e-4 of the largest) amplify; judged like the GPU
        // against the CPU, with the budget's 1 % and its floor of 1e-4 of the largest torque.
        assert_eq!(a.status, c.status);
        assert_eq!(a.steps, c.steps);
        for j in 0..7 {
            let d = (a.peak_joint_torque[j] - c.peak_joint_torque[j]).abs()
                / a.peak_joint_torque[j].max(1e-4 * largest);
            worst = worst.max(d);
            assert!(d <= 0.01, "joint {}: {d:.3e}", j + 1);
        }
    }
    eprintln!(
        "37 steps per dispatch against the default: worst peak torque difference {worst:.3e}"
    );
}

#[test]
fn results_are_identical_run_to_run_on_the_same_adapter() {
    let Some(gpu) = gpu::testing::fresh_backend_for_tests() else {
        return;
    };
    let (model, paper) = common::paper();
    let insts = instances(&paper, 9, 0.3);
    let bits = |rows: &[ffsweep::sim::metrics::RunMetrics]| -> Vec<Vec<String>> {
        rows.iter()
            .map(|m| {
                m.columns(7)
                    .into_iter()
                    .map(|c| match c.value {
                        ffsweep::sim::metrics::CellValue::Float(x) => {
                            format!("{}={:016x}", c.name, x.to_bits())
                        }
                        other => format!("{}={other:?}", c.name),
                    })
                    .collect()
            })
            .collect()
    };
    let first = bits(&gpu.run(&model, &insts));
    let second = bits(&gpu.run(&model, &insts));
    assert_eq!(gpu.fallback_chunks(), 0);
    assert_eq!(
        first, second,
        "the same instances on the same adapter give the same bits"
    );
}

#[test]
fn invalid_instances_get_the_cpu_rows() {
    let Some(gpu) = gpu::testing::backend_for_tests() else {
        return;
    };
    let (model, paper) = common::paper();
    let mut wrong_angles = paper.clone();
    wrong_angles.robot.joint_angles_deg = vec![0.0; 3];
    let mut negative_mass = paper.clone();
    negative_mass.target.mass = -1.0;
    let mut insts = vec![
        Instance::single(wrong_angles, ControllerKind::ModelBased),
        Instance::single(short(&paper, 0.2), ControllerKind::Prismatic),
        Instance::single(negative_mass, ControllerKind::Prismatic),
    ];
    for (k, i) in insts.iter_mut().enumerate() {
        i.id = k as u64;
    }
    let rows = gpu.run(&model, &insts);
    let cpu = CpuBackend::new(1).run(&model, &insts);
    assert_eq!(rows[0].status, Status::Invalid);
    assert_eq!(rows[2].status, Status::Invalid);
    assert_eq!(rows[0].failure, cpu[0].failure);
    assert_eq!(rows[2].failure, cpu[2].failure);
    assert_eq!(rows[1].status, Status::Ok);
}

#[test]
fn adapters_are_listed_and_auto_prefers_a_real_gpu() {
    let Some(gpu) = gpu::testing::backend_for_tests() else {
        return;
    };
    let adapters = gpu::list_adapters();
    for a in &adapters {
        eprintln!("{a}");
    }
    assert!(adapters.iter().any(|a| a.name == gpu.adapter_info().name));
    let (selected, notice) = gpu::select_backend(BackendChoice::Auto, None, 1).unwrap();
    if adapters.iter().any(|a| a.is_real_gpu) {
        assert!(selected.backend().name().starts_with("gpu"));
    } else {
        assert!(selected.backend().name().starts_with("cpu"));
        assert!(notice.unwrap().contains("running on the CPU backend"));
        assert!(!gpu.is_real_gpu());
    }
    let (cpu, _) = gpu::select_backend(BackendChoice::Cpu, None, 1).unwrap();
    assert!(cpu.backend().name().starts_with("cpu"));
    assert!(gpu::select_backend(BackendChoice::Gpu, Some("no such adapter"), 1).is_err());
}

#[test]
fn a_sweep_on_the_gpu_writes_the_traces_it_read_back_from_the_gpu() {
    let Some(_) = gpu::testing::backend_for_tests() else {
        return;
    };
    // The paper's two cases as a sweep, traced, on each backend.
    let dir = common::temp_dir("gpu-traces");
    let config = common::root().join("sweeps/paper.toml");
    let run = |backend: &str| {
        let out = dir.join(backend);
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_ffsweep"))
            .args([
                "sweep",
                config.to_str().unwrap(),
                "--backend",
                backend,
                "--trace",
                "0,1",
                "--out",
            ])
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success(), "ffsweep sweep --backend {backend}");
        ffsweep::output::parquet::read_table(&out.join("traces.parquet")).unwrap()
    };
    let g = run("gpu");
    let c = run("cpu");
    assert_eq!(g.height(), c.height());
    assert_eq!(
        g.height(),
        2 * 4001,
        "20 s at 200 Hz, and the initial row, per controller"
    );
    let col = |t: &polars::prelude::DataFrame, name: &str| -> Vec<f64> {
        t.column(name)
            .unwrap()
            .f64()
            .unwrap()
            .into_no_null_iter()
            .collect()
    };
    // Contact force samples within the budget (1 %, floor 1e-4 of the largest); the rows are
    // the GPU's (f32: not the CPU's bits).
    let (fg, fc) = (col(&g, "contact_force_N"), col(&c, "contact_force_N"));
    let floor = 1e-4 * fc.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let worst = fg
        .iter()
        .zip(&fc)
        .map(|(x, y)| (x - y).abs() / y.abs().max(floor))
        .fold(0.0, f64::max);
    assert!(worst <= 0.01, "contact force samples: {worst:.3e}");
    assert_ne!(fg, fc);
}

#[test]
fn bench_sizes_reports_each_batch_size_and_its_growth() {
    // `ffsweep bench --sizes`, which benches/gpu_device.sh reads: one line per size with its
    // instance-steps/s, each after the first against the previous size; a bad duration is
    // refused.
    if gpu::testing::backend_for_tests().is_none() {
        return;
    }
    let bin = env!("CARGO_BIN_EXE_ffsweep");
    let out = std::process::Command::new(bin)
        .args(["bench", "--sizes", "4,8", "--sim-seconds", "0.002"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sizes: Vec<&str> = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with("size "))
        .collect();
    assert_eq!(sizes.len(), 2, "{stdout}");
    assert!(
        sizes[0].contains("instance-steps/s") && !sizes[0].contains(" the rate of "),
        "{stdout}"
    );
    assert!(
        sizes[1].contains("the rate of 4 for x2.0 the instances"),
        "{stdout}"
    );
    let bad = std::process::Command::new(bin)
        .args(["bench", "--sizes", "4", "--sim-seconds", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--sim-seconds must be positive"));
}
