//! What each run reports, accumulated step by step (generic over the scalar, so that a lane
//! group accumulates each lane's metrics in its lane). The table's schema is declared in
//! [`super::metric_catalogue`]; [`RunMetrics::columns`] gives every column's name, unit and
//! value from it, and the Parquet writer, the summaries and the heatmaps all read that.
//!
//! A metric's accumulation is declared here once for both paths: its [`RunMetrics`] field, its
//! CPU accumulator fields (`accumulator!`) and step ([`Accumulator`]'s `observe_*`), and its
//! GPU accumulator fields and readback (`device_metrics!`, from which the GPU backend's buffer
//! struct, its WGSL twin and the readback follow); the kernel's step is `shaders/metrics.wgsl`.

use crate::model::MAX_REVOLUTE;
use crate::real::{Mask, Real};
use nalgebra::Vector3;
use serde::Serialize;

/// How an instance ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Ran to the end.
    Ok,
    /// Ran to the end, but the slider went past a stroke limit (the end stop acted).
    StrokeLimit,
    /// Stopped: state not finite, penetration past the EE radius, or a joint rate past its bound.
    Diverged,
    /// Stopped: the GJM's condition number passed its bound.
    Singular,
    /// Not run: the instance's parameters do not make a valid scenario (see `failure`).
    Invalid,
}

impl Status {
    /// Every status, in table order.
    pub const ALL: [Status; 5] = [
        Status::Ok,
        Status::StrokeLimit,
        Status::Diverged,
        Status::Singular,
        Status::Invalid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::StrokeLimit => "stroke_limit",
            Status::Diverged => "diverged",
            Status::Singular => "singular",
            Status::Invalid => "invalid",
        }
    }

    /// Whether the run stopped early.
    pub fn is_failure(self) -> bool {
        matches!(self, Status::Diverged | Status::Singular | Status::Invalid)
    }
}

/// One instance's results.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMetrics {
    pub status: Status,
    /// Why a run stopped early (empty when it did not).
    pub failure: String,
    /// Integration steps completed.
    pub steps: u64,
    /// Simulated time [s].
    pub simulated_time: f64,
    /// Peak |tau_i| of each revolute joint [N m], as applied over each step.
    pub peak_joint_torque: [f64; MAX_REVOLUTE],
    /// Peak |u| of the slider [N] (end stops excluded).
    pub peak_slider_force: f64,
    /// Peak contact force magnitude [N].
    pub peak_contact_force: f64,
    /// Total time in contact [s].
    pub contact_time: f64,
    /// Number of separate contact episodes.
    pub contact_episodes: u32,
    /// Time of the first contact [s] (NaN: never).
    pub first_contact_time: f64,
    /// Largest penetration [m].
    pub max_penetration: f64,
    /// Smallest and largest slider coordinate [m].
    pub slider_min: f64,
    pub slider_max: f64,
    /// Base CoM velocity in I at the end [m/s].
    pub final_base_velocity: [f64; 3],
    /// Base angular rate in I at the end [deg/s].
    pub final_base_rate: [f64; 3],
    /// Peak norm of the base angular rate over the run [deg/s].
    pub peak_base_rate: f64,
    /// Target velocity at the end [m/s].
    pub final_target_velocity: [f64; 3],
    /// Base attitude quaternion at the end (w, x, y, z; rotates base-frame vectors into I);
    /// NaN where it is not known (a run that did not start, a backend that does not report
    /// it).
    pub final_base_attitude: [f64; 4],
    /// The EE still touches the target at the end.
    pub in_contact_at_end: bool,
    /// Largest |P(t) - P(0)| over the run, relative to the largest linear momentum of any body.
    pub linear_momentum_drift: f64,
    /// Largest |L(t) - L(0)| (about I's origin), relative to the largest angular momentum of any body.
    pub angular_momentum_drift: f64,
    /// Largest condition number of the controller's GJM seen (sampled).
    pub max_condition_number: f64,
    /// The target was captured (contact held for the gripper's closing time).
    pub captured: bool,
    /// When [s] (NaN: not captured).
    pub capture_time: f64,
    /// The largest relative normal speed (v_t - v_e) . n at the start of each break in the
    /// held contact [m/s] (the rebound; NaN: the contact never broke).
    pub separation_speed: f64,
    /// Peak force of the grasp's spring-damper [N].
    pub peak_grasp_force: f64,
    /// Peak norm of the base angular rate after the capture [deg/s] (NaN: not captured).
    pub peak_base_rate_after_capture: f64,
    /// Peak norm of the base angular rate from the first contact on, that step included
    /// [deg/s]: the disturbance the contact and the capture cause, apart from the arm's own
    /// approach (NaN: no contact).
    pub peak_base_rate_from_contact: f64,
    /// |v_t - v_e| of the sphere centres at the end [m/s] (NaN: no target, or capture off).
    pub final_relative_speed: f64,
    /// Time with an actuator held at its limit [s].
    pub saturation_time: f64,
    /// RMS of the slider force over the time in contact [N] (NaN: no contact).
    pub slider_force_rms_contact: f64,
    /// RMS of the norm of the base angular rate from the first contact on, that step included
    /// [deg/s] (NaN: no contact): the disturbance of [`Self::peak_base_rate_from_contact`]
    /// over the whole contact and capture rather than at its one worst step, so that the
    /// jitter of a noisy rate at that step weighs little.
    pub rms_base_rate_from_contact: f64,
    /// When each phase of the schedule fired [s] (NaN: not).
    pub phase_time: [f64; crate::sim::scenario::MAX_PHASES],
}

