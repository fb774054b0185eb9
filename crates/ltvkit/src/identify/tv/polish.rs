//! Polishing of the ADMM point, in two stages.
//!
//! 1. [`consistent_with`]: ADMM stops with `DC ≈ Z` but not equal; since the penalty is a sum
//!    of non-squared norms, the many tiny differences `(DC)_r` left where `Z_r = 0` add up
//!    linearly in the objective. The sequence whose differences are exactly `Z`,
//!    `C(k) = P_k(Z) + Σ_{j<m} (k/N)^j B_j` (a particular solution plus the null space of D),
//!    with the null-space coefficients `B_j` fitted by least squares, costs O(N d² p) and
//!    usually has a lower objective. Any difference order.
//! 2. [`newton_on_support`] (first differences): the exact minimizer for the support (set of
//!    nonzero differences) that ADMM found, corrected by an active-set loop and accepted only
//!    when the subgradient conditions of the full problem verify it.
//!
//! The caller keeps whichever candidate has the lowest objective.

use std::ops::AddAssign;

use nalgebra::{DMatrix, DVector};

use super::difference::DifferenceOrder;
use super::stats::StepStats;

pub(crate) fn consistent_with(
    stats: &StepStats,
    z: &[f64],
    order: DifferenceOrder,
) -> Option<Vec<DMatrix<f64>>> {
    let n = stats.horizon();
    let (d, p) = (stats.dim(), stats.n_states);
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
    for (k, ((s_k, t_k), p_k)) in stats.gram.iter().zip(&stats.cross).zip(&part).enumerate() {
        let tau = k as f64 / n as f64;
        resid.copy_from(t_k);
        resid.gemm(-1.0, s_k, p_k, 1.0);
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

/// Exact solution on the support found by ADMM (first differences), refined by a small
/// active-set loop. With the set of nonzero differences fixed, the problem reduces to one
/// model per segment, `Σ_j ½ tr(C_jᵀ S̄_j C_j) - tr(C_jᵀ Θ̄_j) + λ Σ_j ‖C_{j+1} - C_j‖_F`
/// (S̄, Θ̄ the segment sums over N), smooth while no difference vanishes: damped Newton solves
/// it to machine precision. A difference that Newton drives to zero is removed from the
/// support; after convergence the subgradients `Γ_r = Σ_{k<=r} ∇g_k / λ` recovered from the
/// gradient are checked on the zero differences, and the worst one with `‖Γ_r‖ > 1` (a
/// missing change) is added. The result is returned only once it passes that check, i.e. is
/// verifiably optimal for the full problem; None after `MAX_SUPPORT_CHANGES` changes or when
/// the reduced problem exceeds `MAX_SEGMENT_UNKNOWNS` unknowns.
pub(crate) fn newton_on_support(
    stats: &StepStats,
    c: &[DMatrix<f64>],
    z: &[f64],
    lambda: f64,
) -> Option<Vec<DMatrix<f64>>> {
    const MAX_SEGMENT_UNKNOWNS: usize = 600;
    const MAX_SUPPORT_CHANGES: usize = 20;
    let n = stats.horizon();
    let (d, p) = (stats.dim(), stats.n_states);
    let block = d * p;
    let inv_n = 1.0 / n as f64;
    let mut starts = vec![0];
    for (r, zr) in z.chunks_exact(block).enumerate() {
        if zr.iter().any(|&v| v != 0.0) {
            starts.push(r + 1);
        }
    }
    // Newton's starting point: the ADMM solution, then the last converged one.
    let mut start = c.to_vec();
    let mut seen: Vec<Vec<usize>> = Vec::new();
    for _ in 0..MAX_SUPPORT_CHANGES {
        // A support seen twice before means the loop cycles (the starting points differ
        // between visits, so a second visit can still succeed): give up.
        let visits = seen.iter().filter(|v| **v == starts).count();
        if starts.len() * block > MAX_SEGMENT_UNKNOWNS || visits >= 2 {
            return None;
        }
        seen.push(starts.clone());
        let out = match newton(stats, &start, &starts, lambda)? {
            Newton::Collapsed(j) => {
                starts.remove(j + 1);
                continue;
            }
            Newton::Converged(out) => out,
        };
        // Subgradients on the zero differences; add the worst violation, if any.
        let mut gamma = DMatrix::<f64>::zeros(d, p);
        let mut next = 1;
        let mut worst: Option<(f64, usize, DMatrix<f64>)> = None;
        for (k, ((s_k, t_k), c_k)) in stats
            .gram
            .iter()
            .zip(&stats.cross)
            .zip(&out)
            .enumerate()
            .take(n - 1)
        {
            // Γ += (S_k C_k - Θ_k) / (N λ), on the raw column-major slices.
            let w = inv_n / lambda;
            let (sk, ck, tk) = (s_k.as_slice(), c_k.as_slice(), t_k.as_slice());
            let g = gamma.as_mut_slice();
            for col in 0..p {
                let cc = &ck[col * d..(col + 1) * d];
                for a in 0..d {
                    let mut v = -tk[a + col * d];
                    for (b, &cb) in cc.iter().enumerate() {
                        v += sk[a + b * d] * cb;
                    }
                    g[a + col * d] += w * v;
                }
            }
            if next < starts.len() && starts[next] == k + 1 {
                next += 1;
            } else {
                let g = gamma.norm();
                if g > 1.0 + 1e-9 && worst.as_ref().is_none_or(|(w, _, _)| g > *w) {
                    worst = Some((g, k + 1, gamma.clone() / g));
                }
            }
        }
        match worst {
            None => return Some(out),
            Some((_, k, direction)) => {
                // Open the new difference along Γ (the descent direction when ‖Γ‖ > 1) by
                // shifting everything after it, which leaves the other differences unchanged.
                let size = out.iter().map(|m| m.norm()).fold(1.0, f64::max);
                start = out;
                for ck in &mut start[k..] {
                    *ck += &direction * (1e-6 * size);
                }
                let at = starts.partition_point(|&s| s < k);
                starts.insert(at, k);
            }
        }
    }
    None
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
    Converged(Vec<DMatrix<f64>>),
    /// Difference j (between segments j and j+1) went to zero.
    Collapsed(usize),
}

fn newton(stats: &StepStats, c: &[DMatrix<f64>], starts: &[usize], lambda: f64) -> Option<Newton> {
    let n = stats.horizon();
    let (d, p) = (stats.dim(), stats.n_states);
    let block = d * p;
    let inv_n = 1.0 / n as f64;
    let s = starts.len();
    let dim = s * block;
    let bounds: Vec<(usize, usize)> = (0..s)
        .map(|j| (starts[j], starts.get(j + 1).copied().unwrap_or(n)))
        .collect();
    let mut gram = vec![DMatrix::<f64>::zeros(d, d); s];
    let mut cross = vec![DMatrix::<f64>::zeros(d, p); s];
    let mut x = DVector::<f64>::zeros(dim);
    for (j, &(a, b)) in bounds.iter().enumerate() {
        for ((s_k, t_k), c_k) in stats.gram[a..b]
            .iter()
            .zip(&stats.cross[a..b])
            .zip(&c[a..b])
        {
            for (g, v) in gram[j].iter_mut().zip(s_k.iter()) {
                *g += inv_n * v;
            }
            for (g, v) in cross[j].iter_mut().zip(t_k.iter()) {
                *g += inv_n * v;
            }
            for (i, v) in c_k.iter().enumerate() {
                x[j * block + i] += v / (b - a) as f64;
            }
        }
    }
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
            let mut out = Vec::with_capacity(n);
            for (j, &(a, b)) in bounds.iter().enumerate() {
                let cj =
                    DMatrix::from_column_slice(d, p, &x.as_slice()[j * block..(j + 1) * block]);
                out.extend(std::iter::repeat_n(cj, b - a));
            }
            return Some(Newton::Converged(out));
        }
        let step = block_tridiagonal_solve(diag, &lower, &(-&grad))?;
        let slope = grad.dot(&step);
        if slope.is_nan() || slope >= 0.0 {
            return None;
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
        let stats = StepStats::from_dataset(&data);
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
