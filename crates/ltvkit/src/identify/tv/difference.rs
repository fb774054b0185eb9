//! The difference operator `D` penalized by the total variation, applied to sequences of d x p
//! blocks stored contiguously (block `k` at `[k*dp, (k+1)*dp)`, column-major like `DMatrix`).
//!
//! First differences `(DC)_r = C(r+1) - C(r)`, r = 0..N-2, favour piecewise-constant dynamics;
//! second differences `(DC)_r = C(r+2) - 2 C(r+1) + C(r)`, r = 0..N-3, piecewise-linear ones.

use serde::{Deserialize, Serialize};

/// Which finite difference of the model sequence the penalty acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DifferenceOrder {
    /// `‖C(k) - C(k-1)‖_F`: piecewise-constant dynamics (the paper's LTVModels).
    #[default]
    First,
    /// `‖C(k+1) - 2 C(k) + C(k-1)‖_F`: piecewise-linear dynamics.
    Second,
}

impl DifferenceOrder {
    /// The stencil weights `w_i` of `(DC)_r = Σ_i w_i C(r+i)`.
    pub fn stencil(self) -> &'static [f64] {
        match self {
            DifferenceOrder::First => &[-1.0, 1.0],
            DifferenceOrder::Second => &[1.0, -2.0, 1.0],
        }
    }

    /// The order m: `D` has N - m rows for N blocks.
    pub fn order(self) -> usize {
        self.stencil().len() - 1
    }

    /// Number of differences for a horizon of `n` blocks.
    pub fn rows(self, n: usize) -> usize {
        n.saturating_sub(self.order())
    }

    /// `out = D c`; `c` holds n blocks of size `block`, `out` n - m blocks.
    pub(crate) fn apply(self, c: &[f64], block: usize, out: &mut [f64]) {
        let w = self.stencil();
        for (r, o) in out.chunks_exact_mut(block).enumerate() {
            o.fill(0.0);
            for (i, &wi) in w.iter().enumerate() {
                let src = &c[(r + i) * block..(r + i + 1) * block];
                for (oj, sj) in o.iter_mut().zip(src) {
                    *oj += wi * sj;
                }
            }
        }
    }

    /// `out += scale * Dᵀ z`; `z` holds n - m blocks, `out` n blocks. (The ADMM loop fuses this
    /// into its C-step; kept as the reference the tests check the band of `DᵀD` with.)
    #[cfg(test)]
    pub(crate) fn apply_transpose_add(self, z: &[f64], block: usize, scale: f64, out: &mut [f64]) {
        let w = self.stencil();
        for (r, zr) in z.chunks_exact(block).enumerate() {
            for (i, &wi) in w.iter().enumerate() {
                let dst = &mut out[(r + i) * block..(r + i + 1) * block];
                for (dj, zj) in dst.iter_mut().zip(zr) {
                    *dj += scale * wi * zj;
                }
            }
        }
    }

    /// The band of `DᵀD` (n x n): `band[j][k]` is entry `(k, k - j)` for j = 0..=m (zero where
    /// `k < j`).
    pub(crate) fn gram_band(self, n: usize) -> Vec<Vec<f64>> {
        let w = self.stencil();
        let m = self.order();
        let mut band = vec![vec![0.0; n]; m + 1];
        for r in 0..self.rows(n) {
            for (a, &wa) in w.iter().enumerate() {
                for (b, &wb) in w.iter().enumerate().take(a + 1) {
                    band[a - b][r + a] += wa * wb;
                }
            }
        }
        band
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use proptest::prelude::*;

    fn dense(order: DifferenceOrder, n: usize) -> DMatrix<f64> {
        let w = order.stencil();
        let rows = order.rows(n);
        DMatrix::from_fn(rows, n, |r, k| {
            if k >= r && k - r < w.len() {
                w[k - r]
            } else {
                0.0
            }
        })
    }

    proptest! {
        #[test]
        fn apply_transpose_and_band_match_dense(
            n in 1usize..12,
            block in 1usize..4,
            second in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let order = if second { DifferenceOrder::Second } else { DifferenceOrder::First };
            let rows = order.rows(n);
            let dm = dense(order, n);
            let val = |i: usize| ((i as u64 * 7919 + seed) % 101) as f64 / 50.0 - 1.0;
            let c: Vec<f64> = (0..n * block).map(val).collect();
            let z: Vec<f64> = (0..rows * block).map(|i| val(i + 13)).collect();
            let mut dc = vec![0.0; rows * block];
            order.apply(&c, block, &mut dc);
            let mut dtz = vec![0.5; n * block];
            order.apply_transpose_add(&z, block, 2.0, &mut dtz);
            for e in 0..block {
                let ce = nalgebra::DVector::from_fn(n, |k, _| c[k * block + e]);
                let ze = nalgebra::DVector::from_fn(rows, |r, _| z[r * block + e]);
                let want_dc = &dm * ce;
                let want_dtz = dm.transpose() * ze * 2.0;
                for r in 0..rows {
                    prop_assert!((dc[r * block + e] - want_dc[r]).abs() < 1e-12);
                }
                for k in 0..n {
                    prop_assert!((dtz[k * block + e] - 0.5 - want_dtz[k]).abs() < 1e-12);
                }
            }
            let gram = dm.transpose() * &dm;
            let band = order.gram_band(n);
            for k in 0..n {
                for j in 0..band.len() {
                    let want = if k >= j { gram[(k, k - j)] } else { 0.0 };
                    prop_assert_eq!(band[j][k], want);
                }
            }
        }
    }
}
