//! The report's reproduction sections: the study over seeds beside the paper's numbers, the
//! paper's claims with their hit rates, and the experiments that explain each gap.

use crate::explain::markov_runs::{FULL_WINDOW_STEPS, USABLE_ERROR};
use crate::explain::probe::{collapse_ratio, find, tracking};
use crate::explain::severity::{first_collapse, LAWS};
use crate::explain::{Explanations, SeverityPoint};
use crate::plant::Scenario;
use crate::published::{self, FAR_WORSE};
use crate::study::{summarize, ModelId, Reproduction};
use ltvkit::control::TrackingLaw;

use super::chart::{Chart, Panel, Series, Stroke};
use super::document::{Block, Cell, Table};
use super::figures::Figure;
use super::format::{ratio, value};
use super::seeds;

const GROUP: &str = "Explaining experiments";
const RECONFIGURING: [Scenario; 2] = [Scenario::InstReconfig, Scenario::Reconfig];

/// A value, or "diverged" where a fit failed or a rollout or loop diverged.
fn shown(v: Option<f64>) -> String {
    v.map(value).unwrap_or_else(|| "diverged".to_string())
}

fn table(header: &[&str]) -> Table {
    Table {
        header: header.iter().map(|h| h.to_string()).collect(),
        ..Table::default()
    }
}

/// The time-invariant / COSMIC ratio, or "diverged" when the time-invariant loop did.
fn collapse_text(r: f64) -> String {
    if r.is_finite() {
        ratio(r)
    } else {
        "diverged".into()
    }
}

fn law_label(law: TrackingLaw) -> &'static str {
    match law {
        TrackingLaw::ErrorFeedback => "u = -K (x - r)",
        TrackingLaw::Optimal => "u = -K x + f",
    }
}

/// The over-seeds table and the claims, first in the report.
fn over_seeds(study: &Reproduction) -> Vec<Block> {
    let runs = &study.runs;
    let seeds: Vec<String> = runs.iter().map(|r| r.config.seed.to_string()).collect();
    let (summary, _) = seeds::summary(runs);
    vec![
        Block::Heading(2, "Reproduction: the paper beside this study".into()),
        Block::Paragraph(format!(
            "Over {} seed(s) ({}). {}",
            runs.len(),
            seeds.join(", "),
            seeds::SUMMARY_NOTE
        )),
        Block::Table(summary),
        Block::Heading(3, "The paper's claims".into()),
        Block::Bullets(seeds::claims(runs)),
    ]
}

fn severity_table(points: &[SeverityPoint]) -> Table {
    let mut t = table(&[
        "Plant",
        "Severity",
        "Lightest mass / nominal",
        "Time-invariant loop radius",
        "Law",
        "COSMIC",
        "Linearization",
        "Time-invariant",
        "Time-invariant / COSMIC",
    ]);
    let mut last = None;
    for p in points {
        if last != Some(p.scenario) {
            t.group_starts.push(t.rows.len());
            last = Some(p.scenario);
        }
        // The plant's own columns, then the law's.
        let plant = || {
            vec![
                Cell::plain(p.scenario.label()),
                Cell::plain(format!("{}", p.severity)),
                Cell::plain(value(p.lightest_mass_ratio)),
                Cell::bold_if(
                    value(p.time_invariant_radius),
                    p.time_invariant_radius > 1.0,
                ),
            ]
        };
        if p.failure.is_some() {
            let mut row = plant();
            row.extend(["-", "simulation diverged", "-", "-", "-"].map(Cell::plain));
            t.rows.push(row);
            continue;
        }
        for law in LAWS {
            let collapse = p.collapse_ratio(law);
            let mut row = plant();
            row.extend([
                Cell::plain(law_label(law)),
                Cell::plain(shown(p.tracking(ModelId::Cosmic, law))),
                Cell::plain(shown(p.tracking(ModelId::Linearization, law))),
                Cell::plain(shown(p.tracking(ModelId::NominalLti, law))),
                Cell::bold_if(
                    collapse.map(collapse_text).unwrap_or_else(|| "-".into()),
                    collapse.is_some_and(|r| r >= FAR_WORSE),
                ),
            ]);
            t.rows.push(row);
        }
    }
    t
}

