//! `ffsweep check`: the same instances on the GPU and the CPU backend, compared metric by metric
//! against the precision budget of SPEC section 9.
//!
//! Budget: each metric's, declared with it in [`crate::sim::metric_catalogue`] (peak joint
//! torques, peak slider force, peak contact force and contact time within 1 %; final base rates
//! and velocities within 2 %; ...). Each comparison is |gpu - cpu| / max(|cpu|, floor)
//! with the floor 1e-4 of the largest |cpu| value of that family over the compared instances
//! (all joints' peak torques together, all base-rate components together, all base-velocity
//! components together). Statuses must agree; metrics are compared on the instances that ran to
//! their end (ok or stroke_limit) on both.

use super::{GpuBackend, DEVIATIONS};
use crate::backend::cpu::CpuBackend;
use crate::backend::Backend;
use crate::instance::Instance;
use crate::model::RobotModel;
use crate::sim::metrics::{RunMetrics, Status};
use std::fmt;
use std::sync::Arc;
use std::time::Instant;

use crate::sim::metric_catalogue::gpu_families;
pub use crate::sim::metric_catalogue::FLOOR;

/// One metric (family) of the comparison.
#[derive(Clone, Debug)]
pub struct MetricCheck {
    pub name: String,
    /// Largest allowed relative difference (None: reported, not judged).
    pub budget: Option<f64>,
    /// The absolute floor of the denominator.
    pub floor: f64,
    /// Largest relative difference over the compared instances.
    pub worst: f64,
    /// Where it occurred: instance id, component, GPU and CPU values.
    pub worst_at: Option<(u64, String, f64, f64)>,
}

impl MetricCheck {
    pub fn passed(&self) -> bool {
        self.budget.is_none_or(|b| self.worst <= b)
    }
}

/// The result of a check.
#[derive(Clone, Debug)]
pub struct CheckReport {
    pub gpu: String,
    pub cpu: String,
    pub instances: usize,
    /// Instances whose metrics were compared (ran to the end on both).
    pub compared: usize,
    /// (instance id, GPU status, CPU status) where they differ.
    pub status_mismatches: Vec<(u64, Status, Status)>,
    /// Instances per status (CPU).
    pub statuses: Vec<(Status, usize)>,
    pub metrics: Vec<MetricCheck>,
    pub fallback_chunks: usize,
    pub gpu_seconds: f64,
    pub cpu_seconds: f64,
}

impl CheckReport {
    /// Statuses agree and every budgeted metric is within its budget.
    pub fn passed(&self) -> bool {
        self.status_mismatches.is_empty() && self.metrics.iter().all(MetricCheck::passed)
    }

    pub fn metric(&self, name: &str) -> Option<&MetricCheck> {
        self.metrics.iter().find(|m| m.name == name)
    }
}

/// Relative difference with a floor; NaN on both sides is no difference.
pub fn relative_difference(gpu: f64, cpu: f64, floor: f64) -> f64 {
    if gpu.is_nan() && cpu.is_nan() {
        return 0.0;
    }
    if gpu == cpu {
        return 0.0;
    }
    let d = (gpu - cpu).abs() / cpu.abs().max(floor);
    if d.is_nan() {
        f64::INFINITY
    } else {
        d
    }
}

/// Compare rows of the same instances from the two backends.
pub fn compare(
    instances: &[Instance],
    gpu_rows: &[RunMetrics],
    cpu_rows: &[RunMetrics],
    n_revolute: usize,
) -> CheckReport {
    let mut status_mismatches = Vec::new();
    let mut compared = Vec::new();
    let mut statuses: Vec<(Status, usize)> = Vec::new();
    for ((inst, g), c) in instances.iter().zip(gpu_rows).zip(cpu_rows) {
        match statuses.iter_mut().find(|(s, _)| *s == c.status) {
            Some((_, n)) => *n += 1,
            None => statuses.push((c.status, 1)),
        }
        if g.status != c.status {
            status_mismatches.push((inst.id, g.status, c.status));
        } else if matches!(c.status, Status::Ok | Status::StrokeLimit) {
            compared.push((inst.id, g, c));
        }
    }
    statuses.sort();
    let mut metrics = Vec::new();
    for family in gpu_families() {
        let extract = |m: &RunMetrics, n: usize| family.values(m, n);
        let largest = compared
            .iter()
            .flat_map(|(_, _, c)| extract(c, n_revolute))
            .map(|(_, v)| v.abs())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let floor = FLOOR * largest;
        let mut worst = 0.0;
        let mut worst_at = None;
        for (id, g, c) in &compared {
            for ((label, gv), (_, cv)) in extract(g, n_revolute)
                .into_iter()
                .zip(extract(c, n_revolute))
            {
                let d = relative_difference(gv, cv, floor);
                if d > worst || worst_at.is_none() {
                    worst = d.max(worst);
                    worst_at = Some((*id, label, gv, cv));
                }
            }
        }
        metrics.push(MetricCheck {
            name: family.name.to_string(),
            budget: family.budget,
            floor,
            worst,
            worst_at,
        });
    }
    CheckReport {
        gpu: String::new(),
        cpu: String::new(),
        instances: instances.len(),
        compared: compared.len(),
        status_mismatches,
        statuses,
        metrics,
        fallback_chunks: 0,
        gpu_seconds: 0.0,
        cpu_seconds: 0.0,
    }
}