/// The column of the largest peak joint torque over the revolute joints [N m].
pub const LARGEST_JOINT_TORQUE_COLUMN: &str = "largest_peak_joint_torque_Nm";
/// The column of the base attitude change over the run [deg].
pub const BASE_ATTITUDE_CHANGE_COLUMN: &str = "base_attitude_change_deg";

/// A value of one table cell.
#[derive(Clone, Debug, PartialEq)]
pub enum CellValue {
    Float(f64),
    Int(i64),
    /// An unsigned 64-bit integer (a seed).
    UInt(u64),
    Bool(bool),
    Text(String),
}

/// One column of the runs table: name (unit in the name's suffix), unit, description, value.
#[derive(Clone, Debug)]
pub struct Column {
    pub name: String,
    pub unit: &'static str,
    pub value: CellValue,
}

impl RunMetrics {
    /// The metric columns of the runs table, in order.
    pub fn columns(&self, n_revolute: usize) -> Vec<Column> {
        let mut c = Vec::with_capacity(64);
        for m in super::metric_catalogue::METRICS {
            for k in 0..m.count(n_revolute) {
                c.push(Column {
                    name: m.column_name(k),
                    unit: m.unit,
                    value: (m.value)(self, k, n_revolute),
                });
            }
        }
        c
    }

    /// Largest peak joint torque over the revolute joints [N m].
    pub fn max_joint_torque(&self) -> f64 {
        self.peak_joint_torque.iter().fold(0.0, |m, &x| m.max(x))
    }

    /// Largest peak joint torque over the first `n_revolute` joints [N m] (NaN if any is).
    pub fn largest_joint_torque(&self, n_revolute: usize) -> f64 {
        let peaks = &self.peak_joint_torque[..n_revolute.min(MAX_REVOLUTE)];
        if peaks.iter().any(|x| x.is_nan()) {
            return f64::NAN;
        }
        peaks.iter().fold(0.0, |m, &x| m.max(x))
    }

    /// The angle of the rotation that takes the base from its initial attitude (aligned with
    /// I) to its final one [deg], in [0, 180]: 2 atan2(|(x, y, z)|, |w|) of the final
    /// quaternion (the sign of w picks the shorter way round). NaN where the final attitude
    /// is not known.
    pub fn base_attitude_change_deg(&self) -> f64 {
        let [w, x, y, z] = self.final_base_attitude;
        let v = (x * x + y * y + z * z).sqrt();
        (2.0 * v.atan2(w.abs())).to_degrees()
    }
}

