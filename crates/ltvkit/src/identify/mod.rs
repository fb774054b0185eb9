//! Identification methods: trajectory data in, an LTV model with the method's diagnostics out.
//!
//! Every method follows one convention (after linfa): its unchecked hyperparameters are a plain
//! serde struct implementing [`Params`]; [`Params::check`] validates them and gives the
//! [`Method`]; [`Method::fit`] returns a [`Fit`]: the model plus the method's own diagnostics
//! (COSMIC's cost terms, the LTVModels solver's iterations and status, the TVERA/TVOKID Hankel
//! singular values). Each method also knows its default tuning grid and how to fit a whole grid
//! at once, reusing what it can (COSMIC's statistics, warm starts for LTVModels), so that
//! [`crate::tune::tune`] is the one tuning code for every caller.
//!
//! [`Registry`] lists the methods by name behind an object-safe face ([`AnyMethod`]) for front
//! ends such as the command line; adding a method is writing its module and one registry entry.

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::data::{Dataset, DatasetView};
use crate::error::Result;
use crate::model::LtvModel;

pub mod cosmic;
pub mod cosmic_io;
pub mod lti;
pub mod markov;
mod registry;
pub mod tv;
pub mod tvera;
pub mod tvokid;

pub use cosmic::{
    Cosmic, CosmicCost, CosmicDiagnostics, CosmicGrid, CosmicParams, CosmicStats,
    CosmicUncertainty, CovarianceMode, LCurve, Lambda, Noise,
};
pub use lti::{Lti, LtiDiagnostics, LtiGrid, LtiParams};
pub use registry::{params_from_json, AnyMethod, FitSummary, Registry, TuneSummary, TunedPoint};
pub use tv::{DifferenceOrder, RefitParams, Tv, TvDiagnostics, TvGrid, TvParams, TvStatus};
pub use tvera::{RealizationSummary, Tvera, TveraGrid, TveraParams};
pub use tvokid::{Tvokid, TvokidGrid, TvokidParams};

/// A method's unchecked hyperparameters: a serde struct whose `Default` is the method's
/// defaults (which work without tuning) and whose unknown keys are errors.
pub trait Params:
    Clone + std::fmt::Debug + PartialEq + Default + Serialize + DeserializeOwned + Send + Sync + 'static
{
    /// The method these parameters configure.
    type Method: Method<Params = Self>;

    /// Validates every field that does not depend on the data.
    fn check(&self) -> Result<Self::Method>;
}

/// An identification method with validated hyperparameters.
pub trait Method: Sized + Sync {
    type Params: Params<Method = Self>;
    /// What a fit reports besides the model.
    type Diagnostics: Clone + std::fmt::Debug + Serialize + Send + Sync;
    /// The values a tuning grid sweeps (serde, with the default grid as `Default`).
    type Grid: Clone + std::fmt::Debug + Default + Serialize + DeserializeOwned + Send + Sync;

    /// The name on the command line and in files, e.g. `cosmic`.
    const NAME: &'static str;

    fn params(&self) -> &Self::Params;

    /// Fits a model covering the data's horizon.
    fn fit(&self, data: &Dataset) -> Result<Fit<Self::Diagnostics>>;

    /// The tuned hyperparameters in the short form the reports print, e.g. `lambda=3e-2`.
    fn describe(params: &Self::Params) -> String;

    /// The points of `grid`: `base` with the swept values put in. Callers with a grid from
    /// outside use [`crate::tune::expand`], which checks it first.
    fn grid(base: &Self::Params, grid: &Self::Grid) -> Vec<Self::Params>;

    /// Checks a grid before [`Method::grid`] expands it: bounds, and at most
    /// [`crate::tune::MAX_GRID_POINTS`] points. The default accepts every grid, right for grids
    /// that list their values (a list is as long as its input).
    fn check_grid(_grid: &Self::Grid) -> Result<()> {
        Ok(())
    }

    /// Which swept value of `params` lies on an edge of `grid` (its smallest or largest value,
    /// of two or more), in words, e.g. `lambda = 1e-6 at the lower edge of its grid`: a tuned
    /// point there may not be the best the method can do. The default knows no edges.
    fn grid_edge(_params: &Self::Params, _grid: &Self::Grid) -> Option<String> {
        None
    }

    /// An upper estimate of the bytes one fit allocates beyond its data, so that a front end can
    /// refuse work that would not fit in memory before starting it. The default allows 40
    /// [`DataShape::blocks`] per step.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        shape.blocks(40)
    }

    /// Fits every point of a grid on `data`, results in grid order. The default fits each point
    /// on its own, in parallel; methods override it to share work between points.
    fn fit_grid(grid: &[Self::Params], data: &Dataset) -> Vec<Result<Fit<Self::Diagnostics>>> {
        use rayon::prelude::*;
        grid.par_iter()
            .map(|params| params.check()?.fit(data))
            .collect()
    }
}

/// The size of the data a fit sees, for memory estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataShape {
    pub n_states: usize,
    pub n_inputs: usize,
    /// Steps N of the longest trajectory.
    pub horizon: usize,
    pub trajectories: usize,
}

impl DataShape {
    pub fn of(data: &Dataset) -> Self {
        DataShape::of_view(&data.view())
    }

    pub fn of_view(data: &DatasetView) -> Self {
        DataShape {
            n_states: data.n_states(),
            n_inputs: data.n_inputs(),
            horizon: data.horizon(),
            trajectories: data.len(),
        }
    }

    /// Bytes of `count` blocks per step, each `(p + q)² + (p + q) + 1` float64 values (a square
    /// block, a row of it and the small change of a separate allocation), saturating.
    pub fn blocks(&self, count: u64) -> u64 {
        let s = (self.n_states + self.n_inputs) as u64;
        let block = s.saturating_mul(s).saturating_add(s).saturating_add(1);
        (self.horizon as u64 + 1)
            .saturating_mul(count)
            .saturating_mul(block)
            .saturating_mul(8)
    }
}

/// A fitted model and the method's diagnostics of the fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit<D> {
    pub model: LtvModel,
    pub diagnostics: D,
}
