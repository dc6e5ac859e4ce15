"""MuJoCo peer benchmark: microseconds per simulation step for a model comparable to ours.

What it measures
    Wall-clock time per ``mj_step`` of MuJoCo on a hand-written MJCF copy of
    ``sweeps/paper_arm.urdf`` (free-floating 100 kg satellite, 7 revolute joints, one
    prismatic "slider", 4 kg end-effector sphere of radius 0.05 m) plus a free-floating
    1000 kg target sphere of radius 0.5 m (inertia 0.4 m R^2) placed 5 mm in front of the
    end-effector sphere along the slider axis.  No gravity, dt = 1e-4 s, arm at
    q0 = [10, -57, -7, -72, 7, 65, 0] deg, hinge damping 150 N m s/rad, slider damping
    500 N s/m and stiffness 40 N/m, nothing actuated, and only the EE-target sphere pair
    can collide (frictionless, condim 1; our case has friction = 0).

    For each integrator (implicitfast, Euler) three configurations are timed:
      * "static":  everything at rest, the 5 mm gap never closes (no contact);
      * "contact": the target starts moving toward the EE at 1e-3 m/s, so the gap closes
        after ~5 s; the contact then pushes the (lighter) robot away and separates again;
      * "pushed":  as "contact", plus a constant 1 N force on the target toward the EE
        (xfrc_applied), so that once the gap closes the contact stays closed to the end.
    Each timing: reset, 1000 warm-up steps, then one ``mj_step(model, data, nstep=N)``
    call with N = 200000 (a C loop, no Python overhead per step), 3 repetitions; best and
    median us/step are reported.  The fraction of steps with contact is sampled every
    1000 steps in a separate run over the same 201000 steps.

How to run
    pip install mujoco
    python3 benches/mujoco_peer.py          # about 45 s on a 2-core machine

This is a peer reference for ``ffsweep bench`` (which reports our us/step on one thread;
MuJoCo's mj_step is single-threaded too).  It is not part of the test suite and nothing
in the Rust build depends on it.
"""

import math
import platform
import statistics
import time

import mujoco

DT = 1e-4
N_STEPS = 200_000
WARMUP = 1000
REPS = 3
SAMPLE_EVERY = 1000
Q0_DEG = [10.0, -57.0, -7.0, -72.0, 7.0, 65.0, 0.0]
GAP = 0.005            # m, EE sphere surface to target surface at t = 0
EE_RADIUS = 0.05
TARGET_MASS = 1000.0
TARGET_RADIUS = 0.5
TARGET_SPEED = 1e-3    # m/s toward the EE in the "contact" and "pushed" configurations
PUSH_FORCE = 1.0       # N, constant force on the target toward the EE in "pushed"
HINGE_DAMPING = 150.0
SLIDER_DAMPING = 500.0
SLIDER_STIFFNESS = 40.0

# Numbers copied from sweeps/paper_arm.urdf.  Each entry:
# (joint name, joint type, joint origin xyz in parent frame, axis,
#  child link name, inertial origin xyz, mass, (ixx, iyy, izz)); all rpy are zero,
# all products of inertia zero.
SATELLITE = ("satellite", (0.0, 0.0, 0.0), 100.0, (2.8, 6.0, 7.4))
CHAIN = [
    ("joint1", "hinge", (0.2, 0.1, 0.4), (0, 0, 1), "link1", (0, 0, 0.14), 1.6, (0.002, 0.002, 0.004)),
    ("joint2", "hinge", (0, 0, 0.28), (0, 1, 0), "link2", (0, 0, 0.1), 4.2, (0.625, 1.25, 0.625)),
    ("joint3", "hinge", (0, 0, 0.2), (0, 0, 1), "link3", (0, 0, 0.3), 1.6, (0.002, 0.002, 0.004)),
    ("joint4", "hinge", (0, 0, 0.6), (0, 1, 0), "link4", (0, 0, 0.3), 4.4, (0.57, 1.14, 0.57)),
    ("joint5", "hinge", (0, 0, 0.6), (0, 0, 1), "link5", (0, 0, 0.1), 1.6, (0.002, 0.002, 0.004)),
    ("joint6", "hinge", (0, 0, 0.2), (0, 1, 0), "link6", (0, 0, 0.05), 1.6, (0.004, 0.008, 0.004)),
    ("joint7", "hinge", (0, 0, 0.1), (0, 0, 1), "link7", (0, 0, 0.05), 0.19, (5e-05, 5e-05, 0.0001)),
    ("slider", "slide", (0, 0, 0.1), (0, 0, 1), "end_effector", (0, 0, 0.05), 4.0, (0.004, 0.004, 0.004)),
]
EE_GEOM_POS = (0, 0, 0.05)  # the URDF's collision origin on end_effector