impl RunMetrics {
    /// The row of a run that has not started: every peak zero, no contact, the slider at
    /// `initial_slider`.
    pub fn empty(initial_slider: f64) -> RunMetrics {
        RunMetrics {
            status: Status::Ok,
            failure: String::new(),
            steps: 0,
            simulated_time: 0.0,
            peak_joint_torque: [0.0; MAX_REVOLUTE],
            peak_slider_force: 0.0,
            peak_contact_force: 0.0,
            contact_time: 0.0,
            contact_episodes: 0,
            first_contact_time: f64::NAN,
            max_penetration: 0.0,
            slider_min: initial_slider,
            slider_max: initial_slider,
            final_base_velocity: [0.0; 3],
            final_base_rate: [0.0; 3],
            peak_base_rate: 0.0,
            final_target_velocity: [0.0; 3],
            final_base_attitude: [f64::NAN; 4],
            in_contact_at_end: false,
            linear_momentum_drift: 0.0,
            angular_momentum_drift: 0.0,
            max_condition_number: 0.0,
            captured: false,
            capture_time: f64::NAN,
            separation_speed: f64::NAN,
            peak_grasp_force: 0.0,
            peak_base_rate_after_capture: f64::NAN,
            peak_base_rate_from_contact: f64::NAN,
            final_relative_speed: f64::NAN,
            saturation_time: 0.0,
            slider_force_rms_contact: f64::NAN,
            rms_base_rate_from_contact: f64::NAN,
            phase_time: [f64::NAN; crate::sim::scenario::MAX_PHASES],
        }
    }

    /// The row of an instance that cannot run, with the reason.
    pub fn invalid(reason: String) -> RunMetrics {
        let mut m = RunMetrics::empty(0.0);
        m.status = Status::Invalid;
        m.failure = reason;
        m
    }
}

