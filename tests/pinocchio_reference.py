"""Generate Pinocchio reference data for the ffsweep rigid-body dynamics tests.

This script loads sweeps/paper_arm.urdf into Pinocchio with a free-flyer root
joint (the same floating base the ffsweep engine adds), draws 60 random states
from a fixed seed, and writes tests/data/pinocchio_reference.json holding, per
state: the configuration, velocity, joint torques, an external force at the
end-effector point, and Pinocchio's mass matrix (CRBA), nonlinear bias
(Coriolis/centrifugal, zero gravity), forward dynamics (ABA with the external
force), the world position of the end-effector point and the kinetic energy.
Every result is cross-checked inside the script against an independent
computation (RNEA columns for M, RNEA for b, M^-1 (tau + J^T F - b) for ddq,
computeKineticEnergy for the energy), so the JSON is self-consistent.

To regenerate (from the repository root):

    pip install pin numpy
    python3 tests/pinocchio_reference.py

The Rust tests read the committed JSON file only; they never need Python or
Pinocchio.
"""

import json
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
URDF = os.path.join(HERE, "..", "sweeps", "paper_arm.urdf")
OUT = os.path.join(HERE, "data", "pinocchio_reference.json")

N_STATES = 60
SEED = 20221
EE_POINT_LOCAL = np.array([0.0, 0.0, 0.05])  # in the end_effector / slider joint frame
REVOLUTE = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"]
REL_TOL = 1e-10

CONVENTION = (
    "Model: sweeps/paper_arm.urdf loaded with pinocchio.buildModelFromUrdf(path, "
    "JointModelFreeFlyer()); the free-flyer joint carries the root link 'satellite', so the "
    "base frame is the satellite link frame. Gravity is zero. Configuration: base_position is "
    "the base-frame origin in world coordinates (m); base_quaternion_wxyz is the unit "
    "quaternion (w, x, y, z) rotating base-frame vectors into the world frame (Pinocchio's q "
    "stores it as x, y, z, w; it is written here reordered as w, x, y, z, and the sign is as "
    "drawn, w may be negative); joint_positions is [joint1..joint7 (rad), slider (m)]. "
    "Generalized velocity (nv = 14) follows Pinocchio's free-flyer convention: velocity[0:3] "
    "is the linear velocity of the base-frame origin expressed in the BASE frame, "
    "velocity[3:6] the base angular velocity expressed in the BASE frame, velocity[6:13] the "
    "joint1..joint7 rates (rad/s), velocity[13] the slider rate (m/s). tau, bias, ddq and the "
    "rows/columns of mass_matrix use the same ordering (tau[0:6], the base wrench, is zero: "
    "the base is unactuated; ddq[0:6] is the base spatial acceleration in Pinocchio's sense, "
    "i.e. the time derivative of velocity[0:6] as body-frame quantities). mass_matrix is the "
    "full symmetric joint-space inertia matrix M(q) (row-major list of rows); bias is "
    "b(q, v) = C(q, v) v, the Coriolis/centrifugal term of M ddq + b = tau + J^T F with "
    "gravity zero. ee_force_world is a pure force F (N) in world coordinates applied at the "
    "EE point, the point [0, 0, 0.05] in the frame of link 'end_effector' (which coincides "
    "with the slider joint frame), i.e. the centre of the end-effector sphere; there is no "
    "external moment other than the one F makes about that point. ee_point_world is that "
    "point's world position. ddq = M^-1 (tau + J_ee^T F - b), with J_ee the 3 x nv world-frame "
    "linear Jacobian of the EE point, computed with pinocchio.aba (LOCAL convention) with the "
    "force given as a local-frame wrench on the slider joint. kinetic_energy = 0.5 v^T M v (J)."
)


def rel_err(a, b):
    a = np.asarray(a)
    b = np.asarray(b)
    return np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b))


def check(name, a, b, i):
    e = rel_err(a, b)
    assert e <= REL_TOL, f"state {i}: {name} mismatch, relative error {e:.3e}"
    return e