def _v(xs):
    return " ".join(repr(float(x)) for x in xs)


def build_mjcf(integrator):
    """The MJCF string: robot chain nested under a free satellite, plus a free target."""
    name, ipos, mass, diag = SATELLITE
    lines = [
        '<mujoco model="ffsweep_paper_arm_peer">',
        # balanceinertia off: several links sit exactly on the triangle-inequality edge
        # (e.g. 0.625 + 0.625 = 1.25); we want the URDF numbers verbatim.
        '  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false"/>',
        f'  <option timestep="{DT!r}" gravity="0 0 0" integrator="{integrator}"/>',
        "  <worldbody>",
        f'    <body name="{name}" pos="0 0 0">',
        "      <freejoint/>",
        f'      <inertial pos="{_v(ipos)}" mass="{mass!r}" diaginertia="{_v(diag)}"/>',
    ]
    indent = "      "
    for jname, jtype, jpos, axis, link, lipos, lmass, ldiag in CHAIN:
        lines.append(f'{indent}<body name="{link}" pos="{_v(jpos)}">')
        indent += "  "
        if jtype == "hinge":
            lines.append(
                f'{indent}<joint name="{jname}" type="hinge" axis="{_v(axis)}" '
                f'limited="false" damping="{HINGE_DAMPING!r}"/>'
            )
        else:
            # URDF stroke limits +-0.03 m; a MuJoCo limit only adds a constraint row
            # when the joint is near it, which it never is here.
            lines.append(
                f'{indent}<joint name="{jname}" type="slide" axis="{_v(axis)}" '
                f'limited="true" range="-0.03 0.03" damping="{SLIDER_DAMPING!r}" '
                f'stiffness="{SLIDER_STIFFNESS!r}" springref="0"/>'
            )
        lines.append(f'{indent}<inertial pos="{_v(lipos)}" mass="{lmass!r}" diaginertia="{_v(ldiag)}"/>')
    # EE sphere on the slider body: contype 1 / conaffinity 2, target the reverse, so
    # the only collidable pair is EE-target.  condim 1 = frictionless normal contact.
    lines.append(
        f'{indent}<geom name="ee" type="sphere" size="{EE_RADIUS!r}" pos="{_v(EE_GEOM_POS)}" '
        f'contype="1" conaffinity="2" condim="1"/>'
    )
    for _ in CHAIN:
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    i_t = 0.4 * TARGET_MASS * TARGET_RADIUS ** 2
    lines += [
        "    </body>",
        # Placed properly at run time through qpos (a free joint's qpos is its world pose).
        '    <body name="target" pos="3 0 0">',
        "      <freejoint/>",
        f'      <inertial pos="0 0 0" mass="{TARGET_MASS!r}" diaginertia="{_v([i_t] * 3)}"/>',
        f'      <geom name="target" type="sphere" size="{TARGET_RADIUS!r}" contype="2" conaffinity="1" condim="1"/>',
        "    </body>",
        "  </worldbody>",
        "</mujoco>",
    ]
    return "\n".join(lines)


