//! The impedance schedule (the paper's "variable impedance"): phases that trigger in the order
//! listed, each once, at a time, at a gap between EE and target, or some time after the
//! capture, and move some of the controllers' impedance parameters to new values over a ramp
//! with the quintic rest-to-rest profile. The schedule resolves the parameters for the current
//! time and events ([`gains_at`]); the controllers keep their equations and read the result.

use crate::dynamics::spatial::{mat_mat, mat_t_vec};
use crate::real::{Mask, Real};
use crate::sim::scenario::{ReferenceFrame, Scenario, Trigger, MAX_PHASES};
use nalgebra::{Matrix3, Vector3};

/// The scheduled parameters, in this order (also [`crate::sim::scenario::Phase::values`]).
pub const N_GAINS: usize = 7;
/// The slider's setpoint lambda0 [m] (controller `prismatic`).
pub const SETPOINT: usize = 0;
/// The slider's E [N/m].
pub const STIFFNESS: usize = 1;
/// The slider's D [N s/m].
pub const DAMPING: usize = 2;
/// The slider's virtual mass Md [kg] (with the axial force sensor).
pub const MASS: usize = 3;
/// The model-based controller's scale factors on Md, D, E.
pub const MASS_SCALE: usize = 4;
pub const DAMPING_SCALE: usize = 5;
pub const STIFFNESS_SCALE: usize = 6;

/// One instance's schedule. Trigger kinds are 0/1 flags and absent values NaN, so that lanes
/// may differ.
#[derive(Clone, Debug, PartialEq)]
pub struct ScheduleParams<S: Real = f64> {
    /// 1 where the instance has a schedule.
    pub active: S,
    /// Per phase: 1 for a time, gap or capture trigger (all 0: no such phase).
    pub on_time: [S; MAX_PHASES],
    pub on_gap: [S; MAX_PHASES],
    pub on_capture: [S; MAX_PHASES],
    /// Per phase: the trigger's time [s], gap [m] and delay after capture [s].
    pub at: [S; MAX_PHASES],
    pub gap: [S; MAX_PHASES],
    pub delay: [S; MAX_PHASES],
    /// Per phase: the ramp's duration [s].
    pub ramp: [S; MAX_PHASES],
    /// Per phase: the new value of each parameter (NaN: not named).
    pub values: [[S; N_GAINS]; MAX_PHASES],
    /// Per phase: 1 where it sets the setpoint to the slider's position at the trigger.
    pub hold: [S; MAX_PHASES],
    /// Per phase: 1 where it freezes the reference in the base frame, 1 in `to_inertial`
    /// where it returns it to the virtual trajectory in I (neither: the frame stays).
    pub to_base: [S; MAX_PHASES],
    pub to_inertial: [S; MAX_PHASES],
    /// Each parameter's value before any phase.
    pub initial: [S; N_GAINS],
}

crate::impl_lanewise!(ScheduleParams {
    lanes: [
        active,
        on_time,
        on_gap,
        on_capture,
        at,
        gap,
        delay,
        ramp,
        values,
        hold,
        to_base,
        to_inertial,
        initial
    ],
});

/// Where the schedule stands: the next phase to arm, when each fired, and each parameter's
/// current ramp.
#[derive(Clone, Debug, PartialEq)]
pub struct ScheduleState<S: Real = f64> {
    /// The index of the next phase that may fire.
    pub next: S,
    /// The time each phase fired [s] (NaN: not yet).
    pub fired_at: [S; MAX_PHASES],
    /// Each parameter's ramp: from, to, start time [s], duration [s] (0: a step).
    pub from: [S; N_GAINS],
    pub to: [S; N_GAINS],
    pub start: [S; N_GAINS],
    pub duration: [S; N_GAINS],
    /// 1 while the Cartesian reference is held in the base frame.
    pub base_frame: S,
    /// The reference in the base frame, taken at the trigger: r = R_b^T (x0 - p_b) [m] and
    /// Q = R_b^T R0.
    pub anchor: Vector3<S>,
    pub anchor_rotation: Matrix3<S>,
}

crate::impl_lanewise!(ScheduleState {
    lanes: [
        next,
        fired_at,
        from,
        to,
        start,
        duration,
        base_frame,
        anchor,
        anchor_rotation
    ],
});

/// What a phase that freezes the reference in the base frame reads at its trigger: the
/// reference then in force (x0 [m], R0) and the base's pose (p_b [m], R_b), in I.
#[derive(Clone, Copy, Debug)]
pub struct FrameAtTrigger<S: Real> {
    pub position: Vector3<S>,
    pub orientation: Matrix3<S>,
    pub base_position: Vector3<S>,
    pub base_rotation: Matrix3<S>,
}

