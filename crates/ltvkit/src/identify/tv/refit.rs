//! Debiasing refit: the total-variation penalty shrinks every jump of the model sequence, so
//! after detecting the change points (`‖(DC)_r‖_F` above a threshold) each segment between
//! them is refitted by plain least squares: a constant `C` per segment for first differences,
//! a `C` affine in time for second differences.
//!
//! Detection is cleaned up before refitting: runs of consecutive above-threshold differences
//! (a jump smeared over a few steps) count as one change at their largest difference; each
//! change is then moved within `window` steps to the split with the least two-segment
//! residual (the TV solution may place a jump a step or two off); and a segment whose data
//! cannot determine its model (rank-deficient) is merged into a neighbour across the smaller
//! of its two jumps.

use nalgebra::DMatrix;

use super::difference::DifferenceOrder;
use crate::error::{Error, Result};
use crate::identify::statistics::StepStatistics;

/// Steps `k` where a new segment starts: clusters of consecutive differences above
/// `threshold`, each represented by its largest difference.
pub(crate) fn detect(jumps: &[f64], threshold: f64) -> Vec<usize> {
    let mut points = Vec::new();
    let mut r = 0;
    while r < jumps.len() {
        if jumps[r] > threshold {
            let mut best = r;
            while r < jumps.len() && jumps[r] > threshold {
                if jumps[r] > jumps[best] {
                    best = r;
                }
                r += 1;
            }
            // A first difference r sits between steps r and r+1; a second difference r is a
            // kink at step r+1. Either way the new piece starts at r+1.
            points.push(best + 1);
        } else {
            r += 1;
        }
    }
    points
}

/// Least-squares fit of one segment `[start, end)`: the normal equations of the regressor
/// `v(k)` (degree 0) or `[v(k); τ v(k)]` with `τ = (k - start) / len` (degree 1).
struct SegmentFit {
    /// Coefficients, (degree+1) d x p.
    coef: DMatrix<f64>,
    residual: f64,
}

fn segment_normal(
    stats: &StepStatistics,
    start: usize,
    end: usize,
    degree: usize,
) -> (DMatrix<f64>, DMatrix<f64>, f64) {
    let (d, p) = (stats.regressors(), stats.n_states());
    let m = (degree + 1) * d;
    let mut gram = DMatrix::zeros(m, m);
    let mut cross = DMatrix::zeros(m, p);
    let mut target = 0.0;
    let len = (end - start) as f64;
    for k in start..end {
        let tau = (k - start) as f64 / len;
        for a in 0..=degree {
            let ta = tau.powi(a as i32);
            for b in 0..=degree {
                let tab = ta * tau.powi(b as i32);
                let mut view = gram.view_mut((a * d, b * d), (d, d));
                for (g, s) in view.iter_mut().zip(stats.gram_slice(k).iter()) {
                    *g += tab * s;
                }
            }
            let mut view = cross.view_mut((a * d, 0), (d, p));
            for (g, t) in view.iter_mut().zip(stats.cross_slice(k).iter()) {
                *g += ta * t;
            }
        }
        target += stats.target_sq(k);
    }
    (gram, cross, target)
}

fn fit_segment(
    stats: &StepStatistics,
    start: usize,
    end: usize,
    degree: usize,
) -> Option<SegmentFit> {
    let (gram, cross, target) = segment_normal(stats, start, end, degree);
    let m = gram.nrows();
    // Rank check relative to the segment's own scale, then a Cholesky solve.
    let eig = gram.clone().symmetric_eigen();
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let min = eig
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    if max.is_nan() || max <= 0.0 || min <= max * (m as f64) * 1e3 * f64::EPSILON {
        return None;
    }
    let coef = gram.clone().cholesky()?.solve(&cross);
    let residual = (target - (cross.transpose() * &coef).trace()).max(0.0);
    Some(SegmentFit { coef, residual })
}

