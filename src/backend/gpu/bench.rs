//! Throughput benchmark: instance-steps per second of the GPU and the CPU backend on the same
//! instances (copies of the paper case, shortened), for `ffsweep bench`.

use super::GpuBackend;
use crate::backend::cpu::CpuBackend;
use crate::backend::Backend;
use crate::instance::Instance;
use crate::model::RobotModel;
use crate::sim::scenario::{ControllerKind, Scenario};
use std::fmt;
use std::sync::Arc;
use std::time::Instant;

/// One timed run.
#[derive(Clone, Debug)]
pub struct BenchLine {
    pub backend: String,
    pub instances: usize,
    /// Steps completed over all instances.
    pub instance_steps: u64,
    pub seconds: f64,
    /// GPU chunks rerun on the CPU during the run (their time is included).
    pub fallback_chunks: usize,
    /// Time before the run that is not in `seconds`: the GPU kernel's compile for the model
    /// (about 15 s on lavapipe, once per process); 0 for the CPU.
    pub setup_seconds: f64,
}

impl BenchLine {
    pub fn instance_steps_per_second(&self) -> f64 {
        self.instance_steps as f64 / self.seconds
    }
}

impl fmt::Display for BenchLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:40} {:6} instances {:>10} instance-steps in {:7.2} s: {:>10.0} instance-steps/s",
            self.backend,
            self.instances,
            self.instance_steps,
            self.seconds,
            self.instance_steps_per_second()
        )?;
        if self.setup_seconds > 0.0 {
            write!(f, " (kernel compile before: {:.1} s)", self.setup_seconds)?;
        }
        if self.fallback_chunks > 0 {
            write!(
                f,
                " ({} chunk(s) fell back to the CPU)",
                self.fallback_chunks
            )?;
        }
        Ok(())
    }
}

/// `n` copies of `scenario` shortened to `duration` seconds ([`crate::bench::shortened`]),
/// alternating the controllers model_based and
/// prismatic.
pub fn paper_instances(scenario: &Scenario, n: usize, duration: f64) -> Vec<Instance> {
    let s = crate::bench::shortened(scenario, duration);
    (0..n)
        .map(|i| {
            let kind = if i % 2 == 0 {
                ControllerKind::ModelBased
            } else {
                ControllerKind::Prismatic
            };
            let mut inst = Instance::single(s.clone(), kind);
            inst.id = i as u64;
            inst
        })
        .collect()
}

/// Why the GPU kernel would not take one of `instances` (the first refused, by
/// [`super::layout::pack`]'s answer), if it takes them all: a refused instance runs on the CPU
/// inside a GPU run, so its time is not the GPU's.
pub fn refusal(model: &Arc<RobotModel>, instances: &[Instance]) -> Option<String> {
    instances.iter().find_map(|i| {
        let sim = crate::sim::Simulation::with_seed(model, &i.scenario, i.controller, i.seed);
        match sim {
            Ok(sim) => super::layout::pack(&sim, None).err().map(|e| e.0),
            Err(e) => Some(format!("{}: {}", e.key, e.message)),
        }
    })
}

/// Run `instances` on `backend`: their rows and the seconds it took.
pub fn timed_rows(
    backend: &dyn Backend,
    model: &Arc<RobotModel>,
    instances: &[Instance],
) -> (Vec<crate::sim::metrics::RunMetrics>, f64) {
    let start = Instant::now();
    let rows = backend.run(model, instances);
    (rows, start.elapsed().as_secs_f64())
}

fn time(backend: &dyn Backend, model: &Arc<RobotModel>, instances: &[Instance]) -> (u64, f64) {
    let (rows, seconds) = timed_rows(backend, model, instances);
    (rows.iter().map(|r| r.steps).sum(), seconds)
}

