//! The per-step least-squares kernel of the Markov-parameter estimators.
//!
//! Each step solves `min ‖Φ θ - Y‖_F` across the runs (`Φ`: runs x regressors) for the
//! minimum-norm `θ`. The regressors can be exactly rank-deficient (observer lags beyond what the
//! state needs, a zero initial output) or outnumber the runs, so the solve is rank revealing,
//! by faer's Householder QR with column pivoting, without forming `ΦᵀΦ` (which would square the
//! condition number):
//! - at least as many runs as regressors: `Φ P = Q R`; when every `|R_jj| > RCOND·|R_00|`,
//!   `θ = P R⁻¹ Qᵀ Y`, the unique least-squares solution;
//! - fewer runs than regressors: `Φᵀ P = Q R`; when R is well conditioned (the runs are
//!   independent), `θ = Q R⁻ᵀ Pᵀ Y`, the minimum-norm interpolant;
//! - otherwise (numerically rank-deficient): `θ = Φ⁺ Y` with the pseudo-inverse from the SVD
//!   cut at `RCOND·σ_max`.
//!
//! Noisy data is full rank and takes one of the QR paths.

use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, MatRef};
use nalgebra::DMatrix;

use super::svd::Svd;
use super::RCOND;
use crate::error::Result;

/// Workspace of one per-step least-squares problem. Fill `phi` (first `regressors` columns) and
/// `y`, then [`StepRegression::solve`].
pub(crate) struct StepRegression {
    /// `runs x max_regressors`.
    pub(crate) phi: DMatrix<f64>,
    /// `runs x m`.
    pub(crate) y: DMatrix<f64>,
    active: usize,
}

/// True when the diagonal of the triangular factor stays above `RCOND·|R_00|`.
fn well_conditioned(r: MatRef<'_, f64>) -> bool {
    let k = r.nrows().min(r.ncols());
    let r00 = r[(0, 0)].abs();
    r00 > 0.0 && (0..k).all(|i| r[(i, i)].abs() > RCOND * r00)
}

