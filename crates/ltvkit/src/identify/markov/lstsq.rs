//! The per-step least-squares kernel of the Markov-parameter estimators.
//!
//! Each step solves `min ‖Φ θ - Y‖_F` across the runs (`Φ`: runs x regressors) for the
//! minimum-norm `θ`. The regressors can be exactly rank-deficient (observer lags beyond what the
//! state needs, a zero initial output) or outnumber the runs, so the solve is rank revealing,
//! by Householder QR with column pivoting and without forming `ΦᵀΦ` (which would square the
//! condition number):
//! - at least as many runs as regressors: `Φ P = Q R`; when every `|R_jj| > RCOND·|R_00|`,
//!   `θ = P R⁻¹ Qᵀ Y`, the unique least-squares solution;
//! - fewer runs than regressors: `Φᵀ P = Q R`; when R is well conditioned (the runs are
//!   independent), `θ = Q R⁻ᵀ Pᵀ Y`, the minimum-norm interpolant;
//! - otherwise (numerically rank-deficient): `θ = Φ⁺ Y` with the pseudo-inverse from the Jacobi
//!   SVD cut at `RCOND·σ_max`.
//!
//! Noisy data is full rank and takes one of the fast paths. The factorizations run in place in
//! buffers sized once for the largest step.

use nalgebra::DMatrix;

use super::svd::Svd;
use super::RCOND;
use crate::error::Result;
use crate::linalg::dot::dot;
use crate::linalg::reflector::reflect_columns;
use crate::linalg::wide::with_avx2;

/// Workspace of one per-step least-squares problem: [`StepRegression::fill`], then
/// [`StepRegression::solve`].
pub(crate) struct StepRegression {
    /// `runs x max_regressors`, of which the first `active` columns are this step's.
    phi: DMatrix<f64>,
    /// `runs x m`.
    y: DMatrix<f64>,
    active: usize,
    /// `Φ` (or `Φᵀ`), overwritten by the factorization: R on and above the diagonal, the
    /// Householder vectors below it.
    work: Vec<f64>,
    /// `Y`, overwritten by `Qᵀ Y` (overdetermined case).
    rhs: Vec<f64>,
    qr: PivotedQr,
}

/// Bookkeeping of an in-place Householder QR with column pivoting.
#[derive(Default)]
struct PivotedQr {
    permutation: Vec<usize>,
    /// First entries and squared norms of the Householder vectors.
    heads: Vec<f64>,
    betas: Vec<f64>,
    norms: Vec<f64>,
    reference_norms: Vec<f64>,
    scratch: Vec<f64>,
}

impl PivotedQr {
    /// Factors the `rows x cols` column-major `a` (leading dimension `rows`) in place as
    /// `A P = Q R`, applying `Qᵀ` to the `rhs_cols` columns of `rhs` on the way. Returns the
    /// number of reflectors, `min(rows, cols)`.
    #[inline(always)]
    fn factor(
        &mut self,
        a: &mut [f64],
        rows: usize,
        cols: usize,
        rhs: &mut [f64],
        rhs_cols: usize,
    ) -> usize {
        let ld = rows;
        let k = rows.min(cols);
        self.permutation.clear();
        self.permutation.extend(0..cols);
        self.heads.clear();
        self.heads.resize(k, 0.0);
        self.betas.clear();
        self.betas.resize(k, 0.0);
        self.scratch.clear();
        self.scratch.resize(rows, 0.0);
        // Squared norms of the trailing part of each column, downdated row by row and
        // recomputed when cancellation has eaten most of them.
        self.norms.clear();
        self.norms
            .extend((0..cols).map(|c| dot(&a[c * ld..(c + 1) * ld], &a[c * ld..(c + 1) * ld])));
        self.reference_norms.clear();
        self.reference_norms.extend_from_slice(&self.norms);
        let (norms, reference) = (&mut self.norms, &mut self.reference_norms);
        for j in 0..k {
            let pivot = (j..cols).fold(j, |best, c| if norms[c] > norms[best] { c } else { best });
            if pivot != j {
                for r in 0..rows {
                    a.swap(j * ld + r, pivot * ld + r);
                }
                self.permutation.swap(j, pivot);
                norms.swap(j, pivot);
                reference.swap(j, pivot);
            }
            // Reflector H = I - v vᵀ (2 / vᵀv) of a[j..rows, j] onto α e_1.
            let len = rows - j;
            let col = &a[j * ld + j..(j + 1) * ld];
            let norm = dot(col, col).sqrt();
            if norm == 0.0 {
                continue;
            }
            let alpha = if col[0] > 0.0 { -norm } else { norm };
            let v = &mut self.scratch[..len];
            v.copy_from_slice(col);
            v[0] -= alpha;
            let vv = dot(v, v);
            self.heads[j] = v[0];
            self.betas[j] = vv;
            a[j * ld + j] = alpha;
            a[j * ld + j + 1..(j + 1) * ld].copy_from_slice(&v[1..]);
            if vv == 0.0 {
                continue;
            }
            let v = &self.scratch[..len];
            let trailing = a[(j + 1) * ld..cols * ld].chunks_exact_mut(ld);
            let rhs = rhs[..rhs_cols * ld].chunks_exact_mut(ld);
            let targets = trailing.chain(rhs).map(|column| &mut column[j..]);
            reflect_columns(v, 0, targets, |_, s| 2.0 * s / vv);
            for c in j + 1..cols {
                let top = a[c * ld + j];
                norms[c] -= top * top;
                if norms[c] <= 1e-3 * reference[c] {
                    let tail = &a[c * ld + j + 1..(c + 1) * ld];
                    norms[c] = dot(tail, tail);
                    reference[c] = norms[c];
                }
            }
        }
        k
    }

