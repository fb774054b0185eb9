//! Block-banded SPD factor/solve for the C-step of ADMM (first and second differences).
//!
//! The matrix has full d x d diagonal blocks `D_k` and scalar off-diagonal blocks `a_{k,j} I`
//! at `(k, k-j)`, j = 1..=m (`DᵀD ⊗ I` plus a block-diagonal Gram term). It is factored once
//! as a block Cholesky `L Lᵀ` with the same band; each solve is then O(N m d² cols).

use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// The block Cholesky factor of a block-banded SPD matrix.
#[derive(Debug, Clone)]
pub(crate) struct BlockBanded {
    n: usize,
    d: usize,
    m: usize,
    /// Block `(k, k-j)` of L at `(k*(m+1)+j)*d*d`, column-major d x d; the diagonal blocks
    /// hold `L_kk⁻¹` instead of `L_kk`.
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
                    return Err(Error::NotPositiveDefinite {
                        what: format!("block-banded system at block {k}, column {c}"),
                        block: k,
                    });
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
        // Replace each diagonal factor by its (lower-triangular) inverse: the solves then
        // multiply instead of dividing, which is what bounds their speed on small blocks.
        let mut inv = vec![0.0; dd];
        for k in 0..n {
            let b = at(k, 0);
            let lkk = &l[b..b + dd];
            inv.fill(0.0);
            for c in 0..d {
                inv[c + c * d] = 1.0 / lkk[c + c * d];
                for r in c + 1..d {
                    let mut v = 0.0;
                    for t in c..r {
                        v -= lkk[r + t * d] * inv[t + c * d];
                    }
                    inv[r + c * d] = v / lkk[r + r * d];
                }
            }
            l[b..b + dd].copy_from_slice(&inv);
        }
        Ok(BlockBanded { n, d, m, l })
    }

    /// Overwrites the flat right-hand side (N consecutive column-major d x `cols` blocks)
    /// with the solution; `tmp` is scratch of at least d entries (no allocation).
    pub fn solve_flat_in_place(&self, rhs: &mut [f64], cols: usize, tmp: &mut [f64]) {
        // Small blocks (the usual case: d = p + q of a few states and inputs) get a kernel
        // with the block size known at compile time, fully unrolled.
        match self.d {
            1 => self.solve_fixed::<1>(rhs, cols),
            2 => self.solve_fixed::<2>(rhs, cols),
            3 => self.solve_fixed::<3>(rhs, cols),
            4 => self.solve_fixed::<4>(rhs, cols),
            5 => self.solve_fixed::<5>(rhs, cols),
            6 => self.solve_fixed::<6>(rhs, cols),
            _ => self.solve_dynamic(rhs, cols, tmp),
        }
    }

    fn solve_fixed<const D: usize>(&self, rhs: &mut [f64], cols: usize) {
        let (n, m) = (self.n, self.m);
        let dd = D * D;
        let len = D * cols;
        debug_assert_eq!(rhs.len(), n * len);
        let l = &self.l;
        for k in 0..n {
            let (lo, hi) = rhs.split_at_mut(k * len);
            for c in 0..cols {
                let mut t = [0.0; D];
                t.copy_from_slice(&hi[c * D..(c + 1) * D]);
                for j in 1..=m.min(k) {
                    let at = (k * (m + 1) + j) * dd;
                    let b = &l[at..at + dd];
                    let off = (k - j) * len + c * D;
                    let prev = &lo[off..off + D];
                    for tt in 0..D {
                        let pv = prev[tt];
                        for r in 0..D {
                            t[r] -= b[r + tt * D] * pv;
                        }
                    }
                }
                let at = k * (m + 1) * dd;
                let inv = &l[at..at + dd];
                let y = &mut hi[c * D..(c + 1) * D];
                for r in 0..D {
                    let mut v = 0.0;
                    for tt in 0..=r {
                        v += inv[r + tt * D] * t[tt];
                    }
                    y[r] = v;
                }
            }
        }
        for k in (0..n).rev() {
            let (lo, hi) = rhs.split_at_mut((k + 1) * len);
            for c in 0..cols {
                let mut t = [0.0; D];
                t.copy_from_slice(&lo[k * len + c * D..k * len + (c + 1) * D]);
                for j in 1..=m.min(n - 1 - k) {
                    let at = ((k + j) * (m + 1) + j) * dd;
                    let b = &l[at..at + dd];
                    let off = (j - 1) * len + c * D;
                    let next = &hi[off..off + D];
                    for r in 0..D {
                        let mut sum = 0.0;
                        for tt in 0..D {
                            sum += b[tt + r * D] * next[tt];
                        }
                        t[r] -= sum;
                    }
                }
                let at = k * (m + 1) * dd;
                let inv = &l[at..at + dd];
                let x = &mut lo[k * len + c * D..k * len + (c + 1) * D];
                for r in 0..D {
                    let mut v = 0.0;
                    for tt in r..D {
                        v += inv[tt + r * D] * t[tt];
                    }
                    x[r] = v;
                }
            }
        }
    }

    fn solve_dynamic(&self, rhs: &mut [f64], cols: usize, tmp: &mut [f64]) {
        let (n, d, m) = (self.n, self.d, self.m);
        let dd = d * d;
        let len = d * cols;
        debug_assert_eq!(rhs.len(), n * len);
        let at = |k: usize, j: usize| (k * (m + 1) + j) * dd;
        let l = &self.l;
        let tmp = &mut tmp[..d];
        // Forward: y_k = L_kk⁻¹ (r_k - Σ_j L_{k,k-j} y_{k-j}).
        for k in 0..n {
            let (lo, hi) = rhs.split_at_mut(k * len);
            let y = &mut hi[..len];
            for c in 0..cols {
                let yc = &mut y[c * d..(c + 1) * d];
                tmp.copy_from_slice(yc);
                for j in 1..=m.min(k) {
                    let prev = &lo[(k - j) * len + c * d..(k - j) * len + (c + 1) * d];
                    let b = &l[at(k, j)..at(k, j) + dd];
                    for (t, &pv) in prev.iter().enumerate() {
                        let col = &b[t * d..(t + 1) * d];
                        for (o, &lv) in tmp.iter_mut().zip(col) {
                            *o -= lv * pv;
                        }
                    }
                }
                let inv = &l[at(k, 0)..at(k, 0) + dd];
                yc.fill(0.0);
                for (t, &tv) in tmp.iter().enumerate() {
                    for r in t..d {
                        yc[r] += inv[r + t * d] * tv;
                    }
                }
            }
        }
        // Backward: x_k = L_kk⁻ᵀ (y_k - Σ_j L_{k+j,k}ᵀ x_{k+j}).
        for k in (0..n).rev() {
            let (lo, hi) = rhs.split_at_mut((k + 1) * len);
            let x = &mut lo[k * len..];
            for c in 0..cols {
                let xc = &mut x[c * d..(c + 1) * d];
                tmp.copy_from_slice(xc);
                for j in 1..=m.min(n - 1 - k) {
                    let next = &hi[(j - 1) * len + c * d..(j - 1) * len + (c + 1) * d];
                    let b = &l[at(k + j, j)..at(k + j, j) + dd];
                    for (r, o) in tmp.iter_mut().enumerate() {
                        let col = &b[r * d..(r + 1) * d];
                        let mut sum = 0.0;
                        for (&lv, &nv) in col.iter().zip(next) {
                            sum += lv * nv;
                        }
                        *o -= sum;
                    }
                }
                let inv = &l[at(k, 0)..at(k, 0) + dd];
                for (r, o) in xc.iter_mut().enumerate() {
                    let col = &inv[r * d..(r + 1) * d];
                    let mut sum = 0.0;
                    for t in r..d {
                        sum += col[t] * tmp[t];
                    }
                    *o = sum;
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
        for (k, r) in rhs.iter().enumerate() {
            flat.view_mut((k * d, 0), (d, cols)).copy_from(r);
        }
        let want = dense.cholesky().unwrap().solve(&flat);
        let f = BlockBanded::new(&diag, &off).unwrap();
        let mut got: Vec<f64> = rhs.iter().flat_map(|b| b.iter().copied()).collect();
        f.solve_flat_in_place(&mut got, cols, &mut [0.0; 8]);
        for k in 0..n {
            let w = want.view((k * d, 0), (d, cols));
            let g = DMatrix::from_column_slice(d, cols, &got[k * d * cols..(k + 1) * d * cols]);
            assert!((g - w).amax() < 1e-10, "n={n} d={d} m={m} block {k}");
        }
    }

    #[test]
    fn matches_dense_cholesky() {
        for (i, &(n, d, m)) in [
            (1, 1, 1),
            (5, 3, 1),
            (7, 2, 2),
            (12, 4, 2),
            (3, 3, 2),
            (9, 1, 3),
            (6, 7, 1),
            (5, 8, 2),
            (4, 6, 2),
        ]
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
            Err(Error::NotPositiveDefinite { .. })
        ));
    }
}
