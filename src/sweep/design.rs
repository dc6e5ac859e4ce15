//! The sampling design: which parameter values each instance gets. Instance `id` is computed
//! from its index alone (grid multi-index, per-point random streams, LHS permutations, Sobol
//! points), so a chunk of instances is made without the others and memory does not grow with
//! the sweep (LHS keeps one permutation of the design points per axis).
//!
//! Instance ids: `id = sample * controllers + controller`, `sample = point * replicates +
//! replicate`; every controller runs on identical parameters and dispersion draws.

use super::config::{
    designed_scenario, steps_f64, Dispersion, Distribution, ReplicateDesign, Sampling, SweepConfig,
};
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
        let design_params = file
            .designs
            .iter()
            .flat_map(|d| d.parameters().map(|(p, _)| p));
        for p in dispersion_params.iter().copied().chain(design_params) {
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
        let mut scenario = designed_scenario(&config.file.designs, controller, &config.base);
        for (p, v) in self.axis_params.iter().zip(self.axis_values(point)) {
            (p.set)(&mut scenario, v);
        }
        let seed = derive(config.file.sweep.seed, PURPOSE_DISPERSION, sample);
        let sweep = &config.file.sweep;
        let corner = match sweep.replicate_design {
            ReplicateDesign::Random => None,
            ReplicateDesign::CornersRandom => {
                replicate_levels(replicate, self.dispersion_params.len(), replicates)
            }
        };
        match corner {
            Some(levels) => disperse_at_levels(
                &mut scenario,
                &self.dispersion_params,
                &config.file.dispersions,
                &levels,
                sweep.corner_sigmas,
            ),
            None => disperse(
                &mut scenario,
                &self.dispersion_params,
                &config.file.dispersions,
                &mut Rng::new(seed),
            ),
        }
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

/// Where a dispersion sits in a replicate of a corners design.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Its lower extreme.
    Low,
    /// The middle of its spread (a normal's mean, the middle of a uniform's range).
    Centre,
    /// Its upper extreme.
    High,
}

/// The levels of replicate `r` of a corners design over `d` dispersions with `replicates`
/// replicates in all, None where the replicate is a random draw. Where the 2^d corners fit
/// in the replicates, replicate r < 2^d is the corner whose bit i says dispersion i is high;
/// else the extremes of each dispersion one at a time, the others at their centre
/// (replicates 2i and 2i + 1: dispersion i low, then high). The replicates after those are
/// random draws.
pub fn replicate_levels(r: u64, d: usize, replicates: u64) -> Option<Vec<Level>> {
    let corners = if d < 63 { 1u64 << d } else { u64::MAX };
    if corners <= replicates {
        (r < corners).then(|| {
            (0..d)
                .map(|i| {
                    if r >> i & 1 == 1 {
                        Level::High
                    } else {
                        Level::Low
                    }
                })
                .collect()
        })
    } else {
        (r < 2 * d as u64).then(|| {
            let i = (r / 2) as usize;
            (0..d)
                .map(|k| match (k == i, r % 2 == 1) {
                    (false, _) => Level::Centre,
                    (true, false) => Level::Low,
                    (true, true) => Level::High,
                })
                .collect()
        })
    }
}

/// How many of `replicates` replicates a corners design over `d` dispersions puts at the
/// extremes: 2^d where that fits, else 2d (see [`replicate_levels`]).
pub fn extreme_replicates(d: usize, replicates: u64) -> u64 {
    let corners = if d < 63 { 1u64 << d } else { u64::MAX };
    if corners <= replicates {
        corners
    } else {
        2 * d as u64
    }
}

/// The offset (or relative change, for a `relative` dispersion) of `d` at `level`: a normal
/// at mean +- `sigmas` std, a uniform at min or max. A bound, where given, clamps the value
/// as it clamps a draw; a normal with both bounds has its extremes at them.
fn level_draw(d: &Dispersion, level: Level, sigmas: f64) -> f64 {
    match d.distribution {
        Distribution::Normal => {
            let s = d.std.unwrap_or(0.0) * sigmas;
            match level {
                Level::Low => d.mean - s,
                Level::Centre => d.mean,
                Level::High => d.mean + s,
            }
        }
        Distribution::Uniform => {
            let (lo, hi) = (d.min.unwrap_or(0.0), d.max.unwrap_or(0.0));
            match level {
                Level::Low => lo,
                Level::Centre => 0.5 * (lo + hi),
                Level::High => hi,
            }
        }
    }
}

/// Set `dispersions` (parameters `params`) of `scenario` at `levels` (one per dispersion),
/// as [`disperse`] would set a draw there. A normal dispersion with bounds has its extremes at
/// the bounds; without, at mean +- `sigmas` std.
pub fn disperse_at_levels(
    scenario: &mut Scenario,
    params: &[&'static Parameter],
    dispersions: &[Dispersion],
    levels: &[Level],
    sigmas: f64,
) {
    for ((p, d), &level) in params.iter().zip(dispersions).zip(levels) {
        let nominal = (p.get)(scenario);
        let apply = |draw: f64| {
            if d.relative {
                nominal * (1.0 + draw)
            } else {
                nominal + draw
            }
        };
        let mut value = apply(level_draw(d, level, sigmas));
        if let Some([lo, hi]) = d.bounds {
            if matches!(d.distribution, Distribution::Normal) {
                value = match level {
                    Level::Low => lo,
                    Level::High => hi,
                    Level::Centre => value,
                };
            }
            value = value.clamp(lo, hi);
        }
        (p.set)(scenario, value);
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

/// An estimate of the sweep's instance-steps in all: the mean steps of up to 1000 instances
/// spread over the sweep, times the instance count.
pub fn total_steps_estimate(config: &SweepConfig) -> f64 {
    let n = config.instances();
    if n == 0 {
        return 0.0;
    }
    let design = Design::new(config);
    let probes = n.min(1000);
    let sum: f64 = (0..probes)
        .map(|i| steps_f64(&design.instance(i * n / probes).scenario))
        .sum();
    sum / probes as f64 * n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_corners_come_first_then_the_extremes_one_at_a_time_where_they_do_not_fit() {
        use Level::*;
        assert_eq!(replicate_levels(0, 2, 4), Some(vec![Low, Low]));
        assert_eq!(replicate_levels(1, 2, 4), Some(vec![High, Low]));
        assert_eq!(replicate_levels(3, 2, 5), Some(vec![High, High]));
        assert_eq!(replicate_levels(4, 2, 5), None, "then random draws");
        // 2^3 = 8 corners do not fit in 7 replicates: 2 x 3 extremes, then one random.
        assert_eq!(replicate_levels(0, 3, 7), Some(vec![Low, Centre, Centre]));
        assert_eq!(replicate_levels(3, 3, 7), Some(vec![Centre, High, Centre]));
        assert_eq!(replicate_levels(5, 3, 7), Some(vec![Centre, Centre, High]));
        assert_eq!(replicate_levels(6, 3, 7), None);
        assert_eq!(extreme_replicates(2, 5), 4);
        assert_eq!(extreme_replicates(3, 7), 6);
        assert_eq!(
            replicate_levels(0, 70, 200),
            Some({
                let mut v = vec![Centre; 70];
                v[0] = Low;
                v
            })
        );
    }
}
