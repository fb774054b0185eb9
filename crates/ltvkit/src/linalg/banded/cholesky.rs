//! Block Cholesky `L Lᵀ` of a symmetric positive-definite matrix with `n` diagonal blocks of
//! size `d x d` and `m` block sub-diagonals: the factor keeps the band, so a factorization is
//! O(n m² d³) and a solve O(n m d² cols) instead of the dense O((n d)³).

use crate::linalg::size::{with_size, Size};
use crate::linalg::small::{is_positive_pivot, NotPositive};

/// A block of the factorization whose pivot is not positive: the matrix is not (numerically)
/// positive definite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NotPositiveBlock {
    pub block: usize,
    pub pivot: NotPositive,
}

/// The matrix, filled block by block through [`BlockBanded::block_mut`], then overwritten by
/// its factor: the diagonal blocks hold `L_kk⁻¹` (the solves multiply instead of dividing,
/// which is what bounds their speed on small blocks), the others `L_{k,k-j}`.
#[derive(Debug, Clone)]
pub(crate) struct BlockBanded {
    n: usize,
    d: usize,
    m: usize,
    /// Block `(k, k-j)`, `j = 0..=m`, at `(k (m+1) + j) d²`, column-major.
    blocks: Vec<f64>,
}

impl BlockBanded {
    pub fn zeros(n: usize, d: usize, m: usize) -> Self {
        BlockBanded {
            n,
            d,
            m,
            blocks: vec![0.0; n * (m + 1) * d * d],
        }
    }

    /// Block `(k, k-j)` of the matrix (`j = 0` the diagonal block, of which the factorization
    /// reads the lower triangle); blocks with `k < j` lie outside the matrix and are ignored.
    pub fn block_mut(&mut self, k: usize, j: usize) -> &mut [f64] {
        let dd = self.d * self.d;
        let at = (k * (self.m + 1) + j) * dd;
        &mut self.blocks[at..at + dd]
    }