fn severity_figure(points: &[SeverityPoint]) -> Figure {
    let panels = RECONFIGURING
        .iter()
        .map(|&scenario| {
            let mut panel = Panel::new(
                "severity s (frame masses m_nom (m / m_nom)^s)",
                "mean |x1 − r1|",
            );
            panel.title = Some(scenario.label().to_string());
            panel.y_log = true;
            let mine: Vec<&SeverityPoint> =
                points.iter().filter(|p| p.scenario == scenario).collect();
            for (color, model) in [ModelId::Cosmic, ModelId::Linearization, ModelId::NominalLti]
                .into_iter()
                .enumerate()
            {
                for law in LAWS {
                    let series_points = mine
                        .iter()
                        .filter_map(|p| p.tracking(model, law).map(|m| (p.severity, m)))
                        .collect();
                    let mut series = Series::new(
                        format!("{}, {}", model.name(), law_label(law)),
                        series_points,
                        color,
                    );
                    if law == TrackingLaw::Optimal {
                        series.stroke = Stroke::Dashed;
                    }
                    panel.series.push(series);
                }
            }
            panel
        })
        .collect();
    Figure {
        group: GROUP,
        stem: "explain_severity".into(),
        caption: "Mean tracking error of the three controllers against the severity of the \
                  reconfiguration (frame masses m_nom (m_frame / m_nom)^s), under the paper's \
                  law (solid) and the tracking LQR's optimal law (dashed); a diverged loop \
                  has no point (log scale)"
            .into(),
        chart: Chart {
            title: "Reconfiguration severity and the time-invariant controller".into(),
            panels,
        },
    }
}

fn severity_findings(points: &[SeverityPoint]) -> Vec<String> {
    let mut lines = Vec::new();
    for scenario in RECONFIGURING {
        for law in LAWS {
            lines.push(match first_collapse(points, scenario, law, FAR_WORSE) {
                Some(p) => {
                    let outcome = match p.collapse_ratio(law) {
                        Some(r) if r.is_finite() => format!("ratio {}", ratio(r)),
                        _ => "its loop diverges".to_string(),
                    };
                    format!(
                        "{}, {}: the time-invariant controller's mean error first reaches \
                         {FAR_WORSE}x COSMIC's at severity {} (lightest frame {} of the nominal \
                         mass; its loop radius on the worst frame is {}): {outcome}.",
                        scenario.label(),
                        law_label(law),
                        p.severity,
                        value(p.lightest_mass_ratio),
                        value(p.time_invariant_radius),
                    )
                }
                None => format!(
                    "{}, {}: the time-invariant controller stays below {FAR_WORSE}x COSMIC's at \
                     every severity swept.",
                    scenario.label(),
                    law_label(law)
                ),
            });
        }
    }
    lines
}

fn preset_table(e: &Explanations) -> Table {
    let mut t = table(&[
        "Plant",
        "Law",
        "COSMIC",
        "Linearization",
        "Time-invariant",
        "Time-invariant / COSMIC",
        "Paper: COSMIC",
        "Paper: time-invariant",
    ]);
    for p in &e.preset {
        let paper = |model| published::tracking(p.scenario, model).map(|(mean, _, _)| mean);
        for law in LAWS {
            let of = |model| tracking(&p.probes, model, law);
            let collapse = collapse_ratio(&p.probes, law);
            t.rows.push(vec![
                Cell::plain(p.scenario.label()),
                Cell::plain(law_label(law)),
                Cell::plain(shown(of(ModelId::Cosmic))),
                Cell::plain(shown(of(ModelId::Linearization))),
                Cell::plain(shown(of(ModelId::NominalLti))),
                Cell::plain(collapse.map(collapse_text).unwrap_or_else(|| "-".into())),
                Cell::plain(shown(paper(ModelId::Cosmic))),
                Cell::plain(shown(paper(ModelId::NominalLti))),
            ]);
        }
    }
    t
}

