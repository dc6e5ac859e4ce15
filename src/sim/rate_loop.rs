//! Whether a controller's velocity gains stay stable when they act on measured rates.
//!
//! A command's velocity gains C (the tracking loop's G_thetad on the revolute joints, the
//! slider's D) act implicitly on the true rates: `-C v+` at the end of each step, stable for any
//! gain. Under `[sensors] velocity = "difference"` they act on rates differenced from the
//! encoders instead, computed at each control update and held over its period T: an explicit
//! loop, as on a real controller. Its joint velocities then obey, to first order,
//!
//!   v(k+1) = v(k) - T S^-1 C w(k),   w(k) the mean rate over the last period,
//!
//! with S the joints' mass matrix reduced by the floating base (the arm's inertia as the
//! joints feel it with the base free), w(k) = (v(k) + v(k-1)) / 2 the mean rate over the last
//! period. In the modes of C^1/2 S^-1 C^1/2 the loop is one such scalar loop per eigenvalue,
//! with a = T lambda: z^2 + (a/2 - 1) z + a/2 = 0, stable exactly while the fastest mode's a
//! is below 2. On the paper's arm the wrist joint's inertia is small: the paper's
//! G_thetad = 150 N m s/rad on difference rates is stable only at control periods under about
//! 54 us (a = 3.7 at its 0.1 ms step), and at 1 kHz only gains under about 8.
//!
//! The figure is taken at the initial configuration, for the loop alone, and for unfiltered
//! differences only: with the rates' low-pass (`rate_cutoff_hz`) the runs part from this
//! model (at the 0.1 ms step a 100 Hz low-pass keeps a = 3.7 stable, at 1 kHz a = 1.73
//! diverged), so no figure is given there.

use super::Simulation;
use crate::control::registry::{self, Family};
use crate::dynamics::{crba::crba, kinematics, reduction};
use nalgebra::{DMatrix, SymmetricEigen};

/// The explicit rate loop of an instance.
#[derive(Clone, Debug, PartialEq)]
pub struct RateLoop {
    /// a = T lambda_max(C^1/2 S^-1 C^1/2), the fastest mode's period x gain / inertia.
    pub factor: f64,
    /// The control period T [s].
    pub period: f64,
    /// The joint (0-based; the slider is the last) that moves most in the loop's fastest mode.
    pub joint: usize,
    /// The largest revolute velocity gain G_thetad [N m s/rad] with which, the other gains in
    /// proportion, the factor stays below its bound.
    pub largest_stable_joint_gain: f64,
}

impl RateLoop {
    pub fn stable(&self) -> bool {
        self.factor < BOUND
    }
}

/// The bound of [`RateLoop::factor`]: the loop is stable below it.
pub const BOUND: f64 = 2.0;

/// The explicit rate loop of `sim`, where its sensors difference the rates without a low-pass
/// and its controller has velocity gains (the tracking gains of `[tracking]`, the slider's damping); None otherwise.
pub fn explicit_rate_loop(sim: &Simulation) -> Option<RateLoop> {
    let sensors = &sim.model.sensors;
    if sensors.on < 0.5 || sensors.difference_rates < 0.5 || sensors.rate_filter != 1.0 {
        return None;
    }
    let spec = registry::spec(sim.kind);
    let control = &sim.model.control;
    let mech = &sim.model.mech;
    let nr = mech.n_revolute;
    // The velocity gain of each joint in the loop.
    let mut gains: Vec<(usize, f64)> = Vec::new();
    if spec.reads.contains(&Family::TrackingGains) {
        gains.extend((0..nr).map(|j| (j, control.joint_gain)));
    }
    if spec.reads.contains(&Family::SliderImpedance) && !spec.locks_slider {
        gains.push((nr, control.slider_damping));
    }
    gains.retain(|&(_, c)| c > 0.0);
    if gains.is_empty() {
        return None;
    }
    let mut data = sim.scratch.data.clone();
    kinematics::forward_kinematics(mech, &mut data, &sim.state.robot);
    crba(mech, &mut data);
    let mut red = reduction::BaseReduction::default();
    reduction::reduce_base(mech, &data, &mut red);
    let n = gains.len();
    let s = DMatrix::from_fn(n, n, |a, b| red.schur_entry(gains[a].0, gains[b].0));
    let inverse = s.try_inverse()?;
    let root = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        n,
        gains.iter().map(|&(_, c)| c.sqrt()),
    ));
    let eigen = SymmetricEigen::new(&root * inverse * &root);
    let (mode, lambda) = eigen
        .eigenvalues
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let vector = eigen.eigenvectors.column(mode);
    let joint = (0..n)
        .max_by(|&a, &b| vector[a].abs().total_cmp(&vector[b].abs()))
        .map(|a| gains[a].0)?;
    let period = control.update_period;
    let factor = period * lambda;
    Some(RateLoop {
        factor,
        period,
        joint,
        largest_stable_joint_gain: control.joint_gain * BOUND / factor,
    })
}

/// A warning for `sim` where its explicit rate loop is unstable, naming the controller.
pub fn warning(sim: &Simulation) -> Option<String> {
    let r = explicit_rate_loop(sim).filter(|r| !r.stable())?;
    let joint = if r.joint == sim.model.mech.n_revolute {
        "the slider".to_string()
    } else {
        format!("joint {}", r.joint + 1)
    };
    Some(format!(
        "controller {}: with `[sensors] velocity = \"difference\"` its velocity gains act on \
         measured rates held over the control period ({:.3} ms), an explicit loop that is \
         unstable here (period x gain / inertia = {:.2}, stable only below {BOUND}; \
         fastest at {joint}): \
         expect the run to diverge; a `tracking.joint_gain` below {:.3} N m s/rad (the slider's \
         damping in proportion), a shorter `control.period`, or `velocity = \"noisy\"` keeps it \
         stable",
        sim.kind.name(),
        r.period * 1e3,
        r.factor,
        r.largest_stable_joint_gain
    ))
}
