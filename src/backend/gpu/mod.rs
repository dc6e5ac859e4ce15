//! The GPU backend: the whole step of SPEC sections 3 to 8 in WGSL (`shaders/`), one instance
//! per invocation in f32, through wgpu (Vulkan).
//!
//! - Each instance is resolved on the host by [`Simulation::new`] (initial state and pose,
//!   target, trajectory, gains rotated into I, contact law, end stops, step counts) and packed
//!   into [`layout::GpuInstance`] (constants), [`layout::GpuState`] (what evolves) and
//!   [`layout::GpuMetrics`] (what is accumulated, the only buffer read back). The robot model
//!   comes from [`layout::GpuModel`], built from the URDF model.
//! - A chunk of instances runs as a sequence of dispatches of `steps_per_dispatch` steps each
//!   (1000; on lavapipe also within half its loop cap by the kernel's loop count, [`budget`],
//!   and fewer for chunks of more than 20,000 instances); each
//!   invocation checks the steps it completed and a canary loop, and the host checks every
//!   instance's metrics ([`layout::check_metrics`]). A chunk that fails on the device (error,
//!   lost device, short count, loop cap) is rerun on the CPU backend and counted
//!   ([`GpuBackend::fallback_chunks`]).
//! - f32 precision (SPEC section 9): every dispatch starts by computing the pose of the chain in
//!   double-f32 from the host's f64 initial data (the reference pose); each step then works with
//!   f32 changes from it, so tracking errors and the contact gap, differences of millimetre
//!   displacements, keep about 1e-13 m. Integrated coordinates and velocities are compensated
//!   (Kahan) sums with the opaque-zero trick; the base attitude is a quaternion stored as
//!   (w - 1, x, y, z) and renormalised every step by a small correction. Every loop over joints
//!   is written out in WGSL with constant indices under the pipeline constants N_JOINTS and
//!   N_REVOLUTE, set from the model (lavapipe's cost of a dynamically indexed array grows with
//!   its size). [`DEVIATIONS`] lists what differs from the CPU path.

pub mod bench;
pub mod budget;
pub mod check;
pub mod layout;
pub mod shader;

use super::cpu::{self, CpuBackend};
use super::Backend;
use crate::model::RobotModel;
use crate::sim::metrics::RunMetrics;
use crate::sim::Simulation;
use crate::sweep::instance::Instance;
use layout::{GpuInstance, GpuMetrics, GpuModel, GpuParams, GpuState, Packed};
use rayon::prelude::*;
use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

pub use check::{check, CheckReport};

/// Where the GPU path differs from the CPU reference by design (also printed by `check`).
pub const DEVIATIONS: &str = "\
- f32 arithmetic (the CPU path is f64). Positions are a reference pose plus small f32 changes: \
the reference is recomputed in double-f32 (about 48 bits) from the host's f64 initial data at \
the start of every dispatch (at most 1000 steps); tracking errors and the contact gap are \
differences of displacements; integrated coordinates and velocities are compensated sums.
- Controller model_based's G = Jdot_D thetad is the analytic time derivative of the GJM along \
the current motion; the CPU takes the backward difference of J_D over one control period. They \
agree to first order in the period (in f32 that difference would drown in the rounding of J_D).
- linear_momentum_drift and angular_momentum_drift are not computed on the device: reported NaN.
- The target's attitude is not integrated (nothing depends on it: the sphere is isotropic and \
friction uses its angular velocity only).
- max_condition_number and the singular status come from an f32 one-sided Jacobi SVD of the GJM \
(8 sweeps) instead of f64 eigenvalues of J J^T; an instance within a few percent of the bound \
may stop at a different check.
- The implicit solve goes by blocks (base Cholesky, then the Schur complement of the joints): \
the CPU's system in another order of operations.
- Failure messages carry f32 values.";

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

