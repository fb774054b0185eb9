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

use crate::data::DatasetView;
use crate::error::Result;
use crate::model::LtvModel;

pub mod cosmic;
pub mod cosmic_io;
pub mod lti;
pub mod markov;
mod registry;
pub mod statistics;
pub mod tv;
pub mod tvera;
pub mod tvokid;
#[cfg(feature = "test-method")]
pub mod windowed;

pub use cosmic::{
    Cosmic, CosmicCost, CosmicDiagnostics, CosmicGrid, CosmicParams, CosmicUncertainty,
    CovarianceMode, LCurve, Lambda, Noise,
};
pub use cosmic_io::{CosmicIo, CosmicIoDiagnostics, CosmicIoParams, CosmicIoStatus};
pub use lti::{Lti, LtiDiagnostics, LtiGrid, LtiParams};
pub use registry::{AnyMethod, FitSummary, LCurveSummary, Registry, TuneSummary, TunedPoint};
pub use statistics::StepStatistics;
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
///
/// Every method fits trajectory data ([`Method::fit`], [`Method::fit_grid`]). A method whose data
/// enter only through the per-step statistics ([`Method::FROM_STATISTICS`]) also fits from them,
/// so that shards reduced apart or files streamed one at a time need not be held at once; the
/// L-curve and the posterior uncertainty are further capabilities of some methods. What a method
/// does not do returns [`Error::Unsupported`](crate::Error::Unsupported) naming it.
pub trait Method: Sized + Sync {
    type Params: Params<Method = Self>;
    /// What a fit reports besides the model.
    type Diagnostics: Clone + std::fmt::Debug + Serialize + Send + Sync;
    /// The values a tuning grid sweeps (serde, with the default grid as `Default`).
    type Grid: Clone + std::fmt::Debug + Default + Serialize + DeserializeOwned + Send + Sync;

    /// The name on the command line and in files, e.g. `cosmic`.
    const NAME: &'static str;

    /// What the method fits, in one line, for the front ends' listings.
    const SUMMARY: &'static str;

    /// True when the data enter the fit only through the per-step statistics: the method then
    /// fits from [`StepStatistics`] ([`Method::fit_statistics`]).
    const FROM_STATISTICS: bool = false;

    fn params(&self) -> &Self::Params;

    /// Fits a model covering the data's horizon. The data may come from a view whose values
    /// have not been scanned ([`DatasetView::shapes_only`]): a non-finite value is an error.
    fn fit(&self, data: &DatasetView) -> Result<Fit<Self::Diagnostics>>;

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

    /// The swept values of `params` that lie on an edge of `grid` (its smallest or largest
    /// value, of two or more): a tuned point there may not be the best the method can do.
    fn grid_edges(_params: &Self::Params, _grid: &Self::Grid) -> Vec<GridEdge> {
        Vec::new()
    }

    /// An upper estimate of the bytes one fit allocates beyond its data, so that a front end can
    /// refuse work that would not fit in memory before starting it. The default allows 40
    /// [`DataShape::blocks`] per step.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        shape.blocks(40)
    }

    /// Fits every point of a grid on `data`, results in grid order. The default fits each point
    /// on its own, in parallel; methods override it to share work between points.
    fn fit_grid(grid: &[Self::Params], data: &DatasetView) -> Vec<Result<Fit<Self::Diagnostics>>> {
        use rayon::prelude::*;
        grid.par_iter()
            .map(|params| params.check()?.fit(data))
            .collect()
    }

    /// The fit from per-step statistics with sample time `dt`, for the methods that are
    /// [`Method::FROM_STATISTICS`].
    fn fit_statistics(&self, _stats: &StepStatistics, _dt: f64) -> Result<Fit<Self::Diagnostics>> {
        Err(unsupported::<Self>(
            "fits the trajectories themselves, not their per-step statistics",
        ))
    }

    /// [`Method::fit_grid`] from per-step statistics.
    fn fit_grid_statistics(
        grid: &[Self::Params],
        stats: &StepStatistics,
        dt: f64,
    ) -> Vec<Result<Fit<Self::Diagnostics>>> {
        grid.iter()
            .map(|params| params.check()?.fit_statistics(stats, dt))
            .collect()
    }

    /// Hyperparameters from the training data alone: the fit at the corner of the L-curve over
    /// `grid` (the method's own L-curve grid when `None`), the other hyperparameters from
    /// `base`; the chosen hyperparameters, the fit and the curve.
    fn fit_l_curve(
        _base: &Self::Params,
        _grid: Option<&Self::Grid>,
        _training: Training,
    ) -> Result<LCurveFit<Self>> {
        Err(unsupported::<Self>("has no L-curve"))
    }

    /// The fit and the posterior uncertainty of its model's entries for the noise covariance
    /// `noise`.
    fn fit_with_uncertainty(
        &self,
        _data: &DatasetView,
        _noise: &Noise,
    ) -> Result<(Fit<Self::Diagnostics>, CosmicUncertainty)> {
        Err(unsupported::<Self>("gives no posterior uncertainty"))
    }
}

