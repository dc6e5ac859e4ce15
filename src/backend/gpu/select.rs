//! The backend of a command: `--backend cpu | gpu | auto [--adapter SUBSTRING]`.

use super::{GpuBackend, GpuError};
use crate::backend::cpu::CpuBackend;
use crate::backend::Backend;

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

    /// The GPU backend, where that is the one selected.
    pub fn gpu(&self) -> Option<&GpuBackend> {
        match self {
            SelectedBackend::Cpu(_) => None,
            SelectedBackend::Gpu(b) => Some(b),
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
