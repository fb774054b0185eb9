//! Thin singular value decomposition by one-sided Jacobi rotations (Hestenes), for the
//! pseudo-inverses and least-squares solves, which need every pair.
//!
//! The realization needs SVDs it can trust: nalgebra 0.33's Golub–Kahan SVD returns wrong
//! factors for some small matrices (nalgebra issue #1172; e.g. `U Σ Vᵀ ≠ M` for some 8 x 3
//! matrices with two close singular values). One-sided Jacobi is simple, converges for every
//! matrix, and is accurate to rounding even for tiny singular values; the matrices here are
//! small (observability blocks, regressors). The Hankel blocks, of which a realization keeps a
//! few pairs, go to [`super::TruncatedSvd`] instead.

use nalgebra::DMatrix;

use crate::error::{Error, Result};
use crate::linalg::dot::dot;

/// Sweeps after which the iteration is declared stuck (it converges quadratically, in well under
/// 20 sweeps in practice).
const MAX_SWEEPS: usize = 80;

/// `M = U diag(s) Vᵀ` with `s` descending; `U` is `rows x k`, `V` is `cols x k`,
/// `k = min(rows, cols)`. Singular vectors of zero singular values may be zero columns
/// (they never matter for truncation or pseudo-inverses).
#[derive(Debug, Clone)]
pub struct Svd {
    pub u: DMatrix<f64>,
    pub singular_values: Vec<f64>,
    pub v: DMatrix<f64>,
}

impl Svd {
    /// Decomposes `m`; `step` names the time step in a (rare) convergence error.
    pub fn new(m: &DMatrix<f64>, step: usize) -> Result<Self> {
        if m.nrows() >= 2 * m.ncols() {
            // Tall: Jacobi on the transposed triangular factor of `M = Q R` — fewer rows to
            // rotate, and `Rᵀ` has better separated columns, so fewer sweeps (Drmač's
            // preconditioning). `Rᵀ = U' Σ V'ᵀ` gives `M = (Q V') Σ U'ᵀ`.
            let qr = m.clone().qr();
            let inner = one_sided_jacobi(qr.r().transpose(), step)?;
            Ok(Svd {
                u: qr.q() * inner.v,
                singular_values: inner.singular_values,
                v: inner.u,
            })
        } else if m.nrows() >= m.ncols() {
            one_sided_jacobi(m.clone(), step)
        } else {
            let t = one_sided_jacobi(m.transpose(), step)?;
            Ok(Svd {
                u: t.v,
                singular_values: t.singular_values,
                v: t.u,
            })
        }
    }

    /// The largest singular value (0 for an empty matrix).
    pub fn max(&self) -> f64 {
        self.singular_values.first().copied().unwrap_or(0.0)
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

/// Hestenes' method on a tall matrix: rotate column pairs until all are orthogonal; the column
/// norms are the singular values, the accumulated rotations `V`.
fn one_sided_jacobi(mut a: DMatrix<f64>, step: usize) -> Result<Svd> {
    let (rows, cols) = a.shape();
    let mut v = DMatrix::identity(cols, cols);
    orthogonalize(&mut a, &mut v, step)?;
    let norms: Vec<f64> = (0..cols).map(|i| a.column(i).norm()).collect();
    let order = descending(&norms);
    let mut u = DMatrix::zeros(rows, cols);
    let mut v_sorted = DMatrix::zeros(cols, cols);
    let mut singular_values = Vec::with_capacity(cols);
    for (to, &from) in order.iter().enumerate() {
        let s = norms[from];
        if s > 0.0 {
            u.column_mut(to).copy_from(&(a.column(from) / s));
        }
        v_sorted.column_mut(to).copy_from(&v.column(from));
        singular_values.push(s);
    }
    Ok(Svd {
        u,
        singular_values,
        v: v_sorted,
    })
}

/// Column indices by descending norm.
fn descending(norms: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..norms.len()).collect();
    order.sort_by(|&x, &y| norms[y].total_cmp(&norms[x]));
    order
}

/// Rotates column pairs of `a` until all are orthogonal, each rotation applied to the columns
/// of `v` too.
fn orthogonalize(a: &mut DMatrix<f64>, v: &mut DMatrix<f64>, step: usize) -> Result<()> {
    let (rows, cols) = a.shape();
    // Orthogonality to rounding: the computed inner product carries an error of about
    // `rows·ε·‖a_i‖‖a_j‖`, so a tighter threshold could rotate forever.
    let tol = rows.max(1) as f64 * f64::EPSILON;
    // Columns this far below the matrix norm are left alone: their squared norms reach the
    // subnormal range, where rotations can no longer make them orthogonal.
    let negligible = (a.norm() * 1e-100).powi(2);
    let mut converged = cols < 2;
    let mut squares = vec![0.0; cols];
    for _ in 0..MAX_SWEEPS {
        if converged {
            break;
        }
        // Exact squared column norms once a sweep; updated in closed form after each rotation.
        for (i, sq) in squares.iter_mut().enumerate() {
            *sq = a.column(i).norm_squared();
        }
        let mut rotated = false;
        for i in 0..cols {
            for j in i + 1..cols {
                let (alpha, beta) = (squares[i], squares[j]);
                if alpha <= negligible || beta <= negligible {
                    continue;
                }
                let data = a.as_slice();
                let gamma = dot(
                    &data[i * rows..(i + 1) * rows],
                    &data[j * rows..(j + 1) * rows],
                );
                if gamma.abs() <= tol * (alpha.sqrt() * beta.sqrt()) {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                rotate(a, i, j, c, s);
                rotate(v, i, j, c, s);
                squares[i] = (alpha - t * gamma).max(0.0);
                squares[j] = beta + t * gamma;
            }
        }
        converged = !rotated;
    }
    if !converged {
        return Err(Error::Numerical(format!(
            "singular value decomposition did not converge at step {step}"
        )));
    }
    Ok(())
}

/// Columns `(i, j) ← (c·col_i - s·col_j, s·col_i + c·col_j)`.
fn rotate(m: &mut DMatrix<f64>, i: usize, j: usize, c: f64, s: f64) {
    let rows = m.nrows();
    let data = m.as_mut_slice();
    let (head, tail) = data.split_at_mut(j * rows);
    let ci = &mut head[i * rows..(i + 1) * rows];
    let cj = &mut tail[..rows];
    for (x, y) in ci.iter_mut().zip(cj.iter_mut()) {
        let (xi, yj) = (*x, *y);
        *x = c * xi - s * yj;
        *y = s * xi + c * yj;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::markov::pseudo_random;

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
