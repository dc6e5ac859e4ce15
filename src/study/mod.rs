//! Design studies on the physics: `ffsweep optimize` (each controller's parameters optimised
//! over dispersed replicates, with constraints, one generation per batch on a backend) and
//! `ffsweep sensitivity` (Sobol indices or Morris screening of metrics over factors). They sit
//! beside the sweep engine: they make instances, run them on the same
//! [`Backend`](crate::backend::Backend), read metric rows, and store them in the same chunked,
//! resumable, verified way ([`store`]); the algorithms themselves are in [`crate::search`].

pub mod config;
pub mod evaluate;
pub mod optimize;
pub mod report;
pub mod sensitivity;
pub mod store;

use crate::backend::gpu::BackendChoice;
use crate::error::Error;
use crate::inputs::load_model;
use crate::sim::scenario::Scenario;
use crate::sweep::job::{default_out, make_backend};
use crate::sweep::limits;
use std::path::PathBuf;
use std::sync::Arc;

/// Options of one `ffsweep optimize` or `ffsweep sensitivity`.
#[derive(Clone, Debug)]
pub struct StudyRequest {
    pub config: PathBuf,
    /// Results folder (default: results/NAME).
    pub out: Option<PathBuf>,
    /// Worker threads of the CPU backend (0: one per core).
    pub threads: usize,
    /// Evaluations per controller (optimize only; None: the config's `budget`).
    pub budget: Option<u64>,
    /// Remove what the engine wrote into the folder and start over.
    pub restart: bool,
    pub backend: BackendChoice,
    pub adapter: Option<String>,
    /// Show progress on stderr.
    pub progress: bool,
}

impl StudyRequest {
    /// A request for `config` with every option at its default (CPU backend, all cores).
    pub fn new(config: impl Into<PathBuf>) -> StudyRequest {
        StudyRequest {
            config: config.into(),
            out: None,
            threads: 0,
            budget: None,
            restart: false,
            backend: BackendChoice::Cpu,
            adapter: None,
            progress: false,
        }
    }
}

/// What a study command did.
#[derive(Clone, Debug)]
pub struct StudyOutcome {
    pub out: PathBuf,
    /// The text of summary.md.
    pub summary: String,
    /// Notices for the user (a rebuilt manifest, a backend fallback, ...), also printed.
    pub notices: Vec<String>,
}

/// The resolved base scenario of a study as TOML (what `base_scenario.toml` holds).
pub fn resolved_base_toml(name: &str, base: &Scenario) -> String {
    let body = crate::sweep::config::resolved_toml(base);
    format!(
        "# The base scenario of study `{name}` as it ran: overrides applied, every value written out.\n# Scenario hash {:016x}.\n\n{body}",
        crate::sweep::manifest::fnv1a(&[body.as_bytes()])
    )
}

/// `ffsweep optimize`: load and validate the config, run (or resume) it into its folder,
/// write its outputs.
pub fn run_optimize(req: &StudyRequest) -> Result<StudyOutcome, Error> {
    if req.budget == Some(0) {
        return Err(Error::input(
            "--budget",
            None,
            "expected at least 1 evaluation, got 0",
        ));
    }
    limits::check_threads(req.threads)?;
    let config = config::OptimizeConfig::load(&req.config, &crate::sweep::load::model_facts)?;
    let o = &config.file.optimize;
    let controllers = config.studies.len() as u64;
    let budget = req.budget.unwrap_or(o.budget);
    let instances = budget
        .saturating_mul(o.replicates)
        .saturating_mul(controllers);
    if instances > crate::sweep::config::MAX_INSTANCES {
        return Err(Error::input(
            "--budget",
            None,
            format!(
                "{budget} evaluations x {} replicates x {controllers} controllers is {instances} instances; expected at most {:.0e}",
                o.replicates,
                crate::sweep::config::MAX_INSTANCES as f64
            ),
        ));
    }
    // One generation in flight, and the history: about 1 KB per evaluation.
    let population = if o.population > 0 {
        o.population as u64
    } else {
        40
    };
    limits::check_memory(
        &req.config.display().to_string(),
        limits::study_memory_estimate(
            population.min(budget) * o.replicates * controllers,
            budget.saturating_mul(controllers).saturating_mul(1 << 10),
        ),
    )?;
    let (model, urdf_text) = load_model(&config.base.robot.urdf, &config.urdf_source)?;
    let model = Arc::new(model);
    crate::sweep::load::probe_setup(
        &req.config,
        &config.text,
        &config.base,
        &config.controllers(),
        &model,
    )?;
    let out = default_out(req.out.as_deref(), &config.name);
    let (backend, notice) = make_backend(req.backend, req.threads, req.adapter.as_deref())?;
    let store = optimize::store_for(&config, &urdf_text, &out, req.restart)?;
    let notices: Vec<String> = notice.into_iter().chain(store.notice()).collect();
    eprintln!(
        "optimize {}: {} on {}, controllers {}, {} replicates per candidate, budget {} evaluations each",
        config.name,
        config.algorithm.name(),
        backend.backend().name(),
        config
            .controllers()
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(", "),
        config.file.optimize.replicates,
        req.budget.unwrap_or(config.file.optimize.budget)
    );
    for n in &notices {
        eprintln!("notice: {n}");
    }
    let outcome = optimize::optimize(
        &config,
        &model,
        backend.backend(),
        &store,
        &optimize::OptimizeOptions {
            budget: req.budget,
            progress: req.progress,
        },
    )?;
    let summary = report::write_outputs(&config, &outcome, &store)?;
    Ok(StudyOutcome {
        out,
        summary,
        notices,
    })
}

/// `ffsweep sensitivity`: load and validate the config, run (or resume) its design into its
/// folder, write its outputs.
pub fn run_sensitivity(req: &StudyRequest) -> Result<StudyOutcome, Error> {
    limits::check_threads(req.threads)?;
    let config = config::SensitivityConfig::load(&req.config, &crate::sweep::load::model_facts)?;
    // One chunk in flight, and every instance's metrics kept for the indices (with the
    // bootstrap's copies).
    let kept_per_instance = 8 * 4 * (config.file.sensitivity.metrics.len() as u64 + 1);
    limits::check_memory(
        &req.config.display().to_string(),
        limits::study_memory_estimate(
            config.file.sensitivity.chunk_size,
            sensitivity::instance_count(&config).saturating_mul(kept_per_instance),
        ),
    )?;
    let (model, urdf_text) = load_model(&config.base.robot.urdf, &config.urdf_source)?;
    let model = Arc::new(model);
    crate::sweep::load::probe_setup(
        &req.config,
        &config.text,
        &config.base,
        &config.controllers,
        &model,
    )?;
    let out = default_out(req.out.as_deref(), &config.name);
    let (backend, notice) = make_backend(req.backend, req.threads, req.adapter.as_deref())?;
    let store = sensitivity::store_for(&config, &urdf_text, &out, req.restart)?;
    let notices: Vec<String> = notice.into_iter().chain(store.notice()).collect();
    eprintln!(
        "sensitivity {}: {} instances on {}",
        config.name,
        sensitivity::instance_count(&config),
        backend.backend().name()
    );
    for n in &notices {
        eprintln!("notice: {n}");
    }
    let options = sensitivity::SensitivityOptions {
        progress: req.progress,
    };
    let stats = sensitivity::run(&config, &model, backend.backend(), &store, &options)?;
    let summary = sensitivity::write_outputs(&config, &store, &stats)?;
    Ok(StudyOutcome {
        out,
        summary,
        notices,
    })
}
