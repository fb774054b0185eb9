//! COSMIC: closed-form identification of an LTV model from many trajectories.
//!
//! It minimizes
//!
//! ```text
//! f(C) = 1/(2N) Σ_k Σ_l ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²  +  1/2 Σ_{k=1}^{N-1} λ_k ‖C(k) - C(k-1)‖_F²
//! ```
//!
//! with `v_l(k) = [x_l(k); u_l(k)]` and `C(k) = [A(k)ᵀ; B(k)ᵀ]`. The data enter only through the
//! per-step sufficient statistics `S_k = Σ_l v vᵀ`, `Θ_k = Σ_l v x'ᵀ` (and `Σ_l ‖x'‖²` for the
//! cost), collected in [`CosmicStats`]: they add across trajectories, so shards can be reduced
//! independently and merged, and every λ is solved without touching the data again.
//!
//! The stationarity condition is the block-tridiagonal system
//! `(S_k/N + (λ_k + λ_{k+1}) I) C(k) - λ_k C(k-1) - λ_{k+1} C(k+1) = Θ_k/N`, i.e.
//! `blockdiag(S_k/N) + (path Laplacian with weights λ) ⊗ I`, solved in O(N d³) by a twisted
//! block LDLᵀ elimination that keeps full precision as λ → ∞ (its two halves on two threads for
//! long horizons, with results independent of the thread count): straight from the statistics
//! ([`CosmicStats::solve`]), inside their storage ([`CosmicStats::into_fit`]), or, in
//! [`Cosmic::fit`] on long horizons, from statistics computed a tile of steps at a time just
//! before the elimination reaches them and never stored, with bitwise the same result. The cost
//! terms of the fit come from the elimination too: at the solution,
//! `Σ_k tr(C(k)ᵀ S_k C(k))/N = E - 2 penalty` with the energy `E = Σ_k tr(C(k)ᵀ Θ_k)/N`, so
//! `fidelity = (Σ_k Σ_l ‖x_l(k+1)‖²/N - E)/2 - penalty`.
//!
//! Existence: with every `λ_k > 0`, `Σ_k cₖᵀ (S_k/N) cₖ + Σ_k λ_k ‖c_k - c_{k-1}‖² = 0` forces all
//! `c_k` equal to one `c` (the path is connected) with `cᵀ (Σ_k S_k) c = 0`; so the system is
//! positive definite (the minimizer unique) iff `Σ_k S_k` is, i.e. iff all the `v_l(k)` together
//! span R^d. [`CosmicStats::span_rank`] checks exactly that.

use std::sync::OnceLock;

use nalgebra::{DMatrix, DMatrixView, SymmetricEigen};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::{Dataset, DatasetView, Trajectory, TrajectoryView};
use crate::error::{check_positive, Error, Result};
use crate::identify::{DataShape, Fit, Method, Params, TuneSummary};
use crate::linalg::block_tridiag::{
    solve_laplacian, solve_laplacian_in_place, solve_laplacian_tiles, BlockTridiagWorkspace,
    LaplacianSystem, LaplacianTiles,
};
use crate::linalg::block_tridiag::{PARALLEL_MIN_BLOCKS, TILE_VALUES};
use crate::linalg::buffer::zeroed;
use crate::linalg::small::with_states_inputs;
use crate::model::LtvModel;
use crate::tune::{edge, expand, sci, tune_fits, LogGrid, Sci};

mod bytes;
mod l_curve;
mod step_sums;
mod uncertainty;

pub use l_curve::{curvature, LCurve, L_CURVE_GRID};
use step_sums::StepSums;
pub use uncertainty::{CosmicUncertainty, CovarianceMode, Noise};

/// Relative eigenvalue tolerance of the span check: an eigenvalue of the equilibrated pooled
/// Gram matrix (unit diagonal) below `SPAN_RTOL` times the largest counts as zero, i.e. the
/// scaled regressors have a singular-value ratio below 1e-6.
pub const SPAN_RTOL: f64 = 1e-12;

/// The most values (`N d (d + p)`: every `S_k` and `Θ_k`) statistics may hold: 2^31 values are
/// 16 GiB, which a machine must hold in memory besides the data.
pub const MAX_STATS_VALUES: usize = 1 << 31;

/// `InvalidParameter` unless statistics of `horizon` steps of `p` states and `q` inputs fit
/// within [`MAX_STATS_VALUES`]: checked before anything is allocated, so that absurd sizes are
/// an error rather than an allocation failure.
fn check_size(horizon: usize, p: usize, q: usize) -> Result<()> {
    let d = p.saturating_add(q);
    let values = d
        .checked_add(p)
        .and_then(|w| w.checked_mul(d))
        .and_then(|block| block.checked_mul(horizon));
    match values {
        Some(v) if v <= MAX_STATS_VALUES => Ok(()),
        _ => Err(Error::param(
            "data size",
            format!(
                "COSMIC statistics of {horizon} steps with {p} states and {q} inputs need \
                 N (p+q)(2p+q) values, more than the limit of {MAX_STATS_VALUES}"
            ),
        )),
    }
}

