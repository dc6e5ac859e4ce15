//! The WGSL kernel without a GPU: the generated kernel of every supported joint count parses and
//! validates with naga (and is written under target/generated-shaders/ for inspection), indexes
//! no value at run time, has no loop but the counted ones; every `Gpu*` host struct agrees with
//! its WGSL twin in size and field offsets; the shared constants agree with the Rust ones; every
//! buffer field and constant of the kernel is used; the memory per invocation is within its goal;
//! the kernel calls none of the trigonometric builtins whose WGSL accuracy is looser than its
//! budget (it has its own, shaders/mathf.wgsl).

use ffsweep::backend::gpu::{budget, layout, memory, shader};
use ffsweep::model::{MAX_DOF, MAX_JOINTS, MAX_REVOLUTE, MIN_REVOLUTE};
use naga::proc::Layouter;
use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use shader::{Features, KernelShape, ModelReads};
use std::mem::{offset_of, size_of};

fn shape(n: usize) -> KernelShape {
    KernelShape::new(n).unwrap()
}

fn validate(source: &str) -> (naga::Module, ModuleInfo) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("WGSL does not parse:\n{}", e.emit_to_string(source)));
    // The kernel needs nothing beyond core WGSL: validate against no optional capability.
    let info = Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("WGSL does not validate:\n{}", e.emit_to_string(source)));
    (module, info)
}

fn kernel(n: usize) -> String {
    shader::kernel_source(shape(n)).unwrap()
}

#[test]
fn the_kernel_of_every_joint_count_validates_and_is_written_for_inspection() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/generated-shaders");
    std::fs::create_dir_all(&dir).unwrap();
    for n in MIN_REVOLUTE..=MAX_REVOLUTE {
        let source = kernel(n);
        let (module, _) = validate(&source);
        assert!(
            module
                .entry_points
                .iter()
                .any(|e| e.name == shader::ENTRY_POINT && e.stage == naga::ShaderStage::Compute),
            "the kernel has the compute entry point `{}`",
            shader::ENTRY_POINT
        );
        assert!(source.contains(&format!("const N_REVOLUTE: u32 = {n}u;")));
        std::fs::write(
            dir.join(format!("ffsweep_kernel_{n}_revolute.wgsl")),
            &source,
        )
        .unwrap();
        let (tests, _) = validate(&shader::test_source(shape(n)).unwrap());
        let names: Vec<_> = tests.entry_points.iter().map(|e| e.name.as_str()).collect();
        for entry in [
            "test_kinematics",
            "test_crba",
            "test_rnea",
            "test_momentum",
            "test_contact",
            "test_jacobian",
            "test_controller",
            "test_solve",
            "test_step",
            "test_noise",
            "probe_sum",
            "probe_loop_cap",
        ] {
            assert!(names.contains(&entry), "{entry} in the test module");
        }
    }
    // Every file of shaders/ is part of a module.
    let mut files: Vec<String> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    files.sort();
    for f in &files {
        assert!(
            shader::stages().iter().any(|(n, _)| n == f)
                || *f == shader::STAGE_TESTS.0
                || *f == shader::PROBES.0,
            "shaders/{f} is in no module"
        );
    }
}

#[test]
fn the_generated_kernel_indexes_no_value_at_run_time() {
    // A runtime index into a value (not a variable) makes naga copy the whole value to a
    // temporary, and lavapipe lowers runtime-indexed arrays to code whose cost grows with their
    // size: the kernel indexes with constants only, except the buffers by instance and model.
    let (module, info) = validate(&kernel(7));
    let mut dynamic = Vec::new();
    for (handle, f) in module.functions.iter() {
        let fi = &info[handle];
        for (h, e) in f.expressions.iter() {
            if let naga::Expression::Access { base, .. } = e {
                let pointer = matches!(
                    fi[*base].ty.inner_with(&module.types),
                    naga::TypeInner::Pointer { .. } | naga::TypeInner::ValuePointer { .. }
                );
                if !pointer {
                    dynamic.push(format!("{} {:?}", f.name.as_deref().unwrap_or("?"), h));
                }
            }
        }
    }
    assert!(
        dynamic.is_empty(),
        "runtime indices into values: {dynamic:?}"
    );
}

