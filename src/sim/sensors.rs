//! The sensor layer: what the controllers see of the true state at a control update. Joint
//! encoders and the slider's position sensor (white noise, then rounding to a resolution), the
//! rates (true, true plus noise, or a low-passed backward difference of the measured
//! positions), the force/torque sensor at the EE (wrench plus a bias fixed per instance plus
//! noise, low-passed), and the navigation filter's base attitude and rate (plus noise).
//!
//! Noise is counter-based: each sample is drawn from the instance's seed, a channel per
//! quantity and component, and the control update's index (see [`super::noise`]), so every
//! path and lane width sees the same bits.
//!
//! The low-pass is y_k = y_(k-1) + a (x_k - y_(k-1)) with a = T_c / (T_c + 1 / (2 pi f_c)),
//! T_c the control period and f_c the cut-off (a = 1: no filter).

use crate::dynamics::spatial::Quat;
use crate::dynamics::RobotState;
use crate::model::MAX_JOINTS;
use crate::real::{Mask, Real};
use crate::sim::scenario::{Scenario, VelocityMode};
use nalgebra::{Vector3, Vector6};

/// Noise channels: one per quantity and component.
pub mod channel {
    /// Joint (and slider) positions: `POSITION + j`.
    pub const POSITION: u32 = 0;
    /// Joint (and slider) rates of the `noisy` mode: `RATE + j`.
    pub const RATE: u32 = 16;
    /// Force (0..3) and torque (3..6) of the F/T sensor: `WRENCH + c`.
    pub const WRENCH: u32 = 32;
    /// Base attitude (rotation vector) and angular rate: `ATTITUDE + c`, `BASE_RATE + c`.
    pub const ATTITUDE: u32 = 40;
    pub const BASE_RATE: u32 = 44;
}

/// The sensor models of one instance, in SI units (0/1 flags so that lanes may differ).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorParams<S: Real = f64> {
    /// 1 where the controllers see anything but the true state.
    pub on: S,
    /// Position noise [rad] of the revolute joints, [m] of the slider; resolutions (0: none).
    pub joint_noise: S,
    pub joint_resolution: S,
    pub slider_noise: S,
    pub slider_resolution: S,
    /// 1 for `noisy` rates, 1 for `difference` rates.
    pub noisy_rates: S,
    pub difference_rates: S,
    /// `noisy` rates' noise [rad/s], [m/s].
    pub joint_rate_noise: S,
    pub slider_rate_noise: S,
    /// The rates' low-pass coefficient a (`difference`).
    pub rate_filter: S,
    /// The control period T_c [s].
    pub period: S,
    /// F/T noise [N], [N m], bias (force, torque in I), low-pass coefficient.
    pub force_noise: S,
    pub torque_noise: S,
    pub bias: [S; 6],
    pub force_filter: S,
    /// Navigation noise: attitude [rad] (each axis of a rotation vector), rate [rad/s].
    pub attitude_noise: S,
    pub rate_noise: S,
}

crate::impl_lanewise!(SensorParams {
    lanes: [
        on,
        joint_noise,
        joint_resolution,
        slider_noise,
        slider_resolution,
        noisy_rates,
        difference_rates,
        joint_rate_noise,
        slider_rate_noise,
        rate_filter,
        period,
        force_noise,
        torque_noise,
        bias,
        force_filter,
        attitude_noise,
        rate_noise,
    ],
});

/// The low-pass coefficient for period `period` and cut-off `cutoff` [Hz] (0: no filter).
pub fn filter_coefficient(period: f64, cutoff: f64) -> f64 {
    if cutoff > 0.0 {
        period / (period + 1.0 / (std::f64::consts::TAU * cutoff))
    } else {
        1.0
    }
}