/// Steps per parallel task when accumulating statistics.
const STEP_CHUNK: usize = 2048;

/// The smoothness weights: one λ for every step, or `λ_1 .. λ_{N-1}` (the weight of
/// `‖C(k) - C(k-1)‖²`, length N-1). In serde form a number or an array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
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

/// Per-step sufficient statistics of the COSMIC least-squares problem.
///
/// Storage is flat and column-major: all `S_k` (`d x d`) one after the other, and all `Θ_k`
/// (`d x p`), so that [`CosmicStats::into_fit`] solves in place, writing each pivot inverse
/// over its `S_k` and the solution over the `Θ_k`.
/// A trajectory of `n` steps contributes to steps `0..n`; the horizon is the longest one seen.
#[derive(Debug, Clone, PartialEq)]
pub struct CosmicStats {
    p: usize,
    q: usize,
    horizon: usize,
    trajectories: usize,
    gram: Vec<f64>,
    cross: Vec<f64>,
    target_sq: Vec<f64>,
    count: Vec<usize>,
    /// `Σ_k [S_k | Θ_k]`, computed on first use (span check, time-invariant fit) and
    /// forgotten when data are added.
    pooled: Derived<Vec<f64>>,
}

/// A value computed from the rest of a struct on first use: not part of its equality.
#[derive(Debug, Clone, Default)]
struct Derived<T>(OnceLock<T>);

impl<T> PartialEq for Derived<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl CosmicStats {
    /// Empty statistics for `p` states and `q` inputs.
    pub fn new(n_states: usize, n_inputs: usize) -> Self {
        CosmicStats {
            p: n_states,
            q: n_inputs,
            horizon: 0,
            trajectories: 0,
            gram: Vec::new(),
            cross: Vec::new(),
            pooled: Derived::default(),
            target_sq: Vec::new(),
            count: Vec::new(),
        }
    }

    /// Statistics of every trajectory of the dataset.
    pub fn from_dataset(data: &Dataset) -> Result<Self> {
        CosmicStats::from_view(&data.view())
    }

    /// Statistics of every run of borrowed data.
    pub fn from_view(data: &DatasetView) -> Result<Self> {
        let mut stats = CosmicStats::new(data.n_states(), data.n_inputs());
        stats.accumulate_views(data.trajectories())?;
        Ok(stats)
    }

    /// Forgets all data but keeps the storage, so that statistics of data of the same size are
    /// accumulated again without allocating or faulting in fresh memory (repeated fits in one
    /// process: benchmarks, cross-validation, re-identification on a moving window).
    pub fn clear(&mut self) {
        self.horizon = 0;
        self.trajectories = 0;
        self.gram.clear();
        self.cross.clear();
        self.target_sq.clear();
        self.count.clear();
        self.pooled = Derived::default();
    }

    /// Adds one trajectory.
    pub fn accumulate(&mut self, trajectory: &Trajectory) -> Result<()> {
        self.accumulate_chunk(std::slice::from_ref(trajectory))
    }

    /// Adds a chunk of trajectories (parallel over steps; the result does not depend on the
    /// thread count: every step sums its trajectories in the given order).
    pub fn accumulate_chunk(&mut self, trajectories: &[Trajectory]) -> Result<()> {
        let views: Vec<_> = trajectories.iter().map(Trajectory::view).collect();
        self.accumulate_views(&views)
    }

    /// [`CosmicStats::accumulate_chunk`] of borrowed runs (e.g. a file's samples where they
    /// lie): their values are checked finite as they are summed.
    pub fn accumulate_view(&mut self, data: &DatasetView) -> Result<()> {
        self.accumulate_views(data.trajectories())
    }

    /// [`CosmicStats::accumulate_chunk`] of borrowed runs. Their values are checked finite as
    /// they are summed (a view may not have been scanned): on a non-finite value, or sums
    /// beyond the float range, the error names it and these statistics are not usable.
    fn accumulate_views(&mut self, trajectories: &[TrajectoryView]) -> Result<()> {
        if self.p == 0 {
            return Err(Error::shape("COSMIC statistics states", "at least 1", 0));
        }
        for (l, t) in trajectories.iter().enumerate() {
            self.check_trajectory(l, t)?;
        }
        let longest = trajectories
            .iter()
            .map(TrajectoryView::len)
            .max()
            .unwrap_or(0);
        check_size(longest.max(self.horizon), self.p, self.q)?;
        let filled = self.horizon;
        self.grow(longest);
        let (p, d) = (self.p, self.d());
        let finite = self
            .gram
            .par_chunks_mut(STEP_CHUNK * d * d)
            .zip(self.cross.par_chunks_mut(STEP_CHUNK * d * p))
            .zip(self.target_sq.par_chunks_mut(STEP_CHUNK))
            .zip(self.count.par_chunks_mut(STEP_CHUNK))
            .enumerate()
            .map(|(chunk, (((gram, cross), target_sq), count))| {
                let first = chunk * STEP_CHUNK;
                if first >= longest {
                    return true;
                }
                let steps = count.len().min(longest - first);
                let block = StepBlock {
                    first,
                    steps,
                    filled: filled.saturating_sub(first).min(steps),
                    gram,
                    cross,
                    target_sq,
                    count,
                };
                with_states_inputs!(p, d - p, |pn, qn| block.accumulate((pn, qn), trajectories))
            })
            .reduce(|| true, |a, b| a && b);
        self.trajectories += trajectories.len();
        self.pooled = Derived::default();
        if !finite {
            return Err(non_finite(trajectories));
        }
        Ok(())
    }

