//! The robot as a sweep dimension: an instance's model built from the URDF and its scenario's
//! changes to the mass properties and mount.
//!
//! - Dynamics of three changed models against Pinocchio (tests/pinocchio_modified.py makes the
//!   same changes on Pinocchio's model and writes tests/data/pinocchio_modified.json).
//! - The URDF's own values, given explicitly, give the unchanged run to the bit.
//! - Momentum: after the paper's push, robot and target momenta cancel for every base mass, so
//!   the robot's recoil is the target's momentum over the robot's mass.
//! - A dispersion that breaks the triangle inequality marks exactly those instances invalid.

use crate::common::*;
use ffsweep::backend::cpu::CpuBackend;
use ffsweep::backend::Backend;
use ffsweep::dynamics::spatial::Quat;
use ffsweep::dynamics::{crba::crba, forward, kinematics, rnea, Data, RobotState};
use ffsweep::model::{Mechanism, MAX_DOF};
use ffsweep::sim::metrics::{CellValue, RunMetrics, Status};
use ffsweep::sim::robot::instance_model;
use ffsweep::sim::scenario::{ControllerKind, LinkSection, Scenario};
use ffsweep::sim::Simulation;
use ffsweep::sweep::instance::Instance;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let n: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    d / n.max(1.0)
}

/// The scenario changes of each variant of tests/pinocchio_modified.py.
fn variant(name: &str) -> Scenario {
    let mut s = default_scenario();
    match name {
        "base_mass_20" => s.robot.base.mass = Some(20.0),
        "base_mass_2000" => s.robot.base.mass = Some(2000.0),
        "link3_changed" => {
            s.robot.links.insert(
                "3".into(),
                LinkSection {
                    mass: Some(2.5),
                    inertia_scale: 1.8,
                    com_offset: [0.01, -0.02, 0.03],
                },
            );
            s.robot.mount.offset = [0.02, -0.01, 0.005];
        }
        other => panic!("unknown variant {other}"),
    }
    s
}

#[test]
fn changed_models_match_pinocchio() {
    let text = std::fs::read_to_string(root().join("tests/data/pinocchio_modified.json")).unwrap();
    let reference: Value = serde_json::from_str(&text).unwrap();
    let base = model();
    let variants = reference["variants"].as_object().unwrap();
    assert_eq!(variants.len(), 3);
    for (name, v) in variants {
        let robot = instance_model(&base, &variant(name)).unwrap();
        assert!((robot.total_mass() - v["total_mass"].as_f64().unwrap()).abs() < 1e-12);
        let mech = Mechanism::from_model(&robot);
        let nv = mech.nv();
        let mut data = Data::new();
        let mut worst = 0.0f64;
        for s in v["states"].as_array().unwrap() {
            let p = floats(&s["base_position"]);
            let qw = floats(&s["base_quaternion_wxyz"]);
            let q = UnitQuaternion::from_quaternion(Quaternion::new(qw[0], qw[1], qw[2], qw[3]));
            let mut state = RobotState::at_rest(&floats(&s["joint_positions"]));
            state.base_position = Vector3::new(p[0], p[1], p[2]);
            state.base_orientation = Quat {
                w: q.w,
                x: q.i,
                y: q.j,
                z: q.k,
            };
            state.velocity[..nv].copy_from_slice(&floats(&s["velocity"]));
            kinematics::forward_kinematics(&mech, &mut data, &state);
            kinematics::velocities(&mech, &mut data, &state);
            crba(&mech, &mut data);
            rnea::bias_forces(&mech, &mut data, &state.velocity);
            let m_ref: Vec<f64> = s["mass_matrix"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(floats)
                .collect();
            let m_ours: Vec<f64> = (0..nv)
                .flat_map(|r| data.mass_matrix[r][..nv].to_vec())
                .collect();
            let em = relative_error(&m_ours, &m_ref);
            let eb = relative_error(&data.bias[..nv], &floats(&s["bias"]));
            let mut tau = [0.0; MAX_DOF];
            tau[..nv].copy_from_slice(&floats(&s["tau"]));
            let f = floats(&s["ee_force_world"]);
            let ddq = forward::forward_dynamics(
                &mech,
                &mut data,
                &state,
                &tau,
                &Vector3::new(f[0], f[1], f[2]),
            )
            .unwrap();
            let ea = relative_error(&ddq[..nv], &floats(&s["ddq"]));
            assert!(
                em < 1e-9 && eb < 1e-9 && ea < 1e-9,
                "{name}: M {em:e}, b {eb:e}, ddq {ea:e}"
            );
            worst = worst.max(em).max(eb).max(ea);
        }
        println!("{name}: worst relative error {worst:.2e}");
    }
}

/// Every cell of a row as bits (NaN compared as NaN).
fn cells(row: &RunMetrics) -> Vec<(String, String)> {
    row.columns(7)
        .into_iter()
        .map(|c| {
            let v = match c.value {
                CellValue::Float(x) if x.is_nan() => "NaN".to_string(),
                CellValue::Float(x) => format!("{:016x}", x.to_bits()),
                other => format!("{other:?}"),
            };
            (c.name, v)
        })
        .collect()
}

#[test]
fn the_urdf_values_given_explicitly_change_nothing() {
    let (model, paper) = paper();
    let mut short = paper.clone();
    short.approach.gap = 0.0005;
    short.approach.speed = 0.0025 / 0.5;
    short.approach.hold_time = 0.2;
    let mut explicit = short.clone();
    ffsweep::sim::robot::fill_from_model(&mut explicit.robot, &model);
    explicit.robot.arm.mass_scale = 1.0;
    explicit.robot.links.get_mut("2").unwrap().inertia_scale = 1.0;
    assert_eq!(explicit.robot.base.mass, Some(100.0));
    for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
        let a = run(&model, &short, kind);
        let b = run(&model, &explicit, kind);
        assert_eq!(a.status, Status::Ok);
        assert_eq!(cells(&a), cells(&b), "{}", kind.name());
    }
}

