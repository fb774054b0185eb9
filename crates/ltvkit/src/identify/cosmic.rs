//! COSMIC: closed-form identification of an LTV model from many trajectories.
//!
//! It minimizes
//!
//! ```text
//! f(C) = 1/(2N) Σ_k Σ_l ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²  +  1/2 Σ_{k=1}^{N-1} λ_k ‖C(k) - C(k-1)‖_F²
//! ```
//!
//! with `v_l(k) = [x_l(k); u_l(k)]` and `C(k) = [A(k)ᵀ; B(k)ᵀ]`. The data enter only through the
//! per-step sufficient statistics ([`StepStatistics`]): they add across trajectories, so shards
//! can be reduced independently and merged, and every λ is solved without touching the data
//! again.
//!
//! The stationarity condition is the block-tridiagonal system
//! `(S_k/N + (λ_k + λ_{k+1}) I) C(k) - λ_k C(k-1) - λ_{k+1} C(k+1) = Θ_k/N`, i.e.
//! `blockdiag(S_k/N) + (path Laplacian with weights λ) ⊗ I`, solved in O(N d³) by a twisted
//! block LDLᵀ elimination that keeps full precision as λ → ∞ (its two halves on two threads for
//! long horizons, with results independent of the thread count): from stored statistics
//! ([`Method::fit_statistics`]), inside their storage (short horizons of [`Method::fit`]), or,
//! on long horizons of [`Method::fit`], from statistics computed a tile of steps at a time just
//! before the elimination reaches them and never stored, with bitwise the same result. The cost
//! terms of the fit come from the elimination too: at the solution,
//! `Σ_k tr(C(k)ᵀ S_k C(k))/N = E - 2 penalty` with the energy `E = Σ_k tr(C(k)ᵀ Θ_k)/N`, so
//! `fidelity = (Σ_k Σ_l ‖x_l(k+1)‖²/N - E)/2 - penalty`.
//!
//! Existence: with every `λ_k > 0`, `Σ_k cₖᵀ (S_k/N) cₖ + Σ_k λ_k ‖c_k - c_{k-1}‖² = 0` forces all
//! `c_k` equal to one `c` (the path is connected) with `cᵀ (Σ_k S_k) c = 0`; so the system is
//! positive definite (the minimizer unique) iff `Σ_k S_k` is, i.e. iff all the `v_l(k)` together
//! span R^d. [`StepStatistics::span_rank`] checks exactly that.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{check_positive, Error, Result};
use crate::identify::statistics::{check_size, StepStatistics, STEP_CHUNK};
use crate::identify::{DataShape, Fit, GridEdge, GridValue, LCurveFit, Method, Params, Training};
use crate::linalg::banded::laplacian::{
    solve_laplacian, solve_laplacian_in_place, LaplacianSystem, LaplacianWorkspace,
    PARALLEL_MIN_BLOCKS,
};
use crate::linalg::buffer::zeroed;
use crate::model::LtvModel;
use crate::tune::LogGrid;

mod l_curve;
mod streamed;
mod uncertainty;

pub use l_curve::{curvature, l_curve, LCurve, L_CURVE_GRID};
pub use uncertainty::{CosmicUncertainty, CovarianceMode, Noise};

/// The smoothness weights: one λ for every step, or `λ_1 .. λ_{N-1}` (the weight of
/// `‖C(k) - C(k-1)‖²`, length N-1). In serde form a number or an array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "a number > 0, or N - 1 per-step numbers > 0")]
pub enum Lambda {
    Scalar(f64),
    PerStep(Vec<f64>),
}

impl From<f64> for Lambda {
    fn from(lambda: f64) -> Self {
        Lambda::Scalar(lambda)
    }
}

impl Lambda {
    /// Checks every weight: finite and > 0 (the length is checked against the data).
    pub fn validate(&self) -> Result<()> {
        match self {
            Lambda::Scalar(l) => check_positive("lambda", *l),
            Lambda::PerStep(w) => {
                for (k, &l) in w.iter().enumerate() {
                    check_positive(&format!("lambda[{k}] (between steps {k} and {})", k + 1), l)?;
                }
                Ok(())
            }
        }
    }

