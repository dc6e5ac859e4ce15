//! One instance of a sweep: its id, its seed, the controller, the fully resolved scenario, and
//! the swept parameter values that become the row's parameter columns.

use crate::sim::scenario::{ControllerKind, Scenario};

#[derive(Clone, Debug)]
pub struct Instance {
    /// Row id, 0-based, unique in the sweep.
    pub id: u64,
    /// Seed of this instance's dispersion draws.
    pub seed: u64,
    pub controller: ControllerKind,
    /// The scenario with every axis value and dispersion applied.
    pub scenario: Scenario,
    /// (column name, value) of every swept or dispersed parameter, in config order.
    pub parameters: Vec<(String, f64)>,
}
