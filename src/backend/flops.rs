//! The step's exact operation count: the generic step run on [`Counting`] values (one lane),
//! from the instance's own setup, counting every add, multiply, divide, square root, compare
//! and select it executes. The counts depend on the path a step takes (contact or not, a
//! condition check or not), so they are averaged over a run of steps.

use crate::model::RobotModel;
use crate::real::counting::{clear_stages, counts, stage_counts, Counting, OpCounts};
use crate::real::Lanewise;
use crate::sim::integrator::{advance_clocks, step, StepLanes};
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sim::{Scratch, Setup, SetupError, SimModel, SimState};
use std::sync::Arc;

/// The operations of a run's steps.
#[derive(Clone, Debug)]
pub struct StepOps {
    /// Steps counted.
    pub steps: u64,
    /// Per step, on average.
    pub per_step: OpCounts,
    /// Per step, on average, by stage of the step.
    pub by_stage: Vec<(&'static str, OpCounts)>,
}

fn per(total: OpCounts, steps: u64) -> OpCounts {
    let per = |x: u64| x / steps.max(1);
    OpCounts {
        add: per(total.add),
        mul: per(total.mul),
        div: per(total.div),
        sqrt: per(total.sqrt),
        other: per(total.other),
        compare_select: per(total.compare_select),
    }
}

/// Operations per step of `kind` on `scenario`, averaged over its first `steps` steps (or its
/// whole run if shorter).
pub fn ops_per_step(
    model: &Arc<RobotModel>,
    scenario: &Scenario,
    kind: ControllerKind,
    steps: u64,
) -> Result<StepOps, SetupError> {
    let setup = Setup::new(model, scenario, kind)?;
    let sim_model: SimModel<Counting> = Lanewise::broadcast(&setup.model);
    let mut state: SimState<Counting> = Lanewise::broadcast(&setup.state);
    let mut metrics = Lanewise::<Counting>::broadcast(&setup.metrics);
    let mut scratch = Scratch::<Counting>::default();
    let mut clocks = vec![setup.clock];
    clear_stages();
    let before = counts();
    let mut done = 0;
    while done < steps && !clocks[0].finished() {
        let lanes = StepLanes::from_clocks(&clocks, sim_model.dt);
        let outcome = step::<_, true>(&sim_model, &mut state, &mut scratch, &mut metrics, &lanes);
        advance_clocks(&mut clocks, &outcome, &sim_model, &state, &lanes);
        done += 1;
    }
    let total = counts() - before;
    let by_stage = stage_counts()
        .into_iter()
        .filter(|(name, _)| *name != "end")
        .map(|(name, c)| (name, per(c, done)))
        .collect();
    clear_stages();
    Ok(StepOps {
        steps: done,
        per_step: per(total, done),
        by_stage,
    })
}