/// Refits `c` piecewise between the detected change points; returns the refitted sequence
/// and the final change points (segment starts, excluding 0).
pub(crate) fn refit(
    stats: &StepStatistics,
    c: &[DMatrix<f64>],
    order: DifferenceOrder,
    threshold: f64,
    window: usize,
) -> Result<(Vec<DMatrix<f64>>, Vec<usize>)> {
    let n = stats.horizon();
    let (d, p) = (stats.regressors(), stats.n_states());
    let block = d * p;
    let flat: Vec<f64> = c.iter().flat_map(|m| m.iter().copied()).collect();
    let mut diff = vec![0.0; order.rows(n) * block];
    order.apply(&flat, block, &mut diff);
    let jumps: Vec<f64> = diff
        .chunks_exact(block)
        .map(|b| b.iter().map(|v| v * v).sum::<f64>().sqrt())
        .collect();
    let degree = order.order() - 1;
    let mut points = detect(&jumps, threshold);
    let jump_at = |k: usize| jumps.get(k.saturating_sub(1)).copied().unwrap_or(0.0);

    // Move each change to the best split within the window, between its neighbours.
    for i in 0..points.len() {
        let lo = if i == 0 { 0 } else { points[i - 1] };
        let hi = points.get(i + 1).copied().unwrap_or(n);
        let from = points[i].saturating_sub(window).max(lo + 1);
        let to = points[i].saturating_add(window).min(hi - 1);
        let mut best: Option<(f64, usize)> = None;
        for k in from..=to {
            if let (Some(a), Some(b)) = (
                fit_segment(stats, lo, k, degree),
                fit_segment(stats, k, hi, degree),
            ) {
                let cost = a.residual + b.residual;
                if best.is_none_or(|(bc, _)| cost < bc) {
                    best = Some((cost, k));
                }
            }
        }
        if let Some((_, k)) = best {
            points[i] = k;
        }
    }

    // Fit the segments, merging any that the data cannot determine.
    loop {
        let bounds: Vec<usize> = std::iter::once(0)
            .chain(points.iter().copied())
            .chain(std::iter::once(n))
            .collect();
        let mut fits = Vec::with_capacity(bounds.len() - 1);
        let mut deficient = None;
        for (s, w) in bounds.windows(2).enumerate() {
            match fit_segment(stats, w[0], w[1], degree) {
                Some(f) => fits.push(f),
                None => {
                    deficient = Some(s);
                    break;
                }
            }
        }
        match deficient {
            None => {
                let mut out = Vec::with_capacity(n);
                for (f, w) in fits.iter().zip(bounds.windows(2)) {
                    let len = (w[1] - w[0]) as f64;
                    for k in w[0]..w[1] {
                        let tau = (k - w[0]) as f64 / len;
                        let mut ck = DMatrix::zeros(d, p);
                        for a in 0..=degree {
                            let w = tau.powi(a as i32);
                            for (o, v) in ck.iter_mut().zip(f.coef.rows(a * d, d).iter()) {
                                *o += w * v;
                            }
                        }
                        out.push(ck);
                    }
                }
                return Ok((out, points));
            }
            Some(_) if points.is_empty() => {
                return Err(Error::RankDeficient {
                    rank: stats.span_rank(),
                    needed: d * (degree + 1),
                    step: None,
                });
            }
            Some(s) => {
                // Segment s spans points[s-1]..points[s]; drop the smaller of its boundaries.
                let left = s.checked_sub(1);
                let right = (s < points.len()).then_some(s);
                let drop = match (left, right) {
                    (Some(l), Some(r)) => {
                        if jump_at(points[l]) <= jump_at(points[r]) {
                            l
                        } else {
                            r
                        }
                    }
                    (Some(l), None) => l,
                    (None, Some(r)) => r,
                    (None, None) => unreachable!("points is not empty"),
                };
                points.remove(drop);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consecutive_large_differences_count_once_at_their_largest() {
        let jumps = [0.0, 0.5, 2.0, 0.7, 0.0, 0.0, 3.0, 0.0, 0.2];
        assert_eq!(detect(&jumps, 0.1), vec![3, 7, 9]);
        assert_eq!(detect(&jumps, 5.0), Vec::<usize>::new());
        assert_eq!(detect(&[], 0.0), Vec::<usize>::new());
    }
}
