//! Polishing of the ADMM point, in two stages.
//!
//! 1. [`consistent_with`]: ADMM stops with `DC ≈ Z` but not equal; since the penalty is a sum
//!    of non-squared norms, the many tiny differences `(DC)_r` left where `Z_r = 0` add up
//!    linearly in the objective. The sequence whose differences are exactly `Z`,
//!    `C(k) = P_k(Z) + Σ_{j<m} (k/N)^j B_j` (a particular solution plus the null space of D),
//!    with the null-space coefficients `B_j` fitted by least squares, costs O(N d² p) and
//!    usually has a lower objective. Any difference order.
//! 2. [`newton_on_support`] (first differences): the exact minimizer for the support (set of
//!    nonzero differences) that ADMM found, corrected by an active-set loop and returned only
//!    with a certificate: the subgradient conditions of the full problem hold (to 1e-9).
//!
//! The caller uses a certified point as is; otherwise it keeps the candidate with the lowest
//! objective.

use std::ops::AddAssign;

use nalgebra::{DMatrix, DVector};

use super::difference::DifferenceOrder;
use crate::identify::cosmic::CosmicStats;

pub(crate) fn consistent_with(
    stats: &CosmicStats,
    z: &[f64],
    order: DifferenceOrder,
) -> Option<Vec<DMatrix<f64>>> {
    let n = stats.horizon();
    let (d, p) = (stats.regressors(), stats.n_states());
    let block = d * p;
    let m = order.order();
    if n <= m {
        return None;
    }
    // Particular solution with P_0 = .. = P_{m-1} = 0.
    let mut part = vec![DMatrix::<f64>::zeros(d, p); n];
    for (r, zr) in z.chunks_exact(block).enumerate() {
        let zr = DMatrix::from_column_slice(d, p, zr);
        part[r + m] = match order {
            DifferenceOrder::First => &part[r] + zr,
            DifferenceOrder::Second => zr + &part[r + 1] * 2.0 - &part[r],
        };
    }
    // Normal equations of the null-space coefficients.
    let mut gram = DMatrix::zeros(m * d, m * d);
    let mut rhs = DMatrix::zeros(m * d, p);
    let mut resid = DMatrix::zeros(d, p);
    for (k, p_k) in part.iter().enumerate() {
        let (s_k, t_k) = (stats.gram(k), stats.cross(k));
        let tau = k as f64 / n as f64;
        resid.copy_from(&t_k);
        resid.gemm(-1.0, &s_k, p_k, 1.0);
        for a in 0..m {
            let ta = tau.powi(a as i32);
            for b in 0..m {
                let tab = ta * tau.powi(b as i32);
                let mut view = gram.view_mut((a * d, b * d), (d, d));
                for (g, s) in view.iter_mut().zip(s_k.iter()) {
                    *g += tab * s;
                }
            }
            let mut view = rhs.view_mut((a * d, 0), (d, p));
            for (g, r) in view.iter_mut().zip(resid.iter()) {
                *g += ta * r;
            }
        }
    }
    let coef: DMatrix<f64> = gram.cholesky()?.solve(&rhs);
    if coef.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(
        part.into_iter()
            .enumerate()
            .map(|(k, pk)| {
                let tau = k as f64 / n as f64;
                let mut ck = pk;
                for a in 0..m {
                    ck += coef.rows(a * d, d) * tau.powi(a as i32);
                }
                ck
            })
            .collect(),
    )
}

/// The first step of each segment of constant C implied by the differences `z` (flat blocks
/// of `block` entries): 0 and every `r + 1` with `z_r ≠ 0`.
pub(crate) fn support(z: &[f64], block: usize) -> Vec<usize> {
    let mut starts = vec![0];
    for (r, zr) in z.chunks_exact(block).enumerate() {
        if zr.iter().any(|&v| v != 0.0) {
            starts.push(r + 1);
        }
    }
    starts
}