fn jumps_table(e: &Explanations, study_law: TrackingLaw) -> Table {
    let mut t = table(&[
        "Plant",
        "Jump std",
        "COSMIC test loss",
        "Linearization test loss",
        "Time-invariant test loss",
        "Paper: COSMIC test loss",
        "COSMIC tracking",
        "Linearization tracking",
        "Time-invariant tracking",
    ]);
    let mut last = None;
    for p in &e.jumps {
        if last != Some(p.scenario) {
            t.group_starts.push(t.rows.len());
            last = Some(p.scenario);
        }
        let loss = |model| find(&p.probes, model).and_then(|q| q.test_loss);
        let tracking = |model| find(&p.probes, model).and_then(|q| q.tracking(study_law));
        let paper = published::prediction(p.scenario, ModelId::Cosmic).map(|(mean, _)| mean);
        t.rows.push(vec![
            Cell::plain(p.scenario.label()),
            Cell::plain(value(p.jump_std)),
            Cell::plain(shown(loss(ModelId::Cosmic))),
            Cell::plain(shown(loss(ModelId::Linearization))),
            Cell::plain(shown(loss(ModelId::NominalLti))),
            Cell::plain(shown(paper)),
            Cell::plain(shown(tracking(ModelId::Cosmic))),
            Cell::plain(shown(tracking(ModelId::Linearization))),
            Cell::plain(shown(tracking(ModelId::NominalLti))),
        ]);
    }
    t
}

fn markov_table(e: &Explanations) -> Table {
    let mut t = table(&[
        "Forced runs",
        "Median error over k",
        "Error at k = N/4",
        "Error at k = N/2",
        "Error at k = N",
    ]);
    for p in &e.markov.points {
        let at = |fraction: usize| {
            let k = (p.error.len() * fraction / 4).max(1);
            value(p.error[k - 1])
        };
        t.rows.push(vec![
            Cell::plain(p.runs.to_string()),
            Cell::plain(value(p.median_error)),
            Cell::plain(at(1)),
            Cell::plain(at(2)),
            Cell::plain(at(4)),
        ]);
    }
    t
}

fn markov_figure(e: &Explanations, dt: f64) -> Figure {
    let mut panel = Panel::new("t [s]", "‖Ĥ_k − H_k‖_F / ‖H_k‖_F");
    panel.y_log = true;
    for (color, p) in e.markov.points.iter().enumerate() {
        panel.series.push(Series::new(
            format!("{} forced runs", p.runs),
            p.error
                .iter()
                .enumerate()
                .map(|(i, &v)| ((i + 1) as f64 * dt, v))
                .collect(),
            color,
        ));
    }
    Figure {
        group: GROUP,
        stem: "explain_tvera_markov".into(),
        caption: format!(
            "Relative error of TVERA's direct Markov-parameter estimate (Hankel size {}, \
             window w = {}) against the exact parameters of the LTV plant's linearization, \
             along the horizon, for growing numbers of forced runs (log scale)",
            e.markov.hankel_size, e.markov.window
        ),
        chart: Chart {
            title: "TVERA: direct Markov parameters along the horizon".into(),
            panels: vec![panel],
        },
    }
}

fn exposure_table(e: &Explanations) -> Table {
    let mut t = table(&[
        "NLD split",
        "Trajectories",
        "Runs expecting at least one kick",
        "Mean expected kicks per run",
        "Share of samples within w_d of z_d",
    ]);
    for x in &e.disturbance {
        t.rows.push(vec![
            Cell::plain(format!("{:?}", x.split).to_lowercase()),
            Cell::plain(x.trajectories.to_string()),
            Cell::plain(x.kicked_runs.to_string()),
            Cell::plain(value(x.mean_kicks)),
            Cell::plain(value(x.near_share)),
        ]);
    }
    t
}

