//! Test hooks of the GPU backend: the shared test backend, settings that tests change, the
//! driver probes and the stage test entry points (shaders/stage_tests.wgsl), whose module can
//! be built from the templates of another folder (`FFSWEEP_SHADER_DIR`). Hidden from the
//! documentation and not part of the public API, but compiled into every build, so that the
//! tests link the same library as the binary (a feature for them compiled it a second time).

use super::layout::{GpuParams, Packed};
use super::shader::{self, KernelShape};
use super::{GpuBackend, GpuError};
use crate::backend::Backend;
use std::sync::atomic::Ordering;
use std::sync::OnceLock;

/// Floats each stage test writes per case at most (TEST_STRIDE of stage_tests.wgsl).
pub const TEST_STRIDE: usize = 512;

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

impl GpuBackend {
    /// Override the steps per dispatch (0: the adapter's default).
    pub fn set_steps_per_dispatch(&self, steps: u32) {
        self.overrides
            .steps_per_dispatch
            .store(steps, Ordering::SeqCst);
    }

    /// Override how the kernels read the robot model (`None`: the adapter's choice).
    pub fn set_model_reads(&self, reads: Option<super::shader::ModelReads>) {
        let code = match reads {
            None => 0,
            Some(super::shader::ModelReads::InPlace) => 1,
            Some(super::shader::ModelReads::Copied) => 2,
        };
        self.overrides.model_reads.store(code, Ordering::SeqCst);
    }

    /// Override the instances per chunk (0: from the device limits).
    pub fn set_max_chunk(&self, instances: usize) {
        self.overrides.max_chunk.store(instances, Ordering::SeqCst);
    }

    /// Make the next `n` chunks fail as a lost device would (tests of the CPU fallback).
    pub fn inject_failures(&self, n: usize) {
        self.overrides.inject_failures.store(n, Ordering::SeqCst);
    }

    /// The probe of the compensated sum: [naive, compensated (hi - lo), hi] of `n` copies of
    /// `term`, summed on the device with common.wgsl's `kahan`.
    pub fn probe_compensated_sum(&self, n: u32, term: f32) -> Result<[f32; 3], GpuError> {
        let v = self.run_test_entry(7, "probe_sum", &[], &[n, term.to_bits()], 1)?;
        Ok([
            f32::from_bits(v[0]),
            f32::from_bits(v[1]),
            f32::from_bits(v[2]),
        ])
    }

    /// The probe of the loop cap: (iterations done of a loop of `n`, canary count; 2 when the
    /// cap was not hit).
    pub fn probe_loop_cap(&self, n: u32) -> Result<(u32, u32), GpuError> {
        let v = self.run_test_entry(7, "probe_loop_cap", &[], &[n], 1)?;
        Ok((v[0], v[1]))
    }

    /// Run stage test entry point `entry` of the test module for models of `n_revolute`
    /// revolute joints: one invocation per packed case (instance c at state c), with `input`
    /// as the test_in words; the test_out words of each case ([`TEST_STRIDE`] each).
    pub fn run_stage_test(
        &self,
        n_revolute: usize,
        entry: &str,
        cases: &[Packed],
        input: &[u32],
    ) -> Result<Vec<Vec<u32>>, GpuError> {
        let out = self.run_test_entry(n_revolute, entry, cases, input, cases.len().max(1))?;
        Ok(out
            .chunks(TEST_STRIDE)
            .take(cases.len())
            .map(<[u32]>::to_vec)
            .collect())
    }

