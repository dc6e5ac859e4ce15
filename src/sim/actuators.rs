//! The actuator layer: torque limits of the revolute joints and a force limit of the slider,
//! and a computation delay of whole control periods (the command computed at update k is
//! applied from update k + n). A joint whose torque in the implicit form of the step would pass
//! its limit is held at the limit for that step and its implicit velocity term dropped
//! (see `integrator`).

use crate::control::Command;
use crate::model::MAX_JOINTS;
use crate::real::Real;
use crate::sim::scenario::{Scenario, MAX_DELAY};

/// The actuators of one instance.
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatorParams<S: Real = f64> {
    /// Each joint's force limit [N m or N] (infinite: none), the slider last.
    pub limit: [S; MAX_JOINTS],
    /// 1 where some joint has a limit.
    pub limited: S,
    /// The computation delay [control periods].
    pub delay: S,
}

crate::impl_lanewise!(ActuatorParams {
    lanes: [limit, limited, delay],
});

impl ActuatorParams<f64> {
    pub fn new(scenario: &Scenario, n_revolute: usize) -> Self {
        let a = &scenario.actuators;
        let mut limit = [f64::INFINITY; MAX_JOINTS];
        for (j, l) in limit.iter_mut().enumerate().take(n_revolute) {
            *l = a.joint_limit(j).unwrap_or(f64::INFINITY);
        }
        limit[n_revolute] = a.slider_force_limit.unwrap_or(f64::INFINITY);
        ActuatorParams {
            limited: if limit.iter().any(|l| l.is_finite()) {
                1.0
            } else {
                0.0
            },
            limit,
            delay: a.delay_periods as f64,
        }
    }
}

/// The commands computed and not yet applied: `commands[k]` was computed k updates ago.
#[derive(Clone, Debug, PartialEq)]
pub struct DelayLine<S: Real = f64> {
    pub commands: [Command<S>; MAX_DELAY + 1],
}

crate::impl_lanewise!(DelayLine { lanes: [commands] });

impl<S: Real> Default for DelayLine<S> {
    fn default() -> Self {
        DelayLine {
            commands: [Command::default(); MAX_DELAY + 1],
        }
    }
}

impl<S: Real> DelayLine<S> {
    /// Push `fresh` (in the lanes of `update`) and return the command due in each lane: the one
    /// computed `delay` updates ago (zero before the first is due).
    #[inline(always)]
    pub fn push(&mut self, fresh: &Command<S>, update: S::Mask, delay: S) -> Command<S> {
        for k in (1..=MAX_DELAY).rev() {
            self.commands[k] = Command::select(update, &self.commands[k - 1], &self.commands[k]);
        }
        self.commands[0] = Command::select(update, fresh, &self.commands[0]);
        let mut due = self.commands[0];
        for k in 1..=MAX_DELAY {
            due = Command::select(delay.eq_mask(S::splat(k as f64)), &self.commands[k], &due);
        }
        due
    }
}