/// Exact solution on the support found by ADMM (first differences), refined by a small
/// active-set loop. With the set of nonzero differences fixed, the problem reduces to one
/// model per segment, `Σ_j ½ tr(C_jᵀ S̄_j C_j) - tr(C_jᵀ Θ̄_j) + λ Σ_j ‖C_{j+1} - C_j‖_F`
/// (S̄, Θ̄ the segment sums over N, O(1) each from prefix sums), smooth while no difference
/// vanishes: damped Newton solves it to machine precision. A difference that Newton drives to
/// zero is removed from the support. After convergence the subgradients
/// `Γ_r = Σ_{k<=r} ∇g_k / λ` of the full problem are recovered from the per-step gradients
/// and all optimality conditions are checked to `KKT_TOL`: `Γ_{N-1} = 0`, `Γ_r = ΔC_r/‖ΔC_r‖`
/// on the nonzero differences, `‖Γ_r‖ <= 1` on the zero ones. The worst violation of the last
/// (a missing change) is added to the support, opened by the minimizing step along `Γ_r`.
/// The result is returned only once it passes every check, i.e. is verifiably optimal for the
/// full problem, with its subgradients `Γ_r` (flat blocks; `λ Γ` is the exact dual); None after `MAX_SUPPORT_CHANGES` changes, when the support cycles, or when
/// the reduced problem exceeds `MAX_SEGMENT_UNKNOWNS` unknowns.
pub(crate) fn newton_on_support(
    stats: &CosmicStats,
    c: &[DMatrix<f64>],
    z: &[f64],
    lambda: f64,
) -> Option<(Vec<DMatrix<f64>>, Vec<f64>)> {
    const MAX_SEGMENT_UNKNOWNS: usize = 600;
    const MAX_SUPPORT_CHANGES: usize = 20;
    /// Tolerance of the optimality certificate on the (unit-ball) subgradients.
    const KKT_TOL: f64 = 1e-9;
    let n = stats.horizon();
    let (d, p) = (stats.regressors(), stats.n_states());
    let block = d * p;
    let inv_n = 1.0 / n as f64;
    let mut starts = support(z, block);
    if starts.len() * block > MAX_SEGMENT_UNKNOWNS {
        return None;
    }
    let sums = SegmentSums::new(stats);
    // Newton's starting point: the segment means of the ADMM solution, then the last
    // converged point (split or merged as the support changes).
    let mut start: Vec<f64> = Vec::with_capacity(starts.len() * block);
    for (j, &a) in starts.iter().enumerate() {
        let b = starts.get(j + 1).copied().unwrap_or(n);
        let from = start.len();
        start.resize(from + block, 0.0);
        for c_k in &c[a..b] {
            for (x, v) in start[from..].iter_mut().zip(c_k.iter()) {
                *x += v;
            }
        }
        let inv = 1.0 / (b - a) as f64;
        start[from..].iter_mut().for_each(|x| *x *= inv);
    }
    let mut seen: Vec<Vec<usize>> = Vec::new();
    for _ in 0..MAX_SUPPORT_CHANGES {
        // A support seen twice before means the loop cycles (the starting points differ
        // between visits, so a second visit can still succeed): give up.
        let visits = seen.iter().filter(|v| **v == starts).count();
        if starts.len() * block > MAX_SEGMENT_UNKNOWNS || visits >= 2 {
            return None;
        }
        seen.push(starts.clone());
        let out = match newton(&sums, &start, &starts, lambda)? {
            Newton::Collapsed(j) => {
                // Merge segments j and j+1 of the starting point (length-weighted mean).
                let len = |i: usize| (starts.get(i + 1).copied().unwrap_or(n) - starts[i]) as f64;
                let (l0, l1) = (len(j), len(j + 1));
                let (head, tail) = start.split_at_mut((j + 1) * block);
                for (a, b) in head[j * block..].iter_mut().zip(&tail[..block]) {
                    *a = (*a * l0 + b * l1) / (l0 + l1);
                }
                start.drain((j + 1) * block..(j + 2) * block);
                starts.remove(j + 1);
                continue;
            }
            Newton::Converged(out) => out,
        };
        let mut gamma = vec![0.0; block];
        let mut subgradients = Vec::with_capacity((n - 1) * block);
        let mut seg = 0;
        let mut worst: Option<(f64, usize, Vec<f64>)> = None;
        let mut misfit: f64 = 0.0;
        let w = inv_n / lambda;
        for k in 0..n {
            // Γ += (S_k C_k - Θ_k) / (N λ), on the raw column-major slices.
            let ck = &out[seg * block..(seg + 1) * block];
            let (sk, tk) = (stats.gram_slice(k), stats.cross_slice(k));
            for col in 0..p {
                let cc = &ck[col * d..(col + 1) * d];
                for a in 0..d {
                    let mut v = -tk[a + col * d];
                    for (b, &cb) in cc.iter().enumerate() {
                        v += sk[a + b * d] * cb;
                    }
                    gamma[a + col * d] += w * v;
                }
            }
            let norm = gamma.iter().map(|g| g * g).sum::<f64>().sqrt();
            if k + 1 < n {
                subgradients.extend_from_slice(&gamma);
            }
            if k + 1 == n {
                misfit = misfit.max(norm);
            } else if seg + 1 < starts.len() && starts[seg + 1] == k + 1 {
                let next = &out[(seg + 1) * block..(seg + 2) * block];
                let size = next
                    .iter()
                    .zip(ck)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                let dev = gamma
                    .iter()
                    .zip(next.iter().zip(ck))
                    .map(|(g, (a, b))| (g - (a - b) / size).powi(2))
                    .sum::<f64>()
                    .sqrt();
                misfit = misfit.max(dev);
                seg += 1;
            } else if norm > 1.0 + KKT_TOL && worst.as_ref().is_none_or(|(w, _, _)| norm > *w) {
                worst = Some((norm, k + 1, gamma.iter().map(|g| g / norm).collect()));
            }
        }
        if misfit.is_nan() {
            return None;
        }
        if misfit > KKT_TOL {
            // Newton stopped short on this support: resume from where it stopped (a third
            // visit of the support gives up).
            start = out;
            continue;
        }
        match worst {
            None => return Some((sums.expand(&out, &starts), subgradients)),
            Some((norm, k, direction)) => {
                // Open the new difference along Γ (the descent direction when ‖Γ‖ > 1) by
                // shifting everything after it, which leaves the other differences unchanged.
                // The directional derivative of f is λ (1 - ‖Γ‖) and its curvature
                // h = Σ_{i>=k} tr(vᵀ S_i v) / N: the step λ (‖Γ‖ - 1) / h minimizes the model.
                let h = sums.curvature_after(k, &direction);
                let size = out
                    .chunks_exact(block)
                    .map(|b| b.iter().map(|v| v * v).sum::<f64>().sqrt())
                    .fold(1.0, f64::max);
                let step = if h > 0.0 && h.is_finite() {
                    (lambda * (norm - 1.0) / h).max(1e-6 * size)
                } else {
                    1e-6 * size
                };
                let at = starts.partition_point(|&s| s < k);
                start = out;
                let copy: Vec<f64> = start[(at - 1) * block..at * block].to_vec();
                start.splice(at * block..at * block, copy);
                for blk in start[at * block..].chunks_exact_mut(block) {
                    for (x, v) in blk.iter_mut().zip(&direction) {
                        *x += step * v;
                    }
                }
                starts.insert(at, k);
            }
        }
    }
    None
}