    fn run_test_entry(
        &self,
        n_revolute: usize,
        entry: &str,
        cases: &[Packed],
        input: &[u32],
        invocations: usize,
    ) -> Result<Vec<u32>, GpuError> {
        use wgpu::util::DeviceExt;
        let d = &self.device;
        let module = {
            let mut modules = self.test_modules.lock().unwrap();
            if let Some(m) = modules.get(&n_revolute) {
                m.clone()
            } else {
                let shape = KernelShape::new(n_revolute)
                    .map_err(|e| GpuError::Shader(e.0))?
                    .reading_model(self.model_reads());
                // FFSWEEP_SHADER_DIR: the templates of another shaders/ folder, so that a stage
                // broken on purpose there shows which stage tests catch it.
                let dir = std::env::var_os("FFSWEEP_SHADER_DIR").map(std::path::PathBuf::from);
                let files = |name: &str, text: &str| match &dir {
                    Some(d) => {
                        std::fs::read_to_string(d.join(name)).unwrap_or_else(|_| text.into())
                    }
                    None => text.to_string(),
                };
                let source =
                    shader::test_source_from(shape, &files).map_err(|e| GpuError::Shader(e.0))?;
                let m = d.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("ffsweep stage tests"),
                    source: wgpu::ShaderSource::Wgsl(source.into()),
                });
                modules.insert(n_revolute, m.clone());
                m
            }
        };
        let scope = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut entries = super::kernel_layout_entries();
        entries.push(super::storage_entry(6, true));
        entries.push(super::storage_entry(7, false));
        let layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ffsweep stage tests"),
            entries: &entries,
        });
        let pipeline_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        // Identical models are stored once, as in the kernel's dispatch.
        let refs: Vec<&Packed> = cases.iter().collect();
        let (models, index) = super::dispatch::unique_models(&refs);
        let instances: Vec<_> = cases
            .iter()
            .zip(&index)
            .map(|(p, &m)| {
                let mut inst = p.instance;
                inst.model = m;
                inst
            })
            .collect();
        fn bytes_or_zero<T: bytemuck::Pod>(v: &[T]) -> Vec<u8> {
            let mut b = bytemuck::cast_slice(v).to_vec();
            b.resize(b.len().max(16), 0);
            b
        }
        let storage = |contents: &[u8], extra: wgpu::BufferUsages| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents,
                usage: wgpu::BufferUsages::STORAGE | extra,
            })
        };
        let none = wgpu::BufferUsages::empty();
        let params = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytemuck::bytes_of(&GpuParams::new(cases.len() as u32, 1)),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let states: Vec<_> = cases.iter().map(|p| p.state).collect();
        let metrics: Vec<_> = cases.iter().map(|p| p.metrics).collect();
        let buffers = [
            storage(&bytes_or_zero(&models), none),
            storage(&bytes_or_zero(&instances), none),
            storage(&bytes_or_zero(&states), none),
            storage(&bytes_or_zero(&metrics), none),
            storage(&[0u8; 16], none),
            storage(&bytes_or_zero(input), none),
        ];
        let out_size = (invocations * TEST_STRIDE * 4) as u64;
        let out = d.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: out_size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: out_size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut bind = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: params.as_entire_binding(),
        }];
        for (k, b) in buffers.iter().enumerate() {
            bind.push(wgpu::BindGroupEntry {
                binding: k as u32 + 1,
                resource: b.as_entire_binding(),
            });
        }
        bind.push(wgpu::BindGroupEntry {
            binding: 7,
            resource: out.as_entire_binding(),
        });
        // The delay lines (binding 8 of the kernel's layout, with the others above): empty.
        let delays = storage(
            &vec![0u8; cases.len().max(1) * std::mem::size_of::<super::layout::GpuDelayLine>()],
            none,
        );
        bind.push(wgpu::BindGroupEntry {
            binding: 8,
            resource: delays.as_entire_binding(),
        });
        let bind_group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &layout,
            entries: &bind,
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
            pass.dispatch_workgroups(invocations as u32, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&out, 0, &readback, 0, out_size);
        self.queue.submit([encoder.finish()]);
        readback.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        self.wait()?;
        let view = readback
            .slice(..)
            .get_mapped_range()
            .map_err(|e| GpuError::Run(e.to_string()))?;
        Ok(bytemuck::cast_slice::<u8, u32>(&view).to_vec())
    }
}
