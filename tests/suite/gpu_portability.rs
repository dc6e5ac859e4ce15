//! The kernel on other GPU APIs without a device: naga translates the generated kernel (the
//! pipeline constant set as a GPU's dispatch sets it) to SPIR-V for Vulkan, MSL for Metal, HLSL
//! for DX12 and GLSL for OpenGL, the way wgpu does on those backends. The SPIR-V is validated by
//! the Khronos validator (`spirv-val`, package spirv-tools) and the GLSL compiled by the Khronos
//! reference compiler (`glslangValidator`, package glslang-tools), both installed by CI; MSL and
//! HLSL have no validator on Linux (Apple's Metal compiler runs on macOS only, and DXC is not
//! packaged here), so for them the translation from the validated IR must succeed and produce
//! the compute entry point. Without a tool the check says loudly that it is skipped, except under
//! CI=true, where that is a failure.

use ffsweep::backend::gpu::shader::{self, KernelShape};
use ffsweep::model::{MAX_REVOLUTE, MIN_REVOLUTE};
use naga::back::pipeline_constants::process_overrides;
use naga::valid::{Capabilities, ValidationFlags, Validator};
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The kernel's module for `n` revolute joints with WORKGROUP_SIZE resolved (64, a GPU's).
fn module(n: usize) -> (naga::Module, naga::valid::ModuleInfo) {
    let source = shader::kernel_source(KernelShape::new(n).unwrap()).unwrap();
    let module = naga::front::wgsl::parse_str(&source).unwrap();
    let info = Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap();
    let mut constants = naga::back::PipelineConstants::default();
    constants.insert(
        "WORKGROUP_SIZE".into(),
        ffsweep::backend::gpu::WORKGROUP_SIZE as f64,
    );
    let (m, i) = process_overrides(
        &module,
        &info,
        Some((naga::ShaderStage::Compute, shader::ENTRY_POINT)),
        &constants,
    )
    .unwrap();
    (Cow::into_owned(m), Cow::into_owned(i))
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ffsweep-portability-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Run an external validator; None where it is not installed (a failure under CI=true).
fn tool(program: &str, args: &[&str], file: &Path) -> Option<std::process::Output> {
    match Command::new(program).args(args).arg(file).output() {
        Ok(out) => Some(out),
        Err(e) => {
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("CI=true and `{program}` is not available: {e}");
            }
            eprintln!(
                "\n********************************************************\n\
                 PORTABILITY CHECK SKIPPED: `{program}` is not installed ({e}).\n\
                 Install spirv-tools and glslang-tools.\n\
                 ********************************************************\n"
            );
            None
        }
    }
}

fn joint_counts() -> [usize; 3] {
    [MIN_REVOLUTE, 7, MAX_REVOLUTE]
}

#[test]
fn the_kernel_translates_to_spirv_and_the_khronos_validator_accepts_it() {
    for n in joint_counts() {
        let (module, info) = module(n);
        let options = naga::back::spv::Options {
            lang_version: (1, 3),
            ..Default::default()
        };
        let words = naga::back::spv::write_vec(
            &module,
            &info,
            &options,
            Some(&naga::back::spv::PipelineOptions {
                shader_stage: naga::ShaderStage::Compute,
                entry_point: shader::ENTRY_POINT.into(),
            }),
        )
        .unwrap();
        let file = temp(&format!("kernel_{n}.spv"));
        std::fs::write(&file, bytemuck::cast_slice::<u32, u8>(&words)).unwrap();
        let Some(out) = tool("spirv-val", &["--target-env", "vulkan1.1"], &file) else {
            return;
        };
        assert!(
            out.status.success(),
            "spirv-val refuses the kernel for {n} revolute joints:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        eprintln!(
            "{n} revolute joints: SPIR-V of {} words valid for Vulkan 1.1",
            words.len()
        );
    }
}

#[test]
fn the_kernel_translates_to_glsl_and_the_reference_compiler_accepts_it() {
    for n in joint_counts() {
        let (module, info) = module(n);
        // OpenGL ES 3.1 (compute shaders and storage buffers; wgpu's GL backend targets it).
        let options = naga::back::glsl::Options {
            version: naga::back::glsl::Version::Embedded {
                version: 310,
                is_webgl: false,
            },
            ..Default::default()
        };
        let pipeline = naga::back::glsl::PipelineOptions {
            shader_stage: naga::ShaderStage::Compute,
            entry_point: shader::ENTRY_POINT.into(),
            multiview: None,
        };
        let mut glsl = String::new();
        let mut writer = naga::back::glsl::Writer::new(
            &mut glsl,
            &module,
            &info,
            &options,
            &pipeline,
            naga::proc::BoundsCheckPolicies::default(),
        )
        .unwrap();
        writer.write().unwrap();
        assert!(glsl.contains("layout(local_size_x = 64"));
        let file = temp(&format!("kernel_{n}.comp"));
        std::fs::write(&file, &glsl).unwrap();
        let Some(out) = tool("glslangValidator", &["-S", "comp"], &file) else {
            return;
        };
        assert!(
            out.status.success(),
            "glslangValidator refuses the kernel for {n} revolute joints:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        eprintln!(
            "{n} revolute joints: GLSL ES 3.10 of {} bytes compiles",
            glsl.len()
        );
    }
}

#[test]
fn the_kernel_translates_to_msl_and_hlsl() {
    for n in joint_counts() {
        let (module, info) = module(n);
        let (msl, _) = naga::back::msl::write_string(
            &module,
            &info,
            &naga::back::msl::Options {
                lang_version: (2, 0),
                ..Default::default()
            },
            &naga::back::msl::PipelineOptions {
                entry_point: Some((naga::ShaderStage::Compute, shader::ENTRY_POINT.into())),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(msl.contains("kernel void"), "an MSL compute kernel");
        let mut hlsl = String::new();
        let options = naga::back::hlsl::Options {
            shader_model: naga::back::hlsl::ShaderModel::V5_1,
            ..Default::default()
        };
        let pipeline = naga::back::hlsl::PipelineOptions {
            entry_point: Some((naga::ShaderStage::Compute, shader::ENTRY_POINT.into())),
        };
        naga::back::hlsl::Writer::new(&mut hlsl, &options, &pipeline)
            .write(&module, &info, None)
            .unwrap();
        assert!(
            hlsl.contains("[numthreads(64, 1, 1)]"),
            "an HLSL compute shader"
        );
        eprintln!(
            "{n} revolute joints: MSL 2.0 of {} bytes, HLSL SM 5.1 of {} bytes",
            msl.len(),
            hlsl.len()
        );
    }
}
