//! The comparison and trade-off figures of a sweep: a heatmap may compare two controllers per
//! cell (`compare = "difference"`: the second minus the first; `"ratio"`: the second over the
//! first), drawn on a diverging colour scale centred on no change (0 or 1); a `[[scatter]]`
//! entry plots one metric (or parameter) against another over every instance, coloured by
//! controller or by a parameter or metric, with the Pareto-efficient instances (none lower in
//! both coordinates) ringed and joined.
//!
//! ```toml
//! [[heatmaps]]
//! x = "slider.stiffness"
//! y = "slider.damping"
//! metric = "peak_base_rate_degps"
//! compare = "difference"                      # or "ratio"
//! controllers = ["model_based", "prismatic"]  # default: the sweep's first two
//!
//! [[scatter]]
//! x = "peak_torque_joint2_Nm"
//! y = "peak_base_rate_degps"
//! color = "controller"                        # or a parameter or metric
//! pareto = true                               # mark the efficient instances (lower is better)
//! x_log = false
//! y_log = false
//! ```
//!
//! Scatter plots stream over the chunk files: every Pareto-efficient instance is kept exactly
//! (the front is updated point by point), the other points are a uniform sample of at most
//! [`MAX_POINTS`] per group.

use super::config::SweepConfig;
// The comparison and scatter settings are config: parsed and validated in `config`, named
// here too for the callers that know them as the figures' own.
pub use super::config::{scatter_file, validate_compare, validate_scatter, Compare, ScatterConfig};
// A comparison panel is a heatmap's: drawn there, named here too.
pub use super::heatmaps::{compared, comparison_panel};
use crate::output::charts::{self, ScatterGroup, ScatterSpec};
use crate::output::parquet::{self, float_column, text_column};
use crate::sim::metrics::Status;
use crate::sweep::rng::Rng;
use std::path::{Path, PathBuf};

/// Points drawn per scatter group besides the front.
pub const MAX_POINTS: usize = 200_000;

/// A streaming 2-D Pareto front (minimisation): the points no other seen so far dominates.
#[derive(Clone, Debug, Default)]
pub struct Front {
    points: Vec<(f64, f64)>,
}

impl Front {
    /// Offer a point; true when it is on the front now.
    pub fn offer(&mut self, p: (f64, f64)) -> bool {
        if !(p.0.is_finite() && p.1.is_finite()) {
            return false;
        }
        let dominated =
            |a: &(f64, f64), b: &(f64, f64)| a.0 <= b.0 && a.1 <= b.1 && (a.0 < b.0 || a.1 < b.1);
        if self.points.iter().any(|q| dominated(q, &p)) {
            return false;
        }
        self.points.retain(|q| !dominated(&p, q));
        self.points.push(p);
        true
    }

    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }
}

/// One group's points while streaming.
struct Group {
    label: String,
    sample: Vec<(f64, f64, f64)>,
    seen: u64,
    rng: Rng,
    front: Front,
}

impl Group {
    fn new(label: String) -> Self {
        Group {
            label,
            sample: Vec::new(),
            seen: 0,
            rng: Rng::new(0x5CA7),
            front: Front::default(),
        }
    }

    fn push(&mut self, p: (f64, f64, f64)) {
        self.front.offer((p.0, p.1));
        self.seen += 1;
        if self.sample.len() < MAX_POINTS {
            self.sample.push(p);
        } else {
            let j = self.rng.below(self.seen) as usize;
            if j < MAX_POINTS {
                self.sample[j] = p;
            }
        }
    }
}

