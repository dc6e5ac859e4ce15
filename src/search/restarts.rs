//! Restarts around [`CmaEs`]: IPOP (Auger and Hansen, CEC 2005: each restart doubles the
//! population) and BIPOP (Hansen, GECCO 2009 BBOB workshop: restarts alternate between the
//! doubling "large" regime and a "small" regime of random small populations and step sizes,
//! whichever has used fewer evaluations so far). A run ends by the termination criteria of
//! [`CmaEs`]; the next one starts from a uniformly random point of the restart region (the
//! first from the given start point).
//!
//! Still ask/tell, and deterministic in the seed: run k draws from its own stream
//! `derive(seed, 1, k)` and the restart decisions from `derive(seed, 2, k)`, so replaying the
//! rankings of a stored history rebuilds the same state.

use super::cmaes::{default_population, CmaEs, Termination, Tolerances};
use crate::sweep::rng::{derive, Rng};

/// Which restarts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Restarts {
    /// One run.
    None,
    /// Doubling populations.
    #[default]
    Ipop,
    /// Large and small regimes.
    Bipop,
}

/// One finished run, for the report.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRecord {
    pub run: u32,
    pub population: usize,
    pub sigma0: f64,
    pub generations: u64,
    pub evaluations: u64,
    pub termination: Termination,
}

/// CMA-ES with restarts.
#[derive(Clone, Debug)]
pub struct RestartCmaEs {
    strategy: Restarts,
    start: Vec<f64>,
    /// Lower and upper corner of the region restart means are drawn from.
    region: (Vec<f64>, Vec<f64>),
    sigma0: f64,
    default_lambda: usize,
    seed: u64,
    tolerances: Tolerances,
    max_runs: u32,
    current: CmaEs,
    run: u32,
    /// Current run's population and initial step size.
    run_lambda: usize,
    run_sigma0: f64,
    /// BIPOP: the large regime's doubling count and the budgets used by each regime.
    large_doublings: u32,
    large_budget: u64,
    small_budget: u64,
    current_is_small: bool,
    finished: Vec<RunRecord>,
}

impl RestartCmaEs {
    /// Restarts from `start` with step `sigma0` and base population `lambda` (0: the
    /// default), restart means drawn uniformly in `region` = (lower, upper corner).
    pub fn new(
        strategy: Restarts,
        start: &[f64],
        region: (Vec<f64>, Vec<f64>),
        sigma0: f64,
        lambda: usize,
        seed: u64,
        tolerances: Tolerances,
    ) -> Self {
        let default_lambda = if lambda == 0 {
            default_population(start.len())
        } else {
            lambda
        };
        let current = CmaEs::new(start, sigma0, default_lambda, derive(seed, 1, 0))
            .with_tolerances(tolerances.clone());
        RestartCmaEs {
            strategy,
            start: start.to_vec(),
            region,
            sigma0,
            default_lambda,
            seed,
            tolerances,
            max_runs: 1000,
            current,
            run: 0,
            run_lambda: default_lambda,
            run_sigma0: sigma0,
            large_doublings: 0,
            large_budget: 0,
            small_budget: 0,
            current_is_small: false,
            finished: Vec::new(),
        }
    }

    /// The population of the next generation.
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        self.current.ask()
    }

    /// The size of the next population (without drawing it).
    pub fn population(&self) -> usize {
        self.current.population()
    }

    /// The run (0-based) that asked the current population.
    pub fn run(&self) -> u32 {
        self.run
    }

    pub fn finished_runs(&self) -> &[RunRecord] {
        &self.finished
    }

    /// True once no further run may start (strategy `None` after its one run, or the run cap).
    pub fn exhausted(&self) -> bool {
        self.current.stopped().is_some()
    }

    /// The state of the current run.
    pub fn current(&self) -> &CmaEs {
        &self.current
    }

    /// Tell the ranking (see [`CmaEs::tell`]); starts the next run when this one has stopped.
    pub fn tell(&mut self, order: &[usize], values: &[f64]) {
        self.current.tell(order, values);
        let Some(reason) = self.current.stopped() else {
            return;
        };
        self.finished.push(RunRecord {
            run: self.run,
            population: self.run_lambda,
            sigma0: self.run_sigma0,
            generations: self.current.generation(),
            evaluations: self.current.evaluations(),
            termination: reason,
        });
        if self.current_is_small {
            self.small_budget += self.current.evaluations();
        } else {
            self.large_budget += self.current.evaluations();
        }
        if self.strategy == Restarts::None || self.run + 1 >= self.max_runs {
            return; // `exhausted` stays true
        }
        self.run += 1;
        let mut rng = Rng::new(derive(self.seed, 2, self.run as u64));
        let (lambda, sigma0, small) = match self.strategy {
            Restarts::None => unreachable!(),
            Restarts::Ipop => (self.default_lambda << self.run.min(20), self.sigma0, false),
            Restarts::Bipop => {
                // The first restart is always large; then the regime with the smaller budget.
                if self.run == 1 || self.small_budget >= self.large_budget {
                    self.large_doublings += 1;
                    (
                        self.default_lambda << self.large_doublings.min(20),
                        self.sigma0,
                        false,
                    )
                } else {
                    let u: f64 = rng.uniform();
                    let v: f64 = rng.uniform();
                    let large = (self.default_lambda << self.large_doublings.min(20)) as f64;
                    let ratio = 0.5 * large / self.default_lambda as f64;
                    let lambda =
                        ((self.default_lambda as f64) * ratio.powf(u * u)).floor() as usize;
                    (
                        lambda.max(self.default_lambda),
                        self.sigma0 * 10f64.powf(-2.0 * v),
                        true,
                    )
                }
            }
        };
        let (lo, hi) = &self.region;
        let mean: Vec<f64> = (0..self.start.len())
            .map(|i| lo[i] + (hi[i] - lo[i]) * rng.uniform())
            .collect();
        self.current = CmaEs::new(&mean, sigma0, lambda, derive(self.seed, 1, self.run as u64))
            .with_tolerances(self.tolerances.clone());
        self.run_lambda = lambda;
        self.run_sigma0 = sigma0;
        self.current_is_small = small;
    }
}
