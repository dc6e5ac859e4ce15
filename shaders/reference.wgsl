// ffsweep GPU kernel, stage "reference": the pose of the chain at the current state in double-f32
// (df.wgsl) from the f64 initial data of the host, once per dispatch (about 1e-14 accurate).
// Each step then works with f32 changes from it (kinematics.wgsl), so that the quantities that
// are differences of millimetre displacements (tracking errors, contact gap) keep about 1e-13 m.

// The reference of one dispatch. Bodies: 0 the base, j + 1 moved by joint j.
struct Reference {
    // Body rotations and origins (f32 roundings of the df chain).
    rot: array<mat3x3<f32>, N_BODIES>,
    pos: array<vec3<f32>, N_BODIES>,
    // The state at the reference: joint displacements (df, value hi + lo), base position and
    // attitude (w - 1, x, y, z).
    q: array<vec2<f32>, N_JOINTS>,
    base: array<vec2<f32>, 7>,
    // EE point minus joint origin j, and minus the base origin.
    lever: array<vec3<f32>, N_JOINTS>,
    lever_base: vec3<f32>,
    // EE point: absolute, and its displacement from the initial EE point (df).
    ee_pos: vec3<f32>,
    ee: Df3,
    // The slider's stroke vector axis * lambda (df).
    stroke: Df3,
    // R0_ee R_ref,ee^T - I (the EE's attitude error at the reference, small).
    attitude: mat3x3<f32>,
    // Virtual trajectory at the reference: step, u = t / T (df), 1 - u, and the tracking errors
    // x0 - x of the EE point and of W.
    step: u32,
    u: vec2<f32>,
    one_minus_u: f32,
    error_ee: vec3<f32>,
    error_w: vec3<f32>,
}

// Rotation of the unit quaternion (w, x, y, z) in df, w = 1 + wp.
fn quat_rotation_df(wp: vec2<f32>, x: vec2<f32>, y: vec2<f32>, z: vec2<f32>) -> DfM3 {
    let w = df_add(df(1.0), wp);
    let xx = df_mul(x, x);
    let yy = df_mul(y, y);
    let zz = df_mul(z, z);
    let xy = df_mul(x, y);
    let xz = df_mul(x, z);
    let yz = df_mul(y, z);
    let wx = df_mul(w, x);
    let wy = df_mul(w, y);
    let wz = df_mul(w, z);
    let two = df(2.0);
    let one = df(1.0);
    let r00 = df_add(one, df_mul(df(-2.0), df_add(yy, zz)));
    let r11 = df_add(one, df_mul(df(-2.0), df_add(xx, zz)));
    let r22 = df_add(one, df_mul(df(-2.0), df_add(xx, yy)));
    let r01 = df_mul(two, df_add(xy, df_neg(wz)));
    let r10 = df_mul(two, df_add(xy, wz));
    let r02 = df_mul(two, df_add(xz, wy));
    let r20 = df_mul(two, df_add(xz, df_neg(wy)));
    let r12 = df_mul(two, df_add(yz, df_neg(wx)));
    let r21 = df_mul(two, df_add(yz, wx));
    return DfM3(mat3x3<f32>(vec3<f32>(r00.x, r10.x, r20.x), vec3<f32>(r01.x, r11.x, r21.x),
                            vec3<f32>(r02.x, r12.x, r22.x)),
                mat3x3<f32>(vec3<f32>(r00.y, r10.y, r20.y), vec3<f32>(r01.y, r11.y, r21.y),
                            vec3<f32>(r02.y, r12.y, r22.y)));
}

// s(u) = 10u^3 - 15u^4 + 6u^5 in df.
fn quintic_df(u: vec2<f32>) -> vec2<f32> {
    let u2 = df_mul(u, u);
    let u3 = df_mul(u2, u);
    let inner = df_add(df_add(df(10.0), df_mul(df(-15.0), u)), df_mul(df(6.0), u2));
    return df_mul(u3, inner);
}

// The joint turn of revolute joint j at its df displacement q from the initial turn a:
// a (I + sin q K + (1 - cos q) K^2), K = skew(axis).
fn turned(a: DfM3, axis: Df3, q: vec2<f32>) -> DfM3 {
    let sn = df_sin(q);
    let omc = df_one_minus_cos(q);
    let k2 = outer(axis.hi, axis.hi) - IDENTITY3 * dot(axis.hi, axis.hi);
    let de = dfm3_from_cols(
        df3_add(df3_scale(Df3(vec3<f32>(0.0, axis.hi.z, -axis.hi.y), vec3<f32>(0.0, axis.lo.z, -axis.lo.y)), sn), df3_scale(df3(k2[0]), omc)),
        df3_add(df3_scale(Df3(vec3<f32>(-axis.hi.z, 0.0, axis.hi.x), vec3<f32>(-axis.lo.z, 0.0, axis.lo.x)), sn), df3_scale(df3(k2[1]), omc)),
        df3_add(df3_scale(Df3(vec3<f32>(axis.hi.y, -axis.hi.x, 0.0), vec3<f32>(axis.lo.y, -axis.lo.x, 0.0)), sn), df3_scale(df3(k2[2]), omc)));
    return dfm3_add(a, dfm3_mul(a, de));
}