/// The GPU kernel's accumulators of one instance (its `Metrics` buffer) and how each
/// [`RunMetrics`] field is read back from them, declared once. `$then` is given the table:
///
/// - `initial |slider0|`: the name of the initial slider position [m] the initial values use;
/// - `groups`: the fields, each with its docs, type (`u32`, `f32` or an array `[T; N]`, `N` a
///   literal or a size constant the kernel's header shares) and initial value, in groups: the
///   core, then one per optional feature (the `Features` constant's name), in the buffer's order
///   (a kernel without a feature leaves its group out, and the host keeps its initial values);
/// - `readback |m, s, p|`: every [`RunMetrics`] field from the device metrics `m`, the final
///   device state `s` and the packed instance `p` (the CPU's definitions; see
///   `backend::gpu::DEVIATIONS` for what differs).
///
/// `src/backend/gpu/layout.rs` expands it into the host twin `GpuMetrics`, its initial value,
/// its feature groups, the WGSL struct `Metrics` the kernel's generator writes into the header
/// and the readback, so that the names the table's expressions use (`NO_STEP`, `NEG_HUGE`,
/// `at_step`, `or_nan`, ...) are that file's. The kernel's accumulation is
/// `shaders/metrics.wgsl`; the CPU's is [`Accumulator`].
macro_rules! device_metrics {
    ($then:ident) => {
        $then! {
            initial |slider0|;
            groups {
                NONE {
                    /// How the run ended (`STATUS_*`).
                    status: u32 = STATUS_OK,
                    /// Steps completed (observe_step calls).
                    steps: u32 = 0,
                    contact_steps: u32 = 0,
                    contact_episodes: u32 = 0,
                    /// Step index of the first contact (`NO_STEP`: none).
                    first_contact_step: u32 = NO_STEP,
                    /// `END_IN_CONTACT | END_FINALIZED`.
                    end_flags: u32 = 0,
                    /// `FAULT_*`: the kernel's own report that a dispatch went wrong.
                    fault: u32 = 0,
                    /// Why the run stopped (`FAIL_*`), at which step, the value and the joint
                    /// (the host writes the message).
                    failure_code: u32 = 0,
                    failure_step: u32 = 0,
                    failure_joint: u32 = 0,
                    failure_value: f32 = 0.0,
                    /// [N m]
                    peak_joint_torque: [f32; MAX_REVOLUTE] = [0.0; MAX_REVOLUTE],
                    /// [N]
                    peak_slider_force: f32 = 0.0,
                    /// Sum of the slider force squared over the steps in contact [N^2], a
                    /// compensated pair (value hi - lo; metrics.wgsl, observe_slider_force).
                    slider_force_sq_hi: f32 = 0.0,
                    slider_force_sq_lo: f32 = 0.0,
                    /// [N]
                    peak_contact_force: f32 = 0.0,
                    /// [m]
                    max_penetration: f32 = 0.0,
                    /// [m]
                    slider_min: f32 = slider0,
                    slider_max: f32 = slider0,
                    /// [deg/s]
                    peak_base_rate: f32 = 0.0,
                    /// From the first contact on, that step included [deg/s] (`NEG_HUGE`: no
                    /// contact).
                    peak_base_rate_from_contact: f32 = NEG_HUGE,
                    /// Sum of the base rate norm squared from the first contact on, that step
                    /// included [deg^2/s^2], a compensated pair (value hi - lo;
                    /// metrics.wgsl, observe_step).
                    base_rate_sq_hi: f32 = 0.0,
                    base_rate_sq_lo: f32 = 0.0,
                    max_condition_number: f32 = 0.0,
                    /// [m/s]
                    final_base_velocity: [f32; 3] = [0.0; 3],
                    /// [deg/s]
                    final_base_rate: [f32; 3] = [0.0; 3],
                    /// [m/s]
                    final_target_velocity: [f32; 3] = [0.0; 3],
                    /// Momentum of robot and target at the first observation (linear, angular
                    /// about I's origin), the largest body momenta seen, and the largest
                    /// relative drifts (momentum.wgsl).
                    momentum0: [f32; 6] = [0.0; 6],
                    largest_linear: f32 = 0.0,
                    largest_angular: f32 = 0.0,
                    linear_drift: f32 = 0.0,
                    angular_drift: f32 = 0.0,
                }
                CAPTURE {
                    /// Capture: its step (`NO_STEP`: none).
                    capture_step: u32 = NO_STEP,
                    /// The largest relative normal speed at a break of the held contact [m/s]
                    /// (`NEG_HUGE`: none).
                    separation_speed: f32 = NEG_HUGE,
                    /// [deg/s] (`NEG_HUGE`: not captured).
                    peak_base_rate_after_capture: f32 = NEG_HUGE,
                    /// Of EE and target at the end [m/s] (`NEG_HUGE`: none).
                    final_relative_speed: f32 = NEG_HUGE,
                    /// [N]
                    peak_grasp_force: f32 = 0.0,
                }
                SCHEDULE {
                    /// The step each phase of the schedule fired (`NO_STEP`: not).
                    phase_step: [u32; MAX_PHASES] = [NO_STEP; MAX_PHASES],
                }
                ACTUATORS {
                    /// Steps in which some joint was held at its torque or force limit
                    /// (saturation_time_s = saturation_steps dt).
                    saturation_steps: u32 = 0,
                }
            }
            readback |m, s, p| {
                status: status_of(m.status),
                failure: failure_message(m, p),
                steps: m.steps as u64,
                simulated_time: m.steps as f64 * p.dt,
                peak_joint_torque: m.peak_joint_torque.map(f64::from),
                peak_slider_force: m.peak_slider_force as f64,
                peak_contact_force: m.peak_contact_force as f64,
                contact_time: m.contact_steps as f64 * p.dt,
                contact_episodes: m.contact_episodes,
                first_contact_time: at_step(m.first_contact_step, p.dt),
                max_penetration: m.max_penetration as f64,
                slider_min: m.slider_min as f64,
                slider_max: m.slider_max as f64,
                final_base_velocity: m.final_base_velocity.map(f64::from),
                final_base_rate: m.final_base_rate.map(f64::from),
                peak_base_rate: m.peak_base_rate as f64,
                final_target_velocity: m.final_target_velocity.map(f64::from),
                final_base_attitude: final_base_attitude(m, s),
                in_contact_at_end: m.end_flags & END_IN_CONTACT != 0,
                linear_momentum_drift: drift(m.linear_drift, m.largest_linear),
                angular_momentum_drift: drift(m.angular_drift, m.largest_angular),
                max_condition_number: or_infinity(m.max_condition_number),
                captured: m.capture_step != NO_STEP,
                capture_time: at_step(m.capture_step, p.dt),
                separation_speed: or_nan(m.separation_speed),
                peak_grasp_force: m.peak_grasp_force as f64,
                peak_base_rate_after_capture: or_nan(m.peak_base_rate_after_capture),
                peak_base_rate_from_contact: or_nan(m.peak_base_rate_from_contact),
                final_relative_speed: or_nan(m.final_relative_speed),
                // Only the kernels with actuators count it (0 elsewhere, as on the CPU without
                // limits).
                saturation_time: m.saturation_steps as f64 * p.dt,
                // sqrt(sum of u^2 dt / contact time) with the dt cancelled.
                slider_force_rms_contact: compensated_rms(
                    m.slider_force_sq_hi,
                    m.slider_force_sq_lo,
                    m.contact_steps,
                ),
                // Over the steps from the first contact on (none without one: NO_STEP is
                // u32::MAX).
                rms_base_rate_from_contact: compensated_rms(
                    m.base_rate_sq_hi,
                    m.base_rate_sq_lo,
                    m.steps.saturating_sub(m.first_contact_step),
                ),
                phase_time: m.phase_step.map(|k| at_step(k, p.dt)),
            }
        }
    };
}
pub(crate) use device_metrics;