/// One adapter as `ffsweep devices` lists it.
#[derive(Clone, Debug)]
pub struct AdapterInfoLine {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub is_real_gpu: bool,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroups_per_dimension: u32,
    pub max_compute_invocations_per_workgroup: u32,
    /// Instances per chunk the backend would use on it.
    pub max_chunk: usize,
}

impl fmt::Display for AdapterInfoLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} ({}, {}{}{}): storage binding {} MiB, buffer {} MiB, {} workgroups/dim, {} invocations/workgroup, up to {} instances per chunk{}",
            self.name,
            self.backend,
            self.device_type,
            if self.driver.is_empty() { "" } else { ", " },
            self.driver,
            self.max_storage_buffer_binding_size >> 20,
            self.max_buffer_size >> 20,
            self.max_compute_workgroups_per_dimension,
            self.max_compute_invocations_per_workgroup,
            self.max_chunk,
            if self.is_real_gpu { "" } else { " [not a real GPU]" }
        )
    }
}

/// Workgroup size of the kernel on a GPU (the pipeline constant WORKGROUP_SIZE of step.wgsl).
pub const WORKGROUP_SIZE: u32 = 64;
/// Workgroup size on lavapipe: one SIMD group of its 256-bit vectors, so that small batches
/// spread over the CPU cores (lavapipe runs a workgroup on one thread).
pub const LAVAPIPE_WORKGROUP_SIZE: u32 = 8;
/// Soft cap of instances per chunk.
pub const MAX_CHUNK: usize = 1 << 16;
/// Steps of work per queue submission (a batch of dispatches), to keep the queue short.
const STEPS_PER_SUBMIT: u64 = 20_000;