// The reference pose and trajectory of instance `i` (robot model `m`) at state `s`.
fn reference(m: u32, i: u32, s: ptr<function, State>) -> Reference {
    var r: Reference;
    for (var k = 0u; k < 7u; k++) { // @unroll
        r.base[k] = pair_df((*s).cont_hi[k], (*s).cont_lo[k]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        r.q[j] = pair_df((*s).q_hi[j], (*s).q_lo[j]);
    }
    var chain_rot = quat_rotation_df(r.base[C_BASE_QUAT], r.base[C_BASE_QUAT + 1u],
                                     r.base[C_BASE_QUAT + 2u], r.base[C_BASE_QUAT + 3u]);
    var chain_pos = Df3(vec3<f32>(r.base[0].x, r.base[1].x, r.base[2].x),
                        vec3<f32>(r.base[0].y, r.base[1].y, r.base[2].y));
    let base_pos = chain_pos;
    r.rot[0] = chain_rot.hi;
    r.pos[0] = chain_pos.hi;
    // Joint origins at the reference (df), for the lever arms.
    var origin: array<Df3, N_JOINTS>;
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        let joint = models[m].joints[j];
        origin[j] = df3_add(chain_pos, dfm3_mul_vec(chain_rot, Df3(joint.translation, joint.translation_lo)));
        let b = turned(DfM3(instances[i].turn0[j], instances[i].turn0_lo[j]), Df3(joint.axis, joint.axis_lo), r.q[j]);
        chain_rot = dfm3_mul(chain_rot, b);
        chain_pos = origin[j];
        r.rot[j + 1u] = chain_rot.hi;
        r.pos[j + 1u] = chain_pos.hi;
    }
    // The slider: a translation along its axis by lambda.
    let slider = models[m].joints[SLIDER];
    origin[SLIDER] = df3_add(chain_pos, dfm3_mul_vec(chain_rot, Df3(slider.translation, slider.translation_lo)));
    let b = DfM3(instances[i].turn0[SLIDER], instances[i].turn0_lo[SLIDER]);
    chain_rot = dfm3_mul(chain_rot, b);
    r.stroke = df3_scale(dfm3_mul_vec(chain_rot, Df3(slider.axis, slider.axis_lo)), r.q[SLIDER]);
    chain_pos = df3_add(origin[SLIDER], r.stroke);
    r.rot[N_JOINTS] = chain_rot.hi;
    r.pos[N_JOINTS] = chain_pos.hi;

    let ee = df3_add(chain_pos, dfm3_mul_vec(chain_rot, Df3(models[m].ee.xyz, models[m].ee_lo)));
    r.ee_pos = ee.hi;
    r.ee = df3_sub(ee, Df3(instances[i].ee0, instances[i].ee0_lo));
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        r.lever[j] = df3_sub(ee, origin[j]).hi;
    }
    r.lever_base = df3_sub(ee, base_pos).hi;
    // R0_ee R_ref^T - I: the diagonal's 1 cancels exactly in df.
    let e = dfm3_mul(DfM3(instances[i].ee_rot0, instances[i].ee_rot0_lo), dfm3_transpose(chain_rot));
    let d0 = df_add(vec2<f32>(e.hi[0][0], e.lo[0][0]), df(-1.0));
    let d1 = df_add(vec2<f32>(e.hi[1][1], e.lo[1][1]), df(-1.0));
    let d2 = df_add(vec2<f32>(e.hi[2][2], e.lo[2][2]), df(-1.0));
    var att = e.hi + e.lo;
    att[0][0] = d0.x + d0.y;
    att[1][1] = d1.x + d1.y;
    att[2][2] = d2.x + d2.y;
    r.attitude = att;
    // The virtual trajectory at the reference: x0 - x0(0) = s(u) (g + p) k_a.
    r.step = (*s).step;
    let dt_over_t = instances[i].timing.zw;
    let step_f = f32((*s).step);
    let p = two_prod(step_f, dt_over_t.x);
    r.u = df_norm(p.x, p.y + step_f * dt_over_t.y);
    var sq = df(1.0);
    if (r.u.x < 1.0) {
        sq = quintic_df(r.u);
    }
    let one_minus = df_add(df(1.0), df_neg(r.u));
    r.one_minus_u = one_minus.x + one_minus.y;
    let offset = df3_scale(Df3(instances[i].traj_dk, instances[i].traj_dk_lo), sq);
    let e_ee = df3_sub(offset, r.ee);
    r.error_ee = e_ee.hi + e_ee.lo;
    let e_w = df3_add(e_ee, r.stroke);
    r.error_w = e_w.hi + e_w.lo;
    return r;
}