impl SensorParams<f64> {
    /// The sensors of `scenario`, for control period `period` [s].
    pub fn new(scenario: &Scenario, period: f64) -> Self {
        let s = &scenario.sensors;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        SensorParams {
            on: flag(s.any()),
            joint_noise: s.joint_noise_deg.to_radians(),
            joint_resolution: s.joint_resolution_deg.to_radians(),
            slider_noise: s.slider_noise,
            slider_resolution: s.slider_resolution,
            noisy_rates: flag(s.velocity == VelocityMode::Noisy),
            difference_rates: flag(s.velocity == VelocityMode::Difference),
            joint_rate_noise: s.joint_rate_noise_deg_s.to_radians(),
            slider_rate_noise: s.slider_rate_noise,
            rate_filter: filter_coefficient(period, s.rate_cutoff_hz),
            period,
            force_noise: s.force_noise,
            torque_noise: s.torque_noise,
            bias: [
                s.force_bias[0],
                s.force_bias[1],
                s.force_bias[2],
                s.torque_bias[0],
                s.torque_bias[1],
                s.torque_bias[2],
            ],
            force_filter: filter_coefficient(period, s.force_cutoff_hz),
            attitude_noise: s.attitude_noise_deg.to_radians(),
            rate_noise: s.rate_noise_deg_s.to_radians(),
        }
    }
}

/// The filters' memory.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorState<S: Real = f64> {
    /// The measured joint positions at the previous update.
    pub previous: [S; MAX_JOINTS],
    /// The low-passed difference rates.
    pub rates: [S; MAX_JOINTS],
    /// The low-passed wrench.
    pub wrench: [S; 6],
    /// 1 after the first update.
    pub started: S,
}

crate::impl_lanewise!(SensorState {
    lanes: [previous, rates, wrench, started],
});

impl<S: Real> Default for SensorState<S> {
    fn default() -> Self {
        SensorState {
            previous: [S::zero(); MAX_JOINTS],
            rates: [S::zero(); MAX_JOINTS],
            wrench: [S::zero(); 6],
            started: S::zero(),
        }
    }
}

/// What the controllers see at one update.
#[derive(Clone, Copy, Debug)]
pub struct Measurement<S: Real> {
    pub state: RobotState<S>,
    /// The EE wrench as the F/T sensor reads it (force [N], moment about the EE point [N m]).
    pub wrench: Vector6<S>,
}

/// The noise groups (bit g: channels 4g .. 4g + 3, see [`super::noise`]) that [`measure`]
/// draws from: those holding a channel whose sigma is positive in some lane.
#[inline(always)]
pub fn noise_groups<S: Real>(params: &SensorParams<S>, n_joints: usize, slider: usize) -> u32 {
    let zero = S::zero();
    let mut groups = 0u32;
    let mut on = |channel: u32, sigma: S| {
        if sigma.gt(zero).any() {
            groups |= 1 << (channel / super::noise::GROUP_CHANNELS);
        }
    };
    for j in 0..n_joints {
        let slider_joint = j == slider;
        on(
            channel::POSITION + j as u32,
            if slider_joint {
                params.slider_noise
            } else {
                params.joint_noise
            },
        );
        on(
            channel::RATE + j as u32,
            if slider_joint {
                params.slider_rate_noise
            } else {
                params.joint_rate_noise
            },
        );
    }
    for k in 0..3 {
        on(channel::ATTITUDE + k, params.attitude_noise);
        on(channel::BASE_RATE + k, params.rate_noise);
        on(channel::WRENCH + k, params.force_noise);
        on(channel::WRENCH + 3 + k, params.torque_noise);
    }
    groups
}

/// `x` rounded to a multiple of `resolution` (no rounding where it is 0).
#[inline(always)]
fn quantise<S: Real>(x: S, resolution: S) -> S {
    let on = resolution.gt(S::zero());
    let safe = S::select(on, resolution, S::one());
    S::select(on, (x / safe).round() * safe, x)
}