    /// True when the first `k` diagonal entries of R stay above `RCOND·|R_00|`.
    fn well_conditioned(a: &[f64], ld: usize, k: usize) -> bool {
        let r00 = a[0].abs();
        r00 > 0.0 && (0..k).all(|i| a[i * ld + i].abs() > RCOND * r00)
    }

    /// Overwrites the `rows`-vector `x` (leading part filled, rest zero) by `Q x`.
    fn apply_q(&self, a: &[f64], ld: usize, k: usize, x: &mut [f64]) {
        for j in (0..k).rev() {
            let vv = self.betas[j];
            if vv == 0.0 {
                continue;
            }
            let tail = &a[j * ld + j + 1..(j + 1) * ld];
            let s = self.heads[j] * x[j] + dot(tail, &x[j + 1..ld]);
            let f = 2.0 * s / vv;
            x[j] -= f * self.heads[j];
            for (t, v) in x[j + 1..ld].iter_mut().zip(tail) {
                *t -= f * v;
            }
        }
    }
}

impl StepRegression {
    pub(crate) fn new(runs: usize, max_regressors: usize, outputs: usize) -> Self {
        StepRegression {
            phi: DMatrix::zeros(runs, max_regressors),
            y: DMatrix::zeros(runs, outputs),
            active: 0,
            work: vec![0.0; runs * max_regressors],
            rhs: vec![0.0; runs.max(max_regressors) * outputs],
            qr: PivotedQr::default(),
        }
    }

