// ffsweep GPU kernel, part 8 of 10: sphere-sphere contact (src/sim/contact.rs, SPEC section 3),
// the gap from differences of displacements.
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
}

fn target_velocity() -> vec3<f32> {
    return vec3<f32>(st.cont_hi[C_TARGET_VEL], st.cont_hi[C_TARGET_VEL + 1u], st.cont_hi[C_TARGET_VEL + 2u]);
}

fn target_angular_velocity() -> vec3<f32> {
    return vec3<f32>(st.cont_hi[C_TARGET_ANG], st.cont_hi[C_TARGET_ANG + 1u], st.cont_hi[C_TARGET_ANG + 2u]);
}

// The contact at the current kinematics (after forward_kinematics).
fn contact() -> Contact {
    var out = Contact(false, NEG_HUGE, vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    if (ins.target_enabled == 0u) {
        return out;
    }
    let ee = ee_position();
    let tw = twist[N_JOINTS];
    let v_e = tw.lin + cross(tw.ang, ee);
    let w_e = tw.ang;
    let v_t = target_velocity();
    let w_t = target_angular_velocity();
    let sep = ins.target_sep;
    // Delta = dc_t - dc_e, with dc_e = ee_ref (df, since t = 0) + ee_change() (since the reference).
    let tgt_hi = vec3<f32>(st.cont_hi[C_TARGET_POS], st.cont_hi[C_TARGET_POS + 1u], st.cont_hi[C_TARGET_POS + 2u]);
    let tgt_lo = vec3<f32>(st.cont_lo[C_TARGET_POS], st.cont_lo[C_TARGET_POS + 1u], st.cont_lo[C_TARGET_POS + 2u]);
    let delta = ((tgt_hi - ee_ref.hi) - (tgt_lo + ee_ref.lo)) - ee_change();
    let d = sep.xyz + delta;
    let distance = length(d);
    let change = (2.0 * dot(sep.xyz, delta) + dot(delta, delta)) / (distance + sep.w);
    let penetration = ins.target_props.w - change;
    out.penetration = penetration;
    if (!(penetration > 0.0)) {
        return out;
    }
    let normal = d / distance;
    let law = ins.contact;
    let approach_rate = -dot(v_t - v_e, normal);
    let fn_ = max(0.0, law.x * penetration * sqrt(penetration) * (1.0 + law.y * approach_rate));
    let r_e = model.ee.w;
    let from_ee = normal * (r_e - 0.5 * penetration);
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
    out.force_on_target = force;
    out.point_from_ee = from_ee;
    out.point_from_target = from_target;
    return out;
}