def main():
    model = pin.buildModelFromUrdf(URDF, pin.JointModelFreeFlyer())
    model.gravity.setZero()
    assert model.nq == 15, model.nq
    assert model.nv == 14, model.nv

    # Joint ordering must be free-flyer, joint1..joint7, slider.
    names = list(model.names)
    assert names[1:] == ["root_joint"] + REVOLUTE + ["slider"], names
    for k, n in enumerate(REVOLUTE + ["slider"]):
        jid = model.getJointId(n)
        assert model.idx_qs[jid] == 7 + k and model.idx_vs[jid] == 6 + k, n
    slider_id = model.getJointId("slider")

    # The end_effector link frame coincides with the slider joint frame.
    ee_body = model.frames[model.getFrameId("end_effector")]
    assert ee_body.parentJoint == slider_id
    assert np.allclose(ee_body.placement.homogeneous, np.eye(4), atol=0, rtol=0)

    # Add an operational frame at the EE point for the independent Jacobian check
    # (frames do not change the dynamics).
    ee_frame_id = model.addFrame(
        pin.Frame(
            "ee_point",
            slider_id,
            model.getFrameId("end_effector"),
            pin.SE3(np.eye(3), EE_POINT_LOCAL),
            pin.FrameType.OP_FRAME,
        )
    )
    data = model.createData()

    total_mass = sum(inert.mass for inert in model.inertias)
    rng = np.random.default_rng(SEED)
    states = []
    max_err = {"M": 0.0, "b": 0.0, "ddq": 0.0, "ke": 0.0, "p_ee": 0.0}
    min_eig = np.inf
    max_cond = 0.0

    for i in range(N_STATES):
        base_pos = rng.uniform(-1.0, 1.0, 3)
        quat = rng.normal(size=4)  # uniform on S^3 after normalisation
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
        assert q.shape == (15,) and v.shape == (14,)

        # Mass matrix (CRBA fills the upper triangle only).
        pin.crba(model, data, q)
        M = np.triu(data.M) + np.triu(data.M, 1).T
        # Independent check: columns of M from RNEA with v = 0 (gravity is zero).
        M_rnea = np.column_stack(
            [pin.rnea(model, data, q, np.zeros(14), np.eye(14)[:, k]) for k in range(14)]
        )
        max_err["M"] = max(max_err["M"], check("M", M, M_rnea, i))
        assert np.array_equal(M, M.T)
        eig = np.linalg.eigvalsh(M)
        assert eig[0] > 0.0, f"state {i}: M not positive definite"
        min_eig = min(min_eig, eig[0])
        max_cond = max(max_cond, eig[-1] / eig[0])
        assert abs(M[0, 0] - total_mass) <= 1e-12 * total_mass

        # Bias term.
        b = pin.nonLinearEffects(model, data, q, v).copy()
        b_rnea = pin.rnea(model, data, q, v, np.zeros(14))
        max_err["b"] = max(max_err["b"], check("b", b, b_rnea, i))

        # EE point and the external force as a local wrench on the slider joint.
        pin.forwardKinematics(model, data, q)
        oMi = pin.SE3(data.oMi[slider_id])
        p_ee = oMi.act(EE_POINT_LOCAL)
        f_local = oMi.actInv(pin.Force(f_world, np.cross(p_ee, f_world)))
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        fext[slider_id] = f_local
        ddq = pin.aba(model, data, q, v, tau, fext).copy()

        # Independent check: J_ee from the added frame, and from the joint Jacobian
        # with the reference point shifted from the joint origin to p_ee.
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J_frame = pin.getFrameJacobian(model, data, ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        Jj = pin.getJointJacobian(model, data, slider_id, pin.LOCAL_WORLD_ALIGNED)
        r = p_ee - data.oMi[slider_id].translation
        J_shift = Jj[:3] + np.cross(Jj[3:].T, r).T  # v_p = v_o + w x r
        assert rel_err(J_frame, J_shift) <= REL_TOL
        max_err["p_ee"] = max(
            max_err["p_ee"], check("p_ee", data.oMf[ee_frame_id].translation, p_ee, i)
        )
        ddq_ref = np.linalg.solve(M, tau + J_frame.T @ f_world - b)
        max_err["ddq"] = max(max_err["ddq"], check("ddq", ddq, ddq_ref, i))

        ke = 0.5 * v @ M @ v
        ke_pin = pin.computeKineticEnergy(model, data, q, v)
        max_err["ke"] = max(max_err["ke"], check("kinetic energy", ke, ke_pin, i))

        states.append(
            {
                "base_position": base_pos.tolist(),
                "base_quaternion_wxyz": [float(w), float(x), float(y), float(z)],
                "joint_positions": np.concatenate([joints, [slider]]).tolist(),
                "velocity": v.tolist(),
                "tau": tau.tolist(),
                "ee_force_world": f_world.tolist(),
                "ee_point_world": np.asarray(p_ee).tolist(),
                "mass_matrix": M.tolist(),
                "bias": b.tolist(),
                "ddq": ddq.tolist(),
                "kinetic_energy": float(ke),
            }
        )

    header = {
        "generator": "tests/pinocchio_reference.py",
        "pinocchio_version": pin.__version__,
        "urdf": "sweeps/paper_arm.urdf",
        "convention": CONVENTION,
        "seed": SEED,
        "nv": 14,
    }
    # One field per line keeps the file readable and diff-friendly; json.dumps
    # writes floats with repr, which round-trips doubles exactly.
    lines = ["{"]
    for k, val in header.items():
        lines.append(f"  {json.dumps(k)}: {json.dumps(val)},")
    lines.append('  "states": [')
    for si, s in enumerate(states):
        fields = [f"    {json.dumps(k)}: {json.dumps(val)}" for k, val in s.items()]
        lines.append("   {\n" + ",\n".join(fields) + "\n   }" + ("," if si + 1 < len(states) else ""))
    lines.append("  ]")
    lines.append("}")
    text = "\n".join(lines) + "\n"

    # Round-trip check: the file parses back to exactly the same doubles.
    parsed = json.loads(text)
    assert parsed["states"] == states and parsed["pinocchio_version"] == pin.__version__

    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as fh:
        fh.write(text)

    print(f"pinocchio {pin.__version__}: wrote {len(states)} states to {OUT} ({len(text)} bytes)")
    print(f"total mass M[0,0] = {total_mass!r} (expected 119.19)")
    print(f"M symmetric positive definite in all states; min eigenvalue {min_eig:.3e}, "
          f"max condition number {max_cond:.3e}")
    print("max relative errors vs independent checks: "
          + ", ".join(f"{k} {e:.2e}" for k, e in max_err.items()))


if __name__ == "__main__":
    main()
