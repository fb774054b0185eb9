//! What `ltvkit paper` runs: the study over one or more seeds and the experiments that explain
//! its departures from the paper.

use ltvkit::error::Result;
use ltvkit::progress::{Deferred, Progress};

use crate::config::Config;
use crate::explain::{explain, explain_bytes, Explanations};
use crate::study::{run_seeds, study_bytes, StudyResults};

/// The studies (one per seed, the configuration's first) and the explaining experiments.
#[derive(Debug, Clone)]
pub struct Reproduction {
    pub runs: Vec<StudyResults>,
    pub explanations: Explanations,
}

/// Bytes [`reproduce`] holds at its peak, roughly: `studies_at_once` studies
/// ([`study_bytes`]) and, beside them, the explaining experiments ([`explain_bytes`]).
pub fn reproduction_bytes(config: &Config, quick: bool, studies_at_once: u64) -> Option<u64> {
    study_bytes(config)?
        .checked_mul(studies_at_once)?
        .checked_add(explain_bytes(config, quick)?)
}

/// [`run_seeds`] for `count` seeds and, beside them, [`explain`] on the configuration's own
/// seed: the two share the threads, and the experiments' progress shows once the studies are
/// done (what is left of them by then).
pub fn reproduce(
    config: &Config,
    quick: bool,
    count: usize,
    progress: &dyn Progress,
) -> Result<Reproduction> {
    let beside = Deferred::new(progress);
    let (runs, explanations) = rayon::join(
        || {
            let runs = run_seeds(config, quick, count, progress);
            beside.show();
            runs
        },
        || explain(config, quick, &beside),
    );
    Ok(Reproduction {
        runs: runs?,
        explanations: explanations?,
    })
}