/// The measurement of `truth` and the true EE wrench `wrench` at an update, in the lanes of
/// `lanes` (elsewhere the filters keep their memory). `noise(channel)` gives each lane's
/// standard normal of that channel at this update; it is called only for channels whose noise
/// is on in some lane.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn measure<S: Real>(
    params: &SensorParams<S>,
    state: &mut SensorState<S>,
    truth: &RobotState<S>,
    wrench: &Vector6<S>,
    n_joints: usize,
    slider: usize,
    lanes: S::Mask,
    noise: &mut dyn FnMut(u32) -> S,
) -> Measurement<S> {
    let zero = S::zero();
    let half = S::splat(0.5);
    let mut draw = |channel: u32, sigma: S| {
        if sigma.gt(zero).any() {
            noise(channel) * sigma
        } else {
            zero
        }
    };
    let mut m = *truth;
    for j in 0..n_joints {
        let (sigma, resolution) = if j == slider {
            (params.slider_noise, params.slider_resolution)
        } else {
            (params.joint_noise, params.joint_resolution)
        };
        let noisy = truth.joint_positions[j] + draw(channel::POSITION + j as u32, sigma);
        m.joint_positions[j] = quantise(noisy, resolution);
    }
    // Rates.
    let started = state.started.gt(half);
    let noisy_rates = params.noisy_rates.gt(half);
    let difference = params.difference_rates.gt(half);
    for j in 0..n_joints {
        let sigma = if j == slider {
            params.slider_rate_noise
        } else {
            params.joint_rate_noise
        };
        let true_rate = truth.velocity[6 + j];
        let with_noise = true_rate + draw(channel::RATE + j as u32, sigma);
        let raw = S::select(
            started,
            (m.joint_positions[j] - state.previous[j]) / params.period,
            zero,
        );
        // a = 1 (no filter) passes the raw rate as it is.
        let filtered = S::select(
            params.rate_filter.eq_mask(S::one()),
            raw,
            state.rates[j] + params.rate_filter * (raw - state.rates[j]),
        );
        m.velocity[6 + j] = S::select(
            difference,
            filtered,
            S::select(noisy_rates, with_noise, true_rate),
        );
        state.rates[j] = S::select(lanes, filtered, state.rates[j]);
        state.previous[j] = S::select(lanes, m.joint_positions[j], state.previous[j]);
    }
    // Navigation: base attitude and angular rate (in the base frame).
    if params.attitude_noise.gt(zero).any() {
        let tilt = Vector3::new(
            draw(channel::ATTITUDE, params.attitude_noise),
            draw(channel::ATTITUDE + 1, params.attitude_noise),
            draw(channel::ATTITUDE + 2, params.attitude_noise),
        );
        let q = truth
            .base_orientation
            .mul(&Quat::from_scaled_axis(&tilt))
            .normalized();
        let on = params.attitude_noise.gt(zero);
        m.base_orientation = Quat {
            w: S::select(on, q.w, truth.base_orientation.w),
            x: S::select(on, q.x, truth.base_orientation.x),
            y: S::select(on, q.y, truth.base_orientation.y),
            z: S::select(on, q.z, truth.base_orientation.z),
        };
    }
    for k in 0..3 {
        m.velocity[3 + k] =
            truth.velocity[3 + k] + draw(channel::BASE_RATE + k as u32, params.rate_noise);
    }
    // The F/T sensor.
    let mut measured = Vector6::from_column_slice(&[zero; 6]);
    for c in 0..6 {
        let sigma = if c < 3 {
            params.force_noise
        } else {
            params.torque_noise
        };
        let raw = wrench[c] + params.bias[c] + draw(channel::WRENCH + c as u32, sigma);
        let filtered = S::select(
            started.and(params.force_filter.lt(S::one())),
            state.wrench[c] + params.force_filter * (raw - state.wrench[c]),
            raw,
        );
        measured[c] = filtered;
        state.wrench[c] = S::select(lanes, filtered, state.wrench[c]);
    }
    state.started = S::select(lanes, S::one(), state.started);
    Measurement {
        state: m,
        wrench: measured,
    }
}
