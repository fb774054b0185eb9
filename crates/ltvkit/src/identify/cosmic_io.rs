//! Output-COSMIC: COSMIC from partial observations `y(k) = H x(k)` with a known `H`
//! (`ny x n`, `ny < n` allowed). It minimizes, over the states of every trajectory and the
//! dynamics,
//!
//! `J = Σ_l Σ_k ‖y_l(k) - H x_l(k)‖²_{R⁻¹} + Σ_l Σ_k ‖x_l(k+1) - A(k) x_l(k) - B(k) u_l(k)‖²
//!      + Σ_k λ_k ‖C(k+1) - C(k)‖²_F`
//!
//! When `H` has full column rank the states are the weighted least-squares `x̂ = (HᵀR⁻¹H)⁻¹
//! HᵀR⁻¹ y` and one COSMIC fit on them is the answer. Otherwise it alternates a state step
//! (an RTS smoother per trajectory, `smoother`) and a COSMIC step on the estimated states,
//! from a constant model realized from the input-output frequency response
//! (`lti_init`), until `J` changes by less than the tolerance (relative to `max(J, 1)`) or
//! the iteration cap is reached; `J` is reported at every iteration. These are the sid
//! toolbox's definitions (`ltv_disc_io`), so results compare one to one.

use nalgebra::{DMatrix, DMatrixView};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::{DatasetView, TrajectoryView};
use crate::error::{Error, Result};
use crate::identify::cosmic::{step_variations, Cosmic, CosmicGrid, CosmicParams, Lambda};
use crate::identify::{DataShape, Fit, GridEdge, Method, Params};
use crate::model::LtvModel;
use crate::residuals::one_step_residual;

mod lti_init;
mod rows;
mod smoother;

use smoother::{smooth, Observation, SmootherWorkspace};

/// The defaults of the alternation: the relative change of J that ends it, and its cap.
pub const DEFAULT_TOLERANCE: f64 = 1e-6;
pub const DEFAULT_MAX_ITERATIONS: usize = 50;

/// The settings of an Output-COSMIC fit (unchecked). H has no default: the default is empty,
/// which [`Params::check`] refuses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CosmicIoParams {
    /// The observation matrix H (`ny x n`): its columns set the number of states.
    #[serde(with = "rows")]
    pub h: DMatrix<f64>,
    /// COSMIC's smoothness weight.
    pub lambda: Lambda,
    /// The measurement noise covariance R (`ny x ny`, symmetric positive definite); `None`
    /// is the identity.
    #[serde(with = "rows::optional", alias = "noise_cov")]
    pub noise: Option<DMatrix<f64>>,
    /// The alternation stops when `|J_t - J_{t-1}| / max(|J_{t-1}|, 1)` falls below this.
    pub tolerance: f64,
    pub max_iterations: usize,
}

impl Default for CosmicIoParams {
    fn default() -> Self {
        CosmicIoParams::new(DMatrix::zeros(0, 0), CosmicParams::default().lambda)
    }
}

impl CosmicIoParams {
    /// The settings with the default tolerance and cap and `R = I`.
    pub fn new(h: DMatrix<f64>, lambda: impl Into<Lambda>) -> Self {
        CosmicIoParams {
            h,
            lambda: lambda.into(),
            noise: None,
            tolerance: DEFAULT_TOLERANCE,
            max_iterations: DEFAULT_MAX_ITERATIONS,
        }
    }
}

impl Params for CosmicIoParams {
    type Method = CosmicIo;

