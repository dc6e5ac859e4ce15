//! The f64 dynamics against Pinocchio: mass matrix, bias forces and forward dynamics (with an
//! EE force) at 60 random floating-base states of the repository's URDF. The reference data is
//! written by `tests/pinocchio_reference.py` and committed; this test needs no Python.

use ffsweep::dynamics::spatial::Quat;
use ffsweep::dynamics::{crba::crba, forward, kinematics, rnea, Data, RobotState};
use ffsweep::model::{urdf, Mechanism, MAX_DOF};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;
use std::path::Path;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn relative_error(ours: &[f64], reference: &[f64]) -> f64 {
    let scale = reference
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(1e-300);
    ours.iter()
        .zip(reference)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

#[test]
fn mass_matrix_bias_and_forward_dynamics_match_pinocchio() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = urdf::load(&root.join("sweeps/paper_arm.urdf")).unwrap();
    let text = std::fs::read_to_string(root.join("tests/data/pinocchio_reference.json")).unwrap();
    let reference: Value = serde_json::from_str(&text).unwrap();
    let nv = model.nv();
    assert_eq!(reference["nv"].as_u64().unwrap() as usize, nv);
    let states = reference["states"].as_array().unwrap();
    assert!(states.len() >= 50);
    let mech = Mechanism::from_model(&model);
    let mut data = Data::new();
    let (mut worst_m, mut worst_b, mut worst_a) = (0.0f64, 0.0f64, 0.0f64);
    for (k, s) in states.iter().enumerate() {
        let p = floats(&s["base_position"]);
        let qw = floats(&s["base_quaternion_wxyz"]);
        let mut state = RobotState::at_rest(&floats(&s["joint_positions"]));
        state.base_position = Vector3::new(p[0], p[1], p[2]);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(qw[0], qw[1], qw[2], qw[3]));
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

        let ee = kinematics::ee_point(&mech, &data);
        let ee_ref = floats(&s["ee_point_world"]);
        assert!(
            (ee - Vector3::new(ee_ref[0], ee_ref[1], ee_ref[2])).norm() < 1e-12,
            "state {k}: EE point"
        );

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
        assert!(em < 1e-9, "state {k}: mass matrix relative error {em:e}");

        let eb = relative_error(&data.bias[..nv], &floats(&s["bias"]));
        assert!(eb < 1e-9, "state {k}: bias relative error {eb:e}");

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
        .expect("mass matrix is positive definite");
        let ea = relative_error(&ddq[..nv], &floats(&s["ddq"]));
        assert!(
            ea < 1e-9,
            "state {k}: forward dynamics relative error {ea:e}"
        );
        worst_m = worst_m.max(em);
        worst_b = worst_b.max(eb);
        worst_a = worst_a.max(ea);
    }
    println!(
        "{} states: worst relative error M {worst_m:.2e}, b {worst_b:.2e}, ddq {worst_a:.2e}",
        states.len()
    );
}
