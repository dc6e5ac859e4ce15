// ffsweep GPU kernel, stage "trajectory": the virtual trajectory and the pose error
// (src/control/trajectory.rs, src/control/mod.rs), and the damped least-squares pseudo-inverse
// of the GJM (DampedPseudoInverse), shared by the controllers.

struct TrajectoryPoint {
    // Change of the virtual EE point since the reference (reference.wgsl).
    offset_change: vec3<f32>,
    velocity: vec3<f32>,
    acceleration: vec3<f32>,
}

// What the trajectory reads of the instance.
struct TrajectoryParams {
    // The travel vector (g + p) k_a [m].
    dk: vec3<f32>,
    // The approach duration T [s] and dt / T.
    duration: f32,
    dt_over_t: f32,
}

// What the controllers read of the desired pose: the EE's initial orientation R0, the EE point
// in the slider frame, the virtual trajectory.
struct Pose {
    ee_rot0: mat3x3<f32>,
    ee: vec3<f32>,
    trajectory: TrajectoryParams,
}

// The virtual trajectory at `step`. Its position is taken as the change since the reference,
// s(u) - s(u_ref) = du (10 (b^2 + ab + a^2) - 15 (b^3 + ...) + 6 (b^4 + ...)) with a = u_ref,
// b = u, in f32 (full relative precision on the small change).
fn trajectory_at(r: Reference, p: TrajectoryParams, step: u32) -> TrajectoryPoint {
    let duration = p.duration;
    let du_raw = f32(step - r.step) * p.dt_over_t;
    let u = r.u.x + du_raw;
    var ds = 0.0;
    var dds = 0.0;
    if (u < 1.0) {
        let u2 = u * u;
        ds = 30.0 * u2 * (1.0 - 2.0 * u + u2) / duration;
        dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (duration * duration);
    }
    var change = 0.0;
    if (r.u.x < 1.0) {
        let du = min(du_raw, r.one_minus_u);
        let a = r.u.x;
        let b = a + du;
        let a2 = a * a;
        let b2 = b * b;
        let p3 = b2 + a * b + a2;
        let p4 = b2 * b + b2 * a + b * a2 + a2 * a;
        let p5 = b2 * b2 + b2 * b * a + b2 * a2 + b * a2 * a + a2 * a2;
        change = du * (10.0 * p3 - 15.0 * p4 + 6.0 * p5);
    }
    return TrajectoryPoint(p.dk * change, p.dk * ds, p.dk * dds);
}

// R0 R^T - I of the EE body against its initial rotation R0 (`ee_rot0`), from R = R_ref + dR:
// R0 R^T - I = (R0 R_ref^T - I) + R0 dR^T, both small (the first from the df reference).
fn attitude_error(k: Kinematics, r: Reference, ee_rot0: mat3x3<f32>) -> mat3x3<f32> {
    return r.attitude + ee_rot0 * transpose(k.ee_drot);
}

// log(R0 R^T) of the EE body against its initial rotation R0 (`ee_rot0`).
fn orientation_error(k: Kinematics, r: Reference, ee_rot0: mat3x3<f32>) -> vec3<f32> {
    return log_of_near_identity(attitude_error(k, r, ee_rot0));
}

// The rotation vector of the rotation I + m (m = R - I, small entries kept exact).
fn log_of_near_identity(m: mat3x3<f32>) -> vec3<f32> {
    // m[c][r] is row r, column c; m = R0 R^T - I.
    let axial = 0.5 * vec3<f32>(m[1][2] - m[2][1], m[2][0] - m[0][2], m[0][1] - m[1][0]);
    let sin_angle = length(axial);
    let cos_angle = 1.0 + 0.5 * (m[0][0] + m[1][1] + m[2][2]);
    if (sin_angle < 1e-12) {
        return axial;
    }
    return axial * (mf_atan2(sin_angle, cos_angle) / sin_angle);
}

// J x (6 entries: (linear, angular)).
fn arm_times(j: Gjm, x: Row) -> Force {
    var out = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (var r = 0u; r < 6u; r++) { // @unroll
        for (var c = 0u; c < N_REVOLUTE; c++) { // @unroll
            out[r] += j.j[r][c] * x[c];
        }
    }
    return Force(vec3<f32>(out[0], out[1], out[2]), vec3<f32>(out[3], out[4], out[5]));
}

// J^T y.
fn arm_transpose_times(j: Gjm, y: Force) -> Row {
    let yy = array<f32, 6>(y.lin.x, y.lin.y, y.lin.z, y.ang.x, y.ang.y, y.ang.z);
    var out: Row;
    for (var c = 0u; c < N_REVOLUTE; c++) { // @unroll
        out[c] = j.j[0][c] * yy[0];
        for (var r = 1u; r < 6u; r++) { // @unroll
            out[c] += j.j[r][c] * yy[r];
        }
    }
    return out;
}

// The damped pseudo-inverse J+ = J^T (J J^T + lambda^2 I)^-1: the Cholesky factor of
// J J^T + lambda^2 I (packed).
struct Dls {
    factor: array<f32, 21>,
}

fn dls(j: Gjm, lambda: f32) -> Dls {
    // (Pointer arguments must point to whole variables.)
    var factor: array<f32, 21>;
    let l2 = lambda * lambda;
    for (var r = 0u; r < 6u; r++) { // @unroll
        for (var c = 0u; c <= r; c++) { // @unroll
            var s = 0.0;
            for (var k = 0u; k < N_REVOLUTE; k++) { // @unroll
                s += j.j[r][k] * j.j[c][k];
            }
            if (r == c) {
                s += l2;
            }
            factor[@tri(r, c)] = s;
        }
    }
    _ = chol_6(&factor);
    return Dls(factor);
}

// J+ y.
fn dls_apply(d: Dls, j: Gjm, y: Force) -> Row {
    var b = array<f32, 6>(y.lin.x, y.lin.y, y.lin.z, y.ang.x, y.ang.y, y.ang.z);
    var f = d.factor;
    chol_6_solve(&f, &b);
    return arm_transpose_times(j, Force(vec3<f32>(b[0], b[1], b[2]), vec3<f32>(b[3], b[4], b[5])));
}

// The command of one control update: explicit forces and implicit gains per joint.
struct Command {
    // Explicit joint forces [N m, N] and implicit velocity gains C [N m s/rad, N s/m].
    force: array<f32, N_JOINTS>,
    damping: array<f32, N_JOINTS>,
}

// Controller passive: no torque, no force.
fn passive() -> Command {
    var out: Command;
    return out;
}
