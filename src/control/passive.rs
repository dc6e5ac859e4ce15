//! Controller "passive": zero joint torques and zero slider force, for free-drift studies and
//! conservation checks (the slider's end stops still act).

use super::Command;

pub fn command() -> Command {
    Command::default()
}