    /// Validates every setting that does not depend on the data.
    fn check(&self) -> Result<CosmicIo> {
        let (ny, n) = self.h.shape();
        if ny == 0 || n == 0 {
            return Err(Error::shape(
                "H (the hyperparameter `h`)",
                "at least 1 x 1",
                format!("{ny} x {n}"),
            ));
        }
        if self.h.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite { what: "H".into() });
        }
        self.lambda.validate()?;
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::param(
                "tolerance",
                format!("must be finite and > 0, got {}", self.tolerance),
            ));
        }
        if self.max_iterations == 0 {
            return Err(Error::param("max_iterations", "must be at least 1"));
        }
        let noise = self
            .noise
            .clone()
            .unwrap_or_else(|| DMatrix::identity(ny, ny));
        if noise.shape() != (ny, ny) {
            return Err(Error::shape(
                "noise covariance R",
                format!("{ny} x {ny} (H has {ny} rows)"),
                format!("{} x {}", noise.nrows(), noise.ncols()),
            ));
        }
        if noise.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "noise covariance R".into(),
            });
        }
        if (&noise - noise.transpose()).amax() > 1e-12 * noise.amax() {
            return Err(Error::param("noise covariance R", "must be symmetric"));
        }
        let precision =
            noise
                .cholesky()
                .map(|c| c.inverse())
                .ok_or_else(|| Error::NotPositiveDefinite {
                    what: "noise covariance R".into(),
                    block: 0,
                })?;
        let cosmic = CosmicParams {
            lambda: self.lambda.clone(),
        }
        .check()?;
        Ok(CosmicIo {
            params: self.clone(),
            precision,
            cosmic,
        })
    }
}

/// Output-COSMIC with checked settings.
#[derive(Debug, Clone)]
pub struct CosmicIo {
    params: CosmicIoParams,
    /// R⁻¹.
    precision: DMatrix<f64>,
    cosmic: Cosmic,
}

/// How an Output-COSMIC fit ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CosmicIoStatus {
    /// H has full column rank: the states are the outputs' weighted least squares and one
    /// COSMIC fit is the answer (no iterations).
    StatesRecovered,
    /// The relative change of J fell below the tolerance.
    Converged,
    /// The iteration cap was reached first: the result is the last iterate.
    IterationCap,
}

/// What an Output-COSMIC fit reports: the estimated states, J at every iteration and how it
/// ended.
#[derive(Debug, Clone, Serialize)]
pub struct CosmicIoDiagnostics {
    /// Per trajectory, the estimated states, `n x (N_l + 1)` (column `k` is `x̂(k)`); as large
    /// as the data, so not in the serde form.
    #[serde(skip)]
    pub states: Vec<DMatrix<f64>>,
    /// J after each iteration (one value when the states are recovered directly).
    pub cost: Vec<f64>,
    pub iterations: usize,
    pub status: CosmicIoStatus,
    /// False when the initial realization could not be expressed in H's basis (a near-singular
    /// basis change) and started from its own basis instead.
    pub initialized_in_h_basis: bool,
}

/// An Output-COSMIC fit: the model and [`CosmicIoDiagnostics`].
pub type CosmicIoFit = Fit<CosmicIoDiagnostics>;

impl Method for CosmicIo {
    type Params = CosmicIoParams;
    type Diagnostics = CosmicIoDiagnostics;
    type Grid = CosmicGrid;
    const NAME: &'static str = "cosmic_io";
    const SUMMARY: &'static str =
        "Output-COSMIC: COSMIC from partial observations y = H x with a known H (states estimated)";

    fn params(&self) -> &CosmicIoParams {
        &self.params
    }

    /// Fits `data`, whose "states" are the measured outputs y (`ny` per sample, H's rows).
    fn fit(&self, data: &DatasetView) -> Result<CosmicIoFit> {
        self.fit_outputs(data)
    }

    /// COSMIC's on the estimated states (H's columns), the states twice over (the estimate and
    /// the next), and the smoother's gains and covariances: about eight blocks per step.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        let n = self.params.h.ncols();
        let states = DataShape {
            n_states: n,
            ..shape
        };
        let estimates = (shape.trajectories as u64)
            .saturating_mul(shape.horizon as u64 + 1)
            .saturating_mul(n as u64)
            .saturating_mul(16);
        states.blocks(8).saturating_add(estimates)
    }

    fn describe(params: &CosmicIoParams) -> String {
        Cosmic::describe(&CosmicParams {
            lambda: params.lambda.clone(),
        })
    }

    fn grid_edges(params: &CosmicIoParams, grid: &CosmicGrid) -> Vec<GridEdge> {
        let cosmic = CosmicParams {
            lambda: params.lambda.clone(),
        };
        Cosmic::grid_edges(&cosmic, grid)
    }

    fn check_grid(grid: &CosmicGrid) -> Result<()> {
        Cosmic::check_grid(grid)
    }

    fn grid(base: &CosmicIoParams, grid: &CosmicGrid) -> Vec<CosmicIoParams> {
        Cosmic::grid(&CosmicParams::default(), grid)
            .into_iter()
            .map(|p| CosmicIoParams {
                lambda: p.lambda,
                ..base.clone()
            })
            .collect()
    }
}

