//! The actuator layer: torque limits of the revolute joints and a force limit of the slider,
//! and a computation delay of whole control periods (the command computed at update k is
//! applied from update k + n). A joint whose torque in the implicit form of the step would pass
//! its limit is held at the limit for that step and its implicit velocity term dropped
//! (see `integrator`).

use crate::control::Command;
use crate::model::MAX_JOINTS;
use crate::real::{Mask, Real};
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
    ///
    /// Only the slots a lane reads move: slot k of a lane whose delay is below k stays as it
    /// is (zero), so a line of delay d costs d + 1 commands moved, not MAX_DELAY + 1.
    #[inline(always)]
    pub fn push(&mut self, fresh: &Command<S>, update: S::Mask, delay: S) -> Command<S> {
        let longest = (0..S::LANES)
            .map(|i| delay.lane(i))
            .fold(0.0, f64::max)
            .min(MAX_DELAY as f64) as usize;
        for k in (1..=longest).rev() {
            let (older, newer) = self.commands.split_at_mut(k);
            let moves = update.and(delay.ge(S::splat(k as f64)));
            newer[0].set_lanes(moves, &older[k - 1]);
        }
        self.commands[0].set_lanes(update, fresh);
        let mut due = self.commands[0];
        for k in 1..=longest {
            due.set_lanes(delay.eq_mask(S::splat(k as f64)), &self.commands[k]);
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::lanes::Lanes4;
    use crate::real::Lanewise;

    fn command(k: usize, lane: usize) -> Command<f64> {
        let mut c = Command::default();
        for j in 0..MAX_JOINTS {
            c.explicit[j] = (100 * k + 10 * lane + j) as f64;
            c.damping[j] = -((100 * k + lane) as f64);
        }
        c
    }

    #[test]
    fn each_lane_gets_the_command_of_its_own_delay_ago() {
        // Lanes of delays 0, 1, 3 and MAX_DELAY, updated at different updates, against a line
        // per lane on the scalar path and against the command pushed `delay` updates ago.
        let delays = [0.0, 1.0, 3.0, MAX_DELAY as f64];
        let mut lanes = DelayLine::<Lanes4>::default();
        let mut scalar: Vec<DelayLine<f64>> = (0..4).map(|_| DelayLine::default()).collect();
        let mut pushed: Vec<Vec<Command<f64>>> = vec![Vec::new(); 4];
        for k in 0..3 * MAX_DELAY {
            let update = [true, k % 2 == 0, k % 3 != 1, true];
            let mut fresh = Command::<Lanes4>::default();
            for i in 0..4 {
                fresh.set_lane(i, &command(k, i));
            }
            let due = lanes.push(
                &fresh,
                <Lanes4 as Real>::Mask::from_fn(|i| update[i]),
                Lanes4(delays),
            );
            for i in 0..4 {
                let expected = scalar[i].push(&command(k, i), update[i], delays[i]);
                assert_eq!(due.get_lane(i), expected, "lane {i} at update {k}");
                if update[i] {
                    pushed[i].push(command(k, i));
                    let d = delays[i] as usize;
                    let n = pushed[i].len();
                    let want = if n > d {
                        pushed[i][n - 1 - d]
                    } else {
                        Command::default()
                    };
                    assert_eq!(expected, want, "lane {i} at update {k}");
                }
            }
        }
        // Slots beyond a lane's delay are never written.
        assert_eq!(lanes.get_lane(1).commands[2], Command::default());
    }
}