/// The impedance parameters in force at one instant.
#[derive(Clone, Copy, Debug)]
pub struct Gains<S: Real> {
    /// [`SETPOINT`] .. [`STIFFNESS_SCALE`].
    pub value: [S; N_GAINS],
    /// d lambda0 / dt [m/s] (the setpoint ramp's derivative).
    pub setpoint_rate: S,
}

impl ScheduleParams<f64> {
    /// The schedule of `scenario`.
    pub fn new(scenario: &Scenario, slider_mass: f64) -> Self {
        let nan = f64::NAN;
        let mb = &scenario.model_based;
        let mut p = ScheduleParams {
            active: if scenario.schedule.is_empty() {
                0.0
            } else {
                1.0
            },
            on_time: [0.0; MAX_PHASES],
            on_gap: [0.0; MAX_PHASES],
            on_capture: [0.0; MAX_PHASES],
            at: [nan; MAX_PHASES],
            gap: [nan; MAX_PHASES],
            delay: [0.0; MAX_PHASES],
            ramp: [0.0; MAX_PHASES],
            values: [[nan; N_GAINS]; MAX_PHASES],
            hold: [0.0; MAX_PHASES],
            to_base: [0.0; MAX_PHASES],
            to_inertial: [0.0; MAX_PHASES],
            initial: [
                scenario.slider.setpoint,
                scenario.slider.stiffness,
                scenario.slider.damping,
                scenario.slider.mass.unwrap_or(slider_mass),
                mb.mass_scale,
                mb.damping_scale,
                mb.stiffness_scale,
            ],
        };
        for (k, phase) in scenario.schedule.iter().take(MAX_PHASES).enumerate() {
            match phase.trigger {
                Trigger::Time => p.on_time[k] = 1.0,
                Trigger::Gap => p.on_gap[k] = 1.0,
                Trigger::Capture => p.on_capture[k] = 1.0,
            }
            p.at[k] = phase.at.unwrap_or(nan);
            p.gap[k] = phase.gap.unwrap_or(nan);
            p.delay[k] = phase.delay;
            p.ramp[k] = phase.ramp;
            for (g, v) in phase.values().into_iter().enumerate() {
                p.values[k][g] = v.unwrap_or(nan);
            }
            p.hold[k] = if phase.holds_setpoint() { 1.0 } else { 0.0 };
            p.to_base[k] = if phase.reference == Some(ReferenceFrame::Base) {
                1.0
            } else {
                0.0
            };
            p.to_inertial[k] = if phase.reference == Some(ReferenceFrame::Inertial) {
                1.0
            } else {
                0.0
            };
        }
        p
    }

    /// The setpoint in force at t = 0: the scenario's, or that of a `time` phase at t = 0
    /// with no ramp (the first such, in order, as the phases would fire).
    pub fn initial_setpoint(&self) -> f64 {
        let mut value = self.initial[SETPOINT];
        for k in 0..MAX_PHASES {
            let fires_at_start = self.on_time[k] > 0.5 && self.at[k] <= 0.0 && self.ramp[k] == 0.0;
            if !fires_at_start {
                break;
            }
            if !self.values[k][SETPOINT].is_nan() {
                value = self.values[k][SETPOINT];
            }
        }
        value
    }
}

impl ScheduleState<f64> {
    /// Nothing fired; every parameter at its initial value.
    pub fn new(params: &ScheduleParams) -> Self {
        ScheduleState {
            next: 0.0,
            fired_at: [f64::NAN; MAX_PHASES],
            from: params.initial,
            to: params.initial,
            start: [0.0; N_GAINS],
            duration: [0.0; N_GAINS],
            base_frame: 0.0,
            anchor: Vector3::zeros(),
            anchor_rotation: Matrix3::identity(),
        }
    }
}

/// s(u) = 10u^3 - 15u^4 + 6u^5 and ds/du.
#[inline(always)]
fn quintic<S: Real>(u: S) -> (S, S) {
    let c = S::splat;
    let u2 = u * u;
    (
        u2 * u * (c(10.0) - c(15.0) * u + c(6.0) * u2),
        c(30.0) * u2 * (c(1.0) - c(2.0) * u + u2),
    )
}