    /// Factors in place, block row by block row.
    pub fn factor_in_place(&mut self) -> Result<(), NotPositiveBlock> {
        let (n, d, m) = (self.n, self.d, self.m);
        let dd = d * d;
        let at = |k: usize, j: usize| (k * (m + 1) + j) * dd;
        let l = &mut self.blocks;
        let mut acc = vec![0.0; dd];
        for k in 0..n {
            // L_{k,i} = (A_{k,i} - Σ_{s<i} L_{k,s} L_{i,s}ᵀ) L_ii⁻ᵀ, i = k - j from the farthest.
            for j in (1..=m.min(k)).rev() {
                let i = k - j;
                acc.copy_from_slice(&l[at(k, j)..at(k, j) + dd]);
                for s in k.saturating_sub(m)..i {
                    let (lks, lis) = (at(k, k - s), at(i, i - s));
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
                let (lii, lki) = (at(i, 0), at(k, j));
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
            // L_kk = chol(A_kk - Σ_s L_{k,s} L_{k,s}ᵀ), on and below the diagonal. It divides by
            // the pivots where `small::cholesky_in_place` multiplies by their reciprocals: the TV
            // solver stops within its tolerance, and this rounding fixes where.
            acc.copy_from_slice(&l[at(k, 0)..at(k, 0) + dd]);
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
                let diagonal = acc[c + c * d];
                let mut pivot = diagonal;
                for t in 0..c {
                    pivot -= l[lkk + c + t * d] * l[lkk + c + t * d];
                }
                if !is_positive_pivot(pivot, diagonal) {
                    let pivot = NotPositive { column: c, pivot };
                    return Err(NotPositiveBlock { block: k, pivot });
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
        for k in 0..n {
            let lkk = &mut l[at(k, 0)..at(k, 0) + dd];
            acc.copy_from_slice(lkk);
            lower_inverse(&acc, d, lkk);
        }
        Ok(())
    }

    /// Overwrites the right-hand side (`n` consecutive column-major `d x cols` blocks) by the
    /// solution; `scratch` holds at least `d` values.
    pub fn solve_in_place(&self, rhs: &mut [f64], cols: usize, scratch: &mut [f64]) {
        with_size!(self.d, |d| self.solve_sized(
            d,
            rhs,
            cols,
            &mut scratch[..self.d]
        ))
    }

    fn solve_sized(&self, dim: impl Size, rhs: &mut [f64], cols: usize, tmp: &mut [f64]) {
        let (n, d, m) = (self.n, dim.get(), self.m);
        let dd = d * d;
        let len = d * cols;
        debug_assert_eq!(rhs.len(), n * len);
        let at = |k: usize, j: usize| (k * (m + 1) + j) * dd;
        let l = &self.blocks;
        // Forward: y_k = L_kk⁻¹ (r_k - Σ_j L_{k,k-j} y_{k-j}).
        for k in 0..n {
            let (lo, hi) = rhs.split_at_mut(k * len);
            for c in 0..cols {
                let yc = &mut hi[c * d..(c + 1) * d];
                tmp.copy_from_slice(yc);
                for j in 1..=m.min(k) {
                    let prev = &lo[(k - j) * len + c * d..(k - j) * len + (c + 1) * d];
                    let b = &l[at(k, j)..at(k, j) + dd];
                    for (t, &pv) in prev.iter().enumerate() {
                        for (o, &lv) in tmp.iter_mut().zip(&b[t * d..(t + 1) * d]) {
                            *o -= lv * pv;
                        }
                    }
                }
                let inv = &l[at(k, 0)..at(k, 0) + dd];
                for (r, y) in yc.iter_mut().enumerate() {
                    let mut v = 0.0;
                    for t in 0..=r {
                        v += inv[r + t * d] * tmp[t];
                    }
                    *y = v;
                }
            }
        }
        // Backward: x_k = L_kk⁻ᵀ (y_k - Σ_j L_{k+j,k}ᵀ x_{k+j}).
        for k in (0..n).rev() {
            let (lo, hi) = rhs.split_at_mut((k + 1) * len);
            for c in 0..cols {
                let xc = &mut lo[k * len + c * d..k * len + (c + 1) * d];
                tmp.copy_from_slice(xc);
                for j in 1..=m.min(n - 1 - k) {
                    let next = &hi[(j - 1) * len + c * d..(j - 1) * len + (c + 1) * d];
                    let b = &l[at(k + j, j)..at(k + j, j) + dd];
                    for (r, o) in tmp.iter_mut().enumerate() {
                        let mut sum = 0.0;
                        for (&lv, &nv) in b[r * d..(r + 1) * d].iter().zip(next) {
                            sum += lv * nv;
                        }
                        *o -= sum;
                    }
                }
                let inv = &l[at(k, 0)..at(k, 0) + dd];
                for (r, x) in xc.iter_mut().enumerate() {
                    let mut sum = 0.0;
                    for t in r..d {
                        sum += inv[t + r * d] * tmp[t];
                    }
                    *x = sum;
                }
            }
        }
    }
}

/// `out = L⁻¹` of the lower-triangular `d x d` factor `l` (column by column).
fn lower_inverse(l: &[f64], d: usize, out: &mut [f64]) {
    out.fill(0.0);
    for c in 0..d {
        out[c + c * d] = 1.0 / l[c + c * d];
        for r in c + 1..d {
            let mut v = 0.0;
            for t in c..r {
                v -= l[r + t * d] * out[t + c * d];
            }
            out[r + c * d] = v / l[r + r * d];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random SPD block-banded matrix (full off-diagonal blocks, diagonally dominated), as
    /// the factor's input and as a dense matrix.
    fn random(n: usize, d: usize, m: usize, rng: &mut ChaCha8Rng) -> (BlockBanded, DMatrix<f64>) {
        let mut banded = BlockBanded::zeros(n, d, m);
        let mut dense = DMatrix::zeros(n * d, n * d);
        for k in 0..n {
            for j in 1..=m.min(k) {
                let e = DMatrix::from_fn(d, d, |_, _| rng.random_range(-1.0..1.0));
                banded.block_mut(k, j).copy_from_slice(e.as_slice());
                dense.view_mut((k * d, (k - j) * d), (d, d)).copy_from(&e);
                dense
                    .view_mut(((k - j) * d, k * d), (d, d))
                    .copy_from(&e.transpose());
            }
            let g = DMatrix::from_fn(d, d, |_, _| rng.random_range(-1.0..1.0));
            let diag = &g * g.transpose() + DMatrix::identity(d, d) * (2.0 * (m * d) as f64 + 1.0);
            banded.block_mut(k, 0).copy_from_slice(diag.as_slice());
            dense.view_mut((k * d, k * d), (d, d)).copy_from(&diag);
        }
        (banded, dense)
    }

    /// Solves equal a dense Cholesky solve of the assembled matrix to 1e-12 relative, on random
    /// shapes: every specialized block size and the dynamic one, bandwidths 1 to 3, blocks
    /// fewer than the band.
    #[test]
    fn solves_match_a_dense_cholesky() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for case in 0..40 {
            let n = rng.random_range(1..12);
            let d = if case < 14 {
                case % 14 + 1
            } else {
                rng.random_range(1..16)
            };
            let m = rng.random_range(1..4);
            let cols = rng.random_range(1..4);
            let (mut banded, dense) = random(n, d, m, &mut rng);
            let rhs = DMatrix::from_fn(n * d, cols, |_, _| rng.random_range(-1.0..1.0));
            let want = dense.clone().cholesky().unwrap().solve(&rhs);
            banded.factor_in_place().unwrap();
            // The flat layout: block k is the d x cols block of rows k d .. (k+1) d.
            let mut got: Vec<f64> = (0..n)
                .flat_map(|k| rhs.rows(k * d, d).iter().copied().collect::<Vec<_>>())
                .collect();
            banded.solve_in_place(&mut got, cols, &mut vec![0.0; d]);
            let scale = want.amax().max(1.0);
            for k in 0..n {
                let g = DMatrix::from_column_slice(d, cols, &got[k * d * cols..(k + 1) * d * cols]);
                let err = (g - want.rows(k * d, d)).amax();
                assert!(err <= 1e-12 * scale, "n {n} d {d} m {m} block {k}: {err:e}");
            }
        }
    }

    /// An indefinite matrix is refused at the block where the pivot fails.
    #[test]
    fn names_the_block_that_is_not_positive() {
        let mut banded = BlockBanded::zeros(3, 2, 1);
        for k in 0..3 {
            banded
                .block_mut(k, 0)
                .copy_from_slice(&[1.0, 0.0, 0.0, 1.0]);
        }
        for k in 1..3 {
            banded
                .block_mut(k, 1)
                .copy_from_slice(&[2.0, 0.0, 0.0, 2.0]);
        }
        let err = banded.factor_in_place().unwrap_err();
        assert_eq!((err.block, err.pivot.column), (1, 0));
    }
}