/// The budgeted comparison of [`compare`] where the f64 path is itself sensitive: per instance
/// and metric, the GPU's relative difference is allowed up to the larger of the budget and
/// `factor` times the largest difference between the CPU's rows and its rows under small
/// perturbations of the inputs (`perturbed`: the same instances with an input changed by about
/// one f32 rounding). Noise fed back through quantisers, saturating actuators and explicit rate
/// loops can amplify an f32-sized difference of the state past the budget on the f64 path
/// alone; this tells that apart from a defect of the kernel.
#[derive(Clone, Debug)]
pub struct SensitivityCheck {
    /// Per budgeted family: its name, the largest ratio of the GPU's difference to what is
    /// allowed there (<= 1 passes), and where (instance id, component).
    pub families: Vec<FamilySensitivity>,
    /// (instance, component) pairs where the CPU's own sensitivity, not the budget, set the
    /// allowance.
    pub widened: usize,
    /// (instance, component) pairs judged.
    pub judged: usize,
    /// Every (instance id, component, ratio) over its allowance, worst first.
    pub over: Vec<(u64, String, f64)>,
    /// Instances that ran on both paths with one status but not judged, because under some
    /// perturbation the f64 path's status differs.
    pub status_sensitive: Vec<u64>,
}

impl SensitivityCheck {
    pub fn passed(&self) -> bool {
        self.families.iter().all(|(_, r, _)| *r <= 1.0)
    }
}

impl std::fmt::Display for SensitivityCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} of {} values judged against the f64 path's own sensitivity rather than the budget",
            self.widened, self.judged
        )?;
        writeln!(f, "| metric | worst difference / allowance | at |")?;
        writeln!(f, "|---|---:|---|")?;
        for (name, ratio, at) in &self.families {
            let at = at
                .as_ref()
                .map_or(String::new(), |(id, c)| format!("{id} {c}"));
            writeln!(f, "| {name} | {ratio:.3} | {at} |")?;
        }
        for (id, component, ratio) in &self.over {
            writeln!(
                f,
                "over its allowance: instance {id} {component}: {ratio:.3}"
            )?;
        }
        if !self.status_sensitive.is_empty() {
            writeln!(
                f,
                "not judged (the f64 path's status changes under a perturbation): {:?}",
                self.status_sensitive
            )?;
        }
        Ok(())
    }
}

/// One family of a [`SensitivityCheck`]: its name, the largest ratio of the GPU's difference to
/// its allowance, and where (instance id, component).
pub type FamilySensitivity = (String, f64, Option<(u64, String)>);

/// See [`SensitivityCheck`]. Instances whose status differs between any two sets of rows, or
/// that stopped early, are left out (the status comparison is [`compare`]'s).
pub fn compare_with_sensitivity(
    instances: &[Instance],
    gpu_rows: &[RunMetrics],
    cpu_rows: &[RunMetrics],
    perturbed: &[Vec<RunMetrics>],
    n_revolute: usize,
    factor: f64,
) -> SensitivityCheck {
    let ran = |m: &RunMetrics| matches!(m.status, Status::Ok | Status::StrokeLimit);
    let agreed = |i: &usize| ran(&cpu_rows[*i]) && gpu_rows[*i].status == cpu_rows[*i].status;
    let (kept, sensitive): (Vec<usize>, Vec<usize>) = (0..instances.len())
        .filter(agreed)
        .partition(|&i| perturbed.iter().all(|p| p[i].status == cpu_rows[i].status));
    let mut over = Vec::new();
    let mut families_out = Vec::new();
    let (mut widened, mut judged) = (0, 0);
    for family in gpu_families() {
        let Some(budget) = family.budget else {
            continue;
        };
        let name = family.name;
        let extract = |m: &RunMetrics, n: usize| family.values(m, n);
        let largest = kept
            .iter()
            .flat_map(|&i| extract(&cpu_rows[i], n_revolute))
            .map(|(_, v)| v.abs())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let floor = FLOOR * largest;
        let mut worst = 0.0;
        let mut worst_at = None;
        for &i in &kept {
            let c = extract(&cpu_rows[i], n_revolute);
            let g = extract(&gpu_rows[i], n_revolute);
            for (k, ((label, cv), (_, gv))) in c.iter().zip(&g).enumerate() {
                let own = perturbed
                    .iter()
                    .map(|p| relative_difference(extract(&p[i], n_revolute)[k].1, *cv, floor))
                    .fold(0.0, f64::max);
                let allowed = budget.max(factor * own);
                judged += 1;
                widened += (allowed > budget) as usize;
                let ratio = relative_difference(*gv, *cv, floor) / allowed;
                if ratio > 1.0 {
                    over.push((instances[i].id, format!("{name} {label}"), ratio));
                }
                if ratio > worst || worst_at.is_none() {
                    worst = ratio.max(worst);
                    worst_at = Some((instances[i].id, label.clone()));
                }
            }
        }
        families_out.push((name.to_string(), worst, worst_at));
    }
    over.sort_by(|a, b| b.2.total_cmp(&a.2));
    SensitivityCheck {
        families: families_out,
        widened,
        judged,
        over,
        status_sensitive: sensitive.iter().map(|&i| instances[i].id).collect(),
    }
}

