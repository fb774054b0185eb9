//! The paper's study end to end: scenarios x methods -> tables and figure data.

mod pipeline;
mod results;

pub use pipeline::{quick_config, run_study};

pub use results::*;
