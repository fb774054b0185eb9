//! ltvkit: identification of linear time-varying (LTV) models from trajectory data, finite-horizon
//! LQR on them, and the benchmark that compares methods by prediction and tracking on the true
//! (simulated) plants.
//!
//! The library does no file I/O and prints nothing; the `ltvkit` CLI crate does.

pub mod control;
pub mod data;
pub mod discretize;
pub mod error;
pub mod identify;
pub(crate) mod linalg;
pub mod metrics;
pub mod model;
pub mod progress;
pub mod tune;

/// The traits and types most code needs in scope: `use ltvkit::prelude::*;`.
pub mod prelude {
    pub use crate::identify::{Fit, Method, Params};
    pub use crate::{Dataset, Error, LtvModel, Result, Trajectory};
}

pub use data::{Dataset, Trajectory};
pub use error::{Error, Result};
pub use identify::{Fit, Method, Params, Registry};
pub use model::LtvModel;
