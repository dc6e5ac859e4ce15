//! ffsweep: batch simulation of a free-floating space manipulator capturing a free-floating
//! target, to map how controller and mission parameters drive joint loads and the disturbance
//! of the satellite base. See README.md and the specification the physics follows.

// The numeric kernels index fixed-size arrays by explicit loop counters on purpose: they are
// written to be mirrored line for line by the WGSL kernels, which have no iterators.
#![allow(clippy::needless_range_loop)]

pub mod backend;
pub mod bench;
pub mod cli;
pub mod control;
pub mod docs;
pub mod dynamics;
pub mod error;
pub mod hash;
pub mod inputs;
pub mod instance;
pub mod model;
pub mod output;
pub mod real;
pub mod run;
pub mod search;
pub mod sim;
pub mod study;
pub mod sweep;
