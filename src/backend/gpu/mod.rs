//! The GPU backend: the whole step of SPEC sections 3 to 8 in WGSL (`shaders/`), one instance
//! per invocation in f32, through wgpu (Vulkan).
//!
//! - The kernel is generated per joint count ([`shader`]): the stage files of `shaders/`, each a
//!   function of explicit inputs returning its outputs, in the order of the CPU step, with their
//!   loops over joints unrolled for the model. One pipeline per joint count, built on first use.
//! - Each instance is resolved on the host by [`Simulation::new`] (initial state and pose,
//!   target, trajectory, gains rotated into I, contact law, end stops, step counts) and packed
//!   ([`layout::pack`]) into [`layout::GpuInstance`] (constants), [`layout::GpuState`] (what
//!   evolves), [`layout::GpuMetrics`] (what is accumulated, read back at the end) and its robot
//!   model [`layout::GpuModel`] (instances of one chunk may carry different models of the same
//!   joint count; identical models are stored once). The actuators' delay line
//!   ([`layout::GpuDelayLine`]) has a buffer of its own, cleared on the device at a chunk's start.
//! - A chunk of instances runs as a sequence of dispatches of `steps_per_dispatch` steps each
//!   (1000; on lavapipe also within half its loop cap by the kernel's loop count, [`budget`],
//!   and fewer for chunks of more than 20,000 instances); each invocation checks the steps it
//!   completed and a canary loop, and the host checks every instance's metrics
//!   ([`layout::check_metrics`]). A chunk that fails on the device (error, lost device, short
//!   count, loop cap) is rerun on the CPU backend and counted ([`GpuBackend::fallback_chunks`]).
//! - f32 precision (SPEC section 9): every dispatch starts by computing the pose of the chain in
//!   double-f32 from the host's f64 initial data (the reference pose); each step then works with
//!   f32 changes from it, so tracking errors and the contact gap, differences of millimetre
//!   displacements, keep about 1e-13 m. Integrated coordinates and velocities are compensated
//!   (Kahan) sums with the opaque-zero trick; the base attitude is a quaternion stored as
//!   (w - 1, x, y, z) and renormalised every step by a small correction. [`DEVIATIONS`] lists
//!   what differs from the CPU path.
//! - Traces: with [`GpuBackend::run_traced`] the kernel writes a sample of each traced instance
//!   at its trace rate, read back at the end and turned into the CPU's trace rows.

mod adapter;
pub mod bench;
pub mod budget;
pub mod check;
mod dispatch;
pub mod layout;
pub mod memory;
mod select;
pub mod shader;
#[doc(hidden)]
pub mod testing;

use super::cpu;
use super::Backend;
use crate::instance::Instance;
use crate::model::RobotModel;
use crate::sim::metrics::RunMetrics;
use crate::sim::trace::Trace;
use crate::sim::Simulation;
use rayon::prelude::*;
use shader::KernelShape;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

pub use adapter::{ensure_runtime_dir, list_adapters, AdapterInfoLine};
pub use check::{check, CheckReport};
pub use select::{select_backend, BackendChoice, SelectedBackend};

