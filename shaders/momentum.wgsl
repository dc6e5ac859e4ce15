// ffsweep GPU kernel, stage "momentum": the total momentum of robot and target and the largest
// body momenta (src/sim/integrator.rs, observe_momentum; src/sim/metrics.rs), for the momentum
// drift diagnostic. Plain f32: the drift reads about 1e-5 of the largest body momentum where
// there is none (DEVIATIONS in src/backend/gpu/mod.rs).

struct Momentum {
    // Linear and angular (about I's origin) momentum of robot and target.
    total: Force,
    largest_linear: f32,
    largest_angular: f32,
}

// The target: centre [m], velocity [m/s] and angular velocity [rad/s] in I, mass, inertia.
struct TargetBody {
    centre: vec3<f32>,
    velocity: vec3<f32>,
    angular_velocity: vec3<f32>,
    mass: f32,
    inertia: f32,
    enabled: bool,
}

fn momentum(k: Kinematics, t: TargetBody) -> Momentum {
    var out = Momentum(FORCE_ZERO, 0.0, 0.0);
    for (var b = 0u; b < N_BODIES; b++) { // @unroll
        let h = inertia_mul(k.inertia[b], k.twist[b]);
        out.total = force_add(out.total, h);
        out.largest_linear = max(out.largest_linear, length(h.lin));
        out.largest_angular = max(out.largest_angular, length(h.ang));
    }
    if (t.enabled) {
        let p = t.velocity * t.mass;
        let l = cross(t.centre, p) + t.angular_velocity * t.inertia;
        out.total = force_add(out.total, Force(p, l));
        out.largest_linear = max(out.largest_linear, length(p));
        out.largest_angular = max(out.largest_angular, length(l));
    }
    return out;
}

// Record one observation into `mt` (MetricsAccumulator::observe_momentum); the first sets the
// origin.
fn observe_momentum(mt: ptr<function, Metrics>, mo: Momentum, first: bool) {
    if (first) {
        (*mt).momentum0 = array<f32, 6>(mo.total.lin.x, mo.total.lin.y, mo.total.lin.z,
                                        mo.total.ang.x, mo.total.ang.y, mo.total.ang.z);
    }
    (*mt).largest_linear = max((*mt).largest_linear, mo.largest_linear);
    (*mt).largest_angular = max((*mt).largest_angular, mo.largest_angular);
    let p0 = vec3<f32>((*mt).momentum0[0], (*mt).momentum0[1], (*mt).momentum0[2]);
    let l0 = vec3<f32>((*mt).momentum0[3], (*mt).momentum0[4], (*mt).momentum0[5]);
    if ((*mt).largest_linear > 0.0) {
        (*mt).linear_drift = max((*mt).linear_drift, length(mo.total.lin - p0) / (*mt).largest_linear);
    }
    if ((*mt).largest_angular > 0.0) {
        (*mt).angular_drift = max((*mt).angular_drift, length(mo.total.ang - l0) / (*mt).largest_angular);
    }
}

// The target at state `s`: its centre is the initial one plus its displacement.
fn target_body(t: TargetParams, s: ptr<function, State>) -> TargetBody {
    let disp = vec3<f32>((*s).cont_hi[C_TARGET_POS] - (*s).cont_lo[C_TARGET_POS],
                         (*s).cont_hi[C_TARGET_POS + 1u] - (*s).cont_lo[C_TARGET_POS + 1u],
                         (*s).cont_hi[C_TARGET_POS + 2u] - (*s).cont_lo[C_TARGET_POS + 2u]);
    return TargetBody(t.centre0 + disp, target_velocity(s), target_angular_velocity(s), t.mass,
                      t.inertia, t.enabled);
}
