//! The integration tests, one binary: each module is the tests of one part (`cargo test
//! --release --test suite -- gpu_stages::` runs one module). One binary links the library once,
//! where a binary per file linked it (with polars and wgpu) 38 times.

// Index loops read as the math does in the stage and sensitivity tests.
#![allow(clippy::needless_range_loop)]

pub mod common;

mod capture;
mod capture_frames;
mod cli;
mod configs;
mod conservation;
mod controllers;
mod convergence;
mod derived_metrics;
mod doc_examples;
mod doc_links;
mod dynamics_vs_pinocchio;
mod figures_svg;
mod gpu_equivalence;
mod gpu_kernel;
mod gpu_options_equivalence;
mod gpu_portability;
mod gpu_shaders;
mod gpu_stages;
mod heatmap_features;
mod integrity;
mod lanes;
mod limits;
mod optimize;
mod parquet_clients;
mod readme_commands;
mod reliability;
mod robot_params;
mod running;
mod search_cmaes;
mod search_nsga2;
mod search_sensitivity;
mod sensitivity;
mod shards;
mod shipped_rows;
mod slurm;
mod slurm_scripts;
mod study_integrity;
mod sweep_errors;
mod sweep_figures;
mod sweep_pipeline;
mod sweep_sampling;
mod sweep_trends;