    /// The `horizon - 1` weights, validated: finite and > 0.
    pub fn weights(&self, horizon: usize) -> Result<Vec<f64>> {
        self.validate()?;
        let n = horizon.saturating_sub(1);
        match self {
            Lambda::Scalar(l) => Ok(vec![*l; n]),
            Lambda::PerStep(w) if w.len() == n => Ok(w.clone()),
            Lambda::PerStep(w) => Err(Error::shape(
                "per-step lambda",
                format!("{n} values (horizon - 1)"),
                w.len(),
            )),
        }
    }
}

/// Reusable storage of the solves from statistics: the pivots and the solution (`N d²` and
/// `N d p` values), so that repeated solves (λ sweeps, refits with [`StepStatistics::clear`])
/// do not allocate and fault in fresh memory every time; only the returned model is new.
#[derive(Debug, Clone, Default)]
pub struct CosmicWorkspace {
    solution: Vec<f64>,
    block: LaplacianWorkspace,
}

/// The terms of the COSMIC objective at one model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CosmicCost {
    /// `1/(2N) Σ_k Σ_l ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²`.
    pub fidelity: f64,
    /// `1/2 Σ_k ‖C(k) - C(k-1)‖_F²`, without λ (what the report plots against λ).
    pub regularizer: f64,
    /// `1/2 Σ_k λ_k ‖C(k) - C(k-1)‖_F²`.
    pub penalty: f64,
    /// `fidelity + penalty`: the objective f.
    pub total: f64,
}

/// `1/2 Σ_k ‖C(k) - C(k-1)‖_F²` of a model, without λ.
pub fn regularizer(model: &LtvModel) -> f64 {
    0.5 * step_variations(model).iter().sum::<f64>()
}

/// `‖C(k) - C(k-1)‖_F²` for k = 1..N-1.
pub(crate) fn step_variations(model: &LtvModel) -> Vec<f64> {
    let (pp, pq) = (
        model.n_states() * model.n_states(),
        model.n_states() * model.n_inputs(),
    );
    let (a, b) = (model.a_flat(), model.b_flat());
    (1..model.horizon())
        .map(|k| {
            squared_distance(&a[k * pp..(k + 1) * pp], &a[(k - 1) * pp..k * pp])
                + squared_distance(&b[k * pq..(k + 1) * pq], &b[(k - 1) * pq..k * pq])
        })
        .collect()
}

/// The default λ: what tuning picks on the paper's plants lies between 3e-2 and 1e2, and 0.1
/// stays within 1.3x of the tuned validation loss on all five.
pub const DEFAULT_LAMBDA: f64 = 0.1;

/// COSMIC hyperparameters (unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CosmicParams {
    /// Smoothness weight: one λ > 0, or `N - 1` per-step weights. Default [`DEFAULT_LAMBDA`].
    pub lambda: Lambda,
}

impl Default for CosmicParams {
    fn default() -> Self {
        CosmicParams {
            lambda: Lambda::Scalar(DEFAULT_LAMBDA),
        }
    }
}

impl Params for CosmicParams {
    type Method = Cosmic;

    /// Validates λ (finite, > 0; a per-step λ's length is checked against the data).
    fn check(&self) -> Result<Cosmic> {
        self.lambda.validate()?;
        Ok(Cosmic {
            params: self.clone(),
        })
    }
}