#[test]
fn the_generator_expands_loops_for_the_model() {
    // The loops over joints are written once and expanded: a larger model makes a longer
    // kernel, with the same loops left (the counted ones).
    let six = kernel(6);
    let max = kernel(MAX_REVOLUTE);
    assert!(max.len() > six.len() * 5 / 4);
    assert!(!six.contains("@unroll") && !six.contains("@tri("));
    for n in [6, 7, MAX_REVOLUTE] {
        for features in Features::combinations() {
            let s =
                shader::kernel_source(KernelShape::with_features(n, features).unwrap()).unwrap();
            let loops = s.matches("for (").count()
                + s.matches("loop {").count()
                + s.matches("while ").count();
            // The step loop, the condition check's sweeps, the canary loop; with actuators the
            // limits' passes (budget::actuator_iterations_per_step).
            let counted = 3 + features.contains(Features::ACTUATORS) as usize;
            assert_eq!(
                loops, counted,
                "{features}: a new loop in the kernel must be counted in budget.rs"
            );
        }
    }
}

#[test]
fn the_kernel_validates_with_the_model_read_in_place_and_copied() {
    // A GPU's kernels read the robot model where it lies, a CPU driver's copy it once per
    // dispatch (shader::ModelReads): both forms of every feature variant validate, and only the
    // copied one builds the chain.
    for n in [MIN_REVOLUTE, 7, MAX_REVOLUTE] {
        for features in Features::combinations() {
            for reads in [ModelReads::InPlace, ModelReads::Copied] {
                let shape = KernelShape::with_features(n, features)
                    .unwrap()
                    .reading_model(reads);
                let source = shader::kernel_source(shape).unwrap();
                validate(&source);
                assert_eq!(
                    source.contains("parent_axis: array<vec3<f32>, N_JOINTS>"),
                    reads == ModelReads::Copied,
                    "{features}, {reads:?}"
                );
            }
        }
    }
}