    /// Tunes λ over `grid` on these statistics (every λ solved on them, in parallel), each
    /// model scored by its prediction loss on `validation`: what `tune` does for COSMIC, for
    /// statistics reduced from shards.
    pub fn tune(&self, grid: &CosmicGrid, validation: &Dataset, dt: f64) -> Result<TuneSummary> {
        let points = expand::<Cosmic>(&CosmicParams::default(), grid)?;
        let lambdas: Vec<Lambda> = points.iter().map(|p| p.lambda.clone()).collect();
        let tuned = tune_fits(&points, self.sweep(&lambdas, dt), validation)?;
        Ok(TuneSummary::of::<Cosmic>(tuned, grid))
    }

    /// Adds the statistics of another shard (same p, q; horizons may differ).
    pub fn merge(&mut self, other: &CosmicStats) -> Result<()> {
        if (other.p, other.q) != (self.p, self.q) {
            return Err(Error::shape(
                "merged COSMIC statistics (states, inputs)",
                format!("({}, {})", self.p, self.q),
                format!("({}, {})", other.p, other.q),
            ));
        }
        let trajectories = self
            .trajectories
            .checked_add(other.trajectories)
            .ok_or_else(|| {
                Error::param("merged COSMIC statistics", "too many trajectories to count")
            })?;
        if self.horizon == 0 {
            // A copy writes fresh memory once; adding into it would read zero pages first.
            *self = other.clone();
            self.trajectories = trajectories;
            return Ok(());
        }
        self.grow(other.horizon);
        add_into(&mut self.gram, &other.gram);
        add_into(&mut self.cross, &other.cross);
        add_into(&mut self.target_sq, &other.target_sq);
        for (a, b) in self.count.iter_mut().zip(&other.count) {
            *a += b;
        }
        self.trajectories = trajectories;
        self.pooled = Derived::default();
        Ok(())
    }

    pub fn n_states(&self) -> usize {
        self.p
    }

    pub fn n_inputs(&self) -> usize {
        self.q
    }

    /// Number of steps N covered (the longest trajectory accumulated).
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of trajectories accumulated.
    pub fn trajectories(&self) -> usize {
        self.trajectories
    }

    /// Number of trajectories that cover step `k`.
    pub fn count(&self, k: usize) -> usize {
        self.count[k]
    }