fn is_real(info: &wgpu::AdapterInfo) -> bool {
    matches!(
        info.device_type,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

fn type_rank(info: &wgpu::AdapterInfo) -> u32 {
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn max_chunk_for(limits: &wgpu::Limits) -> usize {
    let per = std::mem::size_of::<GpuInstance>()
        .max(std::mem::size_of::<GpuState>())
        .max(std::mem::size_of::<GpuMetrics>()) as u64;
    let by_binding = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size)
        / per;
    let by_dispatch = limits.max_compute_workgroups_per_dimension as u64
        * LAVAPIPE_WORKGROUP_SIZE.min(WORKGROUP_SIZE) as u64;
    (by_binding.min(by_dispatch) as usize).clamp(1, MAX_CHUNK)
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn adapters() -> Vec<wgpu::Adapter> {
    pollster::block_on(instance().enumerate_adapters(wgpu::Backends::all()))
}

/// Every adapter wgpu sees, with the limits that matter here.
pub fn list_adapters() -> Vec<AdapterInfoLine> {
    adapters()
        .iter()
        .map(|a| {
            let info = a.get_info();
            let limits = a.limits();
            AdapterInfoLine {
                name: info.name.clone(),
                backend: format!("{:?}", info.backend),
                device_type: format!("{:?}", info.device_type),
                driver: [info.driver.as_str(), info.driver_info.as_str()]
                    .iter()
                    .filter(|s| !s.is_empty())
                    .copied()
                    .collect::<Vec<_>>()
                    .join(" "),
                is_real_gpu: is_real(&info),
                max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
                max_buffer_size: limits.max_buffer_size,
                max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
                max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
                max_chunk: max_chunk_for(&limits),
            }
        })
        .collect()
}

/// Buffers of one chunk, reused by the next while large enough.
struct Buffers {
    capacity: usize,
    params: wgpu::Buffer,
    model: wgpu::Buffer,
    instances: wgpu::Buffer,
    states: wgpu::Buffer,
    metrics: wgpu::Buffer,
    readback: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// The GPU backend (see the module documentation).
pub struct GpuBackend {
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    device: wgpu::Device,
    queue: wgpu::Queue,
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    /// The kernel specialised per model size: ((n_joints, n_revolute), pipeline), built once.
    pipelines: Mutex<Vec<((u32, u32), wgpu::ComputePipeline)>>,
    layout: wgpu::BindGroupLayout,
    buffers: Mutex<Option<Buffers>>,
    errors: Arc<Mutex<Vec<String>>>,
    lost: Arc<AtomicBool>,
    fallbacks: AtomicUsize,
    notes: Mutex<Vec<String>>,
    steps_override: AtomicU32,
    chunk_override: AtomicUsize,
    inject_failures: AtomicUsize,
}

impl GpuBackend {
    /// Open an adapter: the first whose name contains `adapter_filter` (case-insensitive), or
    /// else the best one (a discrete GPU before an integrated one before a CPU driver).
    pub fn new(adapter_filter: Option<&str>) -> Result<GpuBackend, GpuError> {
        let all = adapters();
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
            None => all.iter().min_by_key(|a| type_rank(&a.get_info())).unwrap(),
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
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("ffsweep step"),
            source: wgpu::ShaderSource::Wgsl(shader::source().into()),
        });
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ffsweep step"),
            entries: &[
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
                storage(1, true),
                storage(2, true),
                storage(3, false),
                storage(4, false),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ffsweep step"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader(e.to_string()));
        }
        Ok(GpuBackend {
            info,
            limits,
            device,
            queue,
            module,
            pipeline_layout,
            pipelines: Mutex::new(Vec::new()),
            layout,
            buffers: Mutex::new(None),
            errors,
            lost,
            fallbacks: AtomicUsize::new(0),
            notes: Mutex::new(Vec::new()),
            steps_override: AtomicU32::new(0),
            chunk_override: AtomicUsize::new(0),
            inject_failures: AtomicUsize::new(0),
        })
    }

    /// The kernel for `model`: the WGSL module with the pipeline constants N_JOINTS and
    /// N_REVOLUTE set from the model (every loop over joints is written out in WGSL, guarded by
    /// them). Built on first use, then reused.
    pub fn pipeline(&self, model: &RobotModel) -> Result<wgpu::ComputePipeline, GpuError> {
        let key = (model.n_joints() as u32, model.n_revolute as u32);
        let mut pipelines = self.pipelines.lock().unwrap();
        if let Some((_, p)) = pipelines.iter().find(|(k, _)| *k == key) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let constants = [
            ("N_JOINTS", key.0 as f64),
            ("N_REVOLUTE", key.1 as f64),
            ("WORKGROUP_SIZE", self.workgroup_size() as f64),
        ];
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("ffsweep step"),
                layout: Some(&self.pipeline_layout),
                module: &self.module,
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
        pipelines.push((key, pipeline.clone()));
        Ok(pipeline)
    }

    /// One empty dispatch (no instance): lavapipe compiles the kernel to machine code at its
    /// first dispatch (about 10 s for this kernel on 2 cores), so that this happens here, once,
    /// and not in the first chunk's time.
    fn warm_up(&self, pipeline: &wgpu::ComputePipeline) -> Result<(), GpuError> {
        let mut guard = self.buffers.lock().unwrap();
        let b = self.ensure_buffers(&mut guard, 1);
        let params = GpuParams {
            n_instances: 0,
            steps: 1,
            zero: 0,
            canary: 2,
        };
        self.queue
            .write_buffer(&b.params, 0, bytemuck::bytes_of(&params));
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ffsweep warm-up"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &b.bind_group, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        self.queue.submit([encoder.finish()]);
        self.wait()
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
        is_real(&self.info)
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

    /// Override the steps per dispatch (0: the adapter's default). For tests and tuning.
    pub fn set_steps_per_dispatch(&self, steps: u32) {
        self.steps_override.store(steps, Ordering::SeqCst);
    }

    /// Override the instances per chunk (0: from the device limits). For tests.
    pub fn set_max_chunk(&self, instances: usize) {
        self.chunk_override.store(instances, Ordering::SeqCst);
    }

    /// Make the next `n` chunks fail as a lost device would (tests of the CPU fallback).
    pub fn inject_failures(&self, n: usize) {
        self.inject_failures.store(n, Ordering::SeqCst);
    }

    /// Instances per chunk: from the buffer-binding and dispatch limits.
    pub fn max_chunk(&self) -> usize {
        match self.chunk_override.load(Ordering::SeqCst) {
            0 => max_chunk_for(&self.limits),
            n => n,
        }
    }

    /// Steps per dispatch for `model` with condition checks every `condition_every` steps:
    /// within half of lavapipe's loop cap and at most 1000 there, 1000 on a real GPU.
    pub fn steps_per_dispatch(&self, model: &RobotModel, condition_every: u64) -> u32 {
        self.steps_for(model, condition_every, 1)
    }

    /// Steps per dispatch for a chunk of `instances`: on lavapipe, which runs the invocations on
    /// the CPU cores, also short enough that a dispatch of a large chunk stays within about
    /// LAVAPIPE_INSTANCE_STEPS_PER_DISPATCH instance-steps (at least 100 steps).
    pub fn steps_for(&self, model: &RobotModel, condition_every: u64, instances: usize) -> u32 {
        match self.steps_override.load(Ordering::SeqCst) {
            0 if self.is_lavapipe() => {
                let by_work = (budget::LAVAPIPE_INSTANCE_STEPS_PER_DISPATCH
                    / instances.max(1) as u64)
                    .clamp(100, u32::MAX as u64) as u32;
                budget::lavapipe_steps_per_dispatch(model, condition_every).min(by_work)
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
            rows.extend(self.run_chunk(model, chunk)?);
        }
        Ok(rows)
    }

    fn run_chunk(
        &self,
        model: &Arc<RobotModel>,
        chunk: &[Instance],
    ) -> Result<Vec<RunMetrics>, GpuError> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(GpuError::Run("the device was lost earlier".into()));
        }
        if self
            .inject_failures
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
            .is_ok()
        {
            return Err(GpuError::Run("injected device failure (test)".into()));
        }
        let mut rows: Vec<Option<RunMetrics>> = vec![None; chunk.len()];
        let mut packed: Vec<Packed> = Vec::new();
        let mut slots = Vec::new();
        for (i, inst) in chunk.iter().enumerate() {
            if let Some(reason) = inst.invalid_reason() {
                rows[i] = Some(cpu::invalid(reason));
                continue;
            }
            match Simulation::with_seed(model, &inst.scenario, inst.controller, inst.seed) {
                Err(e) => rows[i] = Some(cpu::invalid(format!("{}: {}", e.key, e.message))),
                Ok(sim) => match layout::pack(model, &sim) {
                    Ok(p) => {
                        packed.push(p);
                        slots.push(i);
                    }
                    Err(e) => {
                        self.notes
                            .lock()
                            .unwrap()
                            .push(format!("instance {} ran on the CPU: {}", inst.id, e.0));
                        rows[i] = Some(cpu::run_one(model, inst));
                    }
                },
            }
        }
        if !packed.is_empty() {
            // Neighbouring invocations run in lockstep (a SIMD group on lavapipe, a warp on a
            // GPU): grouping instances of the same controller, contact setting and length keeps
            // them on the same code path. Each instance is computed alone, so the order changes
            // no result.
            let mut order: Vec<usize> = (0..packed.len()).collect();
            order.sort_by_key(|&k| {
                let i = &packed[k].instance;
                (
                    i.controller,
                    i.target_enabled,
                    std::cmp::Reverse(i.total_steps),
                )
            });
            let packed: Vec<Packed> = order.iter().map(|&k| packed[k].clone()).collect();
            let slots: Vec<usize> = order.iter().map(|&k| slots[k]).collect();
            let out = self.execute(model, &packed)?;
            for ((m, p), &i) in out.iter().zip(&packed).zip(&slots) {
                layout::check_metrics(m, p)
                    .map_err(|e| GpuError::Run(format!("instance {}: {e}", chunk[i].id)))?;
                rows[i] = Some(layout::unpack(m, p));
            }
        }
        Ok(rows.into_iter().map(|r| r.unwrap()).collect())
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

    fn ensure_buffers<'a>(&self, guard: &'a mut Option<Buffers>, n: usize) -> &'a Buffers {
        if guard.as_ref().is_none_or(|b| b.capacity < n) {
            let capacity = n.max(guard.as_ref().map_or(0, |b| b.capacity));
            let device = &self.device;
            let buffer = |label: &str, size: usize, usage: wgpu::BufferUsages| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size.max(16) as u64,
                    usage,
                    mapped_at_creation: false,
                })
            };
            use wgpu::BufferUsages as U;
            let params = buffer(
                "params",
                std::mem::size_of::<GpuParams>(),
                U::UNIFORM | U::COPY_DST,
            );
            let model = buffer(
                "model",
                std::mem::size_of::<GpuModel>(),
                U::STORAGE | U::COPY_DST,
            );
            let instances = buffer(
                "instances",
                capacity * std::mem::size_of::<GpuInstance>(),
                U::STORAGE | U::COPY_DST,
            );
            let states = buffer(
                "states",
                capacity * std::mem::size_of::<GpuState>(),
                U::STORAGE | U::COPY_DST,
            );
            let metrics_size = capacity * std::mem::size_of::<GpuMetrics>();
            let metrics = buffer(
                "metrics",
                metrics_size,
                U::STORAGE | U::COPY_DST | U::COPY_SRC,
            );
            let readback = buffer("readback", metrics_size, U::MAP_READ | U::COPY_DST);
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ffsweep step"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: model.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: instances.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: states.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: metrics.as_entire_binding(),
                    },
                ],
            });
            *guard = Some(Buffers {
                capacity,
                params,
                model,
                instances,
                states,
                metrics,
                readback,
                bind_group,
            });
        }
        guard.as_ref().unwrap()
    }

    /// Run packed instances to their end on the device; their metrics, in order.
    fn execute(&self, model: &RobotModel, packed: &[Packed]) -> Result<Vec<GpuMetrics>, GpuError> {
        let n = packed.len();
        let pipeline = self.pipeline(model)?;
        let mut guard = self.buffers.lock().unwrap();
        let b = self.ensure_buffers(&mut guard, n);
        let q = &self.queue;
        let instances: Vec<GpuInstance> = packed.iter().map(|p| p.instance).collect();
        let states: Vec<GpuState> = packed.iter().map(|p| p.state).collect();
        let metrics: Vec<GpuMetrics> = packed.iter().map(|p| p.metrics).collect();
        q.write_buffer(
            &b.model,
            0,
            bytemuck::bytes_of(&GpuModel::from_model(model)),
        );
        q.write_buffer(&b.instances, 0, bytemuck::cast_slice(&instances));
        q.write_buffer(&b.states, 0, bytemuck::cast_slice(&states));
        q.write_buffer(&b.metrics, 0, bytemuck::cast_slice(&metrics));
        let condition_every = packed
            .iter()
            .map(|p| p.instance.condition_every as u64)
            .min()
            .unwrap_or(1);
        let steps = self.steps_for(model, condition_every, n).max(1);
        let params = GpuParams {
            n_instances: n as u32,
            steps,
            zero: 0,
            canary: 2,
        };
        q.write_buffer(&b.params, 0, bytemuck::bytes_of(&params));
        let most = packed.iter().map(|p| p.total_steps).max().unwrap_or(0);
        // The last dispatch only finalizes the instances that ended on a dispatch boundary.
        let dispatches = most.div_ceil(steps as u64) + 1;
        let per_submit = (STEPS_PER_SUBMIT / steps as u64).max(1);
        let groups = (n as u32).div_ceil(self.workgroup_size());
        let mut done = 0;
        while done < dispatches {
            let batch = per_submit.min(dispatches - done);
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("ffsweep steps"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &b.bind_group, &[]);
                for _ in 0..batch {
                    pass.dispatch_workgroups(groups, 1, 1);
                }
            }
            q.submit([encoder.finish()]);
            self.wait()?;
            done += batch;
        }
        let size = (n * std::mem::size_of::<GpuMetrics>()) as u64;
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        encoder.copy_buffer_to_buffer(&b.metrics, 0, &b.readback, 0, size);
        q.submit([encoder.finish()]);
        let slice = b.readback.slice(0..size);
        let mapped = Arc::new(Mutex::new(None));
        {
            let mapped = mapped.clone();
            slice.map_async(wgpu::MapMode::Read, move |r| {
                *mapped.lock().unwrap() = Some(r);
            });
        }
        self.wait()?;
        match mapped.lock().unwrap().take() {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(GpuError::Run(format!("readback: {e}"))),
            None => return Err(GpuError::Run("readback never completed".into())),
        }
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Run(format!("readback: {e}")))?;
            bytemuck::cast_slice::<u8, GpuMetrics>(&view).to_vec()
        };
        b.readback.unmap();
        Ok(out)
    }

    fn probe(&self, entry: &str, n: u32, term: f32) -> Result<Vec<f32>, GpuError> {
        use wgpu::util::DeviceExt;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("ffsweep probe"),
                source: wgpu::ShaderSource::Wgsl(shader::probe_source().into()),
            });
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("ffsweep probe"),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
        let params = GpuParams {
            n_instances: 1,
            steps: 0,
            zero: 0,
            canary: 2,
        };
        let input = [n, term.to_bits(), 0, 0];
        let d = &self.device;
        let uniform = |contents: &[u8]| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents,
                usage: wgpu::BufferUsages::UNIFORM,
            })
        };
        let params_buf = uniform(bytemuck::bytes_of(&params));
        let input_buf = uniform(bytemuck::cast_slice(&input));
        let out = d.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 16,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 16,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: out.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: input_buf.as_entire_binding(),
                },
            ],
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader(e.to_string()));
        }
        let mut encoder = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&out, 0, &readback, 0, 16);
        self.queue.submit([encoder.finish()]);
        readback.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        self.wait()?;
        let view = readback
            .slice(..)
            .get_mapped_range()
            .map_err(|e| GpuError::Run(e.to_string()))?;
        Ok(bytemuck::cast_slice::<u8, f32>(&view).to_vec())
    }

    /// The probe of the compensated sum: [naive, compensated (hi - lo), hi] of `n` copies of
    /// `term`, summed on the device with common.wgsl's `kahan`.
    pub fn probe_compensated_sum(&self, n: u32, term: f32) -> Result<[f32; 3], GpuError> {
        let v = self.probe("probe_sum", n, term)?;
        Ok([v[0], v[1], v[2]])
    }

    /// The probe of the loop cap: (iterations done of a loop of `n`, canary count; 2 when the
    /// cap was not hit).
    pub fn probe_loop_cap(&self, n: u32) -> Result<(u32, u32), GpuError> {
        let v = self.probe("probe_loop_cap", n, 0.0)?;
        Ok((v[0] as u32, v[1] as u32))
    }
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
            match self.run_chunk(model, chunk) {
                Ok(r) => rows.extend(r),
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

/// `--backend` of the CLI.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    Cpu,
    Gpu,
    /// A real GPU when there is one, else the CPU backend (with a printed notice).
    Auto,
}

