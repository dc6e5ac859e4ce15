//! The step's exact operation count: the generic step run on [`Counting`] values (one lane),
//! from the instance's own setup, counting every add, multiply, divide, square root, compare
//! and select it executes. The counts depend on the path a step takes (contact or not, a
//! condition check or not), so they are averaged over a run of steps.

use crate::model::RobotModel;
use crate::real::counting::{counts, Counting, OpCounts};
use crate::real::Lanewise;
use crate::sim::integrator::{advance_clocks, step, StepLanes};
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sim::{Scratch, Setup, SetupError, SimModel, SimState};
use std::sync::Arc;

/// Operations per step of `kind` on `scenario`, averaged over its first `steps` steps (or its
/// whole run if shorter), with the number of steps counted.
pub fn ops_per_step(
    model: &Arc<RobotModel>,
    scenario: &Scenario,
    kind: ControllerKind,
    steps: u64,
) -> Result<(OpCounts, u64), SetupError> {
    let setup = Setup::new(model, scenario, kind)?;
    let sim_model: SimModel<Counting> = Lanewise::broadcast(&setup.model);
    let mut state: SimState<Counting> = Lanewise::broadcast(&setup.state);
    let mut metrics = Lanewise::<Counting>::broadcast(&setup.metrics);
    let mut scratch = Scratch::<Counting>::default();
    let mut clocks = vec![setup.clock];
    let before = counts();
    let mut done = 0;
    while done < steps && !clocks[0].finished() {
        let lanes = StepLanes::from_clocks(&clocks, sim_model.dt);
        let outcome = step(&sim_model, &mut state, &mut scratch, &mut metrics, &lanes);
        advance_clocks(&mut clocks, &outcome, &sim_model, &state, &lanes);
        done += 1;
    }
    let total = counts() - before;
    let per = |x: u64| x / done.max(1);
    Ok((
        OpCounts {
            add: per(total.add),
            mul: per(total.mul),
            div: per(total.div),
            sqrt: per(total.sqrt),
            other: per(total.other),
            compare_select: per(total.compare_select),
        },
        done,
    ))
}