/// Prefix sums of `S_k / N` and `Θ_k / N` (entry k holds the sum over steps `< k`), so that
/// each segment's statistics cost O(d²) whatever its length.
struct SegmentSums {
    n: usize,
    d: usize,
    p: usize,
    gram: Vec<f64>,
    cross: Vec<f64>,
}

impl SegmentSums {
    fn new(stats: &CosmicStats) -> Self {
        let n = stats.horizon();
        let (d, p) = (stats.regressors(), stats.n_states());
        let inv_n = 1.0 / n as f64;
        let (dd, dp) = (d * d, d * p);
        let mut gram = vec![0.0; (n + 1) * dd];
        let mut cross = vec![0.0; (n + 1) * dp];
        for k in 0..n {
            let (lo, hi) = gram.split_at_mut((k + 1) * dd);
            for ((o, &prev), &v) in hi[..dd]
                .iter_mut()
                .zip(&lo[k * dd..])
                .zip(stats.gram_slice(k))
            {
                *o = prev + inv_n * v;
            }
            let (lo, hi) = cross.split_at_mut((k + 1) * dp);
            for ((o, &prev), &v) in hi[..dp]
                .iter_mut()
                .zip(&lo[k * dp..])
                .zip(stats.cross_slice(k))
            {
                *o = prev + inv_n * v;
            }
        }
        SegmentSums {
            n,
            d,
            p,
            gram,
            cross,
        }
    }

