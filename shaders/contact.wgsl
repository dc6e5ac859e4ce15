// ffsweep GPU kernel, stage "contact": sphere-sphere contact (src/sim/contact.rs), the gap from
// differences of displacements.
//
// With D0 = c_t0 - c_e0 (host, f64) and Delta = dc_t - dc_e the displacements since t = 0
// (dc_e from the df reference of the dispatch plus the change since, kinematics.wgsl),
// d = D0 + Delta and |d| - |D0| = (2 D0.Delta + Delta.Delta) / (|d| + |D0|), so the penetration
// delta = (r_e + R_t - |D0|) - (|d| - |D0|) keeps full precision at micrometre overlaps.

struct Contact {
    in_contact: bool,
    // delta [m] (negative: the gap; NEG_HUGE without a target).
    penetration: f32,
    // Force on the target [N]; the EE gets its opposite at the contact point.
    force_on_target: vec3<f32>,
    // Contact point minus the EE point.
    point_from_ee: vec3<f32>,
    // Contact point minus the target centre.
    point_from_target: vec3<f32>,
    // Target centre minus EE point; the unit normal from the EE toward the target; the normal
    // force [N]; the relative velocity v_t - v_e of the centres [m/s] (with or without contact).
    d: vec3<f32>,
    // Delta = dc_t - dc_e, the change of d since t = 0 (full precision at small values).
    delta: vec3<f32>,
    normal: vec3<f32>,
    normal_force: f32,
    relative_velocity: vec3<f32>,
}

// What the contact reads of the instance and the model.
struct ContactParams {
    // xyz: D0; w: |D0|.
    sep: vec4<f32>,
    // Target mass, radius, inertia, initial penetration r_e + R_t - |D0|.
    props: vec4<f32>,
    // Hunt-Crossley k, alpha; friction mu, v_eps.
    law: vec4<f32>,
    // The EE point in the slider frame (xyz) and the EE radius (w).
    ee: vec4<f32>,
    enabled: bool,
}

fn target_velocity(s: ptr<function, State>) -> vec3<f32> {
    return vec3<f32>((*s).cont_hi[C_TARGET_VEL], (*s).cont_hi[C_TARGET_VEL + 1u], (*s).cont_hi[C_TARGET_VEL + 2u]);
}

fn target_angular_velocity(s: ptr<function, State>) -> vec3<f32> {
    return vec3<f32>((*s).cont_hi[C_TARGET_ANG], (*s).cont_hi[C_TARGET_ANG + 1u], (*s).cont_hi[C_TARGET_ANG + 2u]);
}

// The contact at kinematics `k` (reference `r`) and the target of state `s`.
fn contact(k: Kinematics, r: Reference, s: ptr<function, State>, p: ContactParams) -> Contact {
    var out = Contact(false, NEG_HUGE, vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0),
                      vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), 0.0, vec3<f32>(0.0));
    if (!p.enabled) {
        return out;
    }
    let d_ee = ee_change(k, p.ee.xyz);
    let ee = r.ee_pos + d_ee;
    let tw = k.twist[N_JOINTS];
    let v_e = tw.lin + cross(tw.ang, ee);
    let w_e = tw.ang;
    let v_t = target_velocity(s);
    let w_t = target_angular_velocity(s);
    // Delta = dc_t - dc_e, with dc_e = r.ee (df, since t = 0) + d_ee (since the reference).
    let tgt_hi = vec3<f32>((*s).cont_hi[C_TARGET_POS], (*s).cont_hi[C_TARGET_POS + 1u], (*s).cont_hi[C_TARGET_POS + 2u]);
    let tgt_lo = vec3<f32>((*s).cont_lo[C_TARGET_POS], (*s).cont_lo[C_TARGET_POS + 1u], (*s).cont_lo[C_TARGET_POS + 2u]);
    let delta = ((tgt_hi - r.ee.hi) - (tgt_lo + r.ee.lo)) - d_ee;
    let d = p.sep.xyz + delta;
    let distance = length(d);
    let change = (2.0 * dot(p.sep.xyz, delta) + dot(delta, delta)) / (distance + p.sep.w);
    let penetration = p.props.w - change;
    out.penetration = penetration;
    let normal = d / distance;
    out.d = d;
    out.delta = delta;
    out.normal = normal;
    out.relative_velocity = v_t - v_e;
    if (!(penetration > 0.0)) {
        return out;
    }
    let law = p.law;
    let approach_rate = -dot(v_t - v_e, normal);
    let fn_ = max(0.0, law.x * penetration * sqrt(penetration) * (1.0 + law.y * approach_rate));
    let from_ee = normal * (p.ee.w - 0.5 * penetration);
    let from_target = from_ee - d;
    var force = normal * fn_;
    if (law.z > 0.0 && fn_ > 0.0) {
        let v_target = v_t + cross(w_t, from_target);
        let v_ee = v_e + cross(w_e, from_ee);
        let slip = v_target - v_ee;
        let tangential = slip - normal * dot(slip, normal);
        force -= tangential * (law.z * fn_ / max(length(tangential), law.w));
    }
    out.in_contact = true;
    out.normal_force = fn_;
    out.force_on_target = force;
    out.point_from_ee = from_ee;
    out.point_from_target = from_target;
    return out;
}