fn to_nalgebra(m: MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

impl StepRegression {
    pub(crate) fn new(runs: usize, max_regressors: usize, outputs: usize) -> Self {
        StepRegression {
            phi: DMatrix::zeros(runs, max_regressors),
            y: DMatrix::zeros(runs, outputs),
            active: 0,
        }
    }

    /// Uses the first `regressors` columns of `phi` in the next solve.
    pub(crate) fn reset(&mut self, regressors: usize) {
        assert!(regressors <= self.phi.ncols(), "regressor buffer too small");
        self.active = regressors;
    }

    /// The minimum-norm least-squares `θ` (`regressors x m`); zeros when `Φ` is zero. `step`
    /// names the time step in a (rare) SVD convergence error.
    pub(crate) fn solve(&mut self, step: usize) -> Result<DMatrix<f64>> {
        let (runs, d) = (self.phi.nrows(), self.active);
        let phi_slice = &self.phi.as_slice()[..runs * d];
        if d == 0 || phi_slice.iter().all(|&v| v == 0.0) {
            return Ok(DMatrix::zeros(d, self.y.ncols()));
        }
        let phi = MatRef::from_column_major_slice(phi_slice, runs, d);
        let y = MatRef::from_column_major_slice(self.y.as_slice(), runs, self.y.ncols());
        let fast = if runs >= d {
            overdetermined(phi, y)
        } else {
            underdetermined(phi, y)
        };
        match fast {
            Some(theta) => Ok(theta),
            None => {
                let svd = Svd::new(&self.phi.columns(0, d).into_owned(), step)?;
                Ok(svd.pseudo_inverse(RCOND * svd.max()) * &self.y)
            }
        }
    }
}

/// `Φ P = Q R`, `θ = P R⁻¹ (Qᵀ Y)[0..d]`; `None` when R is ill-conditioned.
fn overdetermined(phi: MatRef<'_, f64>, y: MatRef<'_, f64>) -> Option<DMatrix<f64>> {
    let qr = phi.col_piv_qr();
    if !well_conditioned(qr.thin_R()) {
        return None;
    }
    let theta: Mat<f64> = qr.solve_lstsq(y);
    Some(to_nalgebra(theta.as_ref()))
}

/// `Φᵀ P = Q R` (`Φᵀ` is d x runs), `θ = Q R⁻ᵀ Pᵀ Y`; `None` when R is ill-conditioned.
fn underdetermined(phi: MatRef<'_, f64>, y: MatRef<'_, f64>) -> Option<DMatrix<f64>> {
    let qr = phi.transpose().col_piv_qr();
    let r = qr.thin_R();
    if !well_conditioned(r) {
        return None;
    }
    let runs = phi.nrows();
    let order = qr.P().arrays().0;
    // Rᵀ z = Pᵀ Y by forward substitution (Rᵀ is lower triangular).
    let mut z = Mat::<f64>::zeros(runs, y.ncols());
    for c in 0..y.ncols() {
        for i in 0..runs {
            let mut acc = y[(order[i], c)];
            for l in 0..i {
                acc -= r[(l, i)] * z[(l, c)];
            }
            z[(i, c)] = acc / r[(i, i)];
        }
    }
    let theta = qr.compute_thin_Q() * z;
    Some(to_nalgebra(theta.as_ref()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::markov::svd::Svd;

    fn pseudo_random(rows: usize, cols: usize, seed: u64) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |i, j| {
            let h = ((i * 31 + j * 17 + 5) as u64)
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(seed.wrapping_mul(1_442_695_040_888_963_407));
            ((h >> 33) % 10_000) as f64 / 10_000.0 - 0.5
        })
    }

    fn solve(phi: &DMatrix<f64>, y: &DMatrix<f64>) -> DMatrix<f64> {
        let mut ws = StepRegression::new(phi.nrows(), phi.ncols() + 3, y.ncols());
        ws.phi.columns_mut(0, phi.ncols()).copy_from(phi);
        ws.y.copy_from(y);
        ws.reset(phi.ncols());
        ws.solve(0).unwrap()
    }

    #[test]
    fn full_rank_matches_the_normal_equations() {
        let phi = pseudo_random(40, 7, 1);
        let y = pseudo_random(40, 3, 2);
        let theta = solve(&phi, &y);
        let gram = phi.transpose() * &phi;
        let dense = gram.cholesky().unwrap().solve(&(phi.transpose() * &y));
        assert!((theta - &dense).norm() < 1e-12 * dense.norm());
    }

    #[test]
    fn rank_deficient_gives_the_minimum_norm_solution() {
        // Φ of rank 4 with 9 columns; reference: pseudo-inverse from the Jacobi SVD.
        let phi = pseudo_random(30, 4, 3) * pseudo_random(4, 9, 4);
        let y = pseudo_random(30, 2, 5);
        let theta = solve(&phi, &y);
        let svd = Svd::new(&phi, 0).unwrap();
        let reference = svd.pseudo_inverse(1e-10 * svd.max()) * &y;
        assert!((&theta - &reference).norm() < 1e-8 * reference.norm());
        // An exactly consistent right-hand side is fitted exactly.
        let exact = &phi * pseudo_random(9, 2, 6);
        let fit = solve(&phi, &exact);
        assert!((&phi * fit - &exact).norm() < 1e-10 * exact.norm());
    }

    #[test]
    fn zero_or_empty_regressors_give_zero() {
        let y = pseudo_random(5, 2, 7);
        assert_eq!(solve(&DMatrix::zeros(5, 3), &y), DMatrix::zeros(3, 2));
        assert_eq!(solve(&DMatrix::zeros(5, 0), &y).shape(), (0, 2));
        // A zero column among nonzero ones gets a zero coefficient.
        let mut phi = pseudo_random(12, 3, 8);
        phi.column_mut(1).fill(0.0);
        let theta = solve(&phi, &y.resize(12, 2, 0.3));
        assert!(theta.row(1).norm() < 1e-12);
    }

    #[test]
    fn fewer_runs_than_regressors_gives_the_minimum_norm_interpolant() {
        for (runs, d) in [(4, 9), (7, 8), (1, 5)] {
            let phi = pseudo_random(runs, d, 9);
            let y = pseudo_random(runs, 2, 10);
            let theta = solve(&phi, &y);
            // Reference: Φᵀ (Φ Φᵀ)⁻¹ Y by a dense solve.
            let gram = &phi * phi.transpose();
            let reference = phi.transpose() * gram.lu().solve(&y).unwrap();
            assert!((&theta - &reference).norm() < 1e-10 * reference.norm());
            assert!((&phi * &theta - &y).norm() < 1e-10 * y.norm());
        }
        // Dependent runs: falls back to the pseudo-inverse.
        let base = pseudo_random(3, 9, 11);
        let phi = DMatrix::from_fn(5, 9, |i, j| base[(i % 3, j)] * (1.0 + (i / 3) as f64));
        let y = pseudo_random(5, 2, 12);
        let theta = solve(&phi, &y);
        let svd = Svd::new(&phi, 0).unwrap();
        let reference = svd.pseudo_inverse(1e-10 * svd.max()) * &y;
        assert!((&theta - &reference).norm() < 1e-8 * reference.norm());
    }
}