/// Where the GPU path differs from the CPU reference by design (also printed by `check`).
pub const DEVIATIONS: &str = "\
- f32 arithmetic (the CPU path is f64). Positions are a reference pose plus small f32 changes: \
the reference is recomputed in double-f32 (about 48 bits) from the host's f64 initial data at \
the start of every dispatch (at most 1000 steps); tracking errors and the contact gap are \
differences of displacements; integrated coordinates and velocities are compensated sums.
- Controller model_based's G = Jdot_D thetad is the analytic time derivative of the GJM along \
the current motion; the CPU takes the backward difference of J_D over one control period. They \
agree to first order in the period (in f32 that difference would drown in the rounding of J_D). \
Under sensor models the CPU differences J_D of consecutive measurements; the kernel takes the \
rate of J_D along the motion the measurements make (the true rates plus the change over the \
period of the encoders', slider's and attitude's offsets from the true state, so the noise's \
difference is in it as on the CPU), at the CPU's control point, times the measured rates: equal \
to the CPU's to first order in the period and in the offsets.
- linear_momentum_drift and angular_momentum_drift are computed in plain f32 (the momenta of the \
bodies and the target summed each step): measured on the paper's cases they read up to 2e-6 \
(linear) and 1e-5 (angular) where the CPU's are 2e-7 and 3e-6, so a figure below about 1e-5 is \
rounding, not drift.
- The target's attitude is integrated only after a capture with grasp, as its rotation since \
the capture (the grasped point follows it); nothing else depends on it (the sphere is isotropic \
and friction uses its angular velocity only).
- max_condition_number and the singular status come from an f32 one-sided Jacobi SVD of the GJM \
(8 sweeps) instead of f64 eigenvalues of J J^T; an instance within a few percent of the bound \
may stop at a different check.
- The implicit solve goes by blocks (base Cholesky, then the Schur complement of the joints): \
the CPU's system in another order of operations.
- Failure messages carry f32 values.
- Capture (hold, capture, grasp spring-damper), the impedance schedule and the slider setpoint are in the kernel, with the schedule's and the capture's times as step counts: a `time` trigger fires at the first step at or past its time (as on the CPU), a `capture` trigger's delay and the closing time are rounded up to whole steps (the CPU compares times, so the two may differ by a step).
- Sensor models and actuator models (torque and force limits, a computation delay) are in the kernel, with the same noise streams as the CPU (Philox4x32-10, bit for bit) and Box-Muller in f32. Encoder and slider quantisation rounds the angle in double-f32 (the threshold where the f64 path puts it to about 1e-14 rad), but the true states of the two paths differ by f32 rounding, so a sample lying that close to a threshold may round to the neighbouring step on one path (a one-update jump of the command on one path only; where the loop amplifies it, as with noisy rates or difference rates at every step, the two runs part from there).
- A reference held in the base frame (`reference = \"base\"`) is kept as changes since its trigger (the tracking errors then, the base's turn from the quaternion product of the double-f32 attitudes, displacements in double-f32), not as the CPU's r and Q; a `base` phase while one is held keeps the first frame (the CPU takes it again, the same r and Q to rounding).
- The kernel is generated per joint count and per set of optional features (capture, schedule, sensors, actuators): a batch runs the kernel of the features its instances use, so a batch with every option off runs the kernel of the plain push.";

/// Errors of the GPU backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found (Vulkan): {0}")]
    NoAdapter(String),
    #[error("no adapter matches '{filter}'; available: {available}")]
    AdapterNotFound { filter: String, available: String },
    #[error("cannot open the device: {0}")]
    Device(String),
    #[error("the WGSL kernel did not compile: {0}")]
    Shader(String),
    #[error("GPU run failed: {0}")]
    Run(String),
}

/// Workgroup size of the kernel on a GPU (the pipeline constant WORKGROUP_SIZE of main.wgsl).
pub const WORKGROUP_SIZE: u32 = 64;
/// Workgroup size on lavapipe: one SIMD group of its 256-bit vectors, so that small batches
/// spread over the CPU cores (lavapipe runs a workgroup on one thread).
pub const LAVAPIPE_WORKGROUP_SIZE: u32 = 8;
/// Soft cap of instances per chunk.
pub const MAX_CHUNK: usize = 1 << 16;

/// Settings that tests change (through the hidden `testing` module).
#[derive(Default)]
struct Overrides {
    steps_per_dispatch: AtomicU32,
    /// 0: the adapter's model reads; 1: in place; 2: copied.
    model_reads: AtomicU32,
    max_chunk: AtomicUsize,
    inject_failures: AtomicUsize,
}

/// The GPU backend (see the module documentation).
pub struct GpuBackend {
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    device: wgpu::Device,
    queue: wgpu::Queue,
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// The kernel per shape (joint count and optional features), built once.
    pipelines: Mutex<HashMap<KernelShape, wgpu::ComputePipeline>>,
    buffers: Mutex<Option<dispatch::Buffers>>,
    errors: Arc<Mutex<Vec<String>>>,
    lost: Arc<AtomicBool>,
    fallbacks: AtomicUsize,
    notes: Mutex<Vec<String>>,
    overrides: Overrides,
    /// The stage-test module per joint count.
    test_modules: Mutex<HashMap<usize, wgpu::ShaderModule>>,
}