/// The CPU's accumulators, declared once: each field's docs, type (`S` or an array of `S`) and
/// initial value (`initial_slider` [m] is the slider's initial position), from which the
/// struct [`Accumulator`], its lanes ([`crate::real::Lanewise`]) and [`Accumulator::new`]
/// follow.
macro_rules! accumulator {
    (
        new |$slider0:ident|;
        $($(#[doc = $doc:literal])* $name:ident: $t:ty = $init:expr,)*
    ) => {
        /// The running accumulators of one instance (or of one per lane). A new value comes
        /// first in each `max`/`min`, so that a NaN of a diverging step leaves the peak of the
        /// steps before.
        #[derive(Clone, Debug, PartialEq)]
        pub struct Accumulator<S: Real = f64> {
            $($(#[doc = $doc])* pub $name: $t,)*
        }

        crate::impl_lanewise!(Accumulator { lanes: [$($name),*] });

        impl Accumulator<f64> {
            /// The accumulators before the first step, the slider at `initial_slider` [m].
            pub fn new($slider0: f64) -> Self {
                Accumulator {
                    $($name: $init,)*
                }
            }
        }
    };
}

accumulator! {
    new |initial_slider|;
    /// Peak |tau_i| of each revolute joint [N m].
    peak_joint_torque: [S; MAX_REVOLUTE] = [0.0; MAX_REVOLUTE],
    /// Peak |u| of the slider [N].
    peak_slider_force: S = 0.0,
    /// Peak contact force [N].
    peak_contact_force: S = 0.0,
    /// Time in contact [s].
    contact_time: S = 0.0,
    /// Contact episodes (a count).
    contact_episodes: S = 0.0,
    /// Time of the first contact [s] (NaN: none yet).
    first_contact_time: S = f64::NAN,
    /// Largest penetration [m].
    max_penetration: S = 0.0,
    /// Smallest and largest slider coordinate [m].
    slider_min: S = initial_slider,
    slider_max: S = initial_slider,
    /// Peak base angular rate norm [deg/s].
    peak_base_rate: S = 0.0,
    /// 1 while the last step was in contact.
    was_in_contact: S = 0.0,
    /// Total momentum (linear, angular about I's origin) at the first observation.
    initial_momentum: [S; 6] = [0.0; 6],
    /// 1 once `initial_momentum` is set.
    has_initial_momentum: S = 0.0,
    /// Largest linear and angular momentum of any body seen.
    largest_linear: S = 0.0,
    largest_angular: S = 0.0,
    /// Relative momentum drifts so far.
    linear_momentum_drift: S = 0.0,
    angular_momentum_drift: S = 0.0,
    /// Largest GJM condition number seen.
    max_condition_number: S = 0.0,
    /// Largest separation speed at a break of the held contact [m/s] (NaN: none yet).
    separation_speed: S = f64::NAN,
    /// Peak grasp force [N].
    peak_grasp_force: S = 0.0,
    /// Peak base rate after capture [deg/s] (NaN: not captured yet).
    peak_base_rate_after_capture: S = f64::NAN,
    /// Peak base rate from the first contact on [deg/s] (NaN: no contact yet).
    peak_base_rate_from_contact: S = f64::NAN,
    /// Time with an actuator at its limit [s].
    saturation_time: S = 0.0,
    /// Sum of the slider force squared over the steps in contact, times dt [N^2 s].
    slider_force_squared: S = 0.0,
    /// Sum of the base rate norm squared times dt from the first contact on [deg^2/s], and the
    /// time it covers [s].
    base_rate_squared_from_contact: S = 0.0,
    time_from_contact: S = 0.0,
}

impl Accumulator<f64> {
    /// The accumulated metrics of a run (status, failure and step count from its clock).
    pub fn to_metrics(&self, status: Status, failure: &str, steps: u64, dt: f64) -> RunMetrics {
        let mut m = RunMetrics::empty(self.slider_min);
        m.status = status;
        m.failure = failure.to_string();
        m.steps = steps;
        m.simulated_time = steps as f64 * dt;
        m.peak_joint_torque = self.peak_joint_torque;
        m.peak_slider_force = self.peak_slider_force;
        m.peak_contact_force = self.peak_contact_force;
        m.contact_time = self.contact_time;
        m.contact_episodes = self.contact_episodes as u32;
        m.first_contact_time = self.first_contact_time;
        m.max_penetration = self.max_penetration;
        m.slider_min = self.slider_min;
        m.slider_max = self.slider_max;
        m.peak_base_rate = self.peak_base_rate;
        m.linear_momentum_drift = self.linear_momentum_drift;
        m.angular_momentum_drift = self.angular_momentum_drift;
        m.max_condition_number = self.max_condition_number;
        m.separation_speed = self.separation_speed;
        m.peak_grasp_force = self.peak_grasp_force;
        m.peak_base_rate_after_capture = self.peak_base_rate_after_capture;
        m.peak_base_rate_from_contact = self.peak_base_rate_from_contact;
        m.saturation_time = self.saturation_time;
        m.slider_force_rms_contact = rms(self.slider_force_squared, self.contact_time);
        m.rms_base_rate_from_contact =
            rms(self.base_rate_squared_from_contact, self.time_from_contact);
        m
    }
}

/// The RMS sqrt(sum / time) of a value whose square times dt sums to `sum` over `time` [s]
/// (NaN: no time).
fn rms(sum: f64, time: f64) -> f64 {
    if time > 0.0 {
        (sum / time).sqrt()
    } else {
        f64::NAN
    }
}

/// One step's values for the accumulators.
pub struct StepValues<'a, S: Real> {
    /// Start time of the step [s].
    pub time: S,
    /// Its length [s].
    pub dt: S,
    /// Revolute joint torques applied [N m].
    pub applied_torque: &'a [S],
    /// Slider force applied [N].
    pub slider_force: S,
    /// Contact force magnitude [N].
    pub contact_force: S,
    pub in_contact: S::Mask,
    /// Penetration at the start of the step [m].
    pub penetration: S,
    /// Slider coordinate at the end of the step [m].
    pub slider_position: S,
    /// Base angular rate norm at the end of the step [deg/s].
    pub base_rate_deg: S,
}

impl<S: Real> Accumulator<S> {
    /// Record the total momentum (linear, angular about the origin) at one instant, and the
    /// largest body momenta in the lanes of `bodies`.
    #[inline(always)]
    pub fn observe_momentum(
        &mut self,
        total: (&Vector3<S>, &Vector3<S>),
        largest_linear: S,
        largest_angular: S,
        bodies: S::Mask,
    ) {
        let pick = |a: S, b: S| S::select(bodies, a, b);
        self.largest_linear = pick(largest_linear.max(self.largest_linear), self.largest_linear);
        self.largest_angular = pick(
            largest_angular.max(self.largest_angular),
            self.largest_angular,
        );
        let first = self.has_initial_momentum.lt(S::splat(0.5));
        for k in 0..3 {
            self.initial_momentum[k] = S::select(first, total.0[k], self.initial_momentum[k]);
            self.initial_momentum[3 + k] =
                S::select(first, total.1[k], self.initial_momentum[3 + k]);
        }
        self.has_initial_momentum = S::select(first, S::one(), self.has_initial_momentum);
        let p0 = &self.initial_momentum;
        let mut dp = S::zero();
        let mut dl = S::zero();
        for k in 0..3 {
            dp += (total.0[k] - p0[k]).square();
            dl += (total.1[k] - p0[3 + k]).square();
        }
        let (dp, dl) = (dp.sqrt(), dl.sqrt());
        let zero = S::zero();
        let linear = self.largest_linear.gt(zero);
        self.linear_momentum_drift = S::select(
            linear,
            (dp / self.largest_linear).max(self.linear_momentum_drift),
            self.linear_momentum_drift,
        );
        let angular = self.largest_angular.gt(zero);
        self.angular_momentum_drift = S::select(
            angular,
            (dl / self.largest_angular).max(self.angular_momentum_drift),
            self.angular_momentum_drift,
        );
    }

    /// Record one step.
    #[inline(always)]
    pub fn observe_step(&mut self, v: &StepValues<S>) {
        for (peak, tau) in self.peak_joint_torque.iter_mut().zip(v.applied_torque) {
            *peak = tau.abs().max(*peak);
        }
        self.peak_slider_force = v.slider_force.abs().max(self.peak_slider_force);
        self.peak_contact_force = v.contact_force.max(self.peak_contact_force);
        let touching = v.in_contact;
        self.contact_time = S::select(touching, self.contact_time + v.dt, self.contact_time);
        let was = self.was_in_contact.gt(S::splat(0.5));
        let new_episode = touching.and(was.not());
        self.contact_episodes = S::select(
            new_episode,
            self.contact_episodes + S::one(),
            self.contact_episodes,
        );
        let first = new_episode.and(
            self.first_contact_time
                .eq_mask(self.first_contact_time)
                .not(),
        );
        self.first_contact_time = S::select(first, v.time, self.first_contact_time);
        self.was_in_contact = S::select(touching, S::one(), S::zero());
        self.max_penetration = v.penetration.max(self.max_penetration);
        self.slider_min = v.slider_position.min(self.slider_min);
        self.slider_max = v.slider_position.max(self.slider_max);
        self.peak_base_rate = v.base_rate_deg.max(self.peak_base_rate);
        let contacted = self.first_contact_time.eq_mask(self.first_contact_time);
        let none_yet = self
            .peak_base_rate_from_contact
            .eq_mask(self.peak_base_rate_from_contact)
            .not();
        self.peak_base_rate_from_contact = S::select(
            contacted,
            S::select(
                none_yet,
                v.base_rate_deg,
                v.base_rate_deg.max(self.peak_base_rate_from_contact),
            ),
            self.peak_base_rate_from_contact,
        );
        let r2 = v.base_rate_deg * v.base_rate_deg * v.dt;
        self.base_rate_squared_from_contact = S::select(
            contacted,
            self.base_rate_squared_from_contact + r2,
            self.base_rate_squared_from_contact,
        );
        self.time_from_contact = S::select(
            contacted,
            self.time_from_contact + v.dt,
            self.time_from_contact,
        );
        let u2 = v.slider_force * v.slider_force * v.dt;
        self.slider_force_squared = S::select(
            touching,
            self.slider_force_squared + u2,
            self.slider_force_squared,
        );
    }

    /// Record a break of the held contact (in the lanes of `broke`) and its normal speed.
    #[inline(always)]
    pub fn observe_separation(&mut self, broke: S::Mask, normal_speed: S) {
        if broke.any() {
            let first = self.separation_speed.eq_mask(self.separation_speed).not();
            let larger = normal_speed.gt(self.separation_speed).or(first);
            self.separation_speed =
                S::select(broke.and(larger), normal_speed, self.separation_speed);
        }
    }

    /// Record one step's grasp force [N] and base rate [deg/s] (after capture, in the lanes of
    /// `captured`).
    #[inline(always)]
    pub fn observe_capture(&mut self, grasp_force: S, base_rate_deg: S, captured: S::Mask) {
        self.peak_grasp_force = grasp_force.max(self.peak_grasp_force);
        let first = self
            .peak_base_rate_after_capture
            .eq_mask(self.peak_base_rate_after_capture)
            .not();
        self.peak_base_rate_after_capture = S::select(
            captured,
            S::select(
                first,
                base_rate_deg,
                base_rate_deg.max(self.peak_base_rate_after_capture),
            ),
            self.peak_base_rate_after_capture,
        );
    }

    /// Record a step of `dt` with an actuator at its limit, in the lanes of `saturated`.
    #[inline(always)]
    pub fn observe_saturation(&mut self, dt: S, saturated: S::Mask) {
        self.saturation_time =
            S::select(saturated, self.saturation_time + dt, self.saturation_time);
    }

    /// Record a GJM condition number in the lanes of `lanes`.
    #[inline(always)]
    pub fn observe_condition(&mut self, cond: S, lanes: S::Mask) {
        self.max_condition_number = S::select(
            lanes,
            cond.max(self.max_condition_number),
            self.max_condition_number,
        );
    }
}
