//! The paper's study end to end: scenarios x methods -> tables and figure data.

mod results;

pub use results::*;