fn bands_table(e: &Explanations) -> Table {
    let mut t = table(&[
        "Entry",
        "Share of steps inside ±2σ",
        "Median σ",
        "Median |estimate − truth|",
    ]);
    for entry in &e.bands.entries {
        t.rows.push(vec![
            Cell::plain(entry.name.clone()),
            Cell::plain(value(entry.inside)),
            Cell::plain(value(entry.median_std)),
            Cell::plain(value(entry.median_error)),
        ]);
    }
    t
}

fn bands_figure(e: &Explanations, dt: f64) -> Figure {
    let panels = e
        .bands
        .entries
        .iter()
        .map(|entry| {
            let mut panel = Panel::new("t [s]", entry.name.clone());
            let time = |values: Vec<f64>| -> Vec<(f64, f64)> {
                values
                    .into_iter()
                    .enumerate()
                    .map(|(k, v)| (k as f64 * dt, v))
                    .collect()
            };
            let band = |sign: f64| {
                entry
                    .estimate
                    .iter()
                    .zip(&entry.std)
                    .map(|(m, s)| m + sign * 2.0 * s)
                    .collect()
            };
            panel
                .series
                .push(Series::new("COSMIC", time(entry.estimate.clone()), 0));
            for (label, sign) in [("±2σ", 1.0), ("", -1.0)] {
                let mut line = Series::new(label, time(band(sign)), 0);
                line.stroke = Stroke::Dashed;
                panel.series.push(line);
            }
            let mut truth = Series::new("linearization", time(entry.truth.clone()), 1);
            truth.color = None;
            panel.series.push(truth);
            panel
        })
        .collect();
    Figure {
        group: GROUP,
        stem: "explain_cosmic_bands".into(),
        caption: format!(
            "COSMIC's identified entries of A(k) and B(k) on the LTV plant (λ = {:.0e}, tuned \
             on the validation split) with ±2σ posterior bands (noise covariance estimated \
             from the residuals), over the plant's linearization",
            e.bands.lambda
        ),
        chart: Chart {
            title: "COSMIC's uncertainty bands on the LTV plant".into(),
            panels,
        },
    }
}

fn markov_finding(e: &Explanations) -> String {
    let m = &e.markov;
    let usable = value(USABLE_ERROR);
    let (Some(first), Some(last)) = (m.points.first(), m.points.last()) else {
        return "No Markov-parameter estimate was made.".into();
    };
    let needed = match m.runs_needed() {
        Some(runs) => format!("The median error first falls below {usable} with {runs} runs."),
        None => format!("No number of runs tried brings the median error below {usable}."),
    };
    format!(
        "The direct estimate regresses x(k) on the last w + 1 = {} inputs across the forced runs \
         and treats older inputs as noise, but the state they built up is still in x(k). From \
         {} to {} forced runs the median error goes from {} to {}. {needed} With a window over \
         the whole past (a {}-step horizon, so that enough runs are affordable) the median \
         error is {}: what is left out of the window, not the number of runs, is the error.",
        m.window + 1,
        first.runs,
        last.runs,
        value(first.median_error),
        value(last.median_error),
        FULL_WINDOW_STEPS,
        value(m.full_window_error),
    )
}

/// The NLD / NL ratio of the mean test loss over the seeds, per identified model of interest.
fn nld_ratios(study: &Reproduction) -> Vec<String> {
    let summary = summarize(&study.runs);
    let mean = |scenario, model| {
        summary
            .iter()
            .find(|m| m.scenario == scenario && m.model == model)
            .and_then(|m| m.test_loss.mean)
    };
    [ModelId::Cosmic, ModelId::Tv]
        .into_iter()
        .map(|model| {
            let paper = published::prediction(Scenario::Nld, model)
                .zip(published::prediction(Scenario::Nl, model))
                .map(|((d, _), (n, _))| d / n);
            let ours = mean(Scenario::Nld, model).zip(mean(Scenario::Nl, model));
            format!(
                "{}: NLD's mean test loss is {} times NL's over the seeds ({} against {}); the \
                 paper's ratio is {}.",
                model.name(),
                ours.map(|(d, n)| ratio(d / n))
                    .unwrap_or_else(|| "-".into()),
                shown(ours.map(|(d, _)| d)),
                shown(ours.map(|(_, n)| n)),
                paper.map(ratio).unwrap_or_else(|| "-".into()),
            )
        })
        .collect()
}

