//! Time-invariant least squares: one `(A, B)` fitted to every transition of every trajectory,
//! `min Σ_k Σ_l ‖Cᵀ v_l(k) - x_l(k+1)‖²` (+ an optional ridge `ρ ‖C‖_F²`), solved from the pooled
//! per-step statistics `(Σ_k S_k + ρ I) C = Σ_k Θ_k`. It is COSMIC's limit as λ → ∞ and the
//! "Time-invariant" data-driven baseline; the model repeats `(A, B)` over the data horizon.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{Error, Result};
use crate::identify::statistics::StepStatistics;
use crate::identify::{DataShape, Fit, GridEdge, GridValue, Method, Params};
use crate::model::LtvModel;

/// Time-invariant least-squares hyperparameters (unchecked).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LtiParams {
    /// Ridge weight ρ ≥ 0 added to the normal matrix. Default 0 (plain least squares, which
    /// needs the regressors to span R^d); ρ > 0 makes rank-deficient data solvable.
    pub ridge: f64,
}

impl Params for LtiParams {
    type Method = Lti;

    /// Validates the ridge weight (finite, ≥ 0).
    fn check(&self) -> Result<Lti> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(Error::param(
                "ridge",
                format!("must be finite and >= 0, got {}", self.ridge),
            ));
        }
        Ok(Lti { params: *self })
    }
}

/// The time-invariant least-squares identifier with validated parameters.
///
/// ```
/// use ltvkit::identify::LtiParams;
/// use ltvkit::nalgebra::DMatrix;
/// use ltvkit::prelude::*;
/// # fn main() -> ltvkit::Result<()> {
/// let truth = LtvModel::time_invariant(
///     DMatrix::from_row_slice(2, 2, &[0.9, 0.1, 0.0, 0.8]),
///     DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
///     50,
///     0.1,
/// )?;
/// let u = DMatrix::from_fn(1, 50, |_, k| (k as f64 * 0.9).sin());
/// let x = truth.rollout(DMatrix::from_column_slice(2, 1, &[1.0, -1.0]).column(0), &u)?;
/// let data = Dataset::new(vec![Trajectory::new(x, u)?], 0.1, 0.0)?;
/// let fit = LtiParams::default().check()?.fit(&data.view())?;
/// assert!((fit.model.a(0) - truth.a(0)).amax() < 1e-12);
/// assert!(fit.diagnostics.fidelity < 1e-12);
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lti {
    params: LtiParams,
}

/// What a time-invariant fit reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LtiDiagnostics {
    /// `1/(2N) Σ_k Σ_l ‖Cᵀ v_l(k) - x_l(k+1)‖²` at the fitted `(A, B)`.
    pub fidelity: f64,
}

/// The ridge weights a tuning run sweeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LtiGrid {
    /// Default: plain least squares only.
    pub ridge: Vec<f64>,
}

impl Default for LtiGrid {
    fn default() -> Self {
        LtiGrid { ridge: vec![0.0] }
    }
}

impl Lti {
    /// `(A, B)` from accumulated statistics.
    pub fn solve(&self, stats: &StepStatistics) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        if self.params.ridge == 0.0 {
            stats.check_span()?;
        } else if stats.horizon() == 0 {
            return Err(Error::insufficient(
                "time-invariant least squares: no data accumulated",
                1,
                0,
            ));
        }
        let p = stats.n_states();
        let d = p + stats.n_inputs();
        let gram = stats.pooled_gram() + DMatrix::identity(d, d) * self.params.ridge;
        let c = gram
            .cholesky()
            .ok_or_else(|| Error::NotPositiveDefinite {
                what: "time-invariant least squares: the pooled normal matrix".into(),
                block: 0,
            })?
            .solve(&stats.pooled_cross());
        let a = c.rows(0, p).transpose();
        let b = c.rows(p, d - p).transpose();
        Ok((a, b))
    }
}

impl Method for Lti {
    type Params = LtiParams;
    type Diagnostics = LtiDiagnostics;
    type Grid = LtiGrid;
    const NAME: &'static str = "lti";
    const SUMMARY: &'static str =
        "time-invariant least squares: one (A, B) for every step (optionally ridge-regularized)";
    const FROM_STATISTICS: bool = true;

    fn params(&self) -> &LtiParams {
        &self.params
    }

    fn fit(&self, data: &DatasetView) -> Result<Fit<LtiDiagnostics>> {
        self.fit_statistics(&StepStatistics::from_view(data)?, data.dt())
    }

    /// The time-invariant fit over the statistics' horizon.
    fn fit_statistics(&self, stats: &StepStatistics, dt: f64) -> Result<Fit<LtiDiagnostics>> {
        let (a, b) = self.solve(stats)?;
        let model = LtvModel::time_invariant(a, b, stats.horizon(), dt)?;
        let fidelity = stats.data_fidelity(&model)?;
        Ok(Fit {
            model,
            diagnostics: LtiDiagnostics { fidelity },
        })
    }

    /// The per-step statistics it pools, and the model repeated over the horizon.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        shape.blocks(6)
    }

    fn describe(params: &LtiParams) -> String {
        format!("ridge={}", params.ridge)
    }

    fn grid_edges(params: &LtiParams, grid: &LtiGrid) -> Vec<GridEdge> {
        GridEdge::of("ridge", params.ridge, &grid.ridge, GridValue::Weight)
            .into_iter()
            .collect()
    }

    fn grid(_base: &LtiParams, grid: &LtiGrid) -> Vec<LtiParams> {
        grid.ridge
            .iter()
            .map(|&ridge| LtiParams { ridge })
            .collect()
    }

    /// One set of statistics for every ridge weight.
    fn fit_grid(grid: &[LtiParams], data: &DatasetView) -> Vec<Result<Fit<LtiDiagnostics>>> {
        match StepStatistics::from_view(data) {
            Ok(stats) => Self::fit_grid_statistics(grid, &stats, data.dt()),
            Err(e) => grid.iter().map(|_| Err(e.clone())).collect(),
        }
    }
}
