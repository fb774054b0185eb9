//! The paper's study end to end: scenarios x methods -> tables and figure data.

mod pipeline;
mod results;
mod seeds;

pub use pipeline::{quick_config, run_study};
pub use seeds::{run_seeds, summarize, ModelOverSeeds, OverSeeds};

pub use results::*;
