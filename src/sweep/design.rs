//! The sampling design: which parameter values each instance gets. Instance `id` is computed
//! from its index alone (grid multi-index, per-point random streams, LHS permutations, Sobol
//! points), so a chunk of instances is made without the others and memory does not grow with
//! the sweep (LHS keeps one permutation of the design points per axis).
//!
//! Instance ids: `id = sample * controllers + controller`, `sample = point * replicates +
//! replicate`; every controller runs on identical parameters and dispersion draws.

use super::config::{Dispersion, Distribution, Sampling, SweepConfig};
use super::instance::Instance;
use super::params::{self, Parameter};
use super::rng::{derive, Rng};
use super::sobol::Sobol;
use crate::sim::scenario::Scenario;

const PURPOSE_POINT: u64 = 1;
const PURPOSE_LHS: u64 = 2;
const PURPOSE_DISPERSION: u64 = 3;
const PURPOSE_SOBOL: u64 = 4;

pub struct Design<'a> {
    pub config: &'a SweepConfig,
    grid: Vec<Vec<f64>>,
    permutations: Vec<Vec<u32>>,
    sobol: Option<Sobol>,
    axis_params: Vec<&'static Parameter>,
    dispersion_params: Vec<&'static Parameter>,
    /// Parameter columns: axes, then dispersed parameters not already an axis.
    columns: Vec<&'static Parameter>,
}

impl<'a> Design<'a> {
    pub fn new(config: &'a SweepConfig) -> Self {
        let file = &config.file;
        let seed = file.sweep.seed;
        let points = config.points();
        let grid = file.axes.iter().map(|a| a.grid_values()).collect();
        let permutations = if file.sweep.sampling == Sampling::Lhs {
            (0..file.axes.len())
                .map(|a| {
                    let mut rng = Rng::new(derive(seed, PURPOSE_LHS, a as u64));
                    let mut p: Vec<u32> = (0..points as u32).collect();
                    for i in (1..p.len()).rev() {
                        let j = rng.below(i as u64 + 1) as usize;
                        p.swap(i, j);
                    }
                    p
                })
                .collect()
        } else {
            Vec::new()
        };
        let sobol = (file.sweep.sampling == Sampling::Sobol).then(|| {
            let shifts = (0..file.axes.len())
                .map(|d| (derive(seed, PURPOSE_SOBOL, d as u64) >> 32) as u32)
                .collect();
            Sobol::new(file.axes.len(), shifts)
        });
        let axis_params: Vec<_> = file
            .axes
            .iter()
            .map(|a| params::find(&a.parameter).expect("validated"))
            .collect();
        let dispersion_params: Vec<_> = file
            .dispersions
            .iter()
            .map(|d| params::find(&d.parameter).expect("validated"))
            .collect();
        let mut columns = axis_params.clone();
        for p in &dispersion_params {
            if !columns.iter().any(|c| c.path == p.path) {
                columns.push(p);
            }
        }
        Design {
            config,
            grid,
            permutations,
            sobol,
            axis_params,
            dispersion_params,
            columns,
        }
    }

