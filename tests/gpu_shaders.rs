//! The WGSL kernel without a GPU: every shader parses and validates with naga, the generated
//! straight-line linear algebra is current, every `Gpu*` host struct agrees with its WGSL twin
//! in size and field offsets, and the shared constants agree with the Rust ones.

use ffsweep::backend::gpu::{budget, layout, shader};
use ffsweep::model::{MAX_BODIES, MAX_DOF, MAX_JOINTS, MAX_REVOLUTE};
use naga::proc::Layouter;
use naga::valid::{Capabilities, ValidationFlags, Validator};
use std::mem::{offset_of, size_of};

fn parse(source: &str) -> naga::Module {
    naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("WGSL does not parse:\n{}", e.emit_to_string(source)))
}

fn validate(source: &str) -> naga::Module {
    let module = parse(source);
    // The kernel needs nothing beyond core WGSL: validate against no optional capability.
    Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("WGSL does not validate:\n{}", e.emit_to_string(source)));
    module
}

#[test]
fn every_shader_parses_and_validates() {
    let kernel = validate(&shader::source());
    assert!(
        kernel
            .entry_points
            .iter()
            .any(|e| e.name == shader::ENTRY_POINT && e.stage == naga::ShaderStage::Compute),
        "the kernel has the compute entry point `{}`",
        shader::ENTRY_POINT
    );
    let probe = validate(&shader::probe_source());
    let names: Vec<_> = probe.entry_points.iter().map(|e| e.name.as_str()).collect();
    assert!(names.contains(&"probe_sum") && names.contains(&"probe_loop_cap"));
    // Every file of shaders/ is part of one of the two modules.
    let mut files: Vec<String> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    files.sort();
    for f in &files {
        assert!(
            shader::FILES.iter().any(|(n, _)| n == f) || f == "probe.wgsl",
            "shaders/{f} is in no module"
        );
    }
}

#[test]
fn unrolled_linear_algebra_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/linalg_unrolled.wgsl");
    let generated = shader::unrolled_linalg();
    if std::env::var("FFSWEEP_WRITE_SHADERS").as_deref() == Ok("1") {
        std::fs::write(path, &generated).unwrap();
    }
    let on_disk = std::fs::read_to_string(path).unwrap();
    assert!(
        on_disk == generated,
        "shaders/linalg_unrolled.wgsl is stale: FFSWEEP_WRITE_SHADERS=1 cargo test --release --test gpu_shaders"
    );
    // Straight-line: no loop at all.
    assert!(
        !generated.contains("for (")
            && !generated.contains("loop {")
            && !generated.contains("while")
    );
}

/// (name, offset) of the WGSL struct's members, and its size.
fn wgsl_struct(
    module: &naga::Module,
    layouter: &Layouter,
    name: &str,
) -> (Vec<(String, u32)>, u32) {
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no WGSL struct {name}"));
    match &ty.inner {
        naga::TypeInner::Struct { members, span } => {
            assert_eq!(*span, layouter[handle].size);
            (
                members
                    .iter()
                    .map(|m| (m.name.clone().unwrap(), m.offset))
                    .collect(),
                *span,
            )
        }
        _ => panic!("{name} is not a struct"),
    }
}

macro_rules! check_twin {
    ($module:expr, $layouter:expr, $wgsl:literal, $rust:ty, [$($field:ident),* $(,)?]) => {{
        let (members, size) = wgsl_struct($module, $layouter, $wgsl);
        assert_eq!(
            size as usize,
            size_of::<$rust>(),
            "size of {} (WGSL) and {} (Rust)",
            $wgsl,
            stringify!($rust)
        );
        let listed: Vec<&str> = vec![$(stringify!($field)),*];
        for (name, _) in &members {
            if name.starts_with("_pad") {
                continue;
            }
            assert!(listed.contains(&name.as_str()), "{}.{} has no Rust twin field", $wgsl, name);
        }
        $(
            let offset = members
                .iter()
                .find(|(n, _)| n == stringify!($field))
                .unwrap_or_else(|| panic!("{}.{} is not in WGSL", $wgsl, stringify!($field)))
                .1;
            assert_eq!(
                offset as usize,
                offset_of!($rust, $field),
                "offset of {}.{}",
                $wgsl,
                stringify!($field)
            );
        )*
    }};
}

