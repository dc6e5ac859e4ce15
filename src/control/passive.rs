//! Controller "passive": zero joint torques and zero slider force, for free-drift studies and
//! conservation checks (the slider's end stops still act).

use super::Command;
use crate::real::Real;

#[inline(always)]
pub fn command<S: Real>() -> Command<S> {
    Command::default()
}
