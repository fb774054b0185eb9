//! The per-step least-squares kernel of the Markov-parameter estimators.
//!
//! Each step solves `min ‖Φ θ - Y‖_F` across the runs (`Φ`: runs x regressors) for the
//! minimum-norm `θ`. The regressors can be exactly rank-deficient (observer lags beyond what the
//! state needs, a zero initial output, fewer runs than regressors), so the solve is rank
//! revealing: Householder QR with column pivoting, `Φ P = Q R`, without forming `ΦᵀΦ` (which
//! would square the condition number). When every `|R_jj| > RCOND·|R_00|` the triangular solve
//! gives the (unique) least-squares solution; otherwise `θ = P R⁺ Qᵀ Y` with `R⁺` from the
//! Jacobi SVD cut at `RCOND·σ_max`, the pseudo-inverse solution. Noisy data is full rank and
//! takes the fast path. The QR runs in place in buffers sized once for the largest step.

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
    /// `Φ`, overwritten by the Householder factorization (R on and above the diagonal).
    work: DMatrix<f64>,
    /// `Y`, overwritten by `Qᵀ Y`.
    rhs: DMatrix<f64>,
    reflector: Vec<f64>,
    permutation: Vec<usize>,
    norms: Vec<f64>,
    reference_norms: Vec<f64>,
}

impl StepRegression {
    pub(crate) fn new(runs: usize, max_regressors: usize, outputs: usize) -> Self {
        StepRegression {
            phi: DMatrix::zeros(runs, max_regressors),
            y: DMatrix::zeros(runs, outputs),
            active: 0,
            work: DMatrix::zeros(runs, max_regressors),
            rhs: DMatrix::zeros(runs, outputs),
            reflector: vec![0.0; runs],
            permutation: Vec::with_capacity(max_regressors),
            norms: Vec::with_capacity(max_regressors),
            reference_norms: Vec::with_capacity(max_regressors),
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
        let (runs, d, m) = (self.phi.nrows(), self.active, self.y.ncols());
        let mut theta = DMatrix::zeros(d, m);
        if d == 0 || self.phi.columns(0, d).iter().all(|&v| v == 0.0) {
            return Ok(theta);
        }
        let ld = runs;
        self.work
            .columns_mut(0, d)
            .copy_from(&self.phi.columns(0, d));
        self.rhs.copy_from(&self.y);
        self.permutation.clear();
        self.permutation.extend(0..d);

        let k = runs.min(d);
        let work = self.work.as_mut_slice();
        let rhs = self.rhs.as_mut_slice();
        let v = &mut self.reflector;
        // Squared norms of the trailing part of each column, downdated row by row and
        // recomputed when cancellation has eaten most of them.
        let norms = &mut self.norms;
        norms.clear();
        norms.extend((0..d).map(|c| {
            work[c * ld..(c + 1) * ld]
                .iter()
                .map(|x| x * x)
                .sum::<f64>()
        }));
        let exact = |c: usize, j: usize, w: &[f64]| {
            w[c * ld + j..(c + 1) * ld]
                .iter()
                .map(|x| x * x)
                .sum::<f64>()
        };
        let reference = &mut self.reference_norms;
        reference.clear();
        reference.extend_from_slice(norms);
        for j in 0..k {
            // Pivot: the column with the largest remaining norm.
            let pivot = (j..d).fold(j, |best, c| if norms[c] > norms[best] { c } else { best });
            if pivot != j {
                for r in 0..runs {
                    work.swap(j * ld + r, pivot * ld + r);
                }
                self.permutation.swap(j, pivot);
                norms.swap(j, pivot);
                reference.swap(j, pivot);
            }
            // Reflector of work[j..runs, j] onto α e_1.
            let len = runs - j;
            let col = &work[j * ld + j..(j + 1) * ld];
            let norm = col.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm == 0.0 {
                continue;
            }
            let alpha = if col[0] > 0.0 { -norm } else { norm };
            v[..len].copy_from_slice(col);
            v[0] -= alpha;
            let vv: f64 = v[..len].iter().map(|x| x * x).sum();
            work[j * ld + j] = alpha;
            for x in &mut work[j * ld + j + 1..(j + 1) * ld] {
                *x = 0.0;
            }
            if vv == 0.0 {
                continue;
            }
            let apply = |target: &mut [f64]| {
                let s: f64 = target.iter().zip(&v[..len]).map(|(t, w)| t * w).sum();
                let f = 2.0 * s / vv;
                for (t, w) in target.iter_mut().zip(&v[..len]) {
                    *t -= f * w;
                }
            };
            for c in j + 1..d {
                apply(&mut work[c * ld + j..(c + 1) * ld]);
            }
            for c in 0..m {
                apply(&mut rhs[c * ld + j..(c + 1) * ld]);
            }
            for c in j + 1..d {
                let top = work[c * ld + j];
                norms[c] -= top * top;
                if norms[c] <= 1e-3 * reference[c] {
                    norms[c] = exact(c, j + 1, work);
                    reference[c] = norms[c];
                }
            }
        }
        let r00 = work[0].abs();
        let full_rank = k == d && (0..d).all(|i| work[i * ld + i].abs() > RCOND * r00);
        let mut permuted = DMatrix::zeros(d, m);
        if full_rank {
            for c in 0..m {
                for i in (0..d).rev() {
                    let mut acc = rhs[c * ld + i];
                    for col in i + 1..d {
                        acc -= work[col * ld + i] * permuted[(col, c)];
                    }
                    permuted[(i, c)] = acc / work[i * ld + i];
                }
            }
        } else {
            // Φ P = Q_k R_k with orthonormal Q_k, so Φ⁺ = P R_k⁺ Q_kᵀ.
            let r_k = DMatrix::from_fn(k, d, |i, c| if i <= c { work[c * ld + i] } else { 0.0 });
            let svd = Svd::new(&r_k, step)?;
            let top = DMatrix::from_fn(k, m, |i, c| rhs[c * ld + i]);
            permuted = svd.pseudo_inverse(RCOND * svd.max()) * top;
        }
        for (i, &original) in self.permutation.iter().enumerate() {
            theta.row_mut(original).copy_from(&permuted.row(i));
        }
        Ok(theta)
    }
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
    fn fewer_runs_than_regressors_is_finite_and_consistent() {
        let phi = pseudo_random(4, 9, 9);
        let y = pseudo_random(4, 2, 10);
        let theta = solve(&phi, &y);
        assert!(theta.iter().all(|v| v.is_finite()));
        assert!((&phi * &theta - &y).norm() < 1e-8 * y.norm());
    }
}
