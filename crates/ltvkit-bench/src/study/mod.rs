//! The paper's study end to end: scenarios x methods -> tables and figure data.

mod pipeline;
mod reproduction;
mod residuals;
mod results;
mod seeds;

pub use pipeline::{quick_config, run_study, study_bytes};
pub use reproduction::{reproduce, reproduction_bytes, Reproduction};
pub use seeds::{run_seeds, summarize, ModelOverSeeds, OverSeeds};

pub use results::*;
