//! Block-banded SPD factor/solve for the C-step of second-difference ADMM.
//!
//! The matrix has full d x d diagonal blocks `D_k` and scalar off-diagonal blocks `a_{k,j} I`
//! at `(k, k-j)`, j = 1..=m (`DᵀD ⊗ I` plus a block-diagonal Gram term). It is factored once
//! as a block Cholesky `L Lᵀ` with the same band; each solve is then O(N m d² cols). The
//! first-difference case (m = 1) uses the shared block-tridiagonal solver instead.

use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// The block Cholesky factor of a block-banded SPD matrix.
#[derive(Debug, Clone)]
pub(crate) struct BlockBanded {
    n: usize,
    d: usize,
    m: usize,
    /// Block `(k, k-j)` of L at `(k*(m+1)+j)*d*d`, column-major d x d.
    l: Vec<f64>,
}

impl BlockBanded {
    /// Factors the matrix with diagonal blocks `diag[k]` and off-diagonal scalars
    /// `off[j-1][k]` at block `(k, k-j)` (entries with `k < j` are ignored).
    pub fn new(diag: &[DMatrix<f64>], off: &[Vec<f64>]) -> Result<Self> {
        let n = diag.len();
        let d = diag.first().map_or(0, |b| b.nrows());
        let m = off.len();
        let dd = d * d;
        let mut l = vec![0.0; n * (m + 1) * dd];
        let mut acc = vec![0.0; dd];
        let at = |k: usize, j: usize| (k * (m + 1) + j) * dd;
        for k in 0..n {
            // Off-diagonal blocks L_{k,i}, i = k-j, from the farthest to the nearest.
            for j in (1..=m.min(k)).rev() {
                let i = k - j;
                acc.fill(0.0);
                for r in 0..d {
                    acc[r + r * d] = off[j - 1][k];
                }
                // Subtract Σ_s L_{k,s} L_{i,s}ᵀ over s < i within both bands.
                let s_lo = k.saturating_sub(m);
                for s in s_lo..i {
                    let lks = at(k, k - s);
                    let lis = at(i, i - s);
                    for c in 0..d {
                        for r in 0..d {
                            let mut sum = 0.0;
                            for t in 0..d {
                                sum += l[lks + r + t * d] * l[lis + c + t * d];
                            }
                            acc[r + c * d] -= sum;
                        }
                    }
                }
                // L_{k,i} = acc L_ii^{-T}: solve L_ii x = acc row, for each row.
                let lii = at(i, 0);
                let lki = at(k, j);
                for r in 0..d {
                    for c in 0..d {
                        let mut v = acc[r + c * d];
                        for t in 0..c {
                            v -= l[lii + c + t * d] * l[lki + r + t * d];
                        }
                        l[lki + r + c * d] = v / l[lii + c + c * d];
                    }
                }
            }
            // Diagonal block: chol(D_k - Σ_s L_{k,s} L_{k,s}ᵀ).
            acc.copy_from_slice(diag[k].as_slice());
            for s in k.saturating_sub(m)..k {
                let lks = at(k, k - s);
                for c in 0..d {
                    for r in c..d {
                        let mut sum = 0.0;
                        for t in 0..d {
                            sum += l[lks + r + t * d] * l[lks + c + t * d];
                        }
                        acc[r + c * d] -= sum;
                    }
                }
            }
            let lkk = at(k, 0);
            for c in 0..d {
                let mut pivot = acc[c + c * d];
                for t in 0..c {
                    pivot -= l[lkk + c + t * d] * l[lkk + c + t * d];
                }
                if !(pivot > 0.0 && pivot.is_finite()) {
                    return Err(Error::Numerical(format!(
                        "block-banded system not positive definite at block {k}, column {c}"
                    )));
                }
                let diag_c = pivot.sqrt();
                l[lkk + c + c * d] = diag_c;
                for r in c + 1..d {
                    let mut v = acc[r + c * d];
                    for t in 0..c {
                        v -= l[lkk + r + t * d] * l[lkk + c + t * d];
                    }
                    l[lkk + r + c * d] = v / diag_c;
                }
            }
        }
        Ok(BlockBanded { n, d, m, l })
    }

