//! Polishing of the ADMM point. ADMM stops with `DC ≈ Z` but not equal; since the penalty is
//! a sum of non-squared norms, the many tiny differences `(DC)_r` left where `Z_r = 0` add up
//! linearly in the objective. The sequence whose differences are exactly `Z`,
//! `C(k) = P_k(Z) + Σ_{j<m} (k/N)^j B_j` (a particular solution plus the null space of D),
//! with the null-space coefficients `B_j` fitted by least squares to the data, costs O(N d² p)
//! and usually has a lower objective; the caller keeps whichever is lower.

use nalgebra::DMatrix;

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
    for (k, ((s_k, t_k), p_k)) in stats.gram.iter().zip(&stats.cross).zip(&part).enumerate() {
        let tau = k as f64 / n as f64;
        let resid = t_k - s_k * p_k;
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