/// One storage binding of the kernel's layout.
fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The bindings of shaders/common.wgsl: params (uniform), models, instances, states, metrics,
/// traces (0 to 5), and the actuators' delay lines (8; declared only by the kernels with
/// actuators, bound for every kernel; 6 and 7 are the stage tests' input and output).
fn kernel_layout_entries() -> Vec<wgpu::BindGroupLayoutEntry> {
    vec![
        wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        },
        storage_entry(1, true),
        storage_entry(2, true),
        storage_entry(3, false),
        storage_entry(4, false),
        storage_entry(5, false),
        storage_entry(8, false),
    ]
}

impl GpuBackend {
    /// Open an adapter: the first whose name contains `adapter_filter` (case-insensitive), or
    /// else the best one (a discrete GPU before an integrated one before a CPU driver).
    pub fn new(adapter_filter: Option<&str>) -> Result<GpuBackend, GpuError> {
        let all = adapter::adapters();
        let names = || {
            all.iter()
                .map(|a| a.get_info().name)
                .collect::<Vec<_>>()
                .join(", ")
        };
        if all.is_empty() {
            return Err(GpuError::NoAdapter(
                "wgpu enumerated no adapter (is a Vulkan driver installed?)".into(),
            ));
        }
        let adapter = match adapter_filter {
            Some(filter) => {
                let f = filter.to_lowercase();
                all.iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&f))
                    .ok_or_else(|| GpuError::AdapterNotFound {
                        filter: filter.to_string(),
                        available: names(),
                    })?
            }
            None => all
                .iter()
                .min_by_key(|a| adapter::type_rank(&a.get_info()))
                .unwrap(),
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ffsweep"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(format!("{}: {e}", info.name)))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let lost = Arc::new(AtomicBool::new(false));
        {
            let sink = errors.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                sink.lock().unwrap().push(e.to_string());
            }));
            let lost = lost.clone();
            let errors = errors.clone();
            device.set_device_lost_callback(move |reason, message| {
                lost.store(true, Ordering::SeqCst);
                errors
                    .lock()
                    .unwrap()
                    .push(format!("device lost ({reason:?}): {message}"));
            });
        }
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ffsweep step"),
            entries: &kernel_layout_entries(),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ffsweep step"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        Ok(GpuBackend {
            info,
            limits,
            device,
            queue,
            layout,
            pipeline_layout,
            pipelines: Mutex::new(HashMap::new()),
            buffers: Mutex::new(None),
            errors,
            lost,
            fallbacks: AtomicUsize::new(0),
            notes: Mutex::new(Vec::new()),
            overrides: Overrides::default(),
            test_modules: Mutex::new(HashMap::new()),
        })
    }

    /// The kernel of the plain push (no optional feature) for models of `n_revolute` revolute
    /// joints (see [`GpuBackend::pipeline_for`]).
    pub fn pipeline(&self, n_revolute: usize) -> Result<wgpu::ComputePipeline, GpuError> {
        let shape = KernelShape::with_features(n_revolute, shader::Features::NONE)
            .map_err(|e| GpuError::Shader(e.0))?
            .reading_model(self.model_reads());
        self.pipeline_for(shape)
    }

    /// How this adapter's kernels read the robot model ([`shader::ModelReads`]): in place on a
    /// GPU, copied once per dispatch on a CPU driver.
    pub fn model_reads(&self) -> shader::ModelReads {
        match self.overrides.model_reads.load(Ordering::SeqCst) {
            1 => shader::ModelReads::InPlace,
            2 => shader::ModelReads::Copied,
            _ => shader::ModelReads::for_adapter(self.is_real_gpu()),
        }
    }

    /// The kernel of `shape` (joint count and optional features), generated ([`shader`]) and
    /// built on first use, then reused.
    pub fn pipeline_for(&self, shape: KernelShape) -> Result<wgpu::ComputePipeline, GpuError> {
        let mut pipelines = self.pipelines.lock().unwrap();
        if let Some(p) = pipelines.get(&shape) {
            return Ok(p.clone());
        }
        let source = shader::kernel_source(shape).map_err(|e| GpuError::Shader(e.0))?;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("ffsweep step"),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        let constants = [("WORKGROUP_SIZE", self.workgroup_size() as f64)];
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("ffsweep step"),
                layout: Some(&self.pipeline_layout),
                module: &module,
                entry_point: Some(shader::ENTRY_POINT),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    ..Default::default()
                },
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader(e.to_string()));
        }
        self.take_errors()?;
        self.warm_up(&pipeline)?;
        pipelines.insert(shape, pipeline.clone());
        Ok(pipeline)
    }

    /// Invocations per workgroup on this adapter.
    pub fn workgroup_size(&self) -> u32 {
        if self.is_lavapipe() {
            LAVAPIPE_WORKGROUP_SIZE
        } else {
            WORKGROUP_SIZE
        }
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// A discrete, integrated or virtual GPU (not a CPU driver such as lavapipe).
    pub fn is_real_gpu(&self) -> bool {
        adapter::is_real(&self.info)
    }

    /// Whether the adapter is Mesa's llvmpipe (lavapipe), with its silent loop cap.
    pub fn is_lavapipe(&self) -> bool {
        self.info.name.to_lowercase().contains("llvmpipe")
            || self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Chunks that failed on the device and were rerun on the CPU backend.
    pub fn fallback_chunks(&self) -> usize {
        self.fallbacks.load(Ordering::SeqCst)
    }

    /// Why each fallback happened.
    pub fn fallback_notes(&self) -> Vec<String> {
        self.notes.lock().unwrap().clone()
    }

    /// Instances per chunk: from the buffer-binding and dispatch limits.
    pub fn max_chunk(&self) -> usize {
        match self.overrides.max_chunk.load(Ordering::SeqCst) {
            0 => adapter::max_chunk_for(&self.limits),
            n => n,
        }
    }

    /// Steps per dispatch with condition checks every `condition_every` steps: within half of
    /// lavapipe's loop cap and at most 1000 there, 1000 on a real GPU.
    pub fn steps_per_dispatch(&self, condition_every: u64) -> u32 {
        self.steps_for(condition_every, 1, 0)
    }

    /// Steps per dispatch for a chunk of `instances`: on lavapipe, which runs the invocations on
    /// the CPU cores, also short enough that a dispatch of a large chunk stays within about
    /// LAVAPIPE_INSTANCE_STEPS_PER_DISPATCH instance-steps (at least 100 steps).
    /// `extra_per_step`: loop iterations a step of the kernel makes besides those of
    /// [`budget::ITERATIONS_PER_STEP`] (the actuator limits' passes).
    pub fn steps_for(&self, condition_every: u64, instances: usize, extra_per_step: u64) -> u32 {
        match self.overrides.steps_per_dispatch.load(Ordering::SeqCst) {
            0 if self.is_lavapipe() => {
                let by_work = (budget::LAVAPIPE_INSTANCE_STEPS_PER_DISPATCH
                    / instances.max(1) as u64)
                    .clamp(100, u32::MAX as u64) as u32;
                budget::lavapipe_steps_per_dispatch_with(condition_every, extra_per_step)
                    .min(by_work)
            }
            0 => budget::REAL_GPU_STEPS_PER_DISPATCH,
            n => n,
        }
    }

    /// Run every instance on the device, with no CPU fallback: the first failure is the error.
    pub fn run_checked(
        &self,
        model: &Arc<RobotModel>,
        instances: &[Instance],
    ) -> Result<Vec<RunMetrics>, GpuError> {
        let mut rows = Vec::with_capacity(instances.len());
        for chunk in instances.chunks(self.max_chunk()) {
            rows.extend(
                self.run_chunk(model, chunk, None)?
                    .into_iter()
                    .map(|(r, _)| r),
            );
        }
        Ok(rows)
    }

    /// Run resolved instances, each with its own robot model (`sim.robot`), on the device, with
    /// no CPU fallback. Instances the kernel cannot take (see [`layout::pack`]) run on the CPU.
    pub fn run_simulations(&self, sims: Vec<Simulation>) -> Result<Vec<RunMetrics>, GpuError> {
        let mut rows = Vec::with_capacity(sims.len());
        let mut sims = sims.into_iter();
        loop {
            let slots: Vec<Slot> = sims
                .by_ref()
                .take(self.max_chunk())
                .map(|sim| self.slot(sim, None))
                .collect();
            if slots.is_empty() {
                break;
            }
            rows.extend(self.run_slots(slots)?.into_iter().map(|(r, _)| r));
        }
        Ok(rows)
    }

    /// Pack a resolved instance for the device, or run it on the CPU where the kernel cannot
    /// take it (with a note).
    fn slot(&self, mut sim: Simulation, trace_rate: Option<f64>) -> Slot {
        match layout::pack(&sim, trace_rate) {
            Ok(p) => Slot::Gpu(Box::new(p)),
            Err(e) => {
                self.notes
                    .lock()
                    .unwrap()
                    .push(format!("an instance ran on the CPU: {}", e.0));
                let mut trace = trace_rate.map(|r| Trace::new(r, sim.dt(), sim.robot.n_revolute));
                let row = sim.run(trace.as_mut());
                Slot::Done(Box::new((row, trace)))
            }
        }
    }

    /// Run `instances` with the trace of each at its scenario's trace rate, read back from the
    /// device; no CPU fallback (the caller decides).
    pub fn run_traced(
        &self,
        model: &Arc<RobotModel>,
        instances: &[Instance],
    ) -> Result<Vec<(RunMetrics, Option<Trace>)>, GpuError> {
        let mut out = Vec::with_capacity(instances.len());
        for chunk in instances.chunks(self.max_chunk()) {
            let rates: Vec<f64> = chunk.iter().map(|i| i.scenario.run.trace_rate).collect();
            out.extend(self.run_chunk(model, chunk, Some(&rates))?);
        }
        Ok(out)
    }

    fn run_chunk(
        &self,
        model: &Arc<RobotModel>,
        chunk: &[Instance],
        trace_rates: Option<&[f64]>,
    ) -> Result<Vec<(RunMetrics, Option<Trace>)>, GpuError> {
        let slots = chunk
            .iter()
            .enumerate()
            .map(|(k, inst)| {
                if let Some(reason) = inst.invalid_reason() {
                    return Slot::Done(Box::new((cpu::invalid(reason), None)));
                }
                match Simulation::with_seed(model, &inst.scenario, inst.controller, inst.seed) {
                    Err(e) => Slot::Done(Box::new((
                        cpu::invalid(format!("{}: {}", e.key, e.message)),
                        None,
                    ))),
                    Ok(sim) => self.slot(sim, trace_rates.map(|r| r[k])),
                }
            })
            .collect();
        self.run_slots(slots)
    }

    fn take_errors(&self) -> Result<(), GpuError> {
        let mut errors = self.errors.lock().unwrap();
        if errors.is_empty() && !self.lost.load(Ordering::SeqCst) {
            return Ok(());
        }
        let text = errors.join("; ");
        errors.clear();
        Err(GpuError::Run(if text.is_empty() {
            "device lost".into()
        } else {
            text
        }))
    }

    fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Run(format!("poll: {e}")))?;
        self.take_errors()
    }
}