#[test]
fn host_structs_match_their_wgsl_twins() {
    let module = validate(&shader::source());
    let mut layouter = Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let m = &module;
    let l = &layouter;
    check_twin!(m, l, "Mat3", layout::GpuMat3, [c0, c1, c2]);
    check_twin!(
        m,
        l,
        "Params",
        layout::GpuParams,
        [n_instances, steps, zero, canary]
    );
    check_twin!(m, l, "Body", layout::GpuBody, [com_mass, inertia]);
    check_twin!(
        m,
        l,
        "Joint",
        layout::GpuJoint,
        [rotation, translation, translation_lo, axis, axis_lo, kind]
    );
    check_twin!(
        m,
        l,
        "Model",
        layout::GpuModel,
        [
            base,
            bodies,
            joints,
            ee,
            ee_lo,
            n_revolute,
            n_joints,
            slider_lower,
            slider_upper
        ]
    );
    check_twin!(
        m,
        l,
        "Instance",
        layout::GpuInstance,
        [
            turn0,
            turn0_lo,
            ee_rot0,
            ee_body,
            trajectory,
            timing,
            target_sep,
            target_props,
            target_v,
            target_w,
            ee0,
            ee0_lo,
            traj_dk,
            traj_dk_lo,
            dt_over_t,
            contact,
            stops,
            mb_inv_mass,
            mb_damping,
            mb_stiffness,
            control,
            prismatic,
            sensor,
            v0,
            controller,
            total_steps,
            control_every,
            condition_every,
            target_enabled,
            feedforward,
            has_sensor
        ]
    );
    check_twin!(
        m,
        l,
        "State",
        layout::GpuState,
        [
            vel_hi,
            vel_lo,
            q_hi,
            q_lo,
            cont_hi,
            cont_lo,
            cmd_explicit,
            cmd_damping,
            step,
            flags
        ]
    );
    check_twin!(
        m,
        l,
        "Metrics",
        layout::GpuMetrics,
        [
            status,
            steps,
            contact_steps,
            contact_episodes,
            first_contact_step,
            end_flags,
            fault,
            failure_code,
            failure_step,
            failure_joint,
            dispatches,
            failure_value,
            peak_joint_torque,
            peak_slider_force,
            peak_contact_force,
            max_penetration,
            slider_min,
            slider_max,
            peak_base_rate,
            max_condition_number,
            final_base_velocity,
            final_base_rate,
            final_target_velocity
        ]
    );
    // Array strides of the buffers (WGSL array<T> stride is the struct size rounded to its
    // alignment; the Rust slices are packed).
    for (name, rust) in [
        ("Instance", size_of::<layout::GpuInstance>()),
        ("State", size_of::<layout::GpuState>()),
        ("Metrics", size_of::<layout::GpuMetrics>()),
    ] {
        let (handle, _) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap();
        let lay = layouter[handle];
        assert_eq!(
            lay.alignment.round_up(lay.size) as usize,
            rust,
            "stride of {name}"
        );
    }
}

fn wgsl_u32_constant(module: &naga::Module, name: &str) -> u32 {
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no WGSL constant {name}"));
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => v,
        ref e => panic!("{name} is not a u32 literal: {e:?}"),
    }
}

