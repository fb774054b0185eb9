//! The thin singular value decomposition of the realization (Hankel blocks, stacked free
//! responses, observability blocks), by faer, with the truncations TVERA needs.

use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// `M = U diag(s) Vᵀ` with `s` descending; `U` is `rows x k`, `V` is `cols x k`,
/// `k = min(rows, cols)`.
#[derive(Debug, Clone)]
pub struct Svd {
    pub u: DMatrix<f64>,
    pub singular_values: Vec<f64>,
    pub v: DMatrix<f64>,
}

impl Svd {
    /// Decomposes `m`; `step` names the time step in a (rare) convergence error.
    pub fn new(m: &DMatrix<f64>, step: usize) -> Result<Self> {
        let (rows, cols) = m.shape();
        let k = rows.min(cols);
        if k == 0 {
            return Ok(Svd {
                u: DMatrix::zeros(rows, 0),
                singular_values: Vec::new(),
                v: DMatrix::zeros(cols, 0),
            });
        }
        let a = faer::MatRef::from_column_major_slice(m.as_slice(), rows, cols);
        let svd = a.thin_svd().map_err(|e| {
            Error::Numerical(format!("SVD at step {step} did not converge ({e:?})"))
        })?;
        let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
        Ok(Svd {
            u: DMatrix::from_fn(rows, k, |i, j| u[(i, j)]),
            singular_values: (0..k).map(|i| s[i]).collect(),
            v: DMatrix::from_fn(cols, k, |i, j| v[(i, j)]),
        })
    }

    /// The largest singular value (0 for an empty matrix).
    pub fn max(&self) -> f64 {
        self.singular_values.first().copied().unwrap_or(0.0)
    }

    /// `(U_n Σ_n^½, Σ_n^½ V_nᵀ)`: balanced rank-n factors (`n <= k`).
    pub fn balanced_factors(&self, n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut left = self.u.columns(0, n).into_owned();
        let mut right = self.v.columns(0, n).transpose();
        for i in 0..n {
            let s = self.singular_values[i].sqrt();
            left.column_mut(i).scale_mut(s);
            right.row_mut(i).scale_mut(s);
        }
        (left, right)
    }

    /// `V Σ⁺ Uᵀ`, singular values at or below `cut` treated as zero.
    pub fn pseudo_inverse(&self, cut: f64) -> DMatrix<f64> {
        let mut v_scaled = self.v.clone();
        for (i, &s) in self.singular_values.iter().enumerate() {
            let inv = if s > cut { 1.0 / s } else { 0.0 };
            v_scaled.column_mut(i).scale_mut(inv);
        }
        v_scaled * self.u.transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo_random(rows: usize, cols: usize, seed: u64) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |i, j| {
            let h = ((i * 7 + j * 13) as u64)
                .wrapping_mul(2_654_435_761)
                .wrapping_add(seed * 97);
            (h % 1000) as f64 / 1000.0 - 0.5
        })
    }

    fn check(m: &DMatrix<f64>) {
        let svd = Svd::new(m, 0).unwrap();
        let k = m.nrows().min(m.ncols());
        assert_eq!(svd.singular_values.len(), k);
        let sigma =
            DMatrix::from_diagonal(&nalgebra::DVector::from_vec(svd.singular_values.clone()));
        let rebuilt = &svd.u * sigma * svd.v.transpose();
        let scale = m.norm().max(1.0);
        assert!((rebuilt - m).norm() < 1e-13 * scale, "reconstruction");
        // Singular vectors of the nonzero singular values are orthonormal.
        let rank = svd
            .singular_values
            .iter()
            .filter(|&&s| s > 1e-12 * svd.max())
            .count();
        for f in [&svd.u, &svd.v] {
            let basis = f.columns(0, rank);
            let gram = basis.transpose() * basis;
            assert!((gram - DMatrix::identity(rank, rank)).norm() < 1e-13);
        }
        for w in svd.singular_values.windows(2) {
            assert!(w[0] >= w[1]);
        }
        // Frobenius norm identity: Σ σ² = ‖M‖²_F (fails for the nalgebra bug's outputs).
        let sum: f64 = svd.singular_values.iter().map(|s| s * s).sum();
        assert!((sum - m.norm_squared()).abs() < 1e-12 * scale * scale);
    }

    #[test]
    fn reconstructs_matrices_where_nalgebra_fails() {
        // The seeds 46 and 77 of this family break nalgebra 0.33's SVD (U Σ Vᵀ ≠ M).
        for seed in 0..300 {
            check(&pseudo_random(8, 3, seed));
            check(&pseudo_random(3, 8, seed));
            check(&pseudo_random(5, 3, seed));
        }
    }

    #[test]
    fn handles_rank_deficiency_zeros_and_all_ones() {
        check(&DMatrix::from_element(3, 5, 1.0));
        check(&DMatrix::from_element(6, 21, 1.0));
        check(&DMatrix::zeros(4, 3));
        // A column at 1e-158 (squared norm subnormal) next to ordinary ones.
        let mut tiny = pseudo_random(7, 5, 5);
        tiny.column_mut(3).scale_mut(1e-158);
        check(&tiny);
        let low = pseudo_random(7, 2, 3) * pseudo_random(2, 5, 4);
        check(&low);
        let svd = Svd::new(&low, 0).unwrap();
        assert!(svd.singular_values[2] < 1e-14 * svd.singular_values[0]);
    }

    #[test]
    fn pseudo_inverse_satisfies_the_penrose_identities() {
        let m = pseudo_random(6, 2, 1) * pseudo_random(2, 4, 2);
        let svd = Svd::new(&m, 0).unwrap();
        let p = svd.pseudo_inverse(1e-10 * svd.max());
        assert!((&m * &p * &m - &m).norm() < 1e-12);
        assert!((&p * &m * &p - &p).norm() < 1e-10 * p.norm());
        let mp = &m * &p;
        assert!((&mp - mp.transpose()).norm() < 1e-12);
    }
}