/// One instance of a chunk: packed for the device, or already given its row (invalid, or run on
/// the CPU because the kernel cannot take it).
enum Slot {
    Gpu(Box<layout::Packed>),
    Done(Box<(RunMetrics, Option<Trace>)>),
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!(
            "gpu ({}, {:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// Chunks of instances on the device; a chunk that fails there reruns on the CPU (rayon)
    /// and is counted in [`GpuBackend::fallback_chunks`].
    fn run(&self, model: &Arc<RobotModel>, instances: &[Instance]) -> Vec<RunMetrics> {
        let mut rows = Vec::with_capacity(instances.len());
        for chunk in instances.chunks(self.max_chunk()) {
            match self.run_chunk(model, chunk, None) {
                Ok(r) => rows.extend(r.into_iter().map(|(r, _)| r)),
                Err(e) => {
                    let note = format!(
                        "a chunk of {} instances (ids {}..={}) failed on {} and was rerun on the CPU: {e}",
                        chunk.len(),
                        chunk.first().map_or(0, |i| i.id),
                        chunk.last().map_or(0, |i| i.id),
                        self.info.name
                    );
                    eprintln!("warning: {note}");
                    self.notes.lock().unwrap().push(note);
                    self.fallbacks.fetch_add(1, Ordering::SeqCst);
                    rows.extend(
                        chunk
                            .par_iter()
                            .map(|i| cpu::run_one(model, i))
                            .collect::<Vec<_>>(),
                    );
                }
            }
        }
        rows
    }
}