#[test]
fn shared_constants_agree() {
    let module = validate(&shader::source());
    let c = |n| wgsl_u32_constant(&module, n);
    assert_eq!(c("MAX_REVOLUTE") as usize, MAX_REVOLUTE);
    assert_eq!(c("MAX_JOINTS") as usize, MAX_JOINTS);
    assert_eq!(c("MAX_BODIES") as usize, MAX_BODIES);
    assert_eq!(c("MAX_DOF") as usize, MAX_DOF);
    assert_eq!(c("SCHUR") as usize, MAX_JOINTS);
    assert_eq!(c("CONTROLLER_MODEL_BASED"), layout::CONTROLLER_MODEL_BASED);
    assert_eq!(c("CONTROLLER_PRISMATIC"), layout::CONTROLLER_PRISMATIC);
    assert_eq!(c("CONTROLLER_PASSIVE"), layout::CONTROLLER_PASSIVE);
    assert_eq!(c("STATUS_OK"), layout::STATUS_OK);
    assert_eq!(c("STATUS_STROKE_LIMIT"), layout::STATUS_STROKE_LIMIT);
    assert_eq!(c("STATUS_DIVERGED"), layout::STATUS_DIVERGED);
    assert_eq!(c("STATUS_SINGULAR"), layout::STATUS_SINGULAR);
    assert_eq!(c("FAIL_NOT_FINITE"), layout::FAIL_NOT_FINITE);
    assert_eq!(c("FAIL_PENETRATION"), layout::FAIL_PENETRATION);
    assert_eq!(c("FAIL_JOINT_RATE"), layout::FAIL_JOINT_RATE);
    assert_eq!(c("FAIL_SINGULAR"), layout::FAIL_SINGULAR);
    assert_eq!(c("FAIL_NOT_PD"), layout::FAIL_NOT_PD);
    assert_eq!(c("END_IN_CONTACT"), layout::END_IN_CONTACT);
    assert_eq!(c("END_FINALIZED"), layout::END_FINALIZED);
    assert_eq!(c("FAULT_SHORT_COUNT"), layout::FAULT_SHORT_COUNT);
    assert_eq!(c("FAULT_LOOP_CAP"), layout::FAULT_LOOP_CAP);
    assert_eq!(c("NO_STEP"), layout::NO_STEP);
    assert_eq!(c("C_BASE_QUAT") as usize, layout::C_BASE_QUAT);
    assert_eq!(c("C_TARGET_VEL") as usize, layout::C_TARGET_VEL);
    assert_eq!(c("C_TARGET_ANG") as usize, layout::C_TARGET_ANG);
    assert_eq!(
        c("JACOBI_SWEEPS") as u64,
        budget::CONDITION_CHECK_ITERATIONS
    );
    // The pipeline constants the host sets exist, with the maxima as defaults.
    for (name, default) in [
        ("N_JOINTS", MAX_JOINTS as u32),
        ("N_REVOLUTE", MAX_REVOLUTE as u32),
        ("WORKGROUP_SIZE", ffsweep::backend::gpu::WORKGROUP_SIZE),
    ] {
        let (_, o) = module
            .overrides
            .iter()
            .find(|(_, o)| o.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no pipeline constant {name}"));
        match o.init.map(|h| &module.global_expressions[h]) {
            Some(naga::Expression::Literal(naga::Literal::U32(v))) => {
                assert_eq!(*v, default, "{name}")
            }
            e => panic!("{name}: unexpected default {e:?}"),
        }
    }
    let entry = module
        .entry_points
        .iter()
        .find(|e| e.name == shader::ENTRY_POINT)
        .unwrap();
    assert!(
        entry.workgroup_size_overrides.is_some(),
        "the workgroup size is the pipeline constant"
    );
}

#[test]
fn the_loop_budget_fits_lavapipe() {
    let model = ffsweep::model::urdf::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/sweeps/paper_arm.urdf"
    )))
    .unwrap();
    let per_step = budget::iterations_per_step(&model);
    let steps = budget::lavapipe_steps_per_dispatch(&model, 100);
    let total = budget::iterations_per_dispatch(&model, steps, 100);
    let most = budget::steps_within(&model, budget::LAVAPIPE_LOOP_CAP / 2, 100);
    eprintln!(
        "paper model: {per_step} loop iteration(s) per step (+{} per condition check), {steps} steps per dispatch on lavapipe ({total} iterations; the loop budget alone would allow {most})",
        budget::CONDITION_CHECK_ITERATIONS
    );
    assert!(total <= budget::LAVAPIPE_LOOP_CAP / 2);
    assert!(budget::iterations_per_dispatch(&model, most, 100) <= budget::LAVAPIPE_LOOP_CAP / 2);
    assert!(budget::iterations_per_dispatch(&model, most + 1, 100) > budget::LAVAPIPE_LOOP_CAP / 2);
    assert_eq!(steps, most.min(budget::LAVAPIPE_MAX_STEPS_PER_DISPATCH));
    // The kernel itself has exactly three loops: the step loop, the Jacobi sweeps, the canary.
    let loops = shader::source().matches("for (").count()
        + shader::source().matches("loop {").count()
        + shader::source().matches("while ").count();
    assert_eq!(
        loops, 3,
        "a new loop in the kernel must be counted in budget.rs"
    );
}