#[test]
fn every_feature_variant_validates_and_its_buffers_match_the_host_groups() {
    // The kernel of each combination of optional features: it validates, it has no code of
    // the features it leaves out, and its State and Metrics are the host twins' field groups of
    // its features, in order (the host writes and reads them so: layout::FieldGroups).
    let state_groups = layout::state_groups();
    let metrics_groups = layout::metrics_groups();
    for n in [MIN_REVOLUTE, 7, MAX_REVOLUTE] {
        let (full, _) = validate(&kernel(n));
        for features in Features::combinations() {
            let shape = KernelShape::with_features(n, features).unwrap();
            let source = shader::kernel_source(shape).unwrap();
            let (module, _) = validate(&source);
            for (name, feature, marker) in [
                ("capture", Features::CAPTURE, "fn capture_update("),
                ("schedule", Features::SCHEDULE, "fn schedule_advance("),
                ("sensors", Features::SENSORS, "fn sense("),
                ("actuators", Features::ACTUATORS, "fn limited_solve("),
            ] {
                assert_eq!(
                    source.contains(marker),
                    features.contains(feature),
                    "{features}: the code of {name}"
                );
            }
            let mut layouter = Layouter::default();
            layouter.update(module.to_ctx()).unwrap();
            for (name, groups) in [("State", &state_groups), ("Metrics", &metrics_groups)] {
                let (handle, ty) = module
                    .types
                    .iter()
                    .find(|(_, t)| t.name.as_deref() == Some(name))
                    .unwrap();
                let lay = layouter[handle];
                assert_eq!(
                    lay.alignment.round_up(lay.size) as usize,
                    groups.size_for(features),
                    "{features}: stride of {name}"
                );
                // Every member sits where the packed groups put it.
                let naga::TypeInner::Struct { members, .. } = &ty.inner else {
                    panic!("{name} is a struct")
                };
                let (_, full_ty) = full
                    .types
                    .iter()
                    .find(|(_, t)| t.name.as_deref() == Some(name))
                    .unwrap();
                let naga::TypeInner::Struct {
                    members: all_members,
                    ..
                } = &full_ty.inner
                else {
                    unreachable!()
                };
                for m in members {
                    let full_offset = all_members
                        .iter()
                        .find(|a| a.name == m.name)
                        .unwrap()
                        .offset as usize;
                    // The packed offset: the bytes of the kept groups before the member.
                    let mut packed = 0;
                    let mut found = None;
                    for (f, r) in &groups.groups {
                        if !features.contains(*f) {
                            continue;
                        }
                        if r.contains(&full_offset) {
                            found = Some(packed + full_offset - r.start);
                        }
                        packed += r.len();
                    }
                    assert_eq!(
                        found,
                        Some(m.offset as usize),
                        "{features}: {name}.{}",
                        m.name.as_deref().unwrap_or("?")
                    );
                }
            }
        }
    }
    // The full kernel's State and Metrics are the whole host structs.
    assert_eq!(
        state_groups.size_for(Features::ALL),
        size_of::<layout::GpuState>()
    );
    assert_eq!(
        metrics_groups.size_for(Features::ALL),
        size_of::<layout::GpuMetrics>()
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
    ($module:expr, $layouter:expr, $wgsl:literal, $rust:ty, [$($field:ident),* $(,)?]) => {
        check_twin!($module, $layouter, $wgsl, $rust, [$($field),*], also: std::iter::empty::<&str>())
    };
    // `also`: the names of WGSL members checked by the caller (the controllers' GPU states).
    ($module:expr, $layouter:expr, $wgsl:literal, $rust:ty, [$($field:ident),* $(,)?],
     also: $also:expr) => {{
        let (members, size) = wgsl_struct($module, $layouter, $wgsl);
        assert_eq!(
            size as usize,
            size_of::<$rust>(),
            "size of {} (WGSL) and {} (Rust)",
            $wgsl,
            stringify!($rust)
        );
        let mut listed: Vec<&str> = vec![$(stringify!($field)),*];
        listed.extend($also);
        for (name, _) in &members {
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
    for n in [MIN_REVOLUTE, MAX_REVOLUTE] {
        let (module, _) = validate(&kernel(n));
        let mut layouter = Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let m = &module;
        let l = &layouter;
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
            [rotation, translation, translation_lo, axis, axis_lo]
        );
        check_twin!(
            m,
            l,
            "Model",
            layout::GpuModel,
            [base, bodies, joints, ee, ee_lo]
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
                ee_rot0_lo,
                ee0,
                ee0_lo,
                traj_dk,
                traj_dk_lo,
                target_sep,
                target_props,
                contact,
                stops,
                mb_inv_mass,
                mb_damping,
                mb_stiffness,
                control,
                prismatic,
                timing,
                sensor_ratio,
                model,
                controller,
                total_steps,
                control_every,
                condition_every,
                target_enabled,
                feedforward,
                has_sensor,
                trace_every,
                trace_offset,
                capture_flags,
                close_steps,
                grasp_stiffness,
                grasp_damping,
                schedule_active,
                phase_kind,
                phase_step,
                phase_gap,
                phase_ramp,
                phase_named,
                phase_values,
                gain_initial,
                limited,
                delay_periods,
                force_limit,
                noise_seed_lo,
                noise_seed_hi,
                sensor_flags,
                joint_noise,
                joint_resolution,
                joint_resolution_lo,
                slider_noise,
                slider_resolution,
                slider_resolution_lo,
                joint_rate_noise,
                slider_rate_noise,
                rate_filter,
                control_period,
                force_noise,
                torque_noise,
                force_bias,
                force_filter,
                attitude_noise,
                base_rate_noise,
                q0_hi,
                q0_lo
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
                flags,
                trace_count,
                held_since,
                grasp_lever,
                grasp_delta,
                target_turn,
                phase_next,
                ramp_from,
                ramp_to,
                ramp_start,
                ramp_duration,
                frame_on,
                frame_error_ee,
                frame_error_w,
                frame_ee_hi,
                frame_ee_lo,
                frame_stroke_hi,
                frame_stroke_lo,
                frame_base_hi,
                frame_base_lo,
                frame_lever,
                sensed_previous_hi,
                sensed_previous_lo,
                sensed_rates,
                sensed_wrench,
                sensed_started,
                sensed_offset,
                sensed_tilt,
            ],
            also: ffsweep::control::registry::GPU_MEMORY
                .iter()
                .map(|(_, _, field)| *field)
        );
        // Each controller's GPU state: its member of State where GpuControllerMemory has it,
        // its struct (declared by its stage) of its GpuMemory's size.
        let (members, _) = wgsl_struct(m, l, "State");
        for (kind, range, field) in ffsweep::control::registry::GPU_MEMORY {
            let offset = members.iter().find(|(n, _)| n == field).unwrap().1 as usize;
            assert_eq!(
                offset,
                offset_of!(layout::GpuState, controllers) + range.start,
                "State.{field}"
            );
            let name = ffsweep::backend::gpu::shader::memory_struct(*kind);
            let (_, size) = wgsl_struct(m, l, &name);
            assert_eq!(size as usize, range.len(), "{name}");
        }
        check_twin!(
            m,
            l,
            "DelayLine",
            layout::GpuDelayLine,
            [force, damping, pushes]
        );
        // Metrics and GpuMetrics are both generated from one declaration (device_metrics!):
        // the field table's offsets (Rust's repr(C)) are WGSL's.
        let (members, size) = wgsl_struct(m, l, "Metrics");
        assert_eq!(
            size as usize,
            size_of::<layout::GpuMetrics>(),
            "size of Metrics"
        );
        let fields: Vec<(String, u32)> = layout::GpuMetrics::FIELDS
            .iter()
            .map(|f| (f.name.to_string(), f.offset as u32))
            .collect();
        assert_eq!(members, fields, "Metrics and GpuMetrics::FIELDS");
        check_twin!(
            m,
            l,
            "TraceSample",
            layout::GpuTraceSample,
            [
                step,
                contact_force,
                penetration,
                vel,
                q_hi,
                q_lo,
                applied,
                cont_hi,
                cont_lo
            ]
        );
        // Array strides of the buffers (WGSL array<T> stride is the struct size rounded to its
        // alignment; the Rust slices are packed).
        for (name, rust) in [
            ("Model", size_of::<layout::GpuModel>()),
            ("Instance", size_of::<layout::GpuInstance>()),
            ("State", size_of::<layout::GpuState>()),
            ("Metrics", size_of::<layout::GpuMetrics>()),
            ("TraceSample", size_of::<layout::GpuTraceSample>()),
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
    let (module, _) = validate(&kernel(7));
    let c = |n| wgsl_u32_constant(&module, n);
    assert_eq!(c("MAX_REVOLUTE") as usize, MAX_REVOLUTE);
    assert_eq!(c("MAX_JOINTS") as usize, MAX_JOINTS);
    assert_eq!(c("MAX_DOF") as usize, MAX_DOF);
    assert_eq!(c("N_REVOLUTE"), 7);
    assert_eq!(c("N_JOINTS"), 8);
    assert_eq!(c("NV"), 14);
    for spec in &ffsweep::control::registry::CONTROLLERS {
        let name = ffsweep::control::registry::gpu_constant(spec);
        assert_eq!(
            wgsl_u32_constant(&module, &name),
            ffsweep::control::registry::code(spec.kind),
            "{name}"
        );
    }
    // The header's shared constants, generated from the host's table, and the table's own
    // entries against the named constants (a typo in the table would show here).
    for &(name, value) in layout::KERNEL_CONSTANTS {
        assert_eq!(c(name), value, "{name}");
    }
    assert_eq!(c("STATUS_OK"), layout::STATUS_OK);
    assert_eq!(c("FAIL_NOT_PD"), layout::FAIL_NOT_PD);
    assert_eq!(c("FLAG_CAPTURED"), layout::FLAG_CAPTURED);
    assert_eq!(c("PHASE_TO_INERTIAL"), layout::PHASE_TO_INERTIAL);
    assert_eq!(c("SENSOR_FORCE_FILTER"), layout::SENSOR_FORCE_FILTER);
    assert_eq!(c("NO_STEP"), layout::NO_STEP);
    assert_eq!(c("C_TARGET_ANG") as usize, layout::C_TARGET_ANG);
    assert_eq!(
        layout::KERNEL_CONSTANTS.len(),
        38,
        "every shared u32 constant is in the table"
    );
    assert_eq!(c("MAX_DELAY") as usize, ffsweep::sim::scenario::MAX_DELAY);
    assert_eq!(c("N_DELAY_SLOTS") as usize, layout::N_DELAY_SLOTS);
    {
        use ffsweep::sim::sensors::channel;
        assert_eq!(c("CHANNEL_POSITION"), channel::POSITION);
        assert_eq!(c("CHANNEL_RATE"), channel::RATE);
        assert_eq!(c("CHANNEL_WRENCH"), channel::WRENCH);
        assert_eq!(c("CHANNEL_ATTITUDE"), channel::ATTITUDE);
        assert_eq!(c("CHANNEL_BASE_RATE"), channel::BASE_RATE);
    }
    assert_eq!(c("MAX_PHASES") as usize, ffsweep::sim::scenario::MAX_PHASES);
    assert_eq!(c("N_GAINS") as usize, ffsweep::control::schedule::N_GAINS);
    assert_eq!(c("C_BASE_POS") as usize, layout::C_BASE_POS);
    assert_eq!(c("C_BASE_QUAT") as usize, layout::C_BASE_QUAT);
    assert_eq!(c("C_TARGET_POS") as usize, layout::C_TARGET_POS);
    assert_eq!(c("C_TARGET_VEL") as usize, layout::C_TARGET_VEL);
    assert_eq!(c("C_TARGET_ANG") as usize, layout::C_TARGET_ANG);
    assert_eq!(
        c("JACOBI_SWEEPS") as u64,
        budget::CONDITION_CHECK_ITERATIONS
    );
    // The one pipeline constant the host sets exists, with the GPU size as default.
    let (_, o) = module
        .overrides
        .iter()
        .find(|(_, o)| o.name.as_deref() == Some("WORKGROUP_SIZE"))
        .expect("the pipeline constant WORKGROUP_SIZE");
    match o.init.map(|h| &module.global_expressions[h]) {
        Some(naga::Expression::Literal(naga::Literal::U32(v))) => {
            assert_eq!(*v, ffsweep::backend::gpu::WORKGROUP_SIZE)
        }
        e => panic!("WORKGROUP_SIZE: unexpected default {e:?}"),
    }
    let entry = module
        .entry_points
        .iter()
        .find(|e| e.name == shader::ENTRY_POINT)
        .unwrap();
    assert!(entry.workgroup_size_overrides.is_some());
}

/// Words of `text` that are identifiers.
fn words(text: &str) -> Vec<&str> {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .filter(|w| !w.is_empty())
        .collect()
}

#[test]
fn every_constant_and_buffer_field_of_the_kernel_is_used() {
    // Code only: comments do not count as a use.
    let source = kernel(7);
    let code: String = source
        .lines()
        .map(|l| l.split("//").next().unwrap())
        .collect::<Vec<_>>()
        .join("\n");
    let all = words(&code);
    let (module, _) = validate(&source);
    for (_, c) in module.constants.iter() {
        let name = c.name.as_deref().unwrap();
        let uses = all.iter().filter(|w| **w == name).count();
        assert!(uses >= 2, "the WGSL constant {name} is never used");
    }
    // Every member of a buffer struct is read or written somewhere as `.member`.
    for name in [
        "Params",
        "Body",
        "Joint",
        "Model",
        "Instance",
        "State",
        "Metrics",
        "TraceSample",
    ] {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap();
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            unreachable!()
        };
        for m in members {
            let member = m.name.as_deref().unwrap();
            assert!(
                code.contains(&format!(".{member}")),
                "{name}.{member} is never used by the kernel"
            );
        }
    }
}

#[test]
fn the_loop_budget_fits_lavapipe() {
    let steps = budget::lavapipe_steps_per_dispatch(100);
    let total = budget::iterations_per_dispatch(steps, 100);
    let most = budget::steps_within(budget::LAVAPIPE_LOOP_CAP / 2, 100);
    eprintln!(
        "{} loop iteration(s) per step (+{} per condition check), {steps} steps per dispatch on lavapipe ({total} iterations; the loop budget alone would allow {most})",
        budget::ITERATIONS_PER_STEP,
        budget::CONDITION_CHECK_ITERATIONS
    );
    assert!(total <= budget::LAVAPIPE_LOOP_CAP / 2);
    assert!(budget::iterations_per_dispatch(most, 100) <= budget::LAVAPIPE_LOOP_CAP / 2);
    assert!(budget::iterations_per_dispatch(most + 1, 100) > budget::LAVAPIPE_LOOP_CAP / 2);
    assert_eq!(steps, most.min(budget::LAVAPIPE_MAX_STEPS_PER_DISPATCH));
}

#[test]
fn the_memory_per_invocation_is_within_its_goal() {
    for n in MIN_REVOLUTE..=MAX_REVOLUTE {
        let r = memory::kernel_memory(n).unwrap();
        eprintln!("{n} revolute joints: {r}");
        assert_eq!(r.private_bytes, 0, "no var<private> state");
    }
    // The shipped arm (7 revolute joints), the kernel of the plain push (no optional feature,
    // what the paper's case runs): 7,062 bytes before capture and the schedule; 8,587 when the
    // one kernel carried them for every batch (their state and metrics, about 190 bytes, are
    // copied along main and step_once); 8,310 since the kernel leaves out the code and state of
    // the features a batch does not use (the contact still carries its normal and relative
    // velocity, which capture added outside its blocks); 8 more with the compensated sum of the
    // slider force squared over the contact (the final base attitude is read from the final
    // state, not copied into the metrics); the kernel with all its state in module-level
    // private variables held 14,847 by this measure; 4 more with the peak base rate from the
    // first contact (a metric of every run); 8 more with the compensated sum of its square
    // (rms_base_rate_from_contact_degps); 7,275 since model_based reads its gains and step_once
    // main's step constants where they lie instead of copies of them; 6,463 on a GPU since the
    // kinematics reads the robot model where it lies (a CPU driver's kernel, which copies it
    // once per dispatch, holds the 7,275). A change that holds more must say so here.
    let shipped = memory::kernel_memory(7).unwrap();
    assert!(shipped.total() <= 6_463, "{shipped}");
    let copied = memory::kernel_memory_of(
        KernelShape::with_features(7, Features::NONE).map(|s| s.reading_model(ModelReads::Copied)),
    )
    .unwrap();
    assert!(copied.total() <= 7_275, "the model copied: {copied}");
    // Each optional feature's kernel (the sensors' kernel keeps a second kinematics, mass
    // matrix and Jacobian, and a copy of the state, for the measured state).
    let mut totals = Vec::new();
    for features in Features::combinations() {
        let r = memory::kernel_memory_with(7, features).unwrap();
        eprintln!("7 revolute joints, features {features}: {r}");
        totals.push((features, r.total()));
    }
    let of = |f: Features| totals.iter().find(|(g, _)| *g == f).unwrap().1;
    // Leaving a feature out never costs memory.
    for &(f, t) in &totals {
        for &(g, u) in &totals {
            if g.contains(f) {
                assert!(u >= t, "{g} ({u}) holds less than its part {f} ({t})");
            }
        }
    }
    assert_eq!(of(Features::NONE), shipped.total());
    // The sensors' kernel: 13,949 bytes when the measured J_D rate copied the whole true
    // kinematics to replace its twists, and model_based and step_once held copies of their
    // constants; 10,917 since. Every feature (the schedule's per-step copy of the constants, the
    // state of 2,048 bytes held twice with the measured one): 16,733, then 14,341; 12,469 since
    // the actuators' delay line (936 bytes, held twice with the measured state) is a buffer of
    // its own, read and written in place at control updates (the actuators' kernel: 8,278, then
    // 7,342; with the sensors: 12,856, then 10,984); 11,813 since the schedule writes the gains
    // in force into main's step constants instead of copying them at every step (the
    // schedule's kernel: 8,251, then 7,611); 812 less in each on a GPU, where the kinematics
    // reads the robot model in place (sensors 10,105, actuators 6,530, both 10,172, the
    // schedule 6,799, every feature 11,001). A change that holds more must say so here.
    assert!(of(Features::SCHEDULE) <= 6_799, "schedule");
    let (sensors, actuators, all) = (
        of(Features::SENSORS),
        of(Features::ACTUATORS),
        of(Features::ALL),
    );
    assert!(sensors <= 10_105, "sensors: {sensors}");
    assert!(actuators <= 6_530, "actuators: {actuators}");
    assert!(
        of(Features::SENSORS.union(Features::ACTUATORS)) <= 10_172,
        "sensors and actuators"
    );
    assert!(all <= 11_001, "every feature: {all}");
}

#[test]
fn the_operation_count_per_step_is_consistent() {
    let [mb, pr, pa] = memory::step_flops(7, 100, 1000).unwrap();
    eprintln!("floating-point operations per step: model_based {mb}, prismatic {pr}, passive {pa}");
    assert!(mb > pr && pr > pa && pa > 5_000);
    // More joints, more work.
    let [mb12, _, _] = memory::step_flops(MAX_REVOLUTE, 100, 1000).unwrap();
    assert!(mb12 > mb * 3 / 2);
}

/// The trigonometric builtins whose WGSL accuracy (sin/cos 2^-11 absolute on [-pi, pi],
/// atan2 4096 ulp, the inverse functions from atan2) is looser than the f32 budget.
const LOOSE_BUILTINS: [&str; 7] = ["sin", "cos", "tan", "asin", "acos", "atan", "atan2"];

/// The calls `name(` of `text` with no identifier character before `name`, outside `//`
/// comments: (line number, line).
fn builtin_calls(text: &str, name: &str) -> Vec<(usize, String)> {
    let pattern = format!("{name}(");
    let mut found = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap();
        let mut from = 0;
        while let Some(at) = code[from..].find(&pattern) {
            let at = from + at;
            let before = code[..at].chars().next_back();
            if !before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_') {
                found.push((n + 1, line.to_string()));
            }
            from = at + pattern.len();
        }
    }
    found
}

#[test]
fn the_shaders_call_no_loose_trigonometric_builtin() {
    // The text check sees itself work: it finds a call in a line built to have one, and not
    // in the kernel's own functions or comments.
    assert_eq!(
        builtin_calls("let a = sin(x) + mf_sin(y); // cos(z)", "sin").len(),
        1
    );
    assert!(builtin_calls("let a = mf_cos(x); // cos(z)", "cos").is_empty());
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        files += 1;
        let text = std::fs::read_to_string(&path).unwrap();
        for name in LOOSE_BUILTINS {
            let calls = builtin_calls(&text, name);
            assert!(
                calls.is_empty(),
                "{}: builtin {name} (use mathf.wgsl's mf_*): {calls:?}",
                path.display()
            );
        }
    }
    assert!(files > 20, "{files} shader files read");
    // And in the generated kernel's IR, every feature on, for every joint count.
    use naga::MathFunction as M;
    for n in [MIN_REVOLUTE, 7, MAX_REVOLUTE] {
        let shape = KernelShape::with_features(n, Features::ALL).unwrap();
        let (module, _) = validate(&shader::kernel_source(shape).unwrap());
        let mut calls = 0;
        for (_, f) in module.functions.iter() {
            for (_, e) in f.expressions.iter() {
                if let naga::Expression::Math { fun, .. } = e {
                    calls += 1;
                    assert!(
                        !matches!(
                            fun,
                            M::Sin | M::Cos | M::Tan | M::Asin | M::Acos | M::Atan | M::Atan2
                        ),
                        "the kernel of {n} joints calls the builtin {fun:?}"
                    );
                }
            }
        }
        assert!(
            calls > 0,
            "no builtin call seen at all: the IR walk is broken"
        );
    }
}