impl std::str::FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cpu" => Ok(BackendChoice::Cpu),
            "gpu" => Ok(BackendChoice::Gpu),
            "auto" => Ok(BackendChoice::Auto),
            _ => Err(format!("expected cpu, gpu or auto, got '{s}'")),
        }
    }
}

/// The backend a command runs on.
pub enum SelectedBackend {
    Cpu(CpuBackend),
    Gpu(Box<GpuBackend>),
}

impl SelectedBackend {
    pub fn backend(&self) -> &dyn Backend {
        match self {
            SelectedBackend::Cpu(b) => b,
            SelectedBackend::Gpu(b) => b.as_ref(),
        }
    }

    /// GPU chunks rerun on the CPU (0 for the CPU backend).
    pub fn fallback_chunks(&self) -> usize {
        match self {
            SelectedBackend::Cpu(_) => 0,
            SelectedBackend::Gpu(b) => b.fallback_chunks(),
        }
    }
}

/// Pick the backend of `--backend choice [--adapter SUBSTRING]`; `threads` for the CPU backend.
/// Returns the backend and, for `auto` without a real GPU, the notice to print. With `auto`, an
/// `--adapter` that names a CPU driver (e.g. llvmpipe) is honoured.
pub fn select_backend(
    choice: BackendChoice,
    adapter: Option<&str>,
    threads: usize,
) -> Result<(SelectedBackend, Option<String>), GpuError> {
    match choice {
        BackendChoice::Cpu => Ok((SelectedBackend::Cpu(CpuBackend::new(threads)), None)),
        BackendChoice::Gpu => Ok((
            SelectedBackend::Gpu(Box::new(GpuBackend::new(adapter)?)),
            None,
        )),
        BackendChoice::Auto => match GpuBackend::new(adapter) {
            Ok(gpu) if gpu.is_real_gpu() || adapter.is_some() => {
                Ok((SelectedBackend::Gpu(Box::new(gpu)), None))
            }
            Ok(gpu) => Ok((
                SelectedBackend::Cpu(CpuBackend::new(threads)),
                Some(format!(
                    "notice: no real GPU found (only {}); running on the CPU backend",
                    gpu.adapter_info().name
                )),
            )),
            Err(e) => Ok((
                SelectedBackend::Cpu(CpuBackend::new(threads)),
                Some(format!("notice: {e}; running on the CPU backend")),
            )),
        },
    }
}

