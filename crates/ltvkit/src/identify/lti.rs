//! Time-invariant least squares: one `(A, B)` fitted to every transition of every trajectory,
//! `min Σ_k Σ_l ‖Cᵀ v_l(k) - x_l(k+1)‖²` (+ an optional ridge `ρ ‖C‖_F²`), solved from the pooled
//! COSMIC statistics `(Σ_k S_k + ρ I) C = Σ_k Θ_k`. It is COSMIC's limit as λ → ∞ and the
//! "Time-invariant" data-driven baseline; the model repeats `(A, B)` over the data horizon.

use nalgebra::DMatrix;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::identify::cosmic::CosmicStats;
use crate::identify::Identifier;
use crate::model::LtvModel;

/// Time-invariant least-squares hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LtiParams {
    /// Ridge weight ρ ≥ 0 added to the normal matrix. Default 0 (plain least squares, which
    /// needs the regressors to span R^d); ρ > 0 makes rank-deficient data solvable.
    pub ridge: f64,
}

impl LtiParams {
    /// Validates the ridge weight (finite, ≥ 0).
    pub fn check(self) -> Result<Lti> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(Error::param(
                "ridge",
                format!("must be finite and >= 0, got {}", self.ridge),
            ));
        }
        Ok(Lti { params: self })
    }
}

/// The time-invariant least-squares identifier with validated parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lti {
    params: LtiParams,
}

impl Lti {
    pub fn params(&self) -> &LtiParams {
        &self.params
    }

    /// `(A, B)` from accumulated statistics.
    pub fn solve(&self, stats: &CosmicStats) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        if self.params.ridge == 0.0 {
            stats.check_span()?;
        } else if stats.horizon() == 0 {
            return Err(Error::InsufficientData(
                "time-invariant least squares: no data accumulated".into(),
            ));
        }
        let p = stats.n_states();
        let d = p + stats.n_inputs();
        let gram = stats.pooled_gram() + DMatrix::identity(d, d) * self.params.ridge;
        let c = gram
            .cholesky()
            .ok_or_else(|| {
                Error::Numerical(
                    "time-invariant least squares: pooled normal matrix is not positive definite"
                        .into(),
                )
            })?
            .solve(&stats.pooled_cross());
        let a = c.rows(0, p).transpose();
        let b = c.rows(p, d - p).transpose();
        Ok((a, b))
    }

    /// The time-invariant model over the statistics' horizon.
    pub fn solve_model(&self, stats: &CosmicStats, dt: f64) -> Result<LtvModel> {
        let (a, b) = self.solve(stats)?;
        LtvModel::time_invariant(a, b, stats.horizon(), dt)
    }
}

impl Identifier for Lti {
    fn name(&self) -> &'static str {
        "lti"
    }

    fn hyperparameters(&self) -> String {
        format!("ridge={}", self.params.ridge)
    }

    fn fit(&self, data: &Dataset) -> Result<LtvModel> {
        self.solve_model(&CosmicStats::from_dataset(data)?, data.dt())
    }
}