    /// Overwrites the flat right-hand side (N consecutive column-major d x `cols` blocks)
    /// with the solution; no allocation.
    pub fn solve_flat_in_place(&self, rhs: &mut [f64], cols: usize) {
        let (n, d, m) = (self.n, self.d, self.m);
        let dd = d * d;
        let len = d * cols;
        debug_assert_eq!(rhs.len(), n * len);
        let at = |k: usize, j: usize| (k * (m + 1) + j) * dd;
        let l = &self.l;
        // Forward: L y = r.
        for k in 0..n {
            let (lo, hi) = rhs.split_at_mut(k * len);
            let y = &mut hi[..len];
            for j in 1..=m.min(k) {
                let prev = &lo[(k - j) * len..(k - j + 1) * len];
                let b = at(k, j);
                for c in 0..cols {
                    for t in 0..d {
                        let pv = prev[t + c * d];
                        for r in 0..d {
                            y[r + c * d] -= l[b + r + t * d] * pv;
                        }
                    }
                }
            }
            let b = at(k, 0);
            for c in 0..cols {
                for r in 0..d {
                    let mut v = y[r + c * d];
                    for t in 0..r {
                        v -= l[b + r + t * d] * y[t + c * d];
                    }
                    y[r + c * d] = v / l[b + r + r * d];
                }
            }
        }
        // Backward: Lᵀ x = y.
        for k in (0..n).rev() {
            let (lo, hi) = rhs.split_at_mut((k + 1) * len);
            let x = &mut lo[k * len..];
            for j in 1..=m.min(n - 1 - k) {
                let next = &hi[(j - 1) * len..j * len];
                let b = at(k + j, j);
                for c in 0..cols {
                    for r in 0..d {
                        let mut sum = 0.0;
                        for t in 0..d {
                            sum += l[b + t + r * d] * next[t + c * d];
                        }
                        x[r + c * d] -= sum;
                    }
                }
            }
            let b = at(k, 0);
            for c in 0..cols {
                for r in (0..d).rev() {
                    let mut v = x[r + c * d];
                    for t in r + 1..d {
                        v -= l[b + t + r * d] * x[t + c * d];
                    }
                    x[r + c * d] = v / l[b + r + r * d];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Dense assembly of the same matrix, solved by nalgebra's Cholesky.
    fn check(n: usize, d: usize, m: usize, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let off: Vec<Vec<f64>> = (0..m)
            .map(|_| (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let diag: Vec<DMatrix<f64>> = (0..n)
            .map(|_| {
                let g = DMatrix::from_fn(d, d, |_, _| rng.random_range(-1.0..1.0));
                &g * g.transpose() + DMatrix::identity(d, d) * (2.0 * m as f64 + 0.5)
            })
            .collect();
        let mut dense = DMatrix::zeros(n * d, n * d);
        for k in 0..n {
            dense.view_mut((k * d, k * d), (d, d)).copy_from(&diag[k]);
            for j in 1..=m.min(k) {
                for r in 0..d {
                    dense[((k * d) + r, (k - j) * d + r)] = off[j - 1][k];
                    dense[((k - j) * d + r, (k * d) + r)] = off[j - 1][k];
                }
            }
        }
        let cols = 2;
        let rhs: Vec<DMatrix<f64>> = (0..n)
            .map(|_| DMatrix::from_fn(d, cols, |_, _| rng.random_range(-1.0..1.0)))
            .collect();
        let mut flat = DMatrix::zeros(n * d, cols);
        for k in 0..n {
            flat.view_mut((k * d, 0), (d, cols)).copy_from(&rhs[k]);
        }
        let want = dense.cholesky().unwrap().solve(&flat);
        let f = BlockBanded::new(&diag, &off).unwrap();
        let mut got: Vec<f64> = rhs.iter().flat_map(|b| b.iter().copied()).collect();
        f.solve_flat_in_place(&mut got, cols);
        for k in 0..n {
            let w = want.view((k * d, 0), (d, cols));
            let g = DMatrix::from_column_slice(d, cols, &got[k * d * cols..(k + 1) * d * cols]);
            assert!((g - w).amax() < 1e-10, "n={n} d={d} m={m} block {k}");
        }
    }

    #[test]
    fn matches_dense_cholesky() {
        for (i, &(n, d, m)) in [(1, 1, 1), (5, 3, 1), (7, 2, 2), (12, 4, 2), (3, 3, 2), (9, 1, 3)]
            .iter()
            .enumerate()
        {
            check(n, d, m, i as u64);
        }
    }

    #[test]
    fn rejects_indefinite() {
        let diag = vec![DMatrix::identity(2, 2); 3];
        let off = vec![vec![0.0, 2.0, 2.0]];
        assert!(matches!(
            BlockBanded::new(&diag, &off),
            Err(Error::Numerical(_))
        ));
    }
}
