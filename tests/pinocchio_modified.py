"""Pinocchio reference data for robot models with changed mass properties.

ffsweep builds each instance's model from the URDF plus the scenario's changes
([robot.base], [robot.mount], [robot.arm], [robot.links.K]). This script makes
the same changes directly on Pinocchio's model of sweeps/paper_arm.urdf (with a
free-flyer root, gravity zero) and writes, for each variant and a few random
states, the mass matrix, the bias and the forward dynamics under joint torques
and an external force at the end-effector point, into
tests/data/pinocchio_modified.json. The conventions are those of
tests/pinocchio_reference.py (whose header explains them).

Variants (the keys the Rust test applies as scenario changes):
  base_mass_20:    robot.base.mass = 20 kg
  base_mass_2000:  robot.base.mass = 2000 kg
  link3_changed:   robot.links.3: mass 2.5 kg, inertia x 1.8, centre of mass
                   offset (0.01, -0.02, 0.03) m in the link frame; and the
                   mount moved by (0.02, -0.01, 0.005) m in the base frame

To regenerate (from the repository root):

    pip install pin numpy
    python3 tests/pinocchio_modified.py
"""

import json
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
URDF = os.path.join(HERE, "..", "sweeps", "paper_arm.urdf")
OUT = os.path.join(HERE, "data", "pinocchio_modified.json")
EE_POINT_LOCAL = np.array([0.0, 0.0, 0.05])
N_STATES = 12
SEED = 20261215


def load():
    model = pin.buildModelFromUrdf(URDF, pin.JointModelFreeFlyer())
    model.gravity.setZero()
    return model


def set_mass(model, jid, mass):
    old = model.inertias[jid]
    model.inertias[jid] = pin.Inertia(mass, old.lever, old.inertia)


def variants():
    out = {}
    m = load()
    set_mass(m, m.getJointId("root_joint"), 20.0)
    out["base_mass_20"] = m
    m = load()
    set_mass(m, m.getJointId("root_joint"), 2000.0)
    out["base_mass_2000"] = m
    m = load()
    j3 = m.getJointId("joint3")
    old = m.inertias[j3]
    m.inertias[j3] = pin.Inertia(
        2.5, old.lever + np.array([0.01, -0.02, 0.03]), old.inertia * 1.8
    )
    j1 = m.getJointId("joint1")
    placement = pin.SE3(m.jointPlacements[j1])
    placement.translation = placement.translation + np.array([0.02, -0.01, 0.005])
    m.jointPlacements[j1] = placement
    out["link3_changed"] = m
    return out


def main():
    rng = np.random.default_rng(SEED)
    result = {
        "generator": "tests/pinocchio_modified.py",
        "pinocchio_version": pin.__version__,
        "urdf": "sweeps/paper_arm.urdf",
        "variants": {},
    }
    for name, model in variants().items():
        data = model.createData()
        slider_id = model.getJointId("slider")
        states = []
        for _ in range(N_STATES):
            base_pos = rng.uniform(-1.0, 1.0, 3)
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            w, x, y, z = quat
            joints = rng.uniform(-np.pi, np.pi, 7)
            slider = rng.uniform(-0.03, 0.03)
            v = np.concatenate(
                [rng.uniform(-1.0, 1.0, 6), rng.uniform(-1.0, 1.0, 7), [rng.uniform(-0.1, 0.1)]]
            )
            tau = np.concatenate([np.zeros(6), rng.uniform(-2.0, 2.0, 8)])
            f_world = rng.uniform(-5.0, 5.0, 3)
            q = np.concatenate([base_pos, [x, y, z, w], joints, [slider]])
            pin.crba(model, data, q)
            M = np.triu(data.M) + np.triu(data.M, 1).T
            b = pin.nonLinearEffects(model, data, q, v).copy()
            pin.forwardKinematics(model, data, q)
            oMi = pin.SE3(data.oMi[slider_id])
            p_ee = oMi.act(EE_POINT_LOCAL)
            f_local = oMi.actInv(pin.Force(f_world, np.cross(p_ee, f_world)))
            fext = [pin.Force.Zero() for _ in range(model.njoints)]
            fext[slider_id] = f_local
            ddq = pin.aba(model, data, q, v, tau, fext).copy()
            # Independent check of the forward dynamics.
            Jj = pin.computeJointJacobians(model, data, q)
            Jj = pin.getJointJacobian(model, data, slider_id, pin.LOCAL_WORLD_ALIGNED)
            r = p_ee - data.oMi[slider_id].translation
            J = Jj[:3] + np.cross(Jj[3:].T, r).T
            ddq_ref = np.linalg.solve(M, tau + J.T @ f_world - b)
            assert np.linalg.norm(ddq - ddq_ref) <= 1e-9 * max(1.0, np.linalg.norm(ddq_ref))
            states.append(
                {
                    "base_position": base_pos.tolist(),
                    "base_quaternion_wxyz": [float(w), float(x), float(y), float(z)],
                    "joint_positions": np.concatenate([joints, [slider]]).tolist(),
                    "velocity": v.tolist(),
                    "tau": tau.tolist(),
                    "ee_force_world": f_world.tolist(),
                    "mass_matrix": M.tolist(),
                    "bias": b.tolist(),
                    "ddq": ddq.tolist(),
                }
            )
        result["variants"][name] = {
            "total_mass": float(sum(i.mass for i in model.inertias)),
            "states": states,
        }
    text = json.dumps(result, indent=1) + "\n"
    assert json.loads(text) == result
    with open(OUT, "w") as fh:
        fh.write(text)
    print(f"pinocchio {pin.__version__}: wrote {len(result['variants'])} variants to {OUT}")


if __name__ == "__main__":
    main()