/// Total linear momentum of the robot at its current state [N s].
fn robot_momentum(sim: &Simulation) -> Vector3<f64> {
    let mut data = Data::new();
    kinematics::forward_kinematics(&sim.model.mech, &mut data, &sim.state.robot);
    kinematics::velocities(&sim.model.mech, &mut data, &sim.state.robot);
    forward::robot_momentum(&sim.model.mech, &data).lin
}

#[test]
fn the_robots_recoil_is_the_targets_momentum_over_its_mass() {
    // The paper's push (shortened), prismatic controller, base masses 20, 100 and 2000 kg:
    // no external force acts, so the robot's linear momentum is minus the target's, and the
    // robot's centre of mass recoils at -m_t v_t / M_robot. The base's own velocity follows it
    // (the arm is 19 kg of the robot).
    let (model, paper) = paper();
    let mut s = paper.clone();
    s.approach.gap = 0.001;
    s.approach.speed = 0.003 / 1.5;
    s.approach.hold_time = 1.0;
    let mut recoil = Vec::new();
    for base_mass in [20.0, 100.0, 2000.0] {
        let mut case = s.clone();
        case.robot.base.mass = Some(base_mass);
        let mut sim = Simulation::new(&model, &case, ControllerKind::Prismatic).unwrap();
        let m = sim.run(None);
        assert_eq!(m.status, Status::Ok);
        assert!(m.contact_time > 0.5, "the push happened");
        let robot_mass = sim.robot.total_mass();
        let target = sim.state.target.velocity * s.target.mass;
        let robot = robot_momentum(&sim);
        // Conservation: robot + target momentum stays zero (to the drift of the integrator).
        assert!(
            (robot + target).norm() < 1e-5 * target.norm(),
            "base {base_mass} kg: robot {robot:?} vs target {target:?}"
        );
        let com_velocity = robot / robot_mass;
        let expected = -target / robot_mass;
        assert!((com_velocity - expected).norm() < 1e-5 * expected.norm());
        let base = Vector3::from(m.final_base_velocity);
        println!(
            "base {base_mass} kg: target {:.4e} N s, robot CoM recoil {:.4e} m/s, base {:.4e} m/s",
            target.norm(),
            expected.norm(),
            base.norm()
        );
        recoil.push((
            base_mass,
            robot_mass,
            target.norm(),
            base.norm(),
            com_velocity.norm(),
        ));
    }
    // The ratio of the recoils of two base masses, derived from momentum conservation and the
    // momenta each run gave the target, against the ratio measured on the robots' centres of
    // mass; and the base's own speed falls with its mass. (The base does not move exactly as
    // the centre of mass: the arm, whose end effector moves with the target, carries the rest
    // of the robot's momentum; its share shrinks as the base grows heavier.)
    let (light, heavy) = (&recoil[0], &recoil[2]);
    let derived = (light.2 / light.1) / (heavy.2 / heavy.1);
    let measured = light.4 / heavy.4;
    assert!(
        (measured / derived - 1.0).abs() < 0.01,
        "recoil ratio 20 kg / 2000 kg: measured {measured:.4}, derived {derived:.4}"
    );
    println!("recoil ratio 20 kg / 2000 kg: measured {measured:.4}, derived {derived:.4}");
    assert!(recoil.windows(2).all(|w| w[1].3 < w[0].3), "{recoil:?}");
    for (base_mass, robot_mass, p, v, _) in &recoil {
        println!(
            "base {base_mass} kg: base speed / CoM recoil = {:.3}",
            v / (p / robot_mass)
        );
    }
}