    /// `(Σ_{a<=k<b} S_k / N, Σ_{a<=k<b} Θ_k / N)`.
    fn segment(&self, a: usize, b: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let (d, p) = (self.d, self.p);
        let (dd, dp) = (d * d, d * p);
        let g = DMatrix::from_fn(d, d, |i, j| {
            self.gram[b * dd + i + j * d] - self.gram[a * dd + i + j * d]
        });
        let t = DMatrix::from_fn(d, p, |i, j| {
            self.cross[b * dp + i + j * d] - self.cross[a * dp + i + j * d]
        });
        (g, t)
    }

    /// `Σ_{i>=k} tr(vᵀ S_i v) / N` for a d x p direction `v` (column-major).
    fn curvature_after(&self, k: usize, v: &[f64]) -> f64 {
        let (d, n) = (self.d, self.n);
        let dd = d * d;
        let mut h = 0.0;
        for col in v.chunks_exact(d) {
            for a in 0..d {
                for b in 0..d {
                    let s = self.gram[n * dd + a + b * d] - self.gram[k * dd + a + b * d];
                    h += col[a] * s * col[b];
                }
            }
        }
        h
    }

    /// The per-step sequence of segment values `x` (segment j starts at `starts[j]`).
    fn expand(&self, x: &[f64], starts: &[usize]) -> Vec<DMatrix<f64>> {
        let (d, p) = (self.d, self.p);
        let block = d * p;
        let mut out = Vec::with_capacity(self.n);
        for (j, &a) in starts.iter().enumerate() {
            let b = starts.get(j + 1).copied().unwrap_or(self.n);
            let cj = DMatrix::from_column_slice(d, p, &x[j * block..(j + 1) * block]);
            out.extend(std::iter::repeat_n(cj, b - a));
        }
        out
    }
}

/// Solves the SPD block-tridiagonal system (diagonal blocks `diag`, blocks `(j+1, j)` in
/// `lower`) by block Cholesky: O(s b³) instead of the O((s b)³) of a dense factorization.
fn block_tridiagonal_solve(
    diag: Vec<DMatrix<f64>>,
    lower: &[DMatrix<f64>],
    rhs: &DVector<f64>,
) -> Option<DVector<f64>> {
    let s = diag.len();
    let b = diag.first()?.nrows();
    let mut factors: Vec<DMatrix<f64>> = Vec::with_capacity(s);
    let mut couplings: Vec<DMatrix<f64>> = Vec::with_capacity(s.saturating_sub(1));
    for (j, mut dj) in diag.into_iter().enumerate() {
        if j > 0 {
            // F = E L⁻ᵀ, i.e. L F ᵀ = Eᵀ; then D_j -= F Fᵀ.
            let ft = factors[j - 1].solve_lower_triangular(&lower[j - 1].transpose())?;
            dj -= ft.transpose() * &ft;
            couplings.push(ft);
        }
        factors.push(dj.cholesky()?.l());
    }
    let mut y: Vec<DVector<f64>> = Vec::with_capacity(s);
    for j in 0..s {
        let mut r = rhs.rows(j * b, b).into_owned();
        if j > 0 {
            r -= couplings[j - 1].transpose() * &y[j - 1];
        }
        y.push(factors[j].solve_lower_triangular(&r)?);
    }
    let mut x = DVector::<f64>::zeros(s * b);
    for j in (0..s).rev() {
        let mut r = y[j].clone();
        if j + 1 < s {
            r -= &couplings[j] * x.rows((j + 1) * b, b);
        }
        let xj = factors[j].tr_solve_lower_triangular(&r)?;
        x.rows_mut(j * b, b).copy_from(&xj);
    }
    Some(x)
}

