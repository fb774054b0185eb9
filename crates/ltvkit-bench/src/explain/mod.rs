//! Experiments that explain where the study departs from the paper, run by the report itself:
//! how severe a reconfiguration must be for the time-invariant LQR to collapse, what the
//! velocity jumps do to the reconfiguring plants, why direct-Markov TVERA fails with the
//! study's ensemble, and how often the NLD trajectories meet the disturbance.

pub mod bands;
pub mod disturbance;
pub mod jumps;
pub mod markov_runs;
pub mod probe;
pub mod severity;

use rayon::prelude::*;
use serde::Serialize;

use crate::config::Config;
use crate::plant::{Plant, Scenario};
use crate::preset::Preset;
use crate::study::quick_config;
use ltvkit::error::Result;
use ltvkit::progress::Progress;

pub use disturbance::Exposure;
pub use jumps::JumpPoint;
pub use markov_runs::{MarkovPoint, MarkovStudy};
pub use probe::Probe;
pub use severity::SeverityPoint;

/// One reconfiguring plant under a preset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PresetProbe {
    pub preset: String,
    pub scenario: Scenario,
    pub probes: Vec<Probe>,
}

/// Every explaining experiment of one configuration (the study's first seed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Explanations {
    pub severity: Vec<SeverityPoint>,
    /// The reconfiguring plants under [`Preset::PaperSevere`] (with the configuration's seed).
    pub preset: Vec<PresetProbe>,
    pub jumps: Vec<JumpPoint>,
    pub markov: MarkovStudy,
    pub disturbance: Vec<Exposure>,
    /// COSMIC's ±2σ bands over the LTV plant's linearization.
    pub bands: bands::Bands,
}

/// Runs the experiments on `config` (with `--quick`'s smaller splits, grids and sweeps when
/// `quick`).
pub fn explain(config: &Config, quick: bool, progress: &dyn Progress) -> Result<Explanations> {
    config.validate()?;
    let config = if quick {
        quick_config(config)
    } else {
        config.clone()
    };
    let (severities, scales) = (severities(quick), run_scales(quick));
    progress.start("explaining experiments", 6);
    let mut severe = Preset::PaperSevere.config();
    severe.seed = config.seed;
    if quick {
        severe = quick_config(&severe);
    }
    // The six experiments are independent: they run in parallel, each reporting when done.
    fn advance<T>(progress: &dyn Progress) -> impl Fn(&T) + '_ {
        move |_| progress.advance()
    }
    let ((severity, (preset, jumps)), (markov, (disturbance, bands))) = rayon::join(
        || {
            rayon::join(
                || severity::sweep(&config, severities).inspect(advance(progress)),
                || {
                    rayon::join(
                        || preset_probes(&severe).inspect(advance(progress)),
                        || jumps::ablation(&config).inspect(advance(progress)),
                    )
                },
            )
        },
        || {
            rayon::join(
                || markov_runs::study(&config, scales).inspect(advance(progress)),
                || {
                    rayon::join(
                        || disturbance::exposure(&config).inspect(advance(progress)),
                        || bands::bands(&config).inspect(advance(progress)),
                    )
                },
            )
        },
    );
    progress.finish();
    Ok(Explanations {
        severity: severity?,
        preset: preset?,
        jumps: jumps?,
        markov: markov?,
        disturbance: disturbance?,
        bands: bands?,
    })
}

/// `point` at each of `values` on both reconfiguring plants (plant outer), the points in
/// parallel, collected in order.
fn on_reconfiguring_plants<T, R>(
    values: &[T],
    point: impl Fn(Scenario, T) -> Result<R> + Sync,
) -> Result<Vec<R>>
where
    T: Copy + Send + Sync,
    R: Send,
{
    let points: Vec<(Scenario, T)> = [Scenario::InstReconfig, Scenario::Reconfig]
        .into_iter()
        .flat_map(|scenario| values.iter().map(move |&v| (scenario, v)))
        .collect();
    points
        .into_par_iter()
        .map(|(scenario, value)| point(scenario, value))
        .collect()
}

/// The severities swept (fewer with `--quick`).
fn severities(quick: bool) -> &'static [f64] {
    if quick {
        &[0.0, 1.0, 4.0, 8.0, 10.0]
    } else {
        &severity::SEVERITIES
    }
}

/// The forced-run multiples of the Markov-runs experiment (fewer with `--quick`).
fn run_scales(quick: bool) -> &'static [usize] {
    if quick {
        &[1, 2, 4]
    } else {
        &markov_runs::RUN_SCALES
    }
}

/// Bytes [`explain`] holds at its peak, roughly and at most: the Markov-runs experiment's
/// ensembles and, as if all ran at once, every probed plant variant's train, validation and
/// test splits (twice over, as [`crate::study::study_bytes`] counts them).
pub fn explain_bytes(config: &Config, quick: bool) -> Option<u64> {
    let s = &config.splits;
    let splits = [&s.train, &s.validation, &s.test];
    let forced = splits.iter().map(|split| split.forced).sum();
    let free = splits.iter().map(|split| split.free).sum();
    let steps = config.plant.steps().ok()?;
    let probe = crate::experiment::dataset_bytes(forced, free, steps).ok()?;
    // Both reconfiguring plants at each severity and jump scale, and under the severe preset.
    let variants = 2 * (severities(quick).len() + jumps::JUMP_SCALES.len() + 1) as u64;
    probe
        .checked_mul(2 * variants)?
        .checked_add(markov_runs::study_bytes(config, run_scales(quick))?)
}

/// The reconfiguring plants probed under the severe preset's configuration `severe`.
fn preset_probes(severe: &Config) -> Result<Vec<PresetProbe>> {
    [Scenario::InstReconfig, Scenario::Reconfig]
        .into_iter()
        .map(|scenario| {
            Ok(PresetProbe {
                preset: Preset::PaperSevere.name().to_string(),
                scenario,
                probes: probe::probe(
                    severe,
                    &Plant::new(scenario, &severe.plant)?,
                    &severity::LAWS,
                )?,
            })
        })
        .collect()
}

/// The median of a non-empty sample (the upper one of an even count).
fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted[sorted.len() / 2]
}