impl CosmicIo {
    fn fit_outputs(&self, data: &DatasetView) -> Result<CosmicIoFit> {
        data.check_values()?;
        let h = &self.params.h;
        let (ny, n) = h.shape();
        if data.n_states() != ny {
            return Err(Error::shape(
                "H",
                format!(
                    "{} rows (the outputs y have {} entries)",
                    data.n_states(),
                    data.n_states()
                ),
                format!("{ny} x {n}"),
            ));
        }
        let obs = Observation {
            gram: (h.transpose() * &self.precision * h).as_slice().to_vec(),
            weight: (h.transpose() * &self.precision).as_slice().to_vec(),
            n,
            ny,
        };
        if full_column_rank(h) {
            return self.recovered(data, &obs);
        }
        let start = lti_init::lti_initialization(data, h)?;
        let initialized_in_h_basis = start.in_h_basis;
        let mut model = LtvModel::time_invariant(start.a, start.b, data.horizon(), data.dt())?;
        let mut states: Vec<Vec<f64>> = data
            .trajectories()
            .iter()
            .map(|t| vec![0.0; (t.len() + 1) * n])
            .collect();
        let mut cost = Vec::new();
        let mut status = CosmicIoStatus::IterationCap;
        for iteration in 0..self.params.max_iterations {
            smooth_all(&model, &obs, data, &mut states)?;
            model = self.cosmic_step(data, &states, n, iteration)?;
            let j = self.cost(data, &model, &states, &obs)?;
            let previous = cost.last().copied();
            cost.push(j);
            if let Some(previous) = previous {
                let change = (j - previous).abs() / f64::max(previous.abs(), 1.0);
                if change < self.params.tolerance {
                    status = CosmicIoStatus::Converged;
                    break;
                }
            }
        }
        Ok(Fit {
            model,
            diagnostics: CosmicIoDiagnostics {
                states: matrices(states, n),
                iterations: cost.len(),
                cost,
                status,
                initialized_in_h_basis,
            },
        })
    }

    /// The full-column-rank path: `x̂ = (HᵀR⁻¹H)⁻¹ HᵀR⁻¹ y`, then one COSMIC fit.
    fn recovered(&self, data: &DatasetView, obs: &Observation) -> Result<CosmicIoFit> {
        let (n, ny) = (obs.n, obs.ny);
        let gram = DMatrix::from_column_slice(n, n, &obs.gram);
        let weight = DMatrix::from_column_slice(n, ny, &obs.weight);
        let factor = gram.cholesky().ok_or_else(|| Error::NotPositiveDefinite {
            what: "HᵀR⁻¹H".into(),
            block: 0,
        })?;
        let states: Vec<Vec<f64>> = data
            .trajectories()
            .iter()
            .map(|t| {
                let y = DMatrixView::from_slice(t.states(), ny, t.len() + 1);
                factor.solve(&(&weight * y)).as_slice().to_vec()
            })
            .collect();
        let model = self.cosmic_step(data, &states, n, 0)?;
        let cost = vec![self.cost(data, &model, &states, obs)?];
        Ok(Fit {
            model,
            diagnostics: CosmicIoDiagnostics {
                states: matrices(states, n),
                iterations: 0,
                cost,
                status: CosmicIoStatus::StatesRecovered,
                initialized_in_h_basis: true,
            },
        })
    }