/// The value of parameter `g` at time `t`, and its rate [per s].
#[inline(always)]
fn value_at<S: Real>(state: &ScheduleState<S>, g: usize, t: S) -> (S, S) {
    let zero = S::zero();
    let one = S::one();
    let d = state.duration[g];
    let ramping = d.gt(zero);
    let safe = S::select(ramping, d, one);
    let u = S::select(
        ramping,
        ((t - state.start[g]) / safe).clamp_to(zero, one),
        one,
    );
    let (s, ds) = quintic(u);
    let span = state.to[g] - state.from[g];
    let value = state.from[g] + span * s;
    let rate = S::select(ramping.and(u.lt(one)), span * ds / safe, zero);
    (value, rate)
}

/// Fire the phases due at time `t` (the gap `gap` [m] and the capture state read at the start
/// of the step), in order, each once, in the lanes of `lanes`. A phase that holds the setpoint
/// reads the slider position `lambda` [m]; one that freezes the reference in the base frame,
/// `frame` (the reference and the base pose at the step's start).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn advance<S: Real>(
    params: &ScheduleParams<S>,
    state: &mut ScheduleState<S>,
    t: S,
    gap: S,
    captured: S::Mask,
    capture_time: S,
    lambda: S,
    frame: &FrameAtTrigger<S>,
    lanes: S::Mask,
) {
    let half = S::splat(0.5);
    let lanes = lanes.and(params.active.gt(half));
    for k in 0..MAX_PHASES {
        let armed = state.next.eq_mask(S::splat(k as f64)).and(lanes);
        if !armed.any() {
            continue;
        }
        let due = params.on_time[k]
            .gt(half)
            .and(t.ge(params.at[k]))
            .or(params.on_gap[k].gt(half).and(gap.le(params.gap[k])))
            .or(params.on_capture[k]
                .gt(half)
                .and(captured)
                .and(t.ge(capture_time + params.delay[k])));
        let fire = armed.and(due);
        if !fire.any() {
            continue;
        }
        for g in 0..N_GAINS {
            let new = if g == SETPOINT {
                S::select(params.hold[k].gt(half), lambda, params.values[k][g])
            } else {
                params.values[k][g]
            };
            let named = fire.and(new.eq_mask(new));
            if !named.any() {
                continue;
            }
            let (now, _) = value_at(state, g, t);
            state.from[g] = S::select(named, now, state.from[g]);
            state.to[g] = S::select(named, new, state.to[g]);
            state.start[g] = S::select(named, t, state.start[g]);
            state.duration[g] = S::select(named, params.ramp[k], state.duration[g]);
        }
        let freeze = fire.and(params.to_base[k].gt(half));
        if freeze.any() {
            // r = R_b^T (x0 - p_b), Q = R_b^T R0.
            let rb = &frame.base_rotation;
            let r = mat_t_vec(rb, &(frame.position - frame.base_position));
            let q = mat_mat(&rb.transpose(), &frame.orientation);
            for c in 0..3 {
                state.anchor[c] = S::select(freeze, r[c], state.anchor[c]);
                for rr in 0..3 {
                    state.anchor_rotation[(rr, c)] =
                        S::select(freeze, q[(rr, c)], state.anchor_rotation[(rr, c)]);
                }
            }
            state.base_frame = S::select(freeze, S::one(), state.base_frame);
        }
        let release = fire.and(params.to_inertial[k].gt(half));
        state.base_frame = S::select(release, S::zero(), state.base_frame);
        state.fired_at[k] = S::select(fire, t, state.fired_at[k]);
        state.next = S::select(fire, S::splat((k + 1) as f64), state.next);
    }
}

impl<S: Real> Gains<S> {
    /// The scenario's own values, as [`gains_at`] gives them without a schedule.
    #[inline(always)]
    pub fn initial(params: &ScheduleParams<S>) -> Self {
        Gains {
            value: params.initial,
            setpoint_rate: S::zero(),
        }
    }
}