/// The GPU on the same instances with one shared robot model and with a model per instance:
/// each instance's scenario sets the base mass (`robot.base.mass`) to the URDF's changed by one
/// part in a million per instance, so that the instance's model is built from the scenario as
/// a sweep's is, no two models are equal and each is stored and read on its own. Both
/// through [`GpuBackend::run_simulations`]; the kernel is compiled before; the fastest of three
/// alternating runs of each.
pub fn bench_models(
    model: &Arc<RobotModel>,
    instances: &[Instance],
    gpu: &GpuBackend,
) -> Vec<BenchLine> {
    let _ = gpu.pipeline(model.n_revolute);
    let sims = |own: bool| -> Vec<crate::sim::Simulation> {
        instances
            .iter()
            .enumerate()
            .filter_map(|(k, i)| {
                let mut scenario = i.scenario.clone();
                if own {
                    scenario.robot.base.mass =
                        Some(model.base.mass * (1.0 + 1e-6 * (k + 1) as f64));
                }
                crate::sim::Simulation::new(model, &scenario, i.controller).ok()
            })
            .collect()
    };
    // Three runs of each, alternating, the fastest of each kept (other work on the machine
    // slows single runs).
    let mut lines: Vec<BenchLine> = Vec::new();
    for round in 0..3 {
        for (k, (label, own)) in [("one shared model", false), ("a model per instance", true)]
            .into_iter()
            .enumerate()
        {
            let batch = sims(own);
            let n = batch.len();
            let start = Instant::now();
            let rows = gpu.run_simulations(batch);
            let seconds = start.elapsed().as_secs_f64();
            let (steps, fallback) = match rows {
                Ok(r) => (r.iter().map(|m| m.steps).sum(), 0),
                Err(_) => (0, 1),
            };
            let line = BenchLine {
                backend: format!("{}, {label}", gpu.name()),
                instances: n,
                instance_steps: steps,
                seconds,
                fallback_chunks: fallback,
                setup_seconds: 0.0,
            };
            if round == 0 {
                lines.push(line);
            } else if line.instance_steps_per_second() > lines[k].instance_steps_per_second() {
                lines[k] = line;
            }
        }
    }
    lines
}

/// Time the given backends on the same instances (GPU first; its kernel is compiled before the
/// timed run and that time reported apart).
pub fn bench(
    model: &Arc<RobotModel>,
    instances: &[Instance],
    gpu: Option<&GpuBackend>,
    cpu: Option<&CpuBackend>,
) -> Vec<BenchLine> {
    let mut lines = Vec::new();
    if let Some(g) = gpu {
        let start = Instant::now();
        // A compile failure shows as a fallback to the CPU in the run below.
        let _ = g.pipeline(model.n_revolute);
        let setup_seconds = start.elapsed().as_secs_f64();
        let before = g.fallback_chunks();
        let (steps, seconds) = time(g, model, instances);
        lines.push(BenchLine {
            backend: g.name(),
            instances: instances.len(),
            instance_steps: steps,
            seconds,
            fallback_chunks: g.fallback_chunks() - before,
            setup_seconds,
        });
    }
    if let Some(c) = cpu {
        let (steps, seconds) = time(c, model, instances);
        lines.push(BenchLine {
            backend: c.name(),
            instances: instances.len(),
            instance_steps: steps,
            seconds,
            fallback_chunks: 0,
            setup_seconds: 0.0,
        });
    }
    lines
}

/// Where `ffsweep bench` times the capture options.
pub enum OptionBackend<'a> {
    Cpu(&'a CpuBackend),
    Gpu(&'a GpuBackend),
}

/// One option's line of `ffsweep bench`.
#[derive(Clone, Debug)]
pub struct OptionLine {
    /// The variant's label ("all off", an option's name, "all together").
    pub label: &'static str,
    /// The timed run and its check ([`crate::bench::OptionVariant::check`]), or why the
    /// backend does not take the variant's instances (they would run on the CPU).
    pub result: Result<(BenchLine, String), String>,
}

/// Time `n` instances of each of `variants` ([`crate::bench::option_variants`], alternating
/// the controllers) on `on`, one run each, in order. On the GPU, a variant some of whose
/// instances the kernel refuses ([`refusal`]) is not run: its line says why; the others run
/// one instance untimed first, so that the time excludes compiling the variant's kernel.
pub fn bench_options(
    model: &Arc<RobotModel>,
    variants: &[crate::bench::OptionVariant],
    n: usize,
    on: OptionBackend,
) -> Vec<OptionLine> {
    variants
        .iter()
        .map(|v| {
            let instances = crate::bench::alternating_instances(&v.scenario, n);
            let (backend, before): (&dyn Backend, usize) = match on {
                OptionBackend::Cpu(c) => (c, 0),
                OptionBackend::Gpu(g) => {
                    if let Some(why) = refusal(model, &instances) {
                        return OptionLine {
                            label: v.label(),
                            result: Err(why),
                        };
                    }
                    // Each feature set has its own kernel: compile it before the clock starts
                    // (one instance of the variant, untimed), as the paper case's line does.
                    let _ = g.run(model, &instances[..1]);
                    (g, g.fallback_chunks())
                }
            };
            let (rows, seconds) = timed_rows(backend, model, &instances);
            let fallback_chunks = match on {
                OptionBackend::Cpu(_) => 0,
                OptionBackend::Gpu(g) => g.fallback_chunks() - before,
            };
            let line = BenchLine {
                backend: backend.name(),
                instances: instances.len(),
                instance_steps: rows.iter().map(|r| r.steps).sum(),
                seconds,
                fallback_chunks,
                setup_seconds: 0.0,
            };
            OptionLine {
                label: v.label(),
                result: Ok((line, v.check(&rows))),
            }
        })
        .collect()
}