/// Run `instances` on both backends and compare them.
pub fn check(
    model: &Arc<RobotModel>,
    instances: &[Instance],
    gpu: &GpuBackend,
    cpu: &CpuBackend,
) -> CheckReport {
    // The kernel's compile for this model is not part of the timing (a failure shows below as a
    // fallback).
    let _ = gpu.pipeline(model.n_revolute);
    let before = gpu.fallback_chunks();
    let start = Instant::now();
    let gpu_rows = gpu.run(model, instances);
    let gpu_seconds = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let cpu_rows = cpu.run(model, instances);
    let cpu_seconds = start.elapsed().as_secs_f64();
    let mut report = compare(instances, &gpu_rows, &cpu_rows, model.n_revolute);
    report.gpu = gpu.name();
    report.cpu = cpu.name();
    report.fallback_chunks = gpu.fallback_chunks() - before;
    report.gpu_seconds = gpu_seconds;
    report.cpu_seconds = cpu_seconds;
    report
}

fn sci(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x:.3e}")
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "GPU check: {} instances on {} ({:.2} s) against {} ({:.2} s)",
            self.instances, self.gpu, self.gpu_seconds, self.cpu, self.cpu_seconds
        )?;
        let statuses: Vec<String> = self
            .statuses
            .iter()
            .map(|(s, n)| format!("{} {}", n, s.name()))
            .collect();
        writeln!(f, "CPU statuses: {}", statuses.join(", "))?;
        if self.status_mismatches.is_empty() {
            writeln!(f, "statuses: all {} agree", self.instances)?;
        } else {
            writeln!(f, "statuses: {} differ:", self.status_mismatches.len())?;
            for (id, g, c) in &self.status_mismatches {
                writeln!(f, "  instance {id}: gpu {}, cpu {}", g.name(), c.name())?;
            }
        }
        if self.fallback_chunks > 0 {
            writeln!(
                f,
                "note: {} chunk(s) failed on the GPU and were rerun on the CPU: those rows are CPU rows",
                self.fallback_chunks
            )?;
        }
        writeln!(
            f,
            "metrics on the {} instances that ran to their end on both (relative difference |gpu - cpu| / max(|cpu|, floor)):",
            self.compared
        )?;
        writeln!(
            f,
            "| metric | budget | floor | worst | at instance | gpu | cpu | |"
        )?;
        writeln!(f, "|---|---:|---:|---:|---|---:|---:|---|")?;
        for m in &self.metrics {
            let (at, g, c) = match &m.worst_at {
                Some((id, label, g, c)) => (
                    if label.is_empty() {
                        format!("{id}")
                    } else {
                        format!("{id} ({label})")
                    },
                    sci(*g),
                    sci(*c),
                ),
                None => ("-".into(), "-".into(), "-".into()),
            };
            writeln!(
                f,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                m.name,
                m.budget
                    .map_or("-".into(), |b| format!("{:.0} %", b * 100.0)),
                sci(m.floor),
                sci(m.worst),
                at,
                g,
                c,
                match m.budget {
                    None => "info",
                    Some(_) if m.passed() => "ok",
                    Some(_) => "EXCEEDED",
                }
            )?;
        }
        writeln!(f, "{}", if self.passed() { "PASSED" } else { "FAILED" })?;
        writeln!(
            f,
            "GPU deviations from the CPU path by design:\n{DEVIATIONS}"
        )
    }
}