enum Newton {
    /// The segment values (s blocks of d x p).
    Converged(Vec<f64>),
    /// Difference j (between segments j and j+1) went to zero.
    Collapsed(usize),
}

/// Damped Newton on the reduced problem of the segments starting at `starts`, from the
/// segment values `start`.
fn newton(sums: &SegmentSums, start: &[f64], starts: &[usize], lambda: f64) -> Option<Newton> {
    let n = sums.n;
    let (d, p) = (sums.d, sums.p);
    let block = d * p;
    let s = starts.len();
    let dim = s * block;
    let (gram, cross): (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>) = (0..s)
        .map(|j| sums.segment(starts[j], starts.get(j + 1).copied().unwrap_or(n)))
        .unzip();
    let mut x = DVector::from_column_slice(&start[..dim]);
    let gaps = |x: &DVector<f64>| -> Vec<f64> {
        (0..s - 1)
            .map(|j| (x.rows((j + 1) * block, block) - x.rows(j * block, block)).norm())
            .collect()
    };
    let value = |x: &DVector<f64>| -> f64 {
        // Σ_j ½ tr(C_jᵀ S̄_j C_j) - tr(C_jᵀ Θ̄_j) + λ Σ_j ‖C_{j+1} - C_j‖, allocation free.
        let xs = x.as_slice();
        let mut f = 0.0;
        for j in 0..s {
            let cj = &xs[j * block..(j + 1) * block];
            for col in 0..p {
                let v = &cj[col * d..(col + 1) * d];
                for a in 0..d {
                    let mut sv = 0.0;
                    for b in 0..d {
                        sv += gram[j][(a, b)] * v[b];
                    }
                    f += 0.5 * v[a] * sv - v[a] * cross[j][(a, col)];
                }
            }
            if j + 1 < s {
                let next = &xs[(j + 1) * block..(j + 2) * block];
                let gap: f64 = next.iter().zip(cj).map(|(a, b)| (a - b) * (a - b)).sum();
                f += lambda * gap.sqrt();
            }
        }
        f
    };
    let smallest = |x: &DVector<f64>| -> Option<(usize, f64)> {
        gaps(x)
            .into_iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let size = x.norm().max(1.0);
    let mut f = value(&x);
    for iteration in 0..60 {
        if let Some((j, g)) = smallest(&x) {
            if iteration > 0 && g <= 1e-9 * size {
                return Some(Newton::Collapsed(j));
            }
        }
        // Gradient and the block-tridiagonal Hessian (diagonal blocks `diag`, blocks
        // `(j+1, j)` in `lower`).
        let mut grad = DVector::<f64>::zeros(dim);
        let mut diag: Vec<DMatrix<f64>> = Vec::with_capacity(s);
        for j in 0..s {
            let cj = DMatrix::from_column_slice(d, p, &x.as_slice()[j * block..(j + 1) * block]);
            let gj = &gram[j] * &cj - &cross[j];
            for (i, v) in gj.iter().enumerate() {
                grad[j * block + i] += v;
            }
            let mut dj = DMatrix::<f64>::zeros(block, block);
            for col in 0..p {
                let o = col * d;
                dj.view_mut((o, o), (d, d)).add_assign(&gram[j]);
            }
            diag.push(dj);
        }
        let mut lower: Vec<DMatrix<f64>> = Vec::with_capacity(s.saturating_sub(1));
        for j in 0..s - 1 {
            let delta = x.rows((j + 1) * block, block) - x.rows(j * block, block);
            let nd = delta.norm();
            let u = &delta / nd;
            let m = (DMatrix::identity(block, block) - &u * u.transpose()) * (lambda / nd);
            for i in 0..block {
                grad[j * block + i] -= lambda * u[i];
                grad[(j + 1) * block + i] += lambda * u[i];
            }
            diag[j].add_assign(&m);
            diag[j + 1].add_assign(&m);
            lower.push(-m);
        }
        let scale = size * (gram.iter().map(|g| g.norm()).sum::<f64>() + lambda);
        if grad.norm() <= 1e-13 * scale {
            return Some(Newton::Converged(x.as_slice().to_vec()));
        }
        let step = block_tridiagonal_solve(diag, &lower, &(-&grad))?;
        let slope = grad.dot(&step);
        if slope.is_nan() {
            return None;
        }
        if -slope <= 1e-13 * f.abs() {
            // The Newton decrement is at rounding level of f: converged (the gradient test
            // above can stay out of reach on ill-conditioned segments, and the line search
            // cannot resolve the last step). This step is the linearized correction; the
            // caller's optimality check has the final word.
            x += &step;
            return Some(Newton::Converged(x.as_slice().to_vec()));
        }
        // Backtracking (Armijo); a stalled search means a difference is collapsing.
        let mut t = 1.0;
        loop {
            let trial = &x + &step * t;
            let ft = value(&trial);
            if ft <= f + 1e-4 * t * slope {
                x = trial;
                f = ft;
                break;
            }
            t *= 0.5;
            if t < 1e-12 {
                return smallest(&x).map(|(j, _)| Newton::Collapsed(j));
            }
        }
    }
    smallest(&x).map(|(j, _)| Newton::Collapsed(j))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Dataset, Trajectory};

    /// The polished sequence has differences exactly Z, and among such sequences the least
    /// data residual: perturbing its null-space part (a constant, or a line in k) increases it.
    #[test]
    fn differences_equal_z_and_null_space_part_is_optimal() {
        let n = 25;
        let x = DMatrix::from_fn(2, n + 1, |i, k| ((k * (i + 3)) as f64 * 0.37).sin());
        let u = DMatrix::from_fn(1, n, |_, k| ((k * 5) as f64 * 0.21).cos());
        let data = Dataset::new(vec![Trajectory::new(x, u).unwrap()], 0.1, 0.0).unwrap();
        let stats = CosmicStats::from_dataset(&data).unwrap();
        for order in [DifferenceOrder::First, DifferenceOrder::Second] {
            let block = 6;
            let rows = order.rows(n);
            let z: Vec<f64> = (0..rows * block)
                .map(|i| {
                    if (i / block) % 7 == 3 {
                        0.1 * (i % 5) as f64
                    } else {
                        0.0
                    }
                })
                .collect();
            let c = consistent_with(&stats, &z, order).unwrap();
            let flat: Vec<f64> = c.iter().flat_map(|m| m.iter().copied()).collect();
            let mut dc = vec![0.0; rows * block];
            order.apply(&flat, block, &mut dc);
            let err = dc
                .iter()
                .zip(&z)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-12, "{order:?}: {err}");
            let data_term = |c: &[DMatrix<f64>]| {
                super::super::objective(&data, c, 1.0, order).unwrap()
                    - c.windows(order.order() + 1)
                        .map(|w| match order {
                            DifferenceOrder::First => (&w[1] - &w[0]).norm(),
                            DifferenceOrder::Second => (&w[2] - &w[1] * 2.0 + &w[0]).norm(),
                        })
                        .sum::<f64>()
            };
            let base = data_term(&c);
            for (i, j) in [(0, 0), (2, 1), (1, 0)] {
                for slope in [0.0, 1.0] {
                    let shifted: Vec<DMatrix<f64>> = c
                        .iter()
                        .enumerate()
                        .map(|(k, ck)| {
                            let mut s = ck.clone();
                            let t = if order == DifferenceOrder::Second {
                                slope * k as f64 / n as f64
                            } else {
                                0.0
                            };
                            s[(i, j)] += 1e-3 * (1.0 + t);
                            s
                        })
                        .collect();
                    assert!(data_term(&shifted) > base, "{order:?}");
                }
            }
        }
    }
}