def initial_state(model, data, target_speed, push=0.0):
    """Reset, set q0, put the target GAP ahead of the EE sphere along the slider axis."""
    mujoco.mj_resetData(model, data)
    for i, deg in enumerate(Q0_DEG):
        adr = model.jnt_qposadr[model.joint(f"joint{i + 1}").id]
        data.qpos[adr] = math.radians(deg)
    mujoco.mj_kinematics(model, data)
    ee_center = data.geom("ee").xpos.copy()
    axis = data.body("end_effector").xmat.reshape(3, 3)[:, 2].copy()  # slider axis, world
    dist = EE_RADIUS + GAP + TARGET_RADIUS
    tj = model.joint(model.body("target").jntadr[0])
    qa, va = tj.qposadr[0], tj.dofadr[0]
    data.qpos[qa:qa + 3] = ee_center + dist * axis
    data.qpos[qa + 3:qa + 7] = [1, 0, 0, 0]
    data.qvel[va:va + 3] = -target_speed * axis
    data.xfrc_applied[model.body("target").id, :3] = -push * axis
    mujoco.mj_forward(model, data)
    return ee_center, axis


def time_config(model, data, target_speed, push):
    per_step = []
    for _ in range(REPS):
        initial_state(model, data, target_speed, push)
        mujoco.mj_step(model, data, nstep=WARMUP)
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=N_STEPS)
        per_step.append((time.perf_counter() - t0) / N_STEPS * 1e6)
    return min(per_step), statistics.median(per_step), per_step


def contact_fraction(model, data, target_speed, push):
    """Fraction of sampled steps (every SAMPLE_EVERY) with data.ncon > 0, same span as timing."""
    initial_state(model, data, target_speed, push)
    mujoco.mj_step(model, data, nstep=WARMUP)
    samples = hits = 0
    max_nefc = 0
    first_contact_t = None
    for _ in range(N_STEPS // SAMPLE_EVERY):
        mujoco.mj_step(model, data, nstep=SAMPLE_EVERY)
        samples += 1
        if data.ncon > 0:
            hits += 1
            if first_contact_t is None:
                first_contact_t = data.time
        max_nefc = max(max_nefc, data.nefc)
    tj = model.joint(model.body("target").jntadr[0])
    va = tj.dofadr[0]
    return {
        "fraction": hits / samples,
        "first_contact_t": first_contact_t,
        "max_nefc": max_nefc,
        "ncon_end": data.ncon,
        "target_v_end": data.qvel[va:va + 3].copy(),
        "slider_q_end": data.qpos[model.jnt_qposadr[model.joint("slider").id]],
        "warnings": {mujoco.mjtWarning(i).name: int(data.warning[i].number)
                     for i in range(len(data.warning)) if data.warning[i].number},
    }


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main():
    print(f"CPU: {cpu_model()}  (python {platform.python_version()}, mujoco {mujoco.__version__})")
    first = True
    for integrator in ("implicitfast", "Euler"):
        model = mujoco.MjModel.from_xml_string(build_mjcf(integrator))
        data = mujoco.MjData(model)
        if first:
            first = False
            sat = model.body("satellite").id
            ee_c, axis = initial_state(model, data, 0.0)
            print(f"model: nq={model.nq} nv={model.nv} nbody={model.nbody} ngeom={model.ngeom}")
            print(f"satellite body_subtreemass = {model.body_subtreemass[sat]:.6f} kg "
                  f"(expected 119.19), target mass = {model.body_mass[model.body('target').id]:.1f} kg")
            print(f"EE sphere centre at q0 = {ee_c.round(6).tolist()}, slider axis = {axis.round(6).tolist()}")
        for label, speed, push in (("static", 0.0, 0.0), ("contact", TARGET_SPEED, 0.0),
                                   ("pushed", TARGET_SPEED, PUSH_FORCE)):
            best, med, allv = time_config(model, data, speed, push)
            cf = contact_fraction(model, data, speed, push)
            print(f"mujoco {mujoco.__version__} {integrator} [{label}, target v0={speed:g} m/s, "
                  f"push {push:g} N]: "
                  f"{best:.2f} us/step (best of {REPS}), median {med:.2f}, "
                  f"contact active in {100 * cf['fraction']:.1f} % of sampled steps")
            print(f"    runs us/step = {[round(x, 3) for x in allv]}; first contact seen at "
                  f"t={cf['first_contact_t']}; max nefc={cf['max_nefc']}; ncon at end={cf['ncon_end']}; "
                  f"slider q at end={cf['slider_q_end']:.3e} m; warnings={cf['warnings'] or 'none'}")


if __name__ == "__main__":
    main()