fn open_for_tests() -> Option<GpuBackend> {
    let filter = std::env::var("FFSWEEP_GPU_ADAPTER").ok();
    match GpuBackend::new(filter.as_deref()) {
        Ok(b) => {
            eprintln!("GPU tests run on {}", b.name());
            Some(b)
        }
        Err(e) => {
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("CI=true and no usable GPU adapter: {e}");
            }
            eprintln!(
                "\n********************************************************\n\
                 GPU TEST SKIPPED: no adapter ({e}).\n\
                 Install mesa-vulkan-drivers and libvulkan1 for lavapipe,\n\
                 or set FFSWEEP_GPU_ADAPTER.\n\
                 ********************************************************\n"
            );
            None
        }
    }
}

/// The backend of the GPU tests: the adapter named by `FFSWEEP_GPU_ADAPTER`, else the best one.
/// Where there is none, it prints loudly that the test is skipped and returns None, except under
/// `CI=true`, where no adapter is a failure. Shared by the tests of one binary (one pipeline
/// compile); tests that change its settings use [`fresh_backend_for_tests`].
pub fn backend_for_tests() -> Option<&'static GpuBackend> {
    static BACKEND: OnceLock<Option<GpuBackend>> = OnceLock::new();
    let backend = BACKEND.get_or_init(open_for_tests);
    if backend.is_none() {
        eprintln!("GPU TEST SKIPPED: no adapter");
    }
    backend.as_ref()
}

/// A backend of its own for a test that changes its settings (same rules as
/// [`backend_for_tests`]).
pub fn fresh_backend_for_tests() -> Option<GpuBackend> {
    open_for_tests()
}