/// The COSMIC identifier with validated parameters.
///
/// ```
/// # use ltvkit::nalgebra::DMatrix;
/// # use ltvkit::prelude::*;
/// # fn oscillator(n: usize) -> ltvkit::Result<LtvModel> {
/// #     let a = |k: usize| {
/// #         let c = 0.5 + 0.3 * (0.01 * k as f64).sin();
/// #         DMatrix::from_row_slice(2, 2, &[0.99, 0.1, -0.1 * c, 0.98])
/// #     };
/// #     LtvModel::new((0..n).map(a).collect(), vec![DMatrix::from_row_slice(2, 1, &[0.0, 0.1]); n], 0.1)
/// # }
/// # fn run(model: &LtvModel, l: usize, x0: [f64; 2], forced: bool) -> ltvkit::Result<Trajectory> {
/// #     let n = model.horizon();
/// #     let u = DMatrix::from_fn(1, n, |_, k| if forced { ((k * (l + 3)) as f64 * 0.7).sin() } else { 0.0 });
/// #     let x = model.rollout(DMatrix::from_column_slice(2, 1, &x0).column(0), &u)?;
/// #     Ok(Trajectory::new(x, u)?.with_free(!forced))
/// # }
/// # fn main() -> ltvkit::Result<()> {
/// use ltvkit::identify::{Cosmic, CosmicParams, Lambda};
/// let truth = oscillator(300)?;
/// let runs = (0..6).map(|l| run(&truth, l, [0.1 * l as f64, 0.0], true));
/// let data = Dataset::new(runs.collect::<ltvkit::Result<_>>()?, 0.1, 0.0)?;
/// let fit = CosmicParams { lambda: Lambda::Scalar(1e-6) }.check()?.fit(&data.view())?;
/// assert!((fit.model.a(150) - truth.a(150)).amax() < 1e-3);
/// println!("fidelity {:e}, regularizer {:e}", fit.diagnostics.cost.fidelity, fit.diagnostics.cost.regularizer);
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Cosmic {
    params: CosmicParams,
}

impl Cosmic {
    /// Shorthand for `CosmicParams { lambda: Lambda::Scalar(lambda) }.check()`.
    pub fn new(lambda: f64) -> Result<Self> {
        CosmicParams {
            lambda: Lambda::Scalar(lambda),
        }
        .check()
    }
}

impl Cosmic {
    /// [`Method::fit_statistics`] reusing the pivot and solution storage of `ws`, so that
    /// repeated solves of one size allocate little beyond the returned model.
    pub fn fit_statistics_with(
        &self,
        stats: &StepStatistics,
        dt: f64,
        ws: &mut CosmicWorkspace,
    ) -> Result<Fit<CosmicDiagnostics>> {
        let lambda = &self.params.lambda;
        let weights = lambda.weights(stats.horizon())?;
        stats.check_span()?;
        solve_weights(stats, lambda, &weights, dt, ws)
    }

    /// The terms of the objective at `model` on `stats` (see [`CosmicCost`]); `model` must
    /// cover the statistics' horizon with the same dimensions.
    pub fn cost(&self, stats: &StepStatistics, model: &LtvModel) -> Result<CosmicCost> {
        let weights = self.params.lambda.weights(stats.horizon())?;
        let fidelity = stats.data_fidelity(model)?;
        let steps = step_variations(model);
        let regularizer = 0.5 * steps.iter().sum::<f64>();
        let penalty = 0.5 * steps.iter().zip(&weights).map(|(s, w)| s * w).sum::<f64>();
        Ok(CosmicCost {
            fidelity,
            regularizer,
            penalty,
            total: fidelity + penalty,
        })
    }
}

/// The fits for several λ (in parallel, results in the order of `lambdas`), each handed to `f`
/// as soon as it is solved, only `f`'s result kept (so that the models need not all live at
/// once); one span check and one workspace per worker thread. Each fit is bitwise the one
/// [`Method::fit_statistics`] gives, whatever the thread count.
pub(crate) fn sweep_with<T, F>(
    stats: &StepStatistics,
    lambdas: &[Lambda],
    dt: f64,
    f: F,
) -> Vec<Result<T>>
where
    T: Send,
    F: Fn(&Lambda, Fit<CosmicDiagnostics>) -> T + Sync,
{
    if let Err(e) = stats.check_span() {
        return lambdas.iter().map(|_| Err(e.clone())).collect();
    }
    lambdas
        .par_iter()
        .map_init(CosmicWorkspace::default, |ws, lambda| {
            let weights = lambda.weights(stats.horizon())?;
            Ok(f(lambda, solve_weights(stats, lambda, &weights, dt, ws)?))
        })
        .collect()
}

