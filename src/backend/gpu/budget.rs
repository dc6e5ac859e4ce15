//! Loop-iteration budget of the kernel per dispatch.
//!
//! lavapipe (Mesa's llvmpipe Vulkan driver) runs at most 65,535 loop iterations per invocation
//! per dispatch, counted over all loops together, and then leaves every loop silently. The
//! kernel has three loops (shaders/main.wgsl and condition.wgsl, `Loops:` annotations): the step
//! loop, the Jacobi sweeps of the condition check, and the canary loop; every loop over joints,
//! bodies and matrix entries is unrolled by the generator (src/backend/gpu/shader.rs), so the
//! count does not depend on the model. The driver adds one more iteration per step: Mesa lowers
//! the early returns of `step_once` into a one-iteration loop (measured: 2 iterations per step,
//! 8 more per condition check). tests/suite/gpu_kernel.rs checks on lavapipe that a dispatch of the
//! largest counted size completes and that one past the cap is caught, and tests/suite/gpu_shaders.rs
//! that the kernel has no other loop.

/// The driver's cap (LP_MAX_TGSI_LOOP_ITERATIONS).
pub const LAVAPIPE_LOOP_CAP: u64 = 65_535;

/// Fraction of the cap the host plans for on lavapipe.
pub const LAVAPIPE_MARGIN: f64 = 0.5;

/// Steps per dispatch on a real GPU (no loop cap; kept moderate so that no dispatch runs long).
pub const REAL_GPU_STEPS_PER_DISPATCH: u32 = 1000;

/// Loop iterations of one condition-number check (JACOBI_SWEEPS; its 15 pairs are unrolled).
pub const CONDITION_CHECK_ITERATIONS: u64 = 8;

/// Most steps per dispatch on lavapipe, whatever the loop budget allows: a dispatch of a large
/// chunk should not run for long.
pub const LAVAPIPE_MAX_STEPS_PER_DISPATCH: u32 = 1000;

/// Instance-steps per dispatch on lavapipe at most (about 30 s on 2 cores), for large chunks.
pub const LAVAPIPE_INSTANCE_STEPS_PER_DISPATCH: u64 = 20_000_000;

/// Loop iterations of one step: one pass of the step loop, and the one-iteration loop the driver
/// makes of step_once's early returns; the condition check, every `condition_every` steps, adds
/// CONDITION_CHECK_ITERATIONS.
pub const ITERATIONS_PER_STEP: u64 = 2;

/// Upper bound of the loop iterations of one dispatch of `steps` steps, with condition checks
/// every `condition_every` steps (the smallest of the instances).
pub fn iterations_per_dispatch(steps: u32, condition_every: u64) -> u64 {
    iterations_per_dispatch_with(steps, condition_every, 0)
}

/// Loop iterations per step that the kernel of a batch with actuator limits adds: the passes of
/// the limits' re-solve (shaders/actuators.wgsl, at most one per joint), and one for the loop's
/// exit.
pub fn actuator_iterations_per_step(n_joints: usize) -> u64 {
    n_joints as u64 + 1
}

/// [`iterations_per_dispatch`] for a kernel whose step makes `extra_per_step` more loop
/// iterations.
pub fn iterations_per_dispatch_with(steps: u32, condition_every: u64, extra_per_step: u64) -> u64 {
    let steps = steps as u64;
    let checks = steps / condition_every.max(1) + 1;
    // `steps` passes of the step loop, one more pass that finishes or breaks, the checks, the
    // canary loop (2).
    steps * (ITERATIONS_PER_STEP + extra_per_step) + 1 + checks * CONDITION_CHECK_ITERATIONS + 2
}

/// The largest number of steps per dispatch whose count stays within `budget` iterations.
pub fn steps_within(budget: u64, condition_every: u64) -> u32 {
    steps_within_with(budget, condition_every, 0)
}

/// [`steps_within`] for a kernel whose step makes `extra_per_step` more loop iterations.
pub fn steps_within_with(budget: u64, condition_every: u64, extra_per_step: u64) -> u32 {
    let mut lo = 1u32;
    let mut hi = u32::MAX / 2;
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if iterations_per_dispatch_with(mid, condition_every, extra_per_step) <= budget {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    lo
}

/// Steps per dispatch for lavapipe: within the margin times the cap, and at most
/// LAVAPIPE_MAX_STEPS_PER_DISPATCH.
pub fn lavapipe_steps_per_dispatch(condition_every: u64) -> u32 {
    lavapipe_steps_per_dispatch_with(condition_every, 0)
}

/// [`lavapipe_steps_per_dispatch`] for a kernel whose step makes `extra_per_step` more loop
/// iterations.
pub fn lavapipe_steps_per_dispatch_with(condition_every: u64, extra_per_step: u64) -> u32 {
    steps_within_with(
        (LAVAPIPE_LOOP_CAP as f64 * LAVAPIPE_MARGIN) as u64,
        condition_every,
        extra_per_step,
    )
    .min(LAVAPIPE_MAX_STEPS_PER_DISPATCH)
}
