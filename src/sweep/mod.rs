//! Sweeps: a base scenario plus axes over parameters named by dotted paths, sampled on a grid,
//! at random, by Latin hypercube or Sobol, with Monte Carlo dispersions on top; run in chunks
//! on a backend and streamed to disk.

pub mod chunk;
pub mod config;
pub mod design;
pub mod figures;
pub mod heatmaps;
pub mod instance;
pub mod job;
pub mod limits;
pub mod load;
pub mod lock;
pub mod manifest;
pub mod merge;
pub mod naming;
pub mod params;
pub mod reservoir;
pub mod rng;
pub mod runner;
pub mod shard;
pub mod slurm;
pub mod sobol;