    /// `S_k = Σ_l v_l(k) v_l(k)ᵀ` (`d x d`).
    pub fn gram(&self, k: usize) -> DMatrixView<'_, f64> {
        DMatrixView::from_slice(self.gram_slice(k), self.d(), self.d())
    }

    /// `Θ_k = Σ_l v_l(k) x_l(k+1)ᵀ` (`d x p`).
    pub fn cross(&self, k: usize) -> DMatrixView<'_, f64> {
        DMatrixView::from_slice(self.cross_slice(k), self.d(), self.p)
    }

    /// `Σ_l ‖x_l(k+1)‖²`.
    pub fn target_sq(&self, k: usize) -> f64 {
        self.target_sq[k]
    }

    /// `Σ_k S_k`: the normal matrix of the time-invariant least squares.
    pub fn pooled_gram(&self) -> DMatrix<f64> {
        let d = self.d();
        DMatrix::from_column_slice(d, d, &self.pooled_blocks()[..d * d])
    }

    /// `Σ_k Θ_k`.
    pub fn pooled_cross(&self) -> DMatrix<f64> {
        let d = self.d();
        DMatrix::from_column_slice(d, self.p, &self.pooled_blocks()[d * d..])
    }

    /// Rank of the span of all `v_l(k)`: the eigenvalues of the pooled Gram matrix, equilibrated
    /// to unit diagonal (so the check does not depend on the units of states and inputs), above
    /// [`SPAN_RTOL`] times the largest.
    pub fn span_rank(&self) -> usize {
        span_rank(&self.pooled_gram())
    }

    /// `RankDeficient { rank, needed: d, step: None }` unless the regressors span R^d; also
    /// `InsufficientData` for empty statistics.
    pub fn check_span(&self) -> Result<()> {
        if self.horizon == 0 {
            return Err(Error::insufficient(
                "COSMIC statistics are empty (no trajectory accumulated)",
                1,
                0,
            ));
        }
        let rank = self.span_rank();
        if rank < self.d() {
            return Err(Error::RankDeficient {
                rank,
                needed: self.d(),
                step: None,
            });
        }
        Ok(())
    }

    /// The COSMIC fit for smoothness weights `lambda` over the statistics' horizon.
    pub fn solve(&self, lambda: &Lambda, dt: f64) -> Result<Fit<CosmicDiagnostics>> {
        self.solve_with(lambda, dt, &mut CosmicWorkspace::default())
    }

    /// [`CosmicStats::solve`] reusing the pivot and solution storage of `ws`, so that repeated
    /// solves of one size allocate little beyond the returned model.
    pub fn solve_with(
        &self,
        lambda: &Lambda,
        dt: f64,
        ws: &mut CosmicWorkspace,
    ) -> Result<Fit<CosmicDiagnostics>> {
        let weights = lambda.weights(self.horizon)?;
        self.check_span()?;
        self.solve_weights(lambda, &weights, dt, ws)
    }

    /// The fits for several λ (in parallel, results in the order of `lambdas`), reusing the
    /// statistics, the span check, and one workspace per worker thread. Each result is bitwise
    /// identical to [`CosmicStats::solve`] with that λ, whatever the thread count.
    pub fn sweep(&self, lambdas: &[Lambda], dt: f64) -> Vec<Result<Fit<CosmicDiagnostics>>> {
        self.sweep_with(lambdas, dt, |_, fit| fit)
    }

    /// A λ sweep that hands each fit to `f` (e.g. "validation loss of this model") as soon as
    /// it is solved and keeps only `f`'s result, so that the models do not all live at once.
    /// Parallel; results in the order of `lambdas`, each as deterministic as `solve`.
    pub fn sweep_with<T, F>(&self, lambdas: &[Lambda], dt: f64, f: F) -> Vec<Result<T>>
    where
        T: Send,
        F: Fn(&Lambda, Fit<CosmicDiagnostics>) -> T + Sync,
    {
        if let Err(e) = self.check_span() {
            return lambdas.iter().map(|_| Err(e.clone())).collect();
        }
        lambdas
            .par_iter()
            .map_init(CosmicWorkspace::default, |ws, lambda| {
                let weights = lambda.weights(self.horizon)?;
                Ok(f(lambda, self.solve_weights(lambda, &weights, dt, ws)?))
            })
            .collect()
    }

    /// The COSMIC fit for `lambda`, solved inside the statistics' own storage: the pivot
    /// inverses overwrite the `S_k` and the solution the `Θ_k`, so no memory is needed for
    /// either. The result is bitwise that of [`CosmicStats::solve`].
    pub fn into_fit(mut self, lambda: &Lambda, dt: f64) -> Result<Fit<CosmicDiagnostics>> {
        let weights = lambda.weights(self.horizon)?;
        self.check_span()?;
        let (n, p, d) = (self.horizon, self.p, self.d());
        let target = self.target_total();
        let energy = solve_laplacian_in_place(
            d,
            n,
            p,
            &mut self.gram,
            &mut self.cross,
            1.0 / n as f64,
            &weights,
            &mut BlockTridiagWorkspace::default(),
        )?;
        fit_from_solution(&self.cross, p, d, dt, lambda, &weights, target, energy)
    }

    fn solve_weights(
        &self,
        lambda: &Lambda,
        weights: &[f64],
        dt: f64,
        ws: &mut CosmicWorkspace,
    ) -> Result<Fit<CosmicDiagnostics>> {
        let (n, p, d) = (self.horizon, self.p, self.d());
        let dp = d * p;
        if ws.solution.len() < n * dp {
            ws.solution = zeroed(n * dp);
        }
        let solution = &mut ws.solution[..n * dp];
        let system = LaplacianSystem {
            d,
            n,
            m: p,
            gram: |k| self.gram_slice(k),
            rhs: |k| self.cross_slice(k),
            scale: 1.0 / n as f64,
            weights,
        };
        let energy = solve_laplacian(&system, solution, &mut ws.block)?;
        let target = self.target_total();
        fit_from_solution(solution, p, d, dt, lambda, weights, target, energy)
    }

    /// `Σ_k Σ_l ‖x_l(k+1)‖²`.
    fn target_total(&self) -> f64 {
        lane_sum(&self.target_sq)
    }

    /// The cost terms of `model` on these statistics (see [`CosmicCost`]); `model` must cover the
    /// statistics' horizon with the same dimensions.
    pub fn cost(&self, model: &LtvModel, lambda: &Lambda) -> Result<CosmicCost> {
        let weights = lambda.weights(self.horizon)?;
        let fidelity = self.data_fidelity(model)?;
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

    /// `1/(2N) Σ_k Σ_l ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²`, from the statistics as
    /// `1/(2N) Σ_k [tr(Cᵀ S_k C) - 2 tr(Cᵀ Θ_k) + Σ_l ‖x_l(k+1)‖²]`. Being a difference of
    /// sums, it is accurate to about 1e-16 of `Σ ‖x'‖²/(2N)`, not relative to a tiny residual.
    pub fn data_fidelity(&self, model: &LtvModel) -> Result<f64> {
        self.check_model(model)?;
        let (p, d) = (self.p, self.d());
        let mut c = vec![0.0; d * p];
        let mut sc = vec![0.0; d];
        let mut total = 0.0;
        for k in 0..self.horizon {
            stack_into(model, k, &mut c, d);
            let s = self.gram_slice(k);
            let th = self.cross_slice(k);
            let mut step = self.target_sq[k];
            for j in 0..p {
                let cj = &c[j * d..(j + 1) * d];
                for (i, sci) in sc.iter_mut().enumerate() {
                    *sci = (0..d).map(|m| s[i + m * d] * cj[m]).sum();
                }
                let quad: f64 = cj.iter().zip(&sc).map(|(a, b)| a * b).sum();
                let lin: f64 = cj
                    .iter()
                    .zip(&th[j * d..(j + 1) * d])
                    .map(|(a, b)| a * b)
                    .sum();
                step += quad - 2.0 * lin;
            }
            total += step;
        }
        // A sum of squares: rounding below zero means zero.
        Ok((0.5 * total / self.horizon as f64).max(0.0))
    }

    fn check_model(&self, model: &LtvModel) -> Result<()> {
        if model.horizon() != self.horizon
            || model.n_states() != self.p
            || model.n_inputs() != self.q
        {
            return Err(Error::shape(
                "model for COSMIC cost (horizon, states, inputs)",
                format!("({}, {}, {})", self.horizon, self.p, self.q),
                format!(
                    "({}, {}, {})",
                    model.horizon(),
                    model.n_states(),
                    model.n_inputs()
                ),
            ));
        }
        Ok(())
    }

    fn check_trajectory(&self, index: usize, t: &TrajectoryView) -> Result<()> {
        if t.n_states() != self.p || t.n_inputs() != self.q {
            return Err(Error::shape(
                format!("trajectory {index} (states, inputs) for COSMIC statistics"),
                format!("({}, {})", self.p, self.q),
                format!("({}, {})", t.n_states(), t.n_inputs()),
            ));
        }
        // Shapes and finiteness are invariants of `TrajectoryView`.
        Ok(())
    }

    /// The regressor dimension `d = p + q` of `v = [x; u]`.
    pub fn regressors(&self) -> usize {
        self.p + self.q
    }

    fn d(&self) -> usize {
        self.regressors()
    }

    /// `[Σ_k S_k | Σ_k Θ_k]` (`d x (d + p)`): summed in step order within fixed chunks of steps
    /// (in parallel), then over the chunks in order, so the result does not depend on the
    /// thread count.
    fn pooled_blocks(&self) -> &[f64] {
        self.pooled.0.get_or_init(|| {
            let mut pooled = pooled_sum(&self.gram, self.d() * self.d());
            pooled.extend(pooled_sum(&self.cross, self.d() * self.p));
            pooled
        })
    }

    pub(crate) fn gram_slice(&self, k: usize) -> &[f64] {
        let dd = self.d() * self.d();
        &self.gram[k * dd..(k + 1) * dd]
    }

    pub(crate) fn cross_slice(&self, k: usize) -> &[f64] {
        let dp = self.d() * self.p;
        &self.cross[k * dp..(k + 1) * dp]
    }

    fn grow(&mut self, horizon: usize) {
        if horizon > self.horizon {
            let (dd, dp) = (self.d() * self.d(), self.d() * self.p);
            if self.horizon == 0 && self.gram.capacity() < horizon * dd {
                self.gram = zeroed(horizon * dd);
                self.cross = zeroed(horizon * dp);
                self.target_sq = zeroed(horizon);
                self.count = zeroed(horizon);
            } else {
                self.gram.resize(horizon * dd, 0.0);
                self.cross.resize(horizon * dp, 0.0);
                self.target_sq.resize(horizon, 0.0);
                self.count.resize(horizon, 0);
            }
            self.horizon = horizon;
        }
    }
}

