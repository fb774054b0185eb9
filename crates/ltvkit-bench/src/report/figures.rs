//! The study's figures as chart descriptions: parameter schedules, model variation, residual
//! ECDFs, the COSMIC λ sweep and the closed-loop position responses.

use crate::plant::Scenario;
use crate::study::{ModelId, ScenarioResults, StudyResults};

use super::chart::{Chart, Panel, Series, Stroke};
use super::format::slug;

/// One figure: file stem (under `figures/` and `data/`), caption for the report, the chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Report section the figure belongs to.
    pub group: &'static str,
    pub stem: String,
    pub caption: String,
    pub chart: Chart,
}

/// At most this many points per ECDF line: the plotted step function is indistinguishable
/// from the full one at 1/400 resolution in probability, and the SVG stays small.
const ECDF_POINTS: usize = 400;

/// Sample time of step `k` of a scenario: from its schedule when known, else `k dt`.
fn step_time(s: &ScenarioResults, k: usize, dt: f64) -> f64 {
    s.schedule
        .time
        .get(k)
        .copied()
        .unwrap_or_else(|| s.schedule.time.first().copied().unwrap_or(0.0) + k as f64 * dt)
}

fn schedule(s: &ScenarioResults) -> Figure {
    let sch = &s.schedule;
    let panel = |name: &str, unit: &str, values: &[f64], color: usize| {
        let mut p = Panel::new("t [s]", format!("{name} [{unit}]"));
        p.series.push(Series::new(
            format!("{name}(t)"),
            sch.time
                .iter()
                .copied()
                .zip(values.iter().copied())
                .collect(),
            color,
        ));
        p.vlines = s.reconfiguration_times.clone();
        p
    };
    Figure {
        group: "Parameter schedules",
        stem: format!("schedule_{}", slug(s.scenario.name())),
        caption: format!(
            "Parameter schedules of the {} scenario: mass m, spring constant C_s and damping C_d",
            s.scenario.label()
        ),
        chart: Chart {
            title: format!("Parameter schedules: {}", s.scenario.label()),
            panels: vec![
                panel("m", "kg", &sch.mass, 0),
                panel("C_s", "N/m", &sch.spring, 1),
                panel("C_d", "N·s/m", &sch.damping, 2),
            ],
        },
    }
}

fn variation(s: &ScenarioResults, dt: f64) -> Figure {
    let series = |name: &str, values: &[f64], color: usize| {
        let zeros = values.iter().filter(|v| **v == 0.0).count();
        let label = if zeros > 0 {
            format!("{name} ({zeros} zero steps not shown)")
        } else {
            name.to_string()
        };
        // values[i] = ‖C(k) - C(k-1)‖_F with k = i + 1.
        let points = values
            .iter()
            .enumerate()
            .map(|(i, &v)| (step_time(s, i + 1, dt), v))
            .collect();
        Series::new(label, points, color)
    };
    let mut panel = Panel::new("t [s]", "‖C(k) − C(k−1)‖_F [-]");
    panel.y_log = true;
    panel
        .series
        .push(series("Linearization", &s.variation_linearization, 0));
    panel.series.push(series("COSMIC", &s.variation_cosmic, 1));
    panel.vlines = s.reconfiguration_times.clone();
    Figure {
        group: "Model variation",
        stem: format!("variation_{}", slug(s.scenario.name())),
        caption: format!(
            "Step-to-step variation of the model matrices C(k) = [A(k)ᵀ; B(k)ᵀ] of the linearization \
             and of the tuned COSMIC model, {} scenario (log scale)",
            s.scenario.label()
        ),
        chart: Chart {
            title: format!("Model variation: {}", s.scenario.label()),
            panels: vec![panel],
        },
    }
}

/// ECDF points of a sorted sample, thinned to at most `ECDF_POINTS` evenly spaced ranks (first
/// and last kept). Non-finite samples count in the denominator, so such a curve stays below 1.
pub fn ecdf_points(sorted: &[f64]) -> Vec<(f64, f64)> {
    let n = sorted.len();
    if n == 0 {
        return Vec::new();
    }
    let full = ltvkit::metrics::ecdf(sorted);
    if n <= ECDF_POINTS {
        return full;
    }
    let m = ECDF_POINTS;
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(m);
    let mut last = usize::MAX;
    for j in 0..m {
        let i = (j * (n - 1) + (m - 1) / 2) / (m - 1);
        if i != last {
            out.push(full[i]);
            last = i;
        }
    }
    out
}

fn ecdf(s: &ScenarioResults) -> Figure {
    let mut panel = Panel::new("relative absolute position residual [-]", "ECDF [-]");
    panel.x_log = true;
    for (i, m) in s.models.iter().enumerate() {
        panel.series.push(Series::new(
            m.model.name().to_string(),
            ecdf_points(&m.residuals),
            i,
        ));
    }
    Figure {
        group: "Residual ECDFs",
        stem: format!("ecdf_{}", slug(s.scenario.name())),
        caption: format!(
            "ECDFs of the relative absolute position residuals |x̂1(k) − x1(k)| / mean_k |x1(k)| on the \
             test trajectories, {} scenario",
            s.scenario.label()
        ),
        chart: Chart {
            title: format!("Residual ECDF: {}", s.scenario.label()),
            panels: vec![panel],
        },
    }
}