/// Draw every `[[scatter]]` of `config` from the chunk files into `dir`, one pass over the
/// chunks; instances that did not run to the end are left out. Returns, per plot, the file
/// written (relative to the results folder) and its summary line.
pub fn draw_scatters(
    config: &SweepConfig,
    chunks: &[PathBuf],
    dir: &Path,
    units: &std::collections::BTreeMap<String, String>,
) -> Result<Vec<(String, String)>, String> {
    let scatters = &config.file.scatter;
    if scatters.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let by_controller = |s: &ScatterConfig| s.color.as_deref().is_none_or(|c| c == "controller");
    let mut groups: Vec<Vec<Group>> = scatters
        .iter()
        .map(|s| {
            if by_controller(s) {
                config
                    .controllers
                    .iter()
                    .map(|c| Group::new(c.name().to_string()))
                    .collect()
            } else {
                vec![Group::new("all instances".into())]
            }
        })
        .collect();
    for chunk in chunks {
        let df = parquet::read_table(chunk).map_err(|e| e.to_string())?;
        let status = text_column(&df, "status")?;
        let controller = text_column(&df, "controller")?;
        for (s, gs) in scatters.iter().zip(groups.iter_mut()) {
            let xs = float_column(&df, &s.x)?;
            let ys = float_column(&df, &s.y)?;
            let cs = match &s.color {
                Some(c) if c != "controller" => Some(float_column(&df, c)?),
                _ => None,
            };
            let condition = match s.condition() {
                Some(c) => Some((float_column(&df, &c.column)?, c)),
                None => None,
            };
            for i in 0..df.height() {
                if status[i] != Status::Ok.name() && status[i] != Status::StrokeLimit.name() {
                    continue;
                }
                if condition.as_ref().is_some_and(|(col, c)| !c.holds(col[i])) {
                    continue;
                }
                let g = if by_controller(s) {
                    match config
                        .controllers
                        .iter()
                        .position(|k| k.name() == controller[i])
                    {
                        Some(g) => g,
                        None => continue,
                    }
                } else {
                    0
                };
                let v = cs.as_ref().map_or(f64::NAN, |c| c[i]);
                gs[g].push((xs[i], ys[i], v));
            }
        }
    }
    // In words with the unit and the column, e.g. "Peak base angular rate [deg/s]
    // (peak_base_rate_degps)".
    let label = |name: &str| {
        let unit = match units.get(name).filter(|u| !u.is_empty()) {
            Some(u) => u.as_str(),
            None => super::params::find(name).map_or("", |p| p.unit),
        };
        crate::output::labels::axis_label(name, unit)
    };
    let mut lines = Vec::new();
    for (s, gs) in scatters.iter().zip(groups) {
        let total: u64 = gs.iter().map(|g| g.seen).sum();
        let groups: Vec<ScatterGroup> = gs
            .into_iter()
            .map(|g| {
                // The sampled points, then any front point the sample missed.
                let mut points: Vec<(f64, f64)> = g.sample.iter().map(|p| (p.0, p.1)).collect();
                let mut values: Vec<f64> = g.sample.iter().map(|p| p.2).collect();
                let front: Vec<(f64, f64)> = g.front.points().to_vec();
                for f in &front {
                    if !points.contains(f) {
                        points.push(*f);
                        values.push(f64::NAN);
                    }
                }
                let efficient = if s.pareto {
                    points.iter().map(|p| front.contains(p)).collect()
                } else {
                    Vec::new()
                };
                ScatterGroup {
                    label: g.label,
                    points,
                    efficient,
                    values: if by_controller(s) { Vec::new() } else { values },
                }
            })
            .collect();
        let file = scatter_file(s);
        let color = s.color.clone().unwrap_or_else(|| "controller".into());
        let spec = ScatterSpec {
            title: {
                let human = |n: &str| {
                    crate::output::labels::metric_name(n)
                        .or_else(|| crate::output::labels::parameter_name(n))
                        .unwrap_or_else(|| n.to_string())
                };
                let overrides = super::heatmaps::scenario_overrides(config);
                format!(
                    "{} against {} ({total} instances{}){}",
                    human(&s.y),
                    human(&s.x).to_lowercase(),
                    s.condition()
                        .map_or(String::new(), |c| format!(", where {}", c.describe())),
                    if overrides.is_empty() {
                        String::new()
                    } else {
                        format!("; scenario: {overrides}")
                    }
                )
            },
            x_label: label(&s.x),
            y_label: label(&s.y),
            x_log: s.x_log,
            y_log: s.y_log,
            value_label: (!by_controller(s)).then(|| label(&color)),
            groups,
        };
        charts::scatter(&dir.join(&file), &spec).map_err(|e| e.to_string())?;
        lines.push((
            format!("figures/{file}"),
            format!(
                "- `figures/{file}`: {}, coloured by {color}{}",
                spec.title,
                if s.pareto {
                    ", the Pareto-efficient instances (lower in both) ringed"
                } else {
                    ""
                }
            ),
        ));
    }
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streaming_front_keeps_exactly_the_non_dominated_points() {
        let mut rng = Rng::new(11);
        let pts: Vec<(f64, f64)> = (0..2000)
            .map(|_| {
                (
                    (rng.uniform() * 50.0).floor(),
                    (rng.uniform() * 50.0).floor(),
                )
            })
            .collect();
        let mut f = Front::default();
        for p in &pts {
            f.offer(*p);
        }
        let as_vec: Vec<Vec<f64>> = pts.iter().map(|p| vec![p.0, p.1]).collect();
        let efficient = crate::search::pareto::efficient(&as_vec);
        for (p, e) in pts.iter().zip(efficient) {
            assert_eq!(f.points().contains(p), e, "{p:?}");
        }
    }
}