/// The fit for `lambda` solved inside the statistics' own storage: the pivot inverses
/// overwrite the `S_k` and the solution the `Θ_k`, so no memory is needed for either. Bitwise
/// the fit of [`Method::fit_statistics`].
fn fit_in_place(
    mut stats: StepStatistics,
    lambda: &Lambda,
    dt: f64,
) -> Result<Fit<CosmicDiagnostics>> {
    let weights = lambda.weights(stats.horizon())?;
    stats.check_span()?;
    let (n, p, d) = (stats.horizon(), stats.n_states(), stats.d());
    let target = stats.target_total();
    let (gram, cross) = stats.blocks_mut();
    let energy = solve_laplacian_in_place(
        d,
        n,
        p,
        gram,
        cross,
        1.0 / n as f64,
        &weights,
        &mut LaplacianWorkspace::default(),
    )?;
    fit_from_solution(cross, p, d, dt, lambda, &weights, target, energy)
}

/// The fit for `weights` (the `N - 1` weights of `lambda`) on statistics already checked to
/// span R^d.
fn solve_weights(
    stats: &StepStatistics,
    lambda: &Lambda,
    weights: &[f64],
    dt: f64,
    ws: &mut CosmicWorkspace,
) -> Result<Fit<CosmicDiagnostics>> {
    let (n, p, d) = (stats.horizon(), stats.n_states(), stats.d());
    let dp = d * p;
    if ws.solution.len() < n * dp {
        ws.solution = zeroed(n * dp);
    }
    let solution = &mut ws.solution[..n * dp];
    let system = LaplacianSystem {
        d,
        n,
        m: p,
        gram: |k| stats.gram_slice(k),
        rhs: |k| stats.cross_slice(k),
        scale: 1.0 / n as f64,
        weights,
    };
    let energy = solve_laplacian(&system, solution, &mut ws.block)?;
    let target = stats.target_total();
    fit_from_solution(solution, p, d, dt, lambda, weights, target, energy)
}

/// What a COSMIC fit reports: its λ and the terms of the objective at the solution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CosmicDiagnostics {
    pub lambda: Lambda,
    pub cost: CosmicCost,
}

/// The λ values a COSMIC tuning run sweeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CosmicGrid {
    /// Default logspace(-6, 6, 25).
    pub lambda: LogGrid,
}

impl Default for CosmicGrid {
    fn default() -> Self {
        CosmicGrid {
            lambda: LogGrid {
                start: -6.0,
                stop: 6.0,
                points: 25,
            },
        }
    }
}

impl Method for Cosmic {
    type Params = CosmicParams;
    type Diagnostics = CosmicDiagnostics;
    type Grid = CosmicGrid;
    const NAME: &'static str = "cosmic";
    const SUMMARY: &'static str =
        "closed-form smooth LTV fit of many trajectories (quadratic penalty on the change of [A B])";
    const FROM_STATISTICS: bool = true;

    fn params(&self) -> &CosmicParams {
        &self.params
    }

    /// Long horizons (whose solve runs its two halves on two threads) do not store the
    /// statistics: each tile of steps is accumulated just before the solve eliminates it; where
    /// that solve fails or the span check does not pass, the statistics path decides (and names
    /// the rank). Shorter horizons take the statistics path, whose accumulation is parallel over
    /// chunks of steps. Bitwise the fit of [`Method::fit_statistics`].
    fn fit(&self, data: &DatasetView) -> Result<Fit<CosmicDiagnostics>> {
        let lambda = &self.params.lambda;
        check_size(data.horizon(), data.n_states(), data.n_inputs())?;
        let streamed = if data.horizon() >= PARALLEL_MIN_BLOCKS {
            streamed::fit(data, lambda, false)?
        } else {
            None
        };
        match streamed {
            Some(streamed) => Ok(streamed.fit),
            None => fit_in_place(StepStatistics::from_view(data)?, lambda, data.dt()),
        }
    }