/// The parameters in force at time `t`.
#[inline(always)]
pub fn gains_at<S: Real>(params: &ScheduleParams<S>, state: &ScheduleState<S>, t: S) -> Gains<S> {
    let mut value = params.initial;
    let mut setpoint_rate = S::zero();
    if params.active.gt(S::splat(0.5)).any() {
        for g in 0..N_GAINS {
            let (v, rate) = value_at(state, g, t);
            value[g] = v;
            if g == SETPOINT {
                setpoint_rate = rate;
            }
        }
    }
    Gains {
        value,
        setpoint_rate,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenario::Phase;

    fn at_rest() -> FrameAtTrigger<f64> {
        FrameAtTrigger {
            position: Vector3::zeros(),
            orientation: Matrix3::identity(),
            base_position: Vector3::zeros(),
            base_rotation: Matrix3::identity(),
        }
    }

    #[test]
    fn a_held_setpoint_and_a_base_frame_are_taken_at_the_trigger() {
        let mut s = Scenario::default();
        let mut hold = Phase::new(Trigger::Time);
        hold.at = Some(1.0);
        hold.setpoint = Some(crate::sim::scenario::Setpoint::Hold);
        hold.reference = Some(ReferenceFrame::Base);
        let mut back = Phase::new(Trigger::Time);
        back.at = Some(2.0);
        back.reference = Some(ReferenceFrame::Inertial);
        s.schedule = vec![hold, back];
        let p = ScheduleParams::new(&s, 4.0);
        let mut st = ScheduleState::new(&p);
        let rb = nalgebra::Rotation3::from_euler_angles(0.1, -0.2, 0.3).into_inner();
        let frame = FrameAtTrigger {
            position: Vector3::new(1.0, 2.0, 3.0),
            orientation: Matrix3::identity(),
            base_position: Vector3::new(0.1, 0.0, -0.1),
            base_rotation: rb,
        };
        advance(&p, &mut st, 1.0, 1.0, false, f64::NAN, 0.0123, &frame, true);
        assert_eq!(gains_at(&p, &st, 1.0).value[SETPOINT], 0.0123);
        assert_eq!(st.base_frame, 1.0);
        let back_in_i = frame.base_position + rb * st.anchor;
        assert!((back_in_i - frame.position).norm() < 1e-14);
        assert!((rb * st.anchor_rotation - frame.orientation).norm() < 1e-14);
        advance(&p, &mut st, 2.0, 1.0, false, f64::NAN, 0.0, &frame, true);
        assert_eq!(
            st.base_frame, 0.0,
            "an inertial phase releases the base frame"
        );
        assert_eq!(
            gains_at(&p, &st, 2.0).value[SETPOINT],
            0.0123,
            "the hold stays"
        );
    }

    #[test]
    fn phases_fire_in_order_and_ramp_along_the_quintic() {
        let mut s = Scenario::default();
        let mut soften = Phase::new(Trigger::Gap);
        soften.gap = Some(0.002);
        soften.stiffness = Some(10.0);
        soften.ramp = 1.0;
        let mut later = Phase::new(Trigger::Time);
        later.at = Some(0.0);
        later.setpoint = Some(crate::sim::scenario::Setpoint::Value(0.01));
        s.schedule = vec![soften, later];
        let p = ScheduleParams::new(&s, 4.0);
        let mut st = ScheduleState::new(&p);
        let no = false;
        // The time phase is due from t = 0 but waits for the gap phase before it.
        advance(&p, &mut st, 0.5, 0.004, no, f64::NAN, 0.0, &at_rest(), true);
        assert_eq!(st.next, 0.0);
        assert_eq!(gains_at(&p, &st, 0.5).value[STIFFNESS], 40.0);
        advance(
            &p,
            &mut st,
            1.0,
            0.0019,
            no,
            f64::NAN,
            0.0,
            &at_rest(),
            true,
        );
        assert_eq!(st.next, 2.0, "both fired at t = 1");
        assert_eq!(&st.fired_at[..2], &[1.0, 1.0]);
        assert!(st.fired_at[2].is_nan());
        let mid = gains_at(&p, &st, 1.5);
        assert!(
            (mid.value[STIFFNESS] - 25.0).abs() < 1e-12,
            "halfway down the quintic"
        );
        assert_eq!(gains_at(&p, &st, 3.0).value[STIFFNESS], 10.0);
        assert_eq!(gains_at(&p, &st, 1.0).value[SETPOINT], 0.01, "a step");
        assert_eq!(gains_at(&p, &st, 1.5).setpoint_rate, 0.0);
        // The ramp's derivative: 40 -> 10 over 1 s, peak rate 1.875 x 30 / s at mid-ramp.
        let d = value_at(&st, STIFFNESS, 1.5).1;
        assert!((d + 30.0 * 1.875).abs() < 1e-9, "{d}");
    }

    #[test]
    fn a_time_phase_at_zero_without_ramp_sets_the_initial_setpoint() {
        let mut s = Scenario::default();
        s.slider.setpoint = -0.02;
        let mut start = Phase::new(Trigger::Time);
        start.at = Some(0.0);
        start.setpoint = Some(crate::sim::scenario::Setpoint::Value(-0.025));
        s.schedule = vec![start];
        assert_eq!(ScheduleParams::new(&s, 4.0).initial_setpoint(), -0.025);
        s.schedule[0].ramp = 0.1;
        assert_eq!(ScheduleParams::new(&s, 4.0).initial_setpoint(), -0.02);
    }
}