    /// This step's problem: the `regressors` columns of `Φ` and the `outputs` columns of `Y`,
    /// each one value per run.
    pub(crate) fn fill<'a>(
        &mut self,
        regressors: impl IntoIterator<Item = &'a [f64]>,
        outputs: impl IntoIterator<Item = &'a [f64]>,
    ) {
        let runs = self.phi.nrows();
        let mut columns = self.phi.as_mut_slice().chunks_exact_mut(runs);
        self.active = 0;
        for source in regressors {
            let column = columns.next().expect("regressor buffer too small");
            column.copy_from_slice(source);
            self.active += 1;
        }
        let columns = self.y.as_mut_slice().chunks_exact_mut(runs);
        for (column, source) in columns.zip(outputs) {
            column.copy_from_slice(source);
        }
    }

    /// The minimum-norm least-squares `θ` (`regressors x m`); zeros when `Φ` is zero. `step`
    /// names the time step in a (rare) SVD convergence error. Compiled for AVX2 where the CPU
    /// has it ([`with_avx2`]).
    pub(crate) fn solve(&mut self, step: usize) -> Result<DMatrix<f64>> {
        with_avx2(
            #[inline(always)]
            || self.solve_in_place(step),
        )
    }

    #[inline(always)]
    fn solve_in_place(&mut self, step: usize) -> Result<DMatrix<f64>> {
        let (runs, d) = (self.phi.nrows(), self.active);
        if d == 0 || self.phi.columns(0, d).iter().all(|&v| v == 0.0) {
            return Ok(DMatrix::zeros(d, self.y.ncols()));
        }
        let fast = if runs >= d {
            self.overdetermined()
        } else {
            self.underdetermined()
        };
        match fast {
            Some(theta) => Ok(theta),
            None => {
                let svd = Svd::new(&self.phi.columns(0, d).into_owned(), step)?;
                Ok(svd.pseudo_inverse(RCOND * svd.max()) * &self.y)
            }
        }
    }

    /// `Φ P = Q R`, `θ = P R⁻¹ (Qᵀ Y)[0..d]`; `None` when R is ill-conditioned.
    #[inline(always)]
    fn overdetermined(&mut self) -> Option<DMatrix<f64>> {
        let (runs, d, m) = (self.phi.nrows(), self.active, self.y.ncols());
        let work = &mut self.work[..runs * d];
        work.copy_from_slice(&self.phi.as_slice()[..runs * d]);
        let rhs = &mut self.rhs[..runs * m];
        rhs.copy_from_slice(self.y.as_slice());
        let k = self.qr.factor(work, runs, d, rhs, m);
        if !PivotedQr::well_conditioned(work, runs, k) {
            return None;
        }
        let mut permuted = DMatrix::zeros(d, m);
        for c in 0..m {
            for i in (0..d).rev() {
                let mut acc = rhs[c * runs + i];
                for col in i + 1..d {
                    acc -= work[col * runs + i] * permuted[(col, c)];
                }
                permuted[(i, c)] = acc / work[i * runs + i];
            }
        }
        let mut theta = DMatrix::zeros(d, m);
        for (i, &original) in self.qr.permutation.iter().enumerate() {
            theta.row_mut(original).copy_from(&permuted.row(i));
        }
        Some(theta)
    }

    /// `Φᵀ P = Q R` (`Φᵀ` is d x runs), `θ = Q [R⁻ᵀ Pᵀ Y; 0]`; `None` when R is ill-conditioned.
    #[inline(always)]
    fn underdetermined(&mut self) -> Option<DMatrix<f64>> {
        let (runs, d, m) = (self.phi.nrows(), self.active, self.y.ncols());
        let work = &mut self.work[..runs * d];
        for r in 0..runs {
            for c in 0..d {
                work[r * d + c] = self.phi[(r, c)];
            }
        }
        let k = self.qr.factor(work, d, runs, &mut [], 0);
        if !PivotedQr::well_conditioned(work, d, k) {
            return None;
        }
        let mut theta = DMatrix::zeros(d, m);
        let x = &mut self.rhs[..d];
        for c in 0..m {
            // Rᵀ z = Pᵀ Y: forward substitution (Rᵀ is lower triangular).
            x.fill(0.0);
            for i in 0..runs {
                let mut acc = self.y[(self.qr.permutation[i], c)];
                for (l, &xl) in x.iter().enumerate().take(i) {
                    acc -= work[i * d + l] * xl;
                }
                x[i] = acc / work[i * d + i];
            }
            self.qr.apply_q(work, d, k, x);
            theta.column_mut(c).copy_from_slice(x);
        }
        Some(theta)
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
        filled(phi, y).solve(0).unwrap()
    }

    /// A workspace with room for three regressors more than `phi` has, filled with it.
    fn filled(phi: &DMatrix<f64>, y: &DMatrix<f64>) -> StepRegression {
        let mut ws = StepRegression::new(phi.nrows(), phi.ncols() + 3, y.ncols());
        let (runs, m) = (phi.nrows(), y.nrows());
        ws.fill(
            phi.as_slice().chunks_exact(runs),
            y.as_slice().chunks_exact(m),
        );
        ws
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

    proptest::proptest! {
        /// The AVX2 build (where this CPU has AVX2) against the baseline build of the same
        /// code, bit for bit, over- and underdetermined, full rank and rank-deficient.
        #[test]
        fn avx2_build_is_bitwise_the_baseline(
            runs in 1usize..48,
            regressors in 1usize..48,
            rank in 1usize..48,
            seed in 0u64..1000,
        ) {
            let rank = rank.min(runs).min(regressors);
            let phi = pseudo_random(runs, rank, seed) * pseudo_random(rank, regressors, seed + 1);
            let y = pseudo_random(runs, 2, seed + 2);
            let bits = |theta: DMatrix<f64>| theta.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let dispatched = bits(filled(&phi, &y).solve(0).unwrap());
            let baseline = bits(filled(&phi, &y).solve_in_place(0).unwrap());
            proptest::prop_assert_eq!(dispatched, baseline);
        }
    }
}
