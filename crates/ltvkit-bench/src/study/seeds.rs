//! The study over several seeds: every cell of both tables as a mean with its 95 % interval,
//! and how often each model was the best identified one.

use serde::Serialize;

use ltvkit::error::{Error, Result};
use ltvkit::metrics::mean_ci95;
use ltvkit::progress::{NoProgress, Progress};
use rayon::prelude::*;

use crate::config::Config;
use crate::plant::Scenario;
use crate::study::{run_study, ModelId, ModelKind, StudyResults};

/// One table cell over seeds: the mean and 95 % interval half-width of its finite values, and
/// in how many seeds it had none (the fit failed, or the rollout or loop diverged).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OverSeeds {
    /// `None` when no seed gave a finite value.
    pub mean: Option<f64>,
    /// +inf with one finite value.
    pub half_width: Option<f64>,
    pub finite: usize,
    pub missing: usize,
}

impl OverSeeds {
    fn of(values: impl Iterator<Item = Option<f64>>) -> Self {
        let all: Vec<Option<f64>> = values.collect();
        let finite: Vec<f64> = all
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        let interval = mean_ci95(&finite);
        OverSeeds {
            mean: interval.map(|(m, _)| m),
            half_width: interval.map(|(_, h)| h),
            finite: finite.len(),
            missing: all.len() - finite.len(),
        }
    }
}

/// One model on one scenario over every seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelOverSeeds {
    pub scenario: Scenario,
    pub model: ModelId,
    /// Mean test prediction loss (Table 1).
    pub test_loss: OverSeeds,
    /// Closed-loop mean tracking error (Table 2's mean column).
    pub tracking_mean: OverSeeds,
    /// Seeds in which it had the lowest mean test loss of the identified models (ties count
    /// for each); 0 for baselines.
    pub best_identified: usize,
}

/// The study for `count` seeds: the configuration's and the ones after it (its other numbers
/// unchanged), in order. Several seeds run in parallel and report one unit of progress each;
/// every study draws only from its own seed, so the results do not depend on the threads.
pub fn run_seeds(
    config: &Config,
    quick: bool,
    count: usize,
    progress: &dyn Progress,
) -> Result<Vec<StudyResults>> {
    if count == 0 {
        return Err(Error::insufficient("no seeds to run the study over", 1, 0));
    }
    let with_seed = |i: usize| {
        let mut c = config.clone();
        c.seed = config.seed.wrapping_add(i as u64);
        c
    };
    if count == 1 {
        return Ok(vec![run_study(&with_seed(0), quick, progress)?]);
    }
    progress.start("seeds", count as u64);
    let runs = (0..count)
        .into_par_iter()
        .map(|i| {
            let run = run_study(&with_seed(i), quick, &NoProgress);
            progress.advance();
            run
        })
        .collect::<Result<Vec<_>>>();
    progress.finish();
    runs
}

/// Every (scenario, model) cell over the runs, in the first run's table order.
pub fn summarize(runs: &[StudyResults]) -> Vec<ModelOverSeeds> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (si, s) in first.scenarios.iter().enumerate() {
        for (mi, m) in s.models.iter().enumerate() {
            let cells = || runs.iter().map(move |r| &r.scenarios[si].models[mi]);
            let best_identified = if m.model.kind() == ModelKind::Identified {
                runs.iter()
                    .filter(|r| {
                        let models = &r.scenarios[si].models;
                        let loss = |k: usize| models[k].test_loss.as_ref().map(|l| l.mean);
                        let best = models
                            .iter()
                            .enumerate()
                            .filter(|(_, x)| x.model.kind() == ModelKind::Identified)
                            .filter_map(|(k, _)| loss(k))
                            .fold(f64::INFINITY, f64::min);
                        best.is_finite() && loss(mi) == Some(best)
                    })
                    .count()
            } else {
                0
            };
            out.push(ModelOverSeeds {
                scenario: s.scenario,
                model: m.model,
                test_loss: OverSeeds::of(cells().map(|c| c.test_loss.as_ref().map(|l| l.mean))),
                tracking_mean: OverSeeds::of(cells().map(|c| c.tracking.map(|t| t.mean))),
                best_identified,
            });
        }
    }
    out
}
