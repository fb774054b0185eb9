//! What `ltvkit paper` runs: the study over one or more seeds and the experiments that explain
//! its departures from the paper.

use ltvkit::error::Result;
use ltvkit::progress::Progress;

use crate::config::Config;
use crate::explain::{explain, Explanations};
use crate::study::{run_seeds, StudyResults};

/// The studies (one per seed, the configuration's first) and the explaining experiments.
#[derive(Debug, Clone)]
pub struct Reproduction {
    pub runs: Vec<StudyResults>,
    pub explanations: Explanations,
}

/// [`run_seeds`] for `count` seeds, then [`explain`] on the configuration's own seed.
pub fn reproduce(
    config: &Config,
    quick: bool,
    count: usize,
    progress: &dyn Progress,
) -> Result<Reproduction> {
    let runs = run_seeds(config, quick, count, progress)?;
    let explanations = explain(config, quick, progress)?;
    Ok(Reproduction { runs, explanations })
}
