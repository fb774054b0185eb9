//! The COSMIC fit of long horizons with statistics that are never stored: each tile of steps is
//! accumulated from the trajectories just before the block-tridiagonal elimination reaches it,
//! so the statistics stay in cache and only the per-step `Σ_l ‖x_l(k+1)‖²` (for the cost) goes
//! to memory.

use nalgebra::DMatrix;

use super::{fit_from_solution, CosmicDiagnostics, Lambda};
use crate::data::{DatasetView, TrajectoryView};
use crate::error::Result;
use crate::identify::statistics::{
    add_into, full_rank_in_any_order, lane_sum, non_finite, StepBlock,
};
use crate::identify::Fit;
use crate::linalg::banded::laplacian::{solve_laplacian_tiles, LaplacianTiles, LaplacianWorkspace};
use crate::linalg::buffer::zeroed;
use crate::linalg::size::with_sizes;

/// The fit with the statistics of each tile of steps computed just before the elimination
/// reaches them ([`solve_laplacian_tiles`]). `None` when the solve fails or the pooled Gram
/// matrix (summed along the way) does not have full rank: the statistics path decides then.
/// The pivots are kept when `keep_pivots` (for the uncertainty), else freed before the model
/// is built.
pub(super) fn fit(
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
        &mut LaplacianWorkspace::default(),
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
pub(super) struct Streamed {
    pub fit: Fit<CosmicDiagnostics>,
    pub pivots: Vec<f64>,
    pub weights: Vec<f64>,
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
        let finite = with_sizes!(p, d - p, |pn, qn| block
            .accumulate((pn, qn), self.trajectories));
        sums.non_finite |= !finite;
        sums.targets.push((first, sums.target_sq[..steps].to_vec()));
        sums.pooled_gram.resize(d * d, 0.0);
        for block in gram.chunks_exact(d * d) {
            add_into(&mut sums.pooled_gram, block);
        }
    }
}