#[test]
fn a_dispersion_that_breaks_the_triangle_inequality_marks_exactly_those_instances() {
    let (model, paper) = paper();
    let mut s = paper.clone();
    s.approach.gap = 0.0005;
    s.approach.speed = 0.0025 / 0.05;
    s.approach.hold_time = 0.0;
    s.robot.base.inertia.x = Some(2.8);
    s.robot.base.inertia.y = Some(6.0);
    // z from 6 to 12 kg m^2: past 2.8 + 6.0 = 8.8 the base is not a rigid body.
    let zs: Vec<f64> = (0..24).map(|k| 6.0 + 6.0 * k as f64 / 23.0).collect();
    let instances: Vec<Instance> = zs
        .iter()
        .enumerate()
        .map(|(k, &z)| {
            let mut c = s.clone();
            c.robot.base.inertia.z = Some(z);
            let mut i = Instance::single(c, ControllerKind::Prismatic);
            i.id = k as u64;
            i
        })
        .collect();
    let rows = CpuBackend::new(2).run(&model, &instances);
    for (z, row) in zs.iter().zip(&rows) {
        let broken = *z > 8.8 * (1.0 + 1e-9);
        assert_eq!(
            row.status == Status::Invalid,
            broken,
            "z = {z}: {}",
            row.failure
        );
        if broken {
            assert!(row.failure.contains("robot.base"), "{}", row.failure);
        }
    }
    assert!(rows.iter().any(|r| r.status == Status::Invalid));
    assert!(rows.iter().any(|r| r.status == Status::Ok));
}

#[test]
fn a_twelve_joint_arm_sweeps_its_last_links_and_angles() {
    let n = ffsweep::model::MAX_REVOLUTE;
    let dir = temp_dir("robot-params-twelve-joints");
    std::fs::write(dir.join("arm12.urdf"), arm_urdf(n)).unwrap();
    let angles: Vec<String> = arm_angles(n).iter().map(|a| format!("{a:?}")).collect();
    std::fs::write(
        dir.join("base.toml"),
        format!(
            "[robot]\nurdf = \"arm12.urdf\"\njoint_angles_deg = [{}]\n\n[approach]\ngap = 0.0005\nspeed = 0.05\nhold_time = 0.02\n",
            angles.join(", ")
        ),
    )
    .unwrap();
    let config = dir.join("sweep.toml");
    std::fs::write(
        &config,
        "[sweep]\nbase = \"base.toml\"\ncontrollers = [\"prismatic\"]\n\n[[axes]]\nparameter = \"robot.link11.mass\"\nvalues = [0.2, 0.9]\n\n[[axes]]\nparameter = \"robot.joint_angle.12\"\nvalues = [5.0, 25.0]\n",
    )
    .unwrap();
    let loaded = ffsweep::sweep::load::load_sweep(&config).unwrap();
    assert_eq!(loaded.model.n_revolute, n);
    let design = ffsweep::sweep::design::Design::new(&loaded.config);
    let instances: Vec<Instance> = (0..design.len()).map(|id| design.instance(id)).collect();
    assert_eq!(instances.len(), 4);
    let rows = CpuBackend::new(2).run(&loaded.model, &instances);
    let mut seen = Vec::new();
    for (inst, row) in instances.iter().zip(&rows) {
        assert_eq!(row.status, Status::Ok, "{}", row.failure);
        let own = instance_model(&loaded.model, &inst.scenario).unwrap();
        let mass = own.bodies[10].mass;
        let angle = inst.scenario.robot.joint_angles_deg[11];
        assert!([0.2, 0.9].contains(&mass), "link 11's mass {mass}");
        assert!([5.0, 25.0].contains(&angle), "joint 12's angle {angle}");
        // Only link 11 changed: every other body keeps the URDF's mass.
        for (k, b) in own.bodies.iter().enumerate().filter(|(k, _)| *k != 10) {
            assert_eq!(b.mass, loaded.model.bodies[k].mass, "body {}", k + 1);
        }
        seen.push((mass, angle));
    }
    seen.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(seen, [(0.2, 5.0), (0.2, 25.0), (0.9, 5.0), (0.9, 25.0)]);
    // Both parameters reach the physics: each changes the run.
    assert_ne!(rows[0].final_base_velocity, rows[1].final_base_velocity);
    assert_ne!(rows[0].final_base_velocity, rows[2].final_base_velocity);
}