    /// The per-step statistics, the block-tridiagonal factor and the model: about three
    /// `(p + q)²` blocks per step.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        shape.blocks(4)
    }

    fn describe(params: &CosmicParams) -> String {
        match &params.lambda {
            Lambda::Scalar(l) => format!("lambda={l:.0e}"),
            Lambda::PerStep(_) => "lambda=per-step".to_string(),
        }
    }

    fn grid_edges(params: &CosmicParams, grid: &CosmicGrid) -> Vec<GridEdge> {
        match params.lambda {
            Lambda::Scalar(l) => {
                GridEdge::of("lambda", l, &grid.lambda.values(), GridValue::Weight)
                    .into_iter()
                    .collect()
            }
            Lambda::PerStep(_) => Vec::new(),
        }
    }

    fn check_grid(grid: &CosmicGrid) -> Result<()> {
        grid.lambda.validate("lambda")
    }

    fn grid(_base: &CosmicParams, grid: &CosmicGrid) -> Vec<CosmicParams> {
        grid.lambda
            .values()
            .into_iter()
            .map(|l| CosmicParams {
                lambda: Lambda::Scalar(l),
            })
            .collect()
    }

    /// One set of statistics, every λ solved on it.
    fn fit_grid(grid: &[CosmicParams], data: &DatasetView) -> Vec<Result<Fit<CosmicDiagnostics>>> {
        match StepStatistics::from_view(data) {
            Ok(stats) => Self::fit_grid_statistics(grid, &stats, data.dt()),
            Err(e) => grid.iter().map(|_| Err(e.clone())).collect(),
        }
    }

    fn fit_statistics(&self, stats: &StepStatistics, dt: f64) -> Result<Fit<CosmicDiagnostics>> {
        self.fit_statistics_with(stats, dt, &mut CosmicWorkspace::default())
    }

    /// Every λ solved on `stats`, in parallel ([`sweep_with`]).
    fn fit_grid_statistics(
        grid: &[CosmicParams],
        stats: &StepStatistics,
        dt: f64,
    ) -> Vec<Result<Fit<CosmicDiagnostics>>> {
        let checked = grid.iter().map(|p| p.check().map(|_| ()));
        let lambdas: Vec<Lambda> = grid.iter().map(|p| p.lambda.clone()).collect();
        sweep_with(stats, &lambdas, dt, |_, fit| fit)
            .into_iter()
            .zip(checked)
            .map(|(fit, valid)| valid.and(fit))
            .collect()
    }

    fn fit_l_curve(
        _base: &CosmicParams,
        grid: Option<&CosmicGrid>,
        training: Training,
    ) -> Result<LCurveFit<Self>> {
        let stats = training.statistics()?;
        let curve = l_curve(&stats, grid.map_or(&L_CURVE_GRID, |g| &g.lambda))?;
        let chosen = CosmicParams {
            lambda: Lambda::Scalar(curve.corner_lambda()),
        };
        let fit = chosen.check()?.fit_statistics(&stats, training.dt())?;
        Ok((chosen, fit, curve))
    }

    /// The model is bitwise the one [`Method::fit`] gives, and the uncertainty reuses its
    /// factorization.
    fn fit_with_uncertainty(
        &self,
        data: &DatasetView,
        noise: &Noise,
    ) -> Result<(Fit<CosmicDiagnostics>, CosmicUncertainty)> {
        let lambda = &self.params.lambda;
        check_size(data.horizon(), data.n_states(), data.n_inputs())?;
        data.check_values()?;
        if let Noise::Known(sigma) = noise {
            uncertainty::check_known(sigma, data.n_states())?;
        }
        let streamed = if data.horizon() >= PARALLEL_MIN_BLOCKS {
            streamed::fit(data, lambda, true)?
        } else {
            None
        };
        let streamed::Streamed {
            fit,
            pivots,
            weights,
        } = match streamed {
            Some(streamed) => streamed,
            None => {
                let stats = StepStatistics::from_view(data)?;
                let weights = lambda.weights(stats.horizon())?;
                stats.check_span()?;
                let mut ws = CosmicWorkspace::default();
                let fit = solve_weights(&stats, lambda, &weights, data.dt(), &mut ws)?;
                streamed::Streamed {
                    fit,
                    pivots: ws.block.into_pivots(),
                    weights,
                }
            }
        };
        let uncertainty = CosmicUncertainty::new(data, &fit.model, &weights, &pivots, noise)?;
        Ok((fit, uncertainty))
    }
}