fn response(s: &ScenarioResults, results: &StudyResults) -> Figure {
    let mut panel = Panel::new("t [s]", "position x1 [m]");
    panel.vlines = s.reconfiguration_times.clone();
    let cosmic = s.models.iter().find(|m| m.model == ModelId::Cosmic);
    let responses = cosmic.map(|m| m.responses.as_slice()).unwrap_or_default();
    let ics = &results.config.control.initial_conditions;
    for (i, r) in responses.iter().enumerate() {
        let label = match ics.get(i) {
            Some([z, v]) => format!("x(0) = ({z}, {v})"),
            None => format!("initial condition {}", i + 1),
        };
        panel.series.push(Series::new(
            label,
            s.time.iter().copied().zip(r.iter().copied()).collect(),
            i,
        ));
    }
    if cosmic.is_none() || responses.is_empty() {
        panel
            .series
            .push(Series::new("COSMIC closed loop", Vec::new(), 3));
    }
    // The reference goes last so it stays visible on top of the converged responses.
    let mut reference = Series::new(
        "reference r1",
        s.time
            .iter()
            .copied()
            .zip(s.reference.iter().copied())
            .collect(),
        0,
    );
    reference.color = None;
    reference.stroke = Stroke::Dashed;
    panel.series.push(reference);
    Figure {
        group: "Closed-loop responses",
        stem: format!("response_{}", slug(s.scenario.name())),
        caption: format!(
            "Position responses of the LQR designed on the COSMIC model, applied to the true {} plant \
             from each initial condition, against the reference (dashed vertical lines: reconfiguration \
             instants)",
            s.scenario.label()
        ),
        chart: Chart {
            title: format!("COSMIC LQR closed loop: {}", s.scenario.label()),
            panels: vec![panel],
        },
    }
}

/// The scenario whose λ sweep is plotted: `ltv` as in the paper, else the first with a sweep.
fn sweep_scenario(results: &StudyResults) -> Option<&ScenarioResults> {
    results
        .scenarios
        .iter()
        .find(|s| s.scenario == Scenario::Ltv && !s.cosmic_sweep.is_empty())
        .or_else(|| {
            results
                .scenarios
                .iter()
                .find(|s| !s.cosmic_sweep.is_empty())
        })
        .or_else(|| results.scenarios.first())
}

fn lambda_figures(results: &StudyResults) -> [Figure; 2] {
    let s = sweep_scenario(results);
    let label = s.map(|s| s.scenario.label()).unwrap_or("no scenario");
    let sweep = s.map(|s| s.cosmic_sweep.as_slice()).unwrap_or_default();
    let pick = |f: fn(&crate::study::LambdaPoint) -> f64| -> Vec<(f64, f64)> {
        sweep.iter().map(|p| (p.lambda, f(p))).collect()
    };
    let mut cost = Panel::new("λ [-]", "COSMIC cost term [-]");
    cost.x_log = true;
    cost.y_log = true;
    cost.series
        .push(Series::new("data fidelity", pick(|p| p.data_fidelity), 0));
    cost.series.push(Series::new(
        "regularizer (without λ)",
        pick(|p| p.regularizer),
        1,
    ));
    cost.series
        .push(Series::new("total cost", pick(|p| p.total), 2));

    let best = sweep
        .iter()
        .filter(|p| p.validation_loss.is_finite())
        .min_by(|a, b| a.validation_loss.total_cmp(&b.validation_loss))
        .map(|p| p.lambda);
    let mut val = Panel::new("λ [-]", "validation loss [state RMSE]");
    val.x_log = true;
    val.y_log = true;
    val.series.push(Series::new(
        "validation loss",
        pick(|p| p.validation_loss),
        0,
    ));
    let mut track = Panel::new("λ [-]", "tracking RMSE [m]");
    track.x_log = true;
    track.y_log = true;
    track.series.push(Series::new(
        "tracking RMSE",
        sweep
            .iter()
            .map(|p| (p.lambda, p.tracking_rmse.unwrap_or(f64::NAN)))
            .collect(),
        1,
    ));
    if let Some(b) = best {
        val.vlines = vec![b];
        track.vlines = vec![b];
    }
    [
        Figure {
            group: "COSMIC λ sweep",
        stem: "lambda_cost".to_string(),
            caption: format!(
                "COSMIC cost terms versus λ, {label} scenario: data fidelity, regularizer without λ and \
                 total cost"
            ),
            chart: Chart {
                title: format!("λ versus COSMIC cost: {label}"),
                panels: vec![cost],
            },
        },
        Figure {
            group: "COSMIC λ sweep",
        stem: "lambda_scores".to_string(),
            caption: format!(
                "Validation prediction loss and closed-loop tracking RMSE versus λ, {label} scenario \
                 (dashed line: λ with the lowest validation loss)"
            ),
            chart: Chart {
                title: format!("λ versus validation loss and tracking: {label}"),
                panels: vec![val, track],
            },
        },
    ]
}

/// Every figure of the report, in report order.
pub fn figures(results: &StudyResults) -> Vec<Figure> {
    let dt = results.config.plant.dt;
    let mut out = Vec::new();
    out.extend(results.scenarios.iter().map(schedule));
    out.extend(results.scenarios.iter().map(|s| variation(s, dt)));
    out.extend(results.scenarios.iter().map(ecdf));
    out.extend(lambda_figures(results));
    out.extend(results.scenarios.iter().map(|s| response(s, results)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecdf_thinning_keeps_ends_and_fraction() {
        let sample: Vec<f64> = (1..=10_000).map(|i| i as f64).collect();
        let pts = ecdf_points(&sample);
        assert!(pts.len() <= ECDF_POINTS);
        assert_eq!(pts[0], (1.0, 1e-4));
        assert_eq!(*pts.last().unwrap(), (10_000.0, 1.0));
        // Every kept point lies on the exact ECDF: value i has fraction i / n.
        assert!(pts.iter().all(|&(x, y)| (y - x / 10_000.0).abs() < 1e-12));
        let small = ecdf_points(&[0.1, f64::INFINITY]);
        assert_eq!(small, vec![(0.1, 0.5), (f64::INFINITY, 1.0)]);
    }
}
