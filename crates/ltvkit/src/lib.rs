#![doc = include_str!("../README.md")]

pub mod control;
pub mod data;
pub mod discretize;
pub mod error;
pub mod identify;
pub(crate) mod linalg;
pub mod metrics;
pub mod model;
pub mod progress;
pub mod residuals;
pub mod tune;

/// The traits and types most code needs in scope: `use ltvkit::prelude::*;`.
pub mod prelude {
    pub use crate::identify::{Fit, Method, Params};
    pub use crate::{Dataset, Error, LtvModel, Result, Trajectory};
}

pub use nalgebra;

pub use data::{Dataset, Trajectory};
pub use error::{Error, Result};
pub use identify::{Fit, Method, Params, Registry};
pub use model::LtvModel;
