//! Buffers and dispatch: a chunk of resolved instances packed, grouped by joint count (one
//! pipeline each), run to their end in dispatches of bounded length, read back and unpacked.

use super::layout::{
    self, GpuDelayLine, GpuInstance, GpuMetrics, GpuModel, GpuParams, GpuState, GpuTraceSample,
    Packed,
};
use super::shader::{Features, KernelShape};
use super::{budget, GpuBackend, GpuError, Slot};
use crate::sim::metrics::RunMetrics;
use crate::sim::trace::Trace;
use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};

/// Steps of work per queue submission (a batch of dispatches), to keep the queue short.
const STEPS_PER_SUBMIT: u64 = 20_000;

/// Buffers of one chunk, reused by the next while large enough.
pub(super) struct Buffers {
    instances_capacity: usize,
    models_capacity: usize,
    traces_capacity: usize,
    params: wgpu::Buffer,
    models: wgpu::Buffer,
    instances: wgpu::Buffer,
    states: wgpu::Buffer,
    metrics: wgpu::Buffer,
    traces: wgpu::Buffer,
    /// The actuators' delay lines (binding 8, only the kernels with actuators read it).
    delays: wgpu::Buffer,
    readback: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// The distinct robot models of `packed` (instances sharing one model, or models equal in
/// every value, are stored once) and each instance's index among them.
pub(super) fn unique_models(packed: &[&Packed]) -> (Vec<GpuModel>, Vec<u32>) {
    let mut models: Vec<GpuModel> = Vec::new();
    let mut by_pointer: HashMap<*const crate::model::RobotModel, u32> = HashMap::new();
    let mut by_bytes: HashMap<Vec<u8>, u32> = HashMap::new();
    let index = packed
        .iter()
        .map(|p| {
            *by_pointer.entry(Arc::as_ptr(&p.model)).or_insert_with(|| {
                let gpu = GpuModel::from_model(&p.model);
                *by_bytes
                    .entry(bytemuck::bytes_of(&gpu).to_vec())
                    .or_insert_with(|| {
                        models.push(gpu);
                        (models.len() - 1) as u32
                    })
            })
        })
        .collect();
    (models, index)
}

/// What one chunk needs of the buffers.
#[derive(Clone, Copy)]
struct Needs {
    instances: usize,
    models: usize,
    traces: usize,
}

impl GpuBackend {
    /// Pack, group by joint count, run and unpack one chunk.
    pub(super) fn run_slots(
        &self,
        slots: Vec<Slot>,
    ) -> Result<Vec<(RunMetrics, Option<Trace>)>, GpuError> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(GpuError::Run("the device was lost earlier".into()));
        }
        if self
            .overrides
            .inject_failures
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
            .is_ok()
        {
            return Err(GpuError::Run("injected device failure (test)".into()));
        }
        let n = slots.len();
        let mut rows: Vec<Option<(RunMetrics, Option<Trace>)>> = vec![None; n];
        let mut groups: HashMap<usize, Vec<(usize, Packed)>> = HashMap::new();
        for (i, slot) in slots.into_iter().enumerate() {
            match slot {
                Slot::Done(row) => rows[i] = Some(*row),
                Slot::Gpu(p) => groups.entry(p.n_revolute).or_default().push((i, *p)),
            }
        }
        let mut keys: Vec<usize> = groups.keys().copied().collect();
        keys.sort();
        for n_revolute in keys {
            let mut group = groups.remove(&n_revolute).unwrap();
            // Neighbouring invocations run in lockstep (a SIMD group on lavapipe, a warp on a
            // GPU): grouping instances of the same controller, contact setting and length keeps
            // them on the same code path. Each instance is computed alone, so the order changes
            // no result.
            group.sort_by_key(|(_, p)| {
                let i = &p.instance;
                (
                    i.controller,
                    i.target_enabled,
                    std::cmp::Reverse(i.total_steps),
                )
            });
            let packed: Vec<&Packed> = group.iter().map(|(_, p)| p).collect();
            // One kernel per joint count, with the optional features of any of its instances
            // (an instance that does not use a feature of its kernel is unchanged by it).
            let features = packed
                .iter()
                .fold(Features::NONE, |f, p| f.union(p.features));
            let shape = KernelShape::with_features(n_revolute, features)
                .map_err(|e| GpuError::Shader(e.0))?
                .reading_model(self.model_reads());
            let (metrics, states, samples) = self.execute(shape, &packed)?;
            for ((((slot, p), m), st), s) in group.iter().zip(&metrics).zip(&states).zip(&samples) {
                layout::check_metrics(m, p)
                    .map_err(|e| GpuError::Run(format!("instance {slot} of the chunk: {e}")))?;
                rows[*slot] = Some((layout::unpack(m, st, p), layout::unpack_trace(s, p)));
            }
        }
        Ok(rows.into_iter().map(|r| r.unwrap()).collect())
    }

    /// Run packed instances of one joint count to their end on the device; their metrics, final
    /// states and trace samples, in order.
    #[allow(clippy::type_complexity)]
    fn execute(
        &self,
        shape: KernelShape,
        packed: &[&Packed],
    ) -> Result<(Vec<GpuMetrics>, Vec<GpuState>, Vec<Vec<GpuTraceSample>>), GpuError> {
        let n = packed.len();
        let features = shape.features;
        let pipeline = self.pipeline_for(shape)?;
        let state_groups = layout::state_groups();
        let metrics_groups = layout::metrics_groups();
        let (models, model_index) = unique_models(packed);
        let mut instances: Vec<GpuInstance> = Vec::with_capacity(n);
        let mut trace_slots = 0usize;
        for (p, &m) in packed.iter().zip(&model_index) {
            let mut inst = p.instance;
            inst.model = m;
            inst.trace_offset = trace_slots as u32;
            trace_slots += p.trace_capacity();
            instances.push(inst);
        }
        let trace_bytes = trace_slots as u64 * std::mem::size_of::<GpuTraceSample>() as u64;
        let binding_limit = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        if trace_bytes > binding_limit {
            return Err(GpuError::Run(format!(
                "{trace_slots} trace samples ({} MiB) do not fit one storage binding ({} MiB): trace fewer instances",
                trace_bytes >> 20,
                binding_limit >> 20
            )));
        }
        let states: Vec<GpuState> = packed.iter().map(|p| p.state).collect();
        let metrics: Vec<GpuMetrics> = packed.iter().map(|p| p.metrics).collect();
        let state_bytes = state_groups.pack(&states, features);
        let metrics_bytes = metrics_groups.pack(&metrics, features);
        let mut guard = self.buffers.lock().unwrap();
        let b = self.ensure_buffers(
            &mut guard,
            Needs {
                instances: n,
                models: models.len(),
                traces: trace_slots,
            },
        );
        let q = &self.queue;
        q.write_buffer(&b.models, 0, bytemuck::cast_slice(&models));
        q.write_buffer(&b.instances, 0, bytemuck::cast_slice(&instances));
        q.write_buffer(&b.states, 0, &state_bytes);
        q.write_buffer(&b.metrics, 0, &metrics_bytes);
        let delay_bytes = n * std::mem::size_of::<GpuDelayLine>();
        if features.contains(Features::ACTUATORS) && delay_bytes > 0 {
            // Every instance's delay line starts empty (zero); it stays on the device between
            // the dispatches and is not read back.
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
            encoder.clear_buffer(&b.delays, 0, Some(delay_bytes as u64));
            q.submit([encoder.finish()]);
        }
        let condition_every = packed
            .iter()
            .map(|p| p.instance.condition_every as u64)
            .min()
            .unwrap_or(1);
        let extra = if features.contains(Features::ACTUATORS) {
            budget::actuator_iterations_per_step(shape.n_joints())
        } else {
            0
        };
        let steps = self.steps_for(condition_every, n, extra).max(1);
        q.write_buffer(
            &b.params,
            0,
            bytemuck::bytes_of(&GpuParams::new(n as u32, steps)),
        );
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
        let out_bytes: Vec<u8> = self.read_back(
            &b.metrics,
            &b.readback,
            n * metrics_groups.size_for(features),
        )?;
        // The groups of features the kernel does not have keep their initial values.
        let mut out = metrics;
        metrics_groups.unpack_into(&out_bytes, &mut out, features);
        // The final states: the rows' final base attitude, the trace samples' counts.
        let state_bytes: Vec<u8> =
            self.read_back(&b.states, &b.readback, n * state_groups.size_for(features))?;
        let mut states = states;
        state_groups.unpack_into(&state_bytes, &mut states, features);
        let mut samples = vec![Vec::new(); n];
        if trace_slots > 0 {
            let all: Vec<GpuTraceSample> = self.read_back(
                &b.traces,
                &b.readback,
                trace_slots * std::mem::size_of::<GpuTraceSample>(),
            )?;
            for (k, (inst, st)) in instances.iter().zip(&states).enumerate() {
                let first = inst.trace_offset as usize;
                let count = st.trace_count as usize;
                if count > packed[k].trace_capacity() {
                    return Err(GpuError::Run(format!(
                        "the kernel wrote {count} trace samples for an instance, more than its {}",
                        packed[k].trace_capacity()
                    )));
                }
                samples[k] = all[first..first + count].to_vec();
            }
        }
        Ok((out, states, samples))
    }

    /// Copy `size` bytes of `src` through the mappable `staging` buffer to the host.
    fn read_back<T: bytemuck::Pod>(
        &self,
        src: &wgpu::Buffer,
        staging: &wgpu::Buffer,
        size: usize,
    ) -> Result<Vec<T>, GpuError> {
        if size == 0 {
            return Ok(Vec::new());
        }
        let size = size as u64;
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        encoder.copy_buffer_to_buffer(src, 0, staging, 0, size);
        self.queue.submit([encoder.finish()]);
        let slice = staging.slice(0..size);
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
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        staging.unmap();
        Ok(out)
    }

    /// One empty dispatch (no instance): lavapipe compiles the kernel to machine code at its
    /// first dispatch (several seconds on 2 cores), so that this happens here, once, and not in
    /// the first chunk's time.
    pub(super) fn warm_up(&self, pipeline: &wgpu::ComputePipeline) -> Result<(), GpuError> {
        let mut guard = self.buffers.lock().unwrap();
        let b = self.ensure_buffers(
            &mut guard,
            Needs {
                instances: 1,
                models: 1,
                traces: 1,
            },
        );
        self.queue
            .write_buffer(&b.params, 0, bytemuck::bytes_of(&GpuParams::new(0, 1)));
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

    fn ensure_buffers<'a>(&self, guard: &'a mut Option<Buffers>, need: Needs) -> &'a Buffers {
        let fits = guard.as_ref().is_some_and(|b| {
            b.instances_capacity >= need.instances
                && b.models_capacity >= need.models
                && b.traces_capacity >= need.traces
        });
        if !fits {
            let old = guard.as_ref();
            let instances_capacity = need
                .instances
                .max(old.map_or(0, |b| b.instances_capacity))
                .max(1);
            let models_capacity = need.models.max(old.map_or(0, |b| b.models_capacity)).max(1);
            let traces_capacity = need.traces.max(old.map_or(0, |b| b.traces_capacity)).max(1);
            let device = &self.device;
            let buffer = |label: &str, size: usize, usage: wgpu::BufferUsages| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size.max(16) as u64,
                    usage,
                    mapped_at_creation: false,
                })
            };
            use std::mem::size_of;
            use wgpu::BufferUsages as U;
            let params = buffer("params", size_of::<GpuParams>(), U::UNIFORM | U::COPY_DST);
            let models = buffer(
                "models",
                models_capacity * size_of::<GpuModel>(),
                U::STORAGE | U::COPY_DST,
            );
            let instances = buffer(
                "instances",
                instances_capacity * size_of::<GpuInstance>(),
                U::STORAGE | U::COPY_DST,
            );
            let readable = U::STORAGE | U::COPY_DST | U::COPY_SRC;
            let states = buffer(
                "states",
                instances_capacity * size_of::<GpuState>(),
                readable,
            );
            let metrics = buffer(
                "metrics",
                instances_capacity * size_of::<GpuMetrics>(),
                readable,
            );
            let traces = buffer(
                "traces",
                traces_capacity * size_of::<GpuTraceSample>(),
                readable,
            );
            let delays = buffer(
                "delays",
                instances_capacity * size_of::<GpuDelayLine>(),
                U::STORAGE | U::COPY_DST,
            );
            let readback_size = (instances_capacity
                * size_of::<GpuMetrics>().max(size_of::<GpuState>()))
            .max(traces_capacity * size_of::<GpuTraceSample>());
            let readback = buffer("readback", readback_size, U::MAP_READ | U::COPY_DST);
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
                        resource: models.as_entire_binding(),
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
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: traces.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 8,
                        resource: delays.as_entire_binding(),
                    },
                ],
            });
            *guard = Some(Buffers {
                instances_capacity,
                models_capacity,
                traces_capacity,
                params,
                models,
                instances,
                states,
                metrics,
                traces,
                delays,
                readback,
                bind_group,
            });
        }
        guard.as_ref().unwrap()
    }
}
