//! One instance of a sweep: its id, its seed, the controller, the fully resolved scenario, and
//! the swept parameter values that become the row's parameter columns. It sits below the
//! backends, which take instances and return rows, and below the sweeps and studies that make
//! them.

use crate::sim::scenario::{ControllerKind, Scenario};

#[derive(Clone, Debug)]
pub struct Instance {
    /// Row id, 0-based, unique in the sweep.
    pub id: u64,
    /// Seed of this instance's dispersion draws.
    pub seed: u64,
    /// The design point and replicate together: point x replicates + replicate (the same for
    /// every controller).
    pub sample: u64,
    /// Monte Carlo replicate of the design point.
    pub replicate: u64,
    pub controller: ControllerKind,
    /// The scenario with every axis value and dispersion applied.
    pub scenario: Scenario,
    /// (column name, value) of every swept or dispersed parameter, in config order.
    pub parameters: Vec<(String, f64)>,
}

impl Instance {
    /// A single instance of `scenario` under `controller` (no sweep): id 0, seed 0.
    pub fn single(scenario: Scenario, controller: ControllerKind) -> Self {
        Instance {
            id: 0,
            seed: 0,
            sample: 0,
            replicate: 0,
            controller,
            scenario,
            parameters: Vec::new(),
        }
    }

    /// Why this instance cannot run (its parameters make an invalid scenario), if so.
    pub fn invalid_reason(&self) -> Option<String> {
        let errors = self.scenario.validate("", "");
        (!errors.is_empty()).then(|| {
            errors
                .iter()
                .map(|e| format!("{}: {}", e.key.as_deref().unwrap_or("?"), e.message))
                .collect::<Vec<_>>()
                .join("; ")
        })
    }
}