    /// Total number of instances.
    pub fn len(&self) -> u64 {
        self.config.instances()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The parameter columns of every row, in order.
    pub fn columns(&self) -> &[&'static Parameter] {
        &self.columns
    }

    /// The design values of the axes that are also dispersed, for instance `instance`: one
    /// column `PATH_nominal` each (name, unit, value), after the parameter columns, so that rows
    /// group by design point (the parameter's own column holds the dispersed value). Empty
    /// where no axis is dispersed: the table is as it was.
    pub fn nominal_columns(&self, instance: &Instance) -> Vec<(String, &'static str, f64)> {
        let dispersed: Vec<usize> = (0..self.axis_params.len())
            .filter(|&a| {
                self.dispersion_params
                    .iter()
                    .any(|d| d.path == self.axis_params[a].path)
            })
            .collect();
        if dispersed.is_empty() {
            return Vec::new();
        }
        let point = instance.sample / self.config.file.sweep.replicates.max(1);
        let values = self.axis_values(point);
        dispersed
            .into_iter()
            .map(|a| {
                let p = self.axis_params[a];
                (format!("{}_nominal", p.path), p.unit, values[a])
            })
            .collect()
    }

    /// Unit coordinates (or grid values) of design point `point` on each axis.
    fn axis_values(&self, point: u64) -> Vec<f64> {
        let file = &self.config.file;
        let seed = file.sweep.seed;
        let n = self.config.points();
        match file.sweep.sampling {
            Sampling::Grid => {
                let mut rest = point;
                let mut out = vec![0.0; self.grid.len()];
                for (a, values) in self.grid.iter().enumerate().rev() {
                    let len = values.len() as u64;
                    out[a] = values[(rest % len) as usize];
                    rest /= len;
                }
                out
            }
            Sampling::Random => {
                let mut rng = Rng::new(derive(seed, PURPOSE_POINT, point));
                file.axes.iter().map(|a| a.at_unit(rng.uniform())).collect()
            }
            Sampling::Lhs => {
                let mut rng = Rng::new(derive(seed, PURPOSE_POINT, point));
                file.axes
                    .iter()
                    .enumerate()
                    .map(|(a, axis)| {
                        let stratum = self.permutations[a][point as usize] as f64;
                        axis.at_unit((stratum + rng.uniform()) / n as f64)
                    })
                    .collect()
            }
            Sampling::Sobol => {
                let sobol = self.sobol.as_ref().expect("sobol design");
                file.axes
                    .iter()
                    .enumerate()
                    .map(|(a, axis)| axis.at_unit(sobol.point(point, a)))
                    .collect()
            }
        }
    }

    /// Instance `id` (0 <= id < len()).
    pub fn instance(&self, id: u64) -> Instance {
        let config = self.config;
        let n_controllers = config.controllers.len() as u64;
        let replicates = config.file.sweep.replicates;
        let sample = id / n_controllers;
        let controller = config.controllers[(id % n_controllers) as usize];
        let point = sample / replicates;
        let replicate = sample % replicates;
        let mut scenario = config.base.clone();
        for (p, v) in self.axis_params.iter().zip(self.axis_values(point)) {
            (p.set)(&mut scenario, v);
        }
        let seed = derive(config.file.sweep.seed, PURPOSE_DISPERSION, sample);
        let mut rng = Rng::new(seed);
        disperse(
            &mut scenario,
            &self.dispersion_params,
            &config.file.dispersions,
            &mut rng,
        );
        let parameters = self
            .columns
            .iter()
            .map(|p| (p.path.to_string(), (p.get)(&scenario)))
            .collect();
        Instance {
            id,
            seed,
            sample,
            replicate,
            controller,
            scenario,
            parameters,
        }
    }
}

/// Apply `dispersions` (with their parameters `params`, in the same order) to `scenario`,
/// drawing from `rng`: each value is redrawn up to 64 times while outside its bounds, then
/// clamped. The same `rng` state gives the same draws, which is what makes replicate r of
/// every design point (or candidate) see the same dispersion (common random numbers).
pub fn disperse(
    scenario: &mut Scenario,
    params: &[&'static Parameter],
    dispersions: &[Dispersion],
    rng: &mut Rng,
) {
    for (p, d) in params.iter().zip(dispersions) {
        let nominal = (p.get)(scenario);
        let mut value = f64::NAN;
        for _ in 0..64 {
            let draw = match d.distribution {
                Distribution::Normal => d.mean + d.std.unwrap_or(0.0) * rng.normal(),
                Distribution::Uniform => {
                    let (lo, hi) = (d.min.unwrap_or(0.0), d.max.unwrap_or(0.0));
                    lo + (hi - lo) * rng.uniform()
                }
            };
            value = if d.relative {
                nominal * (1.0 + draw)
            } else {
                nominal + draw
            };
            match d.bounds {
                Some([lo, hi]) if value < lo || value > hi => continue,
                _ => break,
            }
        }
        if let Some([lo, hi]) = d.bounds {
            value = value.clamp(lo, hi);
        }
        (p.set)(scenario, value);
    }
}
