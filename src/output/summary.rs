//! Markdown summaries. For `ffsweep run`: a table shaped like the paper's Table 2 (peak torque
//! per joint for each controller and the percentage comparison), one like its Table 3 (final
//! base velocity and angular rate), and the contact figures.

use crate::sim::metrics::RunMetrics;
use crate::sim::scenario::{ControllerKind, Scenario};
use std::fmt::Write;

/// One controller's run for the summary.
pub struct RunResult<'a> {
    pub controller: ControllerKind,
    pub metrics: &'a RunMetrics,
}

fn percent_change(base: f64, other: f64) -> String {
    if base.abs() < 1e-300 {
        "n/a".into()
    } else {
        format!("{:+.0} %", (other - base) / base * 100.0)
    }
}

/// The summary of `ffsweep run` for scenario `name` read from `file`.
pub fn run_summary(
    name: &str,
    file: &str,
    scenario: &Scenario,
    runs: &[RunResult],
    n_revolute: usize,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# ffsweep run: {name}\n");
    let _ = writeln!(
        s,
        "Scenario `{file}`: approach of {:.1} mm (gap {:.1} mm + overshoot {:.1} mm) in {:.2} s at a mean {:.4} mm/s, \
         then {:.1} s of hold ({:.1} s in all); target {} kg, radius {} m; dt = {:e} s ({} steps).\n",
        (scenario.approach.gap + scenario.approach.overshoot) * 1e3,
        scenario.approach.gap * 1e3,
        scenario.approach.overshoot * 1e3,
        scenario.approach_duration(),
        scenario.approach.speed * 1e3,
        scenario.approach.hold_time,
        scenario.duration(),
        scenario.target.mass,
        scenario.target.radius,
        scenario.integrator.dt,
        scenario.steps(),
    );
    let names: Vec<&str> = runs.iter().map(|r| r.controller.name()).collect();
    let compare = runs.len() == 2;

    // Table 2.
    let _ = writeln!(s, "## Peak joint torques\n");
    let _ = write!(s, "| Joint |");
    for n in &names {
        let _ = write!(s, " {n} [N m] |");
    }
    if compare {
        let _ = write!(s, " {} vs {} |", names[1], names[0]);
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "|---|{}",
        "---:|".repeat(names.len() + usize::from(compare))
    );
    // The average runs over the joints that carry load: a joint whose peak is below 1 % of the
    // largest one (e.g. a roll joint about the approach axis) would dominate a mean of ratios
    // with a ratio of noise.
    let largest = runs
        .iter()
        .map(|r| r.metrics.max_joint_torque())
        .fold(0.0, f64::max);
    let mut changes = Vec::new();
    let mut excluded = Vec::new();
    for j in 0..n_revolute {
        let _ = write!(s, "| {} |", j + 1);
        for r in runs {
            let _ = write!(s, " {:.4e} |", r.metrics.peak_joint_torque[j]);
        }
        if compare {
            let (a, b) = (
                runs[0].metrics.peak_joint_torque[j],
                runs[1].metrics.peak_joint_torque[j],
            );
            if a.min(b) >= 0.01 * largest {
                changes.push((b - a) / a);
            } else {
                excluded.push((j + 1).to_string());
            }
            // A value below the floor: a ratio to a noise-level value (it printed +21818 %
            // for joint 5 of the paper case) says nothing; the same joints are left out of the
            // average.
            let change = if a.min(b) < 0.01 * largest {
                "–".to_string()
            } else {
                percent_change(a, b)
            };
            let _ = write!(s, " {change} |");
        }
        let _ = writeln!(s);
    }
    if compare && !changes.is_empty() {
        let mean = changes.iter().sum::<f64>() / changes.len() as f64;
        let label = if excluded.is_empty() {
            "Average".to_string()
        } else {
            format!(
                "Average (without joints {}: below 1 % of the largest peak, their change shown as –)",
                excluded.join(", ")
            )
        };
        let _ = writeln!(
            s,
            "| {label} |{} {:+.0} % |",
            " |".repeat(names.len()),
            mean * 100.0
        );
    }
    let _ = writeln!(
        s,
        "\nPeaks of |tau| as the integrator applied it over each step (implicit damping at the end-of-step velocity).\n"
    );

    // Table 3.
    let _ = writeln!(
        s,
        "## Base velocity and angular rate at the end of the run (in I)\n"
    );
    let _ = write!(s, "| Component |");
    for n in &names {
        let _ = write!(s, " {n} |");
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "|---|{}", "---:|".repeat(names.len()));
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let _ = write!(s, "| v_{axis} [m/s] |");
        for r in runs {
            let _ = write!(s, " {:.3e} |", r.metrics.final_base_velocity[k]);
        }
        let _ = writeln!(s);
    }
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let _ = write!(s, "| omega_{axis} [deg/s] |");
        for r in runs {
            let _ = write!(s, " {:.3e} |", r.metrics.final_base_rate[k]);
        }
        let _ = writeln!(s);
    }

    // Contact and the rest.
    let _ = writeln!(s, "\n## Contact, slider and diagnostics\n");
    let _ = write!(s, "| Quantity |");
    for n in &names {
        let _ = write!(s, " {n} |");
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "|---|{}", "---:|".repeat(names.len()));
    type Row = (&'static str, fn(&RunMetrics) -> String);
    let rows: [Row; 13] = [
        ("status", |m| m.status.name().to_string()),
        ("peak contact force [N]", |m| {
            format!("{:.4}", m.peak_contact_force)
        }),
        ("contact time [s]", |m| format!("{:.3}", m.contact_time)),
        ("contact episodes", |m| m.contact_episodes.to_string()),
        ("first contact [s]", |m| {
            format!("{:.3}", m.first_contact_time)
        }),
        ("max penetration [mm]", |m| {
            format!("{:.4}", m.max_penetration * 1e3)
        }),
        ("in contact at the end", |m| m.in_contact_at_end.to_string()),
        ("peak slider force [N]", |m| {
            format!("{:.4}", m.peak_slider_force)
        }),
        ("slider stroke used [mm]", |m| {
            format!("{:.3} .. {:.3}", m.slider_min * 1e3, m.slider_max * 1e3)
        }),
        ("peak base rate [deg/s]", |m| {
            format!("{:.3e}", m.peak_base_rate)
        }),
        ("target final speed [m/s]", |m| {
            format!(
                "{:.3e}",
                m.final_target_velocity
                    .iter()
                    .map(|x| x * x)
                    .sum::<f64>()
                    .sqrt()
            )
        }),
        ("momentum drift (lin / ang)", |m| {
            format!(
                "{:.1e} / {:.1e}",
                m.linear_momentum_drift, m.angular_momentum_drift
            )
        }),
        ("max GJM condition number", |m| {
            format!("{:.1}", m.max_condition_number)
        }),
    ];
    for (label, f) in rows {
        let _ = write!(s, "| {label} |");
        for r in runs {
            let _ = write!(s, " {} |", f(r.metrics));
        }
        let _ = writeln!(s);
    }

    // Capture, the schedule and the actuators, where a run has any of them.
    let scheduled = runs
        .iter()
        .any(|r| r.metrics.phase_time.iter().any(|t| !t.is_nan()));
    let capturing = runs
        .iter()
        .any(|r| r.metrics.captured || !r.metrics.final_relative_speed.is_nan());
    let saturating = runs.iter().any(|r| r.metrics.saturation_time > 0.0);
    if scheduled || capturing || saturating {
        let _ = writeln!(s, "\n## Capture, schedule and actuators\n");
        let _ = write!(s, "| Quantity |");
        for n in &names {
            let _ = write!(s, " {n} |");
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "|---|{}", "---:|".repeat(names.len()));
        type Cell = Box<dyn Fn(&RunMetrics) -> String>;
        let mut rows: Vec<(String, Cell)> = vec![
            ("captured".into(), Box::new(|m| m.captured.to_string())),
            (
                "capture time [s]".into(),
                Box::new(|m| format!("{:.3}", m.capture_time)),
            ),
            (
                "separation speed [m/s]".into(),
                Box::new(|m| format!("{:.3e}", m.separation_speed)),
            ),
            (
                "peak grasp force [N]".into(),
                Box::new(|m| format!("{:.4}", m.peak_grasp_force)),
            ),
            (
                "peak base rate after capture [deg/s]".into(),
                Box::new(|m| format!("{:.3e}", m.peak_base_rate_after_capture)),
            ),
            (
                "EE-target relative speed at the end [m/s]".into(),
                Box::new(|m| format!("{:.3e}", m.final_relative_speed)),
            ),
            (
                "time at an actuator limit [s]".into(),
                Box::new(|m| format!("{:.3}", m.saturation_time)),
            ),
            (
                "RMS slider force in contact [N]".into(),
                Box::new(|m| format!("{:.4}", m.slider_force_rms_contact)),
            ),
        ];
        for k in 0..crate::sim::scenario::MAX_PHASES {
            if runs.iter().any(|r| !r.metrics.phase_time[k].is_nan()) {
                rows.push((
                    format!("schedule phase {} fired at [s]", k + 1),
                    Box::new(move |m| format!("{:.3}", m.phase_time[k])),
                ));
            }
        }
        for (label, f) in rows {
            let _ = write!(s, "| {label} |");
            for r in runs {
                let _ = write!(s, " {} |", f(r.metrics));
            }
            let _ = writeln!(s);
        }
    }
    s
}
