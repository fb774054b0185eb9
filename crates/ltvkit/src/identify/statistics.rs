//! Per-step sufficient statistics of the least-squares problem every state-data method shares:
//! for `x_l(k+1) ≈ C(k)ᵀ v_l(k)` with `v_l(k) = [x_l(k); u_l(k)]`,
//!
//! ```text
//! S_k = Σ_l v_l(k) v_l(k)ᵀ,   Θ_k = Σ_l v_l(k) x_l(k+1)ᵀ,   Σ_l ‖x_l(k+1)‖²
//! ```
//!
//! and the number of runs covering each step. They add across trajectories, so shards of a
//! dataset are reduced apart (on other threads, processes or machines: [`StepStatistics::merge`],
//! and the byte form of [`StepStatistics::to_bytes`]) and every fit that reads only them (COSMIC
//! for every λ, the time-invariant least squares, LTVModels' solver) never touches the data
//! again. [`StepStatistics::span_rank`] is the one rank rule of those methods: the problem has a
//! unique solution only when all the `v_l(k)` together span R^d.

use std::sync::OnceLock;

use nalgebra::{DMatrix, DMatrixView, SymmetricEigen};
use rayon::prelude::*;

use crate::data::{DatasetView, TrajectoryView};
use crate::error::{Error, Result};
use crate::linalg::banded::laplacian::TILE_VALUES;
use crate::linalg::buffer::zeroed;
use crate::linalg::size::with_sizes;
use crate::model::LtvModel;

mod bytes;
mod step_sums;

pub(crate) use step_sums::StepSums;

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
pub(crate) fn check_size(horizon: usize, p: usize, q: usize) -> Result<()> {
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
                "statistics of {horizon} steps with {p} states and {q} inputs need \
                 N (p+q)(2p+q) values, more than the limit of {MAX_STATS_VALUES}"
            ),
        )),
    }
}

/// Steps per parallel task when accumulating statistics.
pub(crate) const STEP_CHUNK: usize = 2048;

/// Per-step sufficient statistics of the least-squares problem of state data (module docs).
///
/// Storage is flat and column-major: all `S_k` (`d x d`) one after the other, and all `Θ_k`
/// (`d x p`), so that a COSMIC fit can solve in place, writing each pivot inverse over its
/// `S_k` and the solution over the `Θ_k`. A trajectory of `n` steps contributes to steps
/// `0..n`; the horizon is the longest one seen.
#[derive(Debug, Clone, PartialEq)]
pub struct StepStatistics {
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

impl StepStatistics {
    /// Empty statistics for `p` states and `q` inputs.
    pub fn new(n_states: usize, n_inputs: usize) -> Self {
        StepStatistics {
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

    /// Statistics of every run of the data.
    pub fn from_view(data: &DatasetView) -> Result<Self> {
        let mut stats = StepStatistics::new(data.n_states(), data.n_inputs());
        stats.accumulate(data)?;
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

    /// Adds the runs of `data` (parallel over steps; the result does not depend on the thread
    /// count: every step sums its runs in their order). Their values are checked finite as they
    /// are summed (a view may not have been scanned): on a non-finite value, or sums beyond the
    /// float range, the error names it and these statistics are not usable.
    pub fn accumulate(&mut self, data: &DatasetView) -> Result<()> {
        let trajectories = data.trajectories();
        if self.p == 0 {
            return Err(Error::shape("statistics states", "at least 1", 0));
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
                with_sizes!(p, d - p, |pn, qn| block.accumulate((pn, qn), trajectories))
            })
            .reduce(|| true, |a, b| a && b);
        self.trajectories += trajectories.len();
        self.pooled = Derived::default();
        if !finite {
            return Err(non_finite(trajectories));
        }
        Ok(())
    }

    /// Adds the statistics of another shard (same p, q; horizons may differ).
    pub fn merge(&mut self, other: &StepStatistics) -> Result<()> {
        if (other.p, other.q) != (self.p, self.q) {
            return Err(Error::shape(
                "merged statistics (states, inputs)",
                format!("({}, {})", self.p, self.q),
                format!("({}, {})", other.p, other.q),
            ));
        }
        let trajectories = self
            .trajectories
            .checked_add(other.trajectories)
            .ok_or_else(|| Error::param("merged statistics", "too many trajectories to count"))?;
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
                "the statistics are empty (no trajectory accumulated)",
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

    /// `Σ_k Σ_l ‖x_l(k+1)‖²`.
    pub(crate) fn target_total(&self) -> f64 {
        lane_sum(&self.target_sq)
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
                "model for the data fidelity (horizon, states, inputs)",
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
                format!("trajectory {index} (states, inputs) for the statistics"),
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

    pub(crate) fn d(&self) -> usize {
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

    /// Every `S_k` and every `Θ_k`, to be overwritten (a solve in place).
    pub(crate) fn blocks_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        self.pooled = Derived::default();
        (&mut self.gram, &mut self.cross)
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

/// The statistics of a contiguous range of steps `first .. first + steps`, owned by one
/// parallel task.
pub(crate) struct StepBlock<'a> {
    pub first: usize,
    pub steps: usize,
    /// Steps `0..filled` of the range already hold statistics; the rest may be fresh zeroed
    /// memory that nothing has touched yet.
    pub filled: usize,
    pub gram: &'a mut [f64],
    pub cross: &'a mut [f64],
    pub target_sq: &'a mut [f64],
    pub count: &'a mut [usize],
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
    pub(crate) fn accumulate(self, sizes: impl StepSums, trajectories: &[TrajectoryView]) -> bool {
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
pub(crate) fn non_finite(runs: &[TrajectoryView]) -> Error {
    let first = runs
        .iter()
        .enumerate()
        .find_map(|(l, run)| run.check_values(l).err());
    first.unwrap_or_else(|| Error::NonFinite {
        what: "statistics: sums of squares beyond the float range (rescale the data)".to_string(),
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
pub(crate) fn full_rank_in_any_order(g: &DMatrix<f64>, steps: usize) -> bool {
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

pub(crate) fn add_into(a: &mut [f64], b: &[f64]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

/// `Σ values` in four interleaved partial sums combined in a fixed order: the same result for
/// the same values whatever runs it, with four independent chains of additions where one
/// would wait on each addition in turn.
pub(crate) fn lane_sum(values: &[f64]) -> f64 {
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
