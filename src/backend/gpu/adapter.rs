//! Adapters: what wgpu enumerates (Vulkan), which one the backend prefers, and the limits that
//! size a chunk.

use super::layout::{GpuDelayLine, GpuInstance, GpuMetrics, GpuModel, GpuState};
use super::{LAVAPIPE_WORKGROUP_SIZE, MAX_CHUNK, WORKGROUP_SIZE};
use std::fmt;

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

pub(super) fn is_real(info: &wgpu::AdapterInfo) -> bool {
    matches!(
        info.device_type,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

/// The preference among adapters: a discrete GPU before an integrated one before a CPU driver,
/// and for the same kind the native APIs before OpenGL.
pub(super) fn type_rank(info: &wgpu::AdapterInfo) -> (u32, u32) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let api = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (kind, api)
}

/// Instances per chunk within the adapter's limits: every per-instance buffer (the models
/// buffer holds up to one model per instance) within one storage binding, and the dispatch
/// within the workgroup count.
pub(super) fn max_chunk_for(limits: &wgpu::Limits) -> usize {
    let per = std::mem::size_of::<GpuInstance>()
        .max(std::mem::size_of::<GpuState>())
        .max(std::mem::size_of::<GpuMetrics>())
        .max(std::mem::size_of::<GpuModel>())
        .max(std::mem::size_of::<GpuDelayLine>()) as u64;
    let by_binding = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size)
        / per;
    let by_dispatch = limits.max_compute_workgroups_per_dimension as u64
        * LAVAPIPE_WORKGROUP_SIZE.min(WORKGROUP_SIZE) as u64;
    (by_binding.min(by_dispatch) as usize).clamp(1, MAX_CHUNK)
}

/// Give the process a private runtime directory where `XDG_RUNTIME_DIR` is unset or not a
/// directory. The Vulkan loader's window-system layers look for one and print an alarming error
/// without it, although nothing here needs a display. Call it before any thread starts (the
/// CLI does, first thing).
pub fn ensure_runtime_dir() {
    let ok = std::env::var_os("XDG_RUNTIME_DIR")
        .map(std::path::PathBuf::from)
        .is_some_and(|p| p.is_dir());
    if ok {
        return;
    }
    let dir = std::env::temp_dir().join(format!("ffsweep-runtime-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_ok() {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
        }
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

pub(super) fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

pub(super) fn adapters() -> Vec<wgpu::Adapter> {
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
