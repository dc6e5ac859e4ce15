//! Controller "passive": zero joint torques and zero slider force, for free-drift studies and
//! conservation checks (the slider's end stops still act).

use super::{Command, ControlInput, ControlParams, ControllerMemory};
use crate::real::Real;

/// Zero explicit forces and zero gains in every lane.
#[inline(always)]
pub fn command<S: Real>(
    _params: &ControlParams<S>,
    _input: &ControlInput<S>,
    _memory: &mut ControllerMemory<S>,
    _lanes: S::Mask,
) -> Command<S> {
    Command::default()
}