    /// COSMIC on the estimated states (borrowed in place) and the data's inputs.
    fn cosmic_step(
        &self,
        data: &DatasetView,
        states: &[Vec<f64>],
        n: usize,
        iteration: usize,
    ) -> Result<LtvModel> {
        if let Some(l) = states.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
            return Err(Error::Numerical(format!(
                "Output-COSMIC diverged at iteration {}: the estimated states of trajectory {l} \
                 are not finite",
                iteration + 1
            )));
        }
        let runs = data
            .trajectories()
            .iter()
            .zip(states)
            .map(|(t, x)| TrajectoryView::unchecked(x, t.inputs(), n, t.len()))
            .collect();
        let view = DatasetView::unchecked(runs, data.dt());
        Ok(self.cosmic.fit(&view)?.model)
    }

    /// J at the states and model.
    fn cost(
        &self,
        data: &DatasetView,
        model: &LtvModel,
        states: &[Vec<f64>],
        obs: &Observation,
    ) -> Result<f64> {
        let (n, ny) = (obs.n, obs.ny);
        let (h, r_inv) = (self.params.h.as_slice(), self.precision.as_slice());
        let fidelity: f64 = data
            .trajectories()
            .par_iter()
            .zip(states)
            .map(|(t, x)| {
                let (y, u, q) = (t.states(), t.inputs(), t.n_inputs());
                let (mut misfit, mut residual) = (vec![0.0; ny], vec![0.0; n]);
                let mut total = 0.0;
                for k in 0..=t.len() {
                    // (y - H x)ᵀ R⁻¹ (y - H x).
                    let xk = &x[k * n..(k + 1) * n];
                    for (i, m) in misfit.iter_mut().enumerate() {
                        *m = y[k * ny + i] - (0..n).map(|j| h[i + j * ny] * xk[j]).sum::<f64>();
                    }
                    for (j, &mj) in misfit.iter().enumerate() {
                        total += mj * (0..ny).map(|i| r_inv[i + j * ny] * misfit[i]).sum::<f64>();
                    }
                    if k < t.len() {
                        let step = (xk, &u[k * q..(k + 1) * q], &x[(k + 1) * n..(k + 2) * n]);
                        one_step_residual(model, k, step, &mut residual);
                        total += residual.iter().map(|e| e * e).sum::<f64>();
                    }
                }
                total
            })
            .collect::<Vec<_>>()
            .iter()
            .sum();
        let weights = self.params.lambda.weights(model.horizon())?;
        let smoothness: f64 = weights
            .iter()
            .zip(step_variations(model))
            .map(|(w, v)| w * v)
            .sum();
        let j = fidelity + smoothness;
        if !j.is_finite() {
            return Err(Error::Numerical(
                "Output-COSMIC diverged: its cost is not finite".into(),
            ));
        }
        Ok(j)
    }
}

/// The state step on every trajectory (in parallel; each trajectory is independent).
fn smooth_all(
    model: &LtvModel,
    obs: &Observation,
    data: &DatasetView,
    states: &mut [Vec<f64>],
) -> Result<()> {
    let done: Vec<Result<()>> = data
        .trajectories()
        .par_iter()
        .zip(states.par_iter_mut())
        .enumerate()
        .map_init(SmootherWorkspace::default, |ws, (l, (t, x))| {
            smooth(model, obs, (t.states(), t.inputs()), l, x, ws)
        })
        .collect();
    done.into_iter().collect()
}

/// Numerical full column rank, as numpy's `matrix_rank` decides it.
fn full_column_rank(h: &DMatrix<f64>) -> bool {
    let (rows, cols) = h.shape();
    if rows < cols {
        return false;
    }
    let sigma = h.clone().svd(false, false).singular_values;
    let tol = sigma.max() * rows.max(cols) as f64 * f64::EPSILON;
    sigma.iter().filter(|&&s| s > tol).count() == cols
}

fn matrices(states: Vec<Vec<f64>>, n: usize) -> Vec<DMatrix<f64>> {
    states
        .into_iter()
        .map(|x| {
            let samples = x.len() / n;
            DMatrix::from_vec(n, samples, x)
        })
        .collect()
}
