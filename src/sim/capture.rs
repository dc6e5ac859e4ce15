//! Gripper closing, capture and grasp. The contact is held while its normal force is positive;
//! the first time it has been held without a break for the closing time, the target is
//! captured. With the grasp option the closed gripper then holds the target point that
//! coincided with the EE centre at capture: a spring-damper between the two (explicit), equal
//! and opposite, so internal to robot plus target. The contact law stays active.

use super::contact::Contact;
use super::TargetState;
use crate::dynamics::spatial::{mat_t_vec, mat_vec, zero3, Vec3Ops};
use crate::real::{Mask, Real};
use crate::sim::scenario::Scenario;
use nalgebra::Vector3;

/// The capture options of one instance (0/1 flags, so that lanes may differ).
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureParams<S: Real = f64> {
    /// 1 where captures are recorded.
    pub enabled: S,
    /// T_close [s].
    pub closing_time: S,
    /// 1 where the closed gripper grasps.
    pub grasp: S,
    /// k_g [N/m], c_g [N s/m].
    pub stiffness: S,
    pub damping: S,
}

crate::impl_lanewise!(CaptureParams {
    lanes: [enabled, closing_time, grasp, stiffness, damping],
});

impl CaptureParams<f64> {
    pub fn new(s: &Scenario) -> Self {
        let c = &s.capture;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        CaptureParams {
            enabled: flag(c.enabled),
            closing_time: c.closing_time,
            grasp: flag(c.enabled && c.grasp),
            stiffness: c.grasp_stiffness,
            damping: c.grasp_damping,
        }
    }
}

/// Where the capture stands.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureState<S: Real = f64> {
    /// Start of the current unbroken hold [s] (NaN while not held).
    pub held_since: S,
    /// 1 while the last step's contact was held.
    pub was_held: S,
    /// 1 once captured.
    pub captured: S,
    /// The capture time [s] (NaN: none).
    pub time: S,
    /// The grasped point of the target, in the target's body frame, from its centre [m].
    pub point: Vector3<S>,
}

crate::impl_lanewise!(CaptureState {
    lanes: [held_since, was_held, captured, time, point],
});

impl Default for CaptureState<f64> {
    fn default() -> Self {
        CaptureState {
            held_since: f64::NAN,
            was_held: 0.0,
            captured: 0.0,
            time: f64::NAN,
            point: Vector3::zeros(),
        }
    }
}

/// What one step's capture update found.
#[derive(Clone, Copy, Debug)]
pub struct CaptureEvents<S: Real> {
    /// Lanes captured at this step.
    pub captured_now: S::Mask,
    /// Lanes where a held contact broke at this step.
    pub broke: S::Mask,
    /// The relative normal speed (v_t - v_e) . n at this step's start [m/s] (positive:
    /// separating).
    pub normal_speed: S,
}

/// Update the hold and capture at time `t` from the contact at the start of the step, in the
/// lanes of `lanes`; the EE centre `ee` and the relative velocity `relative` = v_t - v_e.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn update<S: Real>(
    params: &CaptureParams<S>,
    state: &mut CaptureState<S>,
    t: S,
    contact: &Contact<S>,
    ee: &Vector3<S>,
    target: &TargetState<S>,
    relative: &Vector3<S>,
    lanes: S::Mask,
) -> CaptureEvents<S> {
    let half = S::splat(0.5);
    let held = contact
        .active
        .and(contact.normal_force.gt(S::zero()))
        .and(lanes);
    let was = state.was_held.gt(half).and(lanes);
    let starts = held.and(was.not());
    state.held_since = S::select(
        starts,
        t,
        S::select(held, state.held_since, S::splat(f64::NAN)),
    );
    let broke = was.and(held.not());
    state.was_held = S::select(lanes, S::select(held, S::one(), S::zero()), state.was_held);
    // Held for the closing time (a relative 1e-9 keeps a sum of steps from falling short).
    let long_enough = (t - state.held_since).ge(params.closing_time * S::splat(1.0 - 1e-9));
    let captured_now = params
        .enabled
        .gt(half)
        .and(state.captured.lt(half))
        .and(held)
        .and(long_enough);
    if captured_now.any() {
        let r = target.orientation.to_rotation_matrix();
        let point = mat_t_vec(&r, &(ee - target.position));
        for k in 0..3 {
            state.point[k] = S::select(captured_now, point[k], state.point[k]);
        }
        state.captured = S::select(captured_now, S::one(), state.captured);
        state.time = S::select(captured_now, t, state.time);
    }
    CaptureEvents {
        captured_now,
        broke,
        normal_speed: relative.dot3(&contact.normal),
    }
}

/// The grasp: force on the EE at its centre `ee` moving at `ee_velocity` [N] (the target gets
/// its opposite at the grasped point, which is returned), zero where there is none.
#[inline(always)]
pub fn grasp_force<S: Real>(
    params: &CaptureParams<S>,
    state: &CaptureState<S>,
    ee: &Vector3<S>,
    ee_velocity: &Vector3<S>,
    target: &TargetState<S>,
) -> (Vector3<S>, Vector3<S>, S::Mask) {
    let half = S::splat(0.5);
    let on = params.grasp.gt(half).and(state.captured.gt(half));
    if !on.any() {
        return (zero3(), *ee, on);
    }
    let r = target.orientation.to_rotation_matrix();
    let lever = mat_vec(&r, &state.point);
    let point = target.position + lever;
    let v_point = target.velocity + target.angular_velocity.cross3(&lever);
    let force = (point - ee) * params.stiffness + (v_point - ee_velocity) * params.damping;
    let zero = S::zero();
    let masked = Vector3::new(
        S::select(on, force.x, zero),
        S::select(on, force.y, zero),
        S::select(on, force.z, zero),
    );
    (masked, point, on)
}