/// Reusable storage for [`CosmicStats::solve_with`]: the pivots and the solution (`N d²` and
/// `N d p` values), so that repeated solves (λ sweeps, tuning, refits with
/// [`CosmicStats::clear`]) do not allocate and fault in fresh memory every time; only the
/// returned model is new.
#[derive(Debug, Clone, Default)]
pub struct CosmicWorkspace {
    solution: Vec<f64>,
    block: BlockTridiagWorkspace,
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
/// let fit = CosmicParams { lambda: Lambda::Scalar(1e-6) }.check()?.fit(&data)?;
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
    /// The fit of borrowed data ([`Method::fit`] is this on [`Dataset::view`]): long horizons
    /// (whose solve runs its two halves on two threads) do not store the statistics: each tile
    /// of steps is accumulated just before the solve eliminates it; where that solve fails or
    /// the span check does not pass, the statistics path decides (and names the rank). Shorter
    /// horizons take the statistics path, whose accumulation is parallel over chunks of steps.
    /// Bitwise the fit of [`CosmicStats::solve`].
    pub fn fit_view(&self, data: &DatasetView) -> Result<Fit<CosmicDiagnostics>> {
        let lambda = &self.params.lambda;
        check_size(data.horizon(), data.n_states(), data.n_inputs())?;
        let streamed = if data.horizon() >= PARALLEL_MIN_BLOCKS {
            fit_streamed(data, lambda, false)?
        } else {
            None
        };
        match streamed {
            Some(streamed) => Ok(streamed.fit),
            None => CosmicStats::from_view(data)?.into_fit(lambda, data.dt()),
        }
    }

