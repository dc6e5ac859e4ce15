//! Design-search algorithms, free of the physics: they propose points in a normalised box and
//! read back numbers. Everything here works in an ask/tell form, so that a whole population is
//! evaluated as one batch (one call of a [`Backend`](crate::backend::Backend) in the
//! optimisation and sensitivity commands), and everything is deterministic in its seed.
//!
//! - [`cmaes`]: one run of CMA-ES after Hansen's tutorial ("The CMA Evolution Strategy: A
//!   Tutorial", arXiv:1604.00772, 2016), with its default parameters (negative recombination
//!   weights included) and its termination criteria.
//! - [`restarts`]: IPOP and BIPOP restarts around [`cmaes`].
//! - [`constraints`]: the documented constraint handling (Deb's feasibility rules).
//! - [`pareto`]: non-dominated sorting and crowding distance; [`nsga2`]: NSGA-II for two (or
//!   more) objectives.
//! - [`sobol_indices`]: the Saltelli design and first-order and total Sobol indices with
//!   bootstrap confidence intervals; [`morris`]: Morris screening, the cheaper option.
//! - [`stats`]: quantiles and the normal quantile function they need.
//!
//! Why these are written here rather than taken from a crate: `cmaes` 0.2.2 (IPOP/BIPOP)
//! evaluates its objective itself, one point per call (`ObjectiveFunction::evaluate(&mut self,
//! x)`, or a rayon map of the same), and keeps its state private, so a population cannot be
//! handed out as one batch, nor can a run be resumed from a history; `argmin` 0.11 has no
//! CMA-ES; `egobox-ego` is Bayesian optimisation, another method. `salib` 0.3.0 has the
//! Saltelli estimators but normalises by the variance of f(A) alone, while SALib 1.6 (the
//! reference the tests compare with) standardises all outputs and divides by the variance of
//! [f(A); f(B)], so the two give different numbers on the same matrices; its dependencies
//! (ndarray, nalgebra 0.33, rustfft, statrs, rand 0.9) are also far larger than the twenty
//! lines of estimator they would replace.

pub mod cmaes;
pub mod constraints;
pub mod morris;
pub mod nsga2;
pub mod pareto;
pub mod restarts;
pub mod sobol_indices;
pub mod stats;