/// The explaining experiments' figures, rendered by the caller.
pub fn figures(study: &Reproduction) -> Vec<Figure> {
    let dt = study.runs.first().map_or(1.0, |r| r.config.plant.dt);
    vec![
        severity_figure(&study.explanations.severity),
        markov_figure(&study.explanations, dt),
        bands_figure(&study.explanations, dt),
    ]
}

/// The reproduction blocks; `figures` are the rendered [`figures`] in their order.
pub fn blocks(study: &Reproduction, figures: &[super::document::FigureRef]) -> Vec<Block> {
    let e = &study.explanations;
    let law = study
        .runs
        .first()
        .map_or(TrackingLaw::default(), |r| r.config.control.law);
    let mut blocks = over_seeds(study);
    let figure = |i: usize| figures.get(i).cloned().map(Block::Figure);
    blocks.extend([
        Block::Heading(2, GROUP.into()),
        Block::Paragraph(
            "Run on the first seed's configuration by the report itself; each explains one \
             difference from the paper. Files: data/explain_*.csv."
                .into(),
        ),
        Block::Heading(3, "Reconfiguration severity".into()),
        Block::Paragraph(
            "The frame masses scaled in log space by a severity s (0: the nominal mass on every \
             frame, 1: the configured table), springs, dampers and jumps as configured. COSMIC \
             is tuned on each plant's own training split. The loop radius is the largest \
             spectral radius, over the frames, of the time-invariant gain on the plant's \
             linearization at the frame's first step (bold: above 1, unstable on that frame)."
                .into(),
        ),
        Block::Table(severity_table(&e.severity)),
        Block::Bullets(severity_findings(&e.severity)),
    ]);
    blocks.extend(figure(0));
    blocks.extend([
        Block::Heading(3, "Preset paper-severe".into()),
        Block::Paragraph(
            "A reading of the paper's unpublished setup that reproduces its collapse: sample \
             time 0.1 s, no velocity jumps, third frame of mass 0.28 (ltvkit paper --preset \
             paper-severe runs the whole study with it)."
                .into(),
        ),
        Block::Table(preset_table(e)),
        Block::Heading(3, "Velocity jumps".into()),
        Block::Paragraph(
            "The reconfiguring plants with the frame-boundary velocity jumps off, as configured \
             and doubled, under the configured control law. The jumps are impulses no model can \
             predict: without them the linearization's test loss is numerical round-off and \
             COSMIC's is near the paper's."
                .into(),
        ),
        Block::Table(jumps_table(e, law)),
        Block::Heading(3, "TVERA's Markov parameters".into()),
        Block::Paragraph(markov_finding(e)),
        Block::Table(markov_table(e)),
    ]);
    blocks.extend(figure(1));
    blocks.extend([
        Block::Heading(3, "NLD's disturbance".into()),
        Block::Paragraph(
            "NLD's disturbance is a velocity kick of random size that comes at random while the \
             mass is near z_d (chance ρ_d exp(-(x1 - z_d)² / (2 w_d²)) per sample): each kick \
             offsets the open-loop trajectory for good, while the feedback loop recovers from \
             it. The exposure of the NLD splits (expected kicks from the recorded positions):"
                .into(),
        ),
        Block::Table(exposure_table(e)),
        Block::Bullets(nld_ratios(study)),
        Block::Heading(3, "COSMIC's uncertainty".into()),
        Block::Paragraph(format!(
            "COSMIC's posterior bands on the LTV plant: the fit at its validation-tuned λ = \
             {:.0e}, with the noise covariance estimated from its one-step residuals (noise \
             variance {}), against the entries of the plant's linearization. The bands hold \
             {} of the true entries over the horizon (2σ bands of an exact Gaussian posterior \
             would hold about 0.95).",
            e.bands.lambda,
            value(e.bands.noise_variance),
            value(e.bands.inside)
        )),
        Block::Table(bands_table(e)),
    ]);
    blocks.extend(figure(2));
    blocks
}