    /// The fit and its posterior uncertainty ([`CosmicUncertainty`]) with the noise covariance
    /// `noise`: the model is bitwise the one [`Method::fit`] gives, and the uncertainty reuses
    /// its factorization.
    pub fn fit_with_uncertainty(
        &self,
        data: &Dataset,
        noise: &Noise,
    ) -> Result<(Fit<CosmicDiagnostics>, CosmicUncertainty)> {
        let lambda = &self.params.lambda;
        check_size(data.horizon(), data.n_states(), data.n_inputs())?;
        if let Noise::Known(sigma) = noise {
            uncertainty::check_known(sigma, data.n_states())?;
        }
        let streamed = if data.horizon() >= PARALLEL_MIN_BLOCKS {
            fit_streamed(&data.view(), lambda, true)?
        } else {
            None
        };
        let Streamed {
            fit,
            pivots,
            weights,
        } = match streamed {
            Some(streamed) => streamed,
            None => {
                let stats = CosmicStats::from_dataset(data)?;
                let weights = lambda.weights(stats.horizon)?;
                stats.check_span()?;
                let mut ws = CosmicWorkspace::default();
                let fit = stats.solve_weights(lambda, &weights, data.dt(), &mut ws)?;
                Streamed {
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

    fn params(&self) -> &CosmicParams {
        &self.params
    }

    /// [`Cosmic::fit_view`] of the dataset.
    fn fit(&self, data: &Dataset) -> Result<Fit<CosmicDiagnostics>> {
        self.fit_view(&data.view())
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

    fn grid_edge(params: &CosmicParams, grid: &CosmicGrid) -> Option<String> {
        match params.lambda {
            Lambda::Scalar(l) => edge("lambda", Sci(l), &sci(&grid.lambda.values())),
            Lambda::PerStep(_) => None,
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

    /// One set of statistics, every λ solved on it ([`CosmicStats::sweep`]).
    fn fit_grid(grid: &[CosmicParams], data: &Dataset) -> Vec<Result<Fit<CosmicDiagnostics>>> {
        let checked = grid.iter().map(|p| p.check().map(|_| ()));
        let stats = match CosmicStats::from_dataset(data) {
            Ok(stats) => stats,
            Err(e) => return checked.map(|_| Err(e.clone())).collect(),
        };
        let lambdas: Vec<Lambda> = grid.iter().map(|p| p.lambda.clone()).collect();
        stats
            .sweep(&lambdas, data.dt())
            .into_iter()
            .zip(checked)
            .map(|(fit, valid)| valid.and(fit))
            .collect()
    }
}

/// The COSMIC fit with the statistics of each tile of steps computed from the trajectories
/// just before the block-tridiagonal elimination reaches them
/// ([`solve_laplacian_tiles`]): they never go to memory, only the per-step
/// `Σ_l ‖x_l(k+1)‖²` for the cost. `None` when the solve fails or the pooled Gram matrix
/// (summed along the way) does not have full rank. The pivots are kept when `keep_pivots`
/// (for the uncertainty), else freed before the model is built.
fn fit_streamed(
    data: &DatasetView,
    lambda: &Lambda,
    keep_pivots: bool,
) -> Result<Option<Streamed>> {
    // A dataset has p >= 1 and N >= 1 (its invariants).
    let (p, q, n) = (data.n_states(), data.n_inputs(), data.horizon());
    let d = p + q;
    let weights = lambda.weights(n)?;
    let (mut inverses, mut solution) = (zeroed(n * d * d), zeroed(n * d * p));
    let tiles = StatsTiles {
        p,
        q,
        trajectories: data.trajectories(),
    };
    let solved = solve_laplacian_tiles(
        d,
        n,
        p,
        &tiles,
        1.0 / n as f64,
        &weights,
        &mut inverses,
        &mut solution,
        &mut BlockTridiagWorkspace::default(),
    );
    let Ok((sums, energy)) = solved else {
        return Ok(None);
    };
    if sums.iter().any(|sum| sum.non_finite) {
        return Err(non_finite(data.trajectories()));
    }
    let mut pooled = vec![0.0; d * d];
    let mut target_sq = vec![0.0; n];
    for sum in &sums {
        if !sum.pooled_gram.is_empty() {
            add_into(&mut pooled, &sum.pooled_gram);
        }
        for (first, values) in &sum.targets {
            target_sq[*first..*first + values.len()].copy_from_slice(values);
        }
    }
    // Summed in another order than the statistics' pooled sum: only a decision that no
    // rounding can flip is taken here, the rest goes to the statistics path.
    if !full_rank_in_any_order(&DMatrix::from_column_slice(d, d, &pooled), n) {
        return Ok(None);
    }
    if !keep_pivots {
        inverses = Vec::new();
    }
    // Summed as the statistics sum theirs.
    let target = lane_sum(&target_sq);
    let fit = fit_from_solution(&solution, p, d, data.dt(), lambda, &weights, target, energy)?;
    Ok(Some(Streamed {
        fit,
        pivots: inverses,
        weights,
    }))
}

/// A streamed fit with the pivot inverses of its factorization (empty unless kept) and its
/// weights.
struct Streamed {
    fit: Fit<CosmicDiagnostics>,
    pivots: Vec<f64>,
    weights: Vec<f64>,
}

/// The statistics of a set of trajectories, produced a tile of steps at a time.
struct StatsTiles<'a> {
    p: usize,
    q: usize,
    trajectories: &'a [TrajectoryView<'a>],
}

/// What [`StatsTiles`] keeps per half of the solve: the pooled Gram matrix, each tile's
/// `Σ_l ‖x_l(k+1)‖²` by its first step (for the cost), and scratch for the per-step counts the
/// solve does not need.
#[derive(Default)]
struct TileSums {
    /// Some sum of the tiles came out non-finite.
    non_finite: bool,
    pooled_gram: Vec<f64>,
    targets: Vec<(usize, Vec<f64>)>,
    target_sq: Vec<f64>,
    count: Vec<usize>,
}

impl LaplacianTiles for StatsTiles<'_> {
    type Sum = TileSums;

    fn fill(&self, first: usize, gram: &mut [f64], cross: &mut [f64], sums: &mut TileSums) {
        let (p, d) = (self.p, self.p + self.q);
        let steps = gram.len() / (d * d);
        sums.target_sq.resize(steps.max(sums.target_sq.len()), 0.0);
        sums.count.resize(steps.max(sums.count.len()), 0);
        let block = StepBlock {
            first,
            steps,
            filled: 0,
            gram: &mut *gram,
            cross,
            target_sq: &mut sums.target_sq[..steps],
            count: &mut sums.count[..steps],
        };
        let finite = with_states_inputs!(p, d - p, |pn, qn| block
            .accumulate((pn, qn), self.trajectories));
        sums.non_finite |= !finite;
        sums.targets.push((first, sums.target_sq[..steps].to_vec()));
        sums.pooled_gram.resize(d * d, 0.0);
        for block in gram.chunks_exact(d * d) {
            add_into(&mut sums.pooled_gram, block);
        }
    }
}

/// The statistics of a contiguous range of steps `first .. first + steps`, owned by one
/// parallel task.
struct StepBlock<'a> {
    first: usize,
    steps: usize,
    /// Steps `0..filled` of the range already hold statistics; the rest may be fresh zeroed
    /// memory that nothing has touched yet.
    filled: usize,
    gram: &'a mut [f64],
    cross: &'a mut [f64],
    target_sq: &'a mut [f64],
    count: &'a mut [usize],
}

impl StepBlock<'_> {
    /// Adds every trajectory's transitions in this range, tile by tile (L2-sized, so that the
    /// trajectories' streams are long enough for the prefetchers): per tile of steps, each
    /// group of [`GROUP`] trajectories streams through once, and each step's block is summed
    /// over the group in registers (one load and store of the block per group, not per sample).
    /// Each step still sums its trajectories in their given order. The dimensions are
    /// compile-time constants for the common sizes, so the rank-1 updates unroll. Returns
    /// whether the sums are finite (checked on the diagonal of each `S_k` and on `Σ ‖x'‖²`,
    /// which are non-finite when any value summed is).
    fn accumulate(self, sizes: impl StepSums, trajectories: &[TrajectoryView]) -> bool {
        let (p, q) = (sizes.states(), sizes.inputs());
        let d = p + q;
        let (dd, dp) = (d * d, d * p);
        let tile = (TILE_VALUES / (dd + dp)).max(4);
        let mut finite = true;
        for tile_start in (0..self.steps).step_by(tile) {
            let tile_end = (tile_start + tile).min(self.steps);
            // Fresh zero pages are first written, not read: a read maps the shared zero page,
            // and the write after it is a second fault with a TLB flush on every core (an IPI,
            // costly on a VM). Storing zeros over the fresh steps of the tile costs little.
            let fresh = self.filled.max(tile_start)..tile_end.max(self.filled);
            self.gram[fresh.start * dd..fresh.end * dd].fill(0.0);
            self.cross[fresh.start * dp..fresh.end * dp].fill(0.0);
            self.target_sq[fresh.clone()].fill(0.0);
            self.count[fresh].fill(0);
            for group in trajectories.chunks(GROUP) {
                let longest = group.iter().map(TrajectoryView::len).max().unwrap_or(0);
                let covered = longest.saturating_sub(self.first).min(tile_end);
                for i in tile_start..covered {
                    sizes.add_step(
                        group,
                        self.first + i,
                        &mut self.gram[i * dd..(i + 1) * dd],
                        &mut self.cross[i * dp..(i + 1) * dp],
                        &mut self.target_sq[i],
                        &mut self.count[i],
                    );
                }
            }
            let tile_steps = tile_start..tile_end;
            finite &= self.target_sq[tile_steps.clone()]
                .iter()
                .all(|v| v.is_finite());
            finite &= tile_steps
                .flat_map(|i| (0..d).map(move |j| i * dd + j * (d + 1)))
                .all(|e| self.gram[e].is_finite());
        }
        finite
    }
}

/// Trajectories accumulated together, step by step, in registers: few enough that their
/// streams stay within what the hardware prefetchers follow.
const GROUP: usize = 8;

/// The error of statistics that came out non-finite: the first non-finite value of the runs,
/// else sums of squares beyond the float range.
fn non_finite(runs: &[TrajectoryView]) -> Error {
    let first = runs
        .iter()
        .enumerate()
        .find_map(|(l, run)| run.check_values(l).err());
    first.unwrap_or_else(|| Error::NonFinite {
        what: "COSMIC statistics: sums of squares beyond the float range (rescale the data)"
            .to_string(),
    })
}

/// Rank of a pooled Gram matrix `g`: the eigenvalues of `g` equilibrated to unit diagonal above
/// [`SPAN_RTOL`] times the largest.
fn span_rank(g: &DMatrix<f64>) -> usize {
    let eig = equilibrated_eigenvalues(g);
    let largest = eig.iter().copied().fold(0.0, f64::max);
    eig.iter().filter(|&&e| e > SPAN_RTOL * largest).count()
}

/// Whether [`span_rank`] finds full rank for `g` summed over `steps` Gram blocks in *any*
/// order: the smallest equilibrated eigenvalue clears the tolerance by more than the rounding
/// of the sum can move it. Each equilibrated entry of a sum of `steps` positive semidefinite
/// blocks is off by at most `steps ε` from any other summation order (Cauchy–Schwarz bounds
/// `Σ_k |S_k,ij|` by `√(G_ii G_jj)`), so the eigenvalues move by at most `d steps ε` (Weyl);
/// the margin doubles that for both sums and once more for the equilibration.
fn full_rank_in_any_order(g: &DMatrix<f64>, steps: usize) -> bool {
    let d = g.nrows();
    let eig = equilibrated_eigenvalues(g);
    if eig.len() < d {
        return false;
    }
    let shift = 4.0 * d as f64 * steps as f64 * f64::EPSILON;
    let largest = eig.iter().copied().fold(0.0, f64::max);
    let smallest = eig.iter().copied().fold(f64::INFINITY, f64::min);
    smallest - shift > SPAN_RTOL * (largest + shift)
}

/// The eigenvalues of `g` restricted to its nonzero diagonal and equilibrated to unit diagonal
/// (so that the rank does not depend on the units of states and inputs).
fn equilibrated_eigenvalues(g: &DMatrix<f64>) -> Vec<f64> {
    let active: Vec<usize> = (0..g.nrows()).filter(|&i| g[(i, i)] > 0.0).collect();
    if active.is_empty() {
        return Vec::new();
    }
    let scale: Vec<f64> = active.iter().map(|&i| g[(i, i)].sqrt().recip()).collect();
    let m = active.len();
    let scaled = DMatrix::from_fn(m, m, |i, j| g[(active[i], active[j])] * scale[i] * scale[j]);
    SymmetricEigen::new(scaled)
        .eigenvalues
        .iter()
        .copied()
        .collect()
}

/// `Σ_k` of the blocks of `len` values in `blocks`, summed in block order within fixed chunks
/// (in parallel), then over the chunks in order.
fn pooled_sum(blocks: &[f64], len: usize) -> Vec<f64> {
    let chunk_sums: Vec<Vec<f64>> = blocks
        .par_chunks(STEP_CHUNK * len)
        .map(|chunk| {
            let mut sum = vec![0.0; len];
            for block in chunk.chunks_exact(len) {
                add_into(&mut sum, block);
            }
            sum
        })
        .collect();
    let mut sum = vec![0.0; len];
    for chunk_sum in &chunk_sums {
        add_into(&mut sum, chunk_sum);
    }
    sum
}

fn add_into(a: &mut [f64], b: &[f64]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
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

/// `Σ values` in four interleaved partial sums combined in a fixed order: the same result for
/// the same values whatever runs it, with four independent chains of additions where one
/// would wait on each addition in turn.
fn lane_sum(values: &[f64]) -> f64 {
    let mut lanes = [0.0; 4];
    let chunks = values.chunks_exact(4);
    let tail: f64 = chunks.remainder().iter().sum();
    for c in chunks {
        for i in 0..4 {
            lanes[i] += c[i];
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

/// Writes `C(k) = [A(k)ᵀ; B(k)ᵀ]` of the model into the flat `d x p` buffer.
fn stack_into(model: &LtvModel, k: usize, c: &mut [f64], d: usize) {
    let (a, b) = (model.a(k), model.b(k));
    let p = a.nrows();
    for j in 0..p {
        for i in 0..p {
            c[i + j * d] = a[(j, i)];
        }
        for i in 0..b.ncols() {
            c[p + i + j * d] = b[(j, i)];
        }
    }
}