/// What a method is fitted on: trajectories, or (for the methods that fit from them,
/// [`Method::FROM_STATISTICS`]) their per-step statistics with the sample time.
#[derive(Debug, Clone, Copy)]
pub enum Training<'a> {
    Data(&'a DatasetView<'a>),
    Statistics { stats: &'a StepStatistics, dt: f64 },
}

impl Training<'_> {
    pub fn dt(&self) -> f64 {
        match self {
            Training::Data(data) => data.dt(),
            Training::Statistics { dt, .. } => *dt,
        }
    }

    /// The per-step statistics: those given, or those of the data.
    pub fn statistics(&self) -> Result<std::borrow::Cow<'_, StepStatistics>> {
        match self {
            Training::Data(data) => Ok(std::borrow::Cow::Owned(StepStatistics::from_view(data)?)),
            Training::Statistics { stats, .. } => Ok(std::borrow::Cow::Borrowed(stats)),
        }
    }
}

/// The hyperparameters the L-curve chose, their fit, and the curve.
pub type LCurveFit<M> = (
    <M as Method>::Params,
    Fit<<M as Method>::Diagnostics>,
    LCurve,
);

/// [`Error::Unsupported`](crate::Error::Unsupported) of `M`.
fn unsupported<M: Method>(what: &str) -> crate::Error {
    crate::Error::Unsupported {
        method: M::NAME.to_string(),
        what: what.to_string(),
    }
}

/// A tuned value on an edge of its grid: the best value may lie beyond it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GridEdge {
    /// What the value is, as the method's short form names it (`lambda`, `p = q`).
    pub name: &'static str,
    pub value: GridValue,
    pub side: GridSide,
}

/// A swept value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum GridValue {
    /// A weight on a logarithmic grid (λ, a ridge).
    Weight(f64),
    /// A size or an order.
    Count(usize),
}

/// Which edge of its grid a value lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GridSide {
    Lower,
    Upper,
}

impl GridEdge {
    /// The edge `value` lies on among the grid's `values`, if it is the smallest or the largest
    /// of two or more distinct ones.
    pub fn of<T: PartialOrd + Copy>(
        name: &'static str,
        value: T,
        values: &[T],
        as_value: impl Fn(T) -> GridValue,
    ) -> Option<GridEdge> {
        let below = values.iter().filter(|&&v| v < value).count();
        let above = values.iter().filter(|&&v| v > value).count();
        let side = match (below, above) {
            _ if values.len() < 2 || below + above == 0 => return None,
            (0, _) => GridSide::Lower,
            (_, 0) => GridSide::Upper,
            _ => return None,
        };
        Some(GridEdge {
            name,
            value: as_value(value),
            side,
        })
    }
}

impl std::fmt::Display for GridEdge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let side = match self.side {
            GridSide::Lower => "lower",
            GridSide::Upper => "upper",
        };
        match self.value {
            GridValue::Weight(v) => write!(f, "{} = {v:.0e}", self.name)?,
            GridValue::Count(v) => write!(f, "{} = {v}", self.name)?,
        }
        write!(f, " at the {side} edge of its grid")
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
    pub fn of(data: &DatasetView) -> Self {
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