/// The COSMIC fit whose `C(k) = [A(k)ᵀ; B(k)ᵀ]` are the `d x p` blocks of `solution`: the
/// model, unstacked in parallel, and its cost terms from the step variations (summed per chunk
/// of steps as the chunk is unstacked, then over the chunks in order), the solve's `energy`
/// `Σ_k tr(C(k)ᵀ Θ_k)/N` and `target = Σ_k Σ_l ‖x_l(k+1)‖²` (see [`CosmicCost`]).
#[allow(clippy::too_many_arguments)]
fn fit_from_solution(
    solution: &[f64],
    p: usize,
    d: usize,
    dt: f64,
    lambda: &Lambda,
    weights: &[f64],
    target: f64,
    energy: f64,
) -> Result<Fit<CosmicDiagnostics>> {
    let (q, dp) = (d - p, d * p);
    let n = solution.len() / dp;
    let (pp, pq) = (p * p, p * q);
    let (mut a, mut b) = (zeroed(n * pp), zeroed(n * pq));
    // B's chunks paired with A's; with no inputs (q = 0) they are all empty.
    let b_chunks: Vec<&mut [f64]> = if pq == 0 {
        (0..n.div_ceil(STEP_CHUNK)).map(|_| &mut [][..]).collect()
    } else {
        b.chunks_mut(STEP_CHUNK * pq).collect()
    };
    let chunk_variations: Vec<(f64, f64)> = a
        .par_chunks_mut(STEP_CHUNK * pp)
        .zip(b_chunks)
        .zip(solution.par_chunks(STEP_CHUNK * dp))
        .enumerate()
        .map(|(chunk, ((a, b), c))| {
            let steps = a.chunks_exact_mut(pp).zip(c.chunks_exact(dp));
            for (s, (ak, ck)) in steps.enumerate() {
                unstack(ck, p, d, ak, &mut b[s * pq..(s + 1) * pq]);
            }
            // ‖C(k) - C(k-1)‖² for the chunk's steps k >= 1 (C(k-1) may be the last of the
            // previous chunk); weighted per step only for a per-step λ.
            let first = (chunk * STEP_CHUNK).max(1);
            let end = chunk * STEP_CHUNK + c.len() / dp;
            let (current, previous) = (
                &solution[first * dp..end * dp],
                &solution[(first - 1) * dp..(end - 1) * dp],
            );
            match lambda {
                Lambda::Scalar(l) => {
                    let plain = squared_distance(current, previous);
                    (plain, l * plain)
                }
                Lambda::PerStep(_) => current
                    .chunks_exact(dp)
                    .zip(previous.chunks_exact(dp))
                    .zip(&weights[first - 1..])
                    .fold((0.0, 0.0), |(plain, weighted), ((c, p), &w)| {
                        let v = squared_distance(c, p);
                        (plain + v, weighted + w * v)
                    }),
            }
        })
        .collect();
    let (plain, weighted) = chunk_variations
        .iter()
        .fold((0.0, 0.0), |(x, y), (v, w)| (x + v, y + w));
    let (regularizer, penalty) = (0.5 * plain, 0.5 * weighted);
    // The stationarity condition gives Σ tr(CᵀSC)/N = energy - 2 penalty; the fidelity is a
    // sum of squares, so rounding below zero means zero.
    let fidelity = (0.5 * (target / n as f64 - energy) - penalty).max(0.0);
    Ok(Fit {
        model: LtvModel::from_flat(a, b, p, q, dt)?,
        diagnostics: CosmicDiagnostics {
            lambda: lambda.clone(),
            cost: CosmicCost {
                fidelity,
                regularizer,
                penalty,
                total: fidelity + penalty,
            },
        },
    })
}

/// `Σ_i (a_i - b_i)²`, in the lanes of [`lane_sum`].
fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    let mut lanes = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += (x - y) * (x - y);
    }
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            lanes[i] += (x[i] - y[i]) * (x[i] - y[i]);
        }
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) + tail
}

/// `A` and `B` (column-major) of a flat stacked `C = [Aᵀ; Bᵀ]` (`d x p`, column-major).
fn unstack(c: &[f64], p: usize, d: usize, a: &mut [f64], b: &mut [f64]) {
    for col in 0..p {
        for r in 0..p {
            a[r + col * p] = c[col + r * d];
        }
    }
    for col in 0..d - p {
        for r in 0..p {
            b[r + col * p] = c[p + col + r * d];
        }
    }
}
