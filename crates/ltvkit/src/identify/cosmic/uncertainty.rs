//! The Bayesian uncertainty of a COSMIC fit.
//!
//! With measurement noise `w ~ N(0, Σ)` on each next state and the smoothness penalty read as a
//! Gaussian random-walk prior on `C(k)` scaled by the same `Σ`, `N` times the COSMIC cost is the
//! negative log-posterior, and its minimizer (the fit) the posterior mean. The posterior is
//! matrix-normal: `Cov(vec C(k)) = Σ ⊗ P(k)`, with the row covariance `P(k)` the k-th diagonal
//! block of the inverse of that cost's Hessian `blockdiag(S_k) + (path Laplacian with weights
//! N λ) ⊗ I`, i.e. of COSMIC's normal matrix divided by `N`. The diagonal blocks come from a
//! backward recursion on the fit's own factorization, never from the dense inverse.
//!
//! `Σ` is given, or estimated from the one-step residuals `e = x(k+1) - A(k) x(k) - B(k) u(k)`
//! as `Σ e eᵀ / ν` with the effective degrees of freedom `ν = Σ_k L_k - Σ_k tr(S_k P(k))`
//! (samples less the hat matrix's trace), kept diagonal, full or isotropic. The standard
//! deviations follow: `sd(A(k)_ba) = sqrt(Σ_bb P(k)_aa)`, `sd(B(k)_ba) = sqrt(Σ_bb
//! P(k)_{p+a, p+a})`.
//!
//! These are the definitions of the sid toolbox's `ltv_disc(..., uncertainty=True)` but for
//! one: sid builds `P(k)` with the weights `λ` where its own solve (with data scaled by
//! `1/sqrt(N)`) puts `N λ`, so its `P(k)` for `λ` is this module's for `λ / N`.

use nalgebra::{DMatrix, DMatrixView};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::with_states_inputs;
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::linalg::block_tridiag::inverse_diagonal;
use crate::linalg::buffer::zeroed;
use crate::linalg::small::Const;
use crate::model::{transpose_blocks, LtvModel};
use crate::residuals::one_step_residual;

/// The structure imposed on an estimated noise covariance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CovarianceMode {
    /// Independent noise per state: the diagonal of the estimate.
    #[default]
    Diagonal,
    /// Correlated noise across states: the whole estimate.
    Full,
    /// The same noise on every state: `tr(Σ̂)/p I`.
    Isotropic,
}

impl std::str::FromStr for CovarianceMode {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "diagonal" => Ok(CovarianceMode::Diagonal),
            "full" => Ok(CovarianceMode::Full),
            "isotropic" => Ok(CovarianceMode::Isotropic),
            other => Err(Error::param(
                "covariance mode",
                format!("`{other}` is not one of diagonal, full, isotropic"),
            )),
        }
    }
}

/// Where the noise covariance `Σ` (`p x p`) comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Noise {
    /// Estimated from the fit's residuals.
    Estimated(CovarianceMode),
    /// Known (from sensor specifications, say): symmetric, positive semidefinite, finite.
    Known(DMatrix<f64>),
}

impl Default for Noise {
    fn default() -> Self {
        Noise::Estimated(CovarianceMode::Diagonal)
    }
}

/// The posterior uncertainty of a COSMIC fit (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CosmicUncertainty {
    p: usize,
    q: usize,
    /// `P(k)`, `d x d` column-major, step after step.
    row_covariance: Vec<f64>,
    noise_covariance: DMatrix<f64>,
    noise_estimated: bool,
    degrees_of_freedom: Option<f64>,
    /// The standard deviations in the model's layout (column-major `p x p` and `p x q`).
    a_std: Vec<f64>,
    b_std: Vec<f64>,
}

impl CosmicUncertainty {
    /// The uncertainty of `model`, the COSMIC fit on `data` with the weights `weights`, whose
    /// factorization left the pivot inverses `pivots`; a known `noise` has been checked.
    pub(super) fn new(
        data: &Dataset,
        model: &LtvModel,
        weights: &[f64],
        pivots: &[f64],
        noise: &Noise,
    ) -> Result<Self> {
        let (n, p, q) = (model.horizon(), model.n_states(), model.n_inputs());
        let d = p + q;
        let mut row_covariance = zeroed(n * d * d);
        inverse_diagonal(d, n, pivots, weights, &mut row_covariance);
        // The normal matrix is the Hessian over N.
        let scale = 1.0 / n as f64;
        row_covariance.par_iter_mut().for_each(|v| *v *= scale);
        let (noise_covariance, degrees_of_freedom) = match noise {
            Noise::Known(sigma) => (sigma.clone(), None),
            Noise::Estimated(mode) => {
                let pass = with_states_inputs!(p, q, |pn, qn| residual_pass(
                    (pn, qn),
                    data,
                    model,
                    &row_covariance
                ));
                let dof = degrees_of_freedom(pass.samples, pass.hat_trace, n * d);
                (structured(pass.scatter / dof, *mode), Some(dof))
            }
        };
        let noise_sd: Vec<f64> = (0..p)
            .map(|b| noise_covariance[(b, b)].max(0.0).sqrt())
            .collect();
        // Column `a` of A(k) (B(k)) is row `a` (`p + a`) of C(k): sd = sd_b(Σ) sd_a(P(k)).
        let std_of = |rows: std::ops::Range<usize>| {
            let mut out = zeroed(n * p * rows.len());
            if !rows.is_empty() {
                out.par_chunks_mut(p * rows.len())
                    .zip(row_covariance.par_chunks(d * d))
                    .for_each(|(block, pk)| {
                        for (a, r) in rows.clone().enumerate() {
                            let row_sd = pk[r + r * d].max(0.0).sqrt();
                            for (b, sd) in noise_sd.iter().enumerate() {
                                block[b + a * p] = sd * row_sd;
                            }
                        }
                    });
            }
            out
        };
        let (a_std, b_std) = (std_of(0..p), std_of(p..d));
        Ok(CosmicUncertainty {
            p,
            q,
            row_covariance,
            noise_covariance,
            noise_estimated: matches!(noise, Noise::Estimated(_)),
            degrees_of_freedom,
            a_std,
            b_std,
        })
    }

    pub fn n_states(&self) -> usize {
        self.p
    }

    pub fn n_inputs(&self) -> usize {
        self.q
    }

    /// Number of steps N.
    pub fn horizon(&self) -> usize {
        self.a_std.len() / (self.p * self.p)
    }

    /// `P(k)` (`(p+q) x (p+q)`): `Cov(vec C(k)) = Σ ⊗ P(k)` with `C(k) = [A(k)ᵀ; B(k)ᵀ]`.
    pub fn row_covariance(&self, k: usize) -> DMatrixView<'_, f64> {
        let d = self.p + self.q;
        DMatrixView::from_slice(&self.row_covariance[k * d * d..(k + 1) * d * d], d, d)
    }

    /// The noise covariance `Σ` (`p x p`), given or estimated.
    pub fn noise_covariance(&self) -> &DMatrix<f64> {
        &self.noise_covariance
    }

    /// Whether `Σ` was estimated from the residuals.
    pub fn noise_estimated(&self) -> bool {
        self.noise_estimated
    }

    /// `tr(Σ)/p`.
    pub fn noise_variance(&self) -> f64 {
        self.noise_covariance.trace() / self.p as f64
    }

    /// The effective degrees of freedom of the estimate (`None` for a known `Σ`).
    pub fn degrees_of_freedom(&self) -> Option<f64> {
        self.degrees_of_freedom
    }

    /// The standard deviation of every entry of `A(k)`.
    pub fn a_std(&self, k: usize) -> DMatrixView<'_, f64> {
        let pp = self.p * self.p;
        DMatrixView::from_slice(&self.a_std[k * pp..(k + 1) * pp], self.p, self.p)
    }

    /// The standard deviation of every entry of `B(k)`.
    pub fn b_std(&self, k: usize) -> DMatrixView<'_, f64> {
        let pq = self.p * self.q;
        DMatrixView::from_slice(&self.b_std[k * pq..(k + 1) * pq], self.p, self.q)
    }

    /// The standard deviations of `A` as an `(N, p, p)` array in C order.
    pub fn a_std_row_major(&self) -> Vec<f64> {
        transpose_blocks(&self.a_std, self.p, self.p)
    }

    /// The standard deviations of `B` as an `(N, p, q)` array in C order.
    pub fn b_std_row_major(&self) -> Vec<f64> {
        transpose_blocks(&self.b_std, self.q, self.p)
    }

    /// All `P(k)` as an `(N, p+q, p+q)` array in C order.
    pub fn row_covariance_row_major(&self) -> Vec<f64> {
        let d = self.p + self.q;
        transpose_blocks(&self.row_covariance, d, d)
    }
}

/// `InvalidParameter` unless `sigma` is a finite, symmetric, positive semidefinite `p x p`
/// matrix.
pub(super) fn check_known(sigma: &DMatrix<f64>, p: usize) -> Result<()> {
    if sigma.shape() != (p, p) {
        return Err(Error::shape(
            "noise covariance",
            format!("({p}, {p})"),
            format!("({}, {})", sigma.nrows(), sigma.ncols()),
        ));
    }
    if let Some(e) = sigma.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("noise covariance entry ({}, {})", e % p, e / p),
        });
    }
    let asymmetry = (sigma - sigma.transpose()).amax();
    if asymmetry > 1e-12 * sigma.amax() {
        return Err(Error::param(
            "noise covariance",
            format!("not symmetric (entries differ from their transposes by {asymmetry:e})"),
        ));
    }
    let smallest = sigma.symmetric_eigenvalues().min();
    if smallest < -1e-12 * sigma.amax() {
        return Err(Error::param(
            "noise covariance",
            format!("not positive semidefinite (eigenvalue {smallest:e})"),
        ));
    }
    Ok(())
}

/// `ν = samples - Σ_k tr(S_k P(k))`; when that is not positive (more parameters than the data
/// pin down), the samples less the `parameters` (N d), and at least 1.
fn degrees_of_freedom(samples: usize, hat_trace: f64, parameters: usize) -> f64 {
    let dof = samples as f64 - hat_trace;
    if dof > 0.0 {
        return dof;
    }
    let fallback = samples as f64 - parameters as f64;
    if fallback > 0.0 {
        fallback
    } else {
        (samples as f64).max(1.0)
    }
}

/// What one pass over the data gives the noise estimate.
struct ResidualPass {
    /// `Σ e eᵀ` of the one-step residuals (`p x p`).
    scatter: DMatrix<f64>,
    /// `Σ_k Σ_l v_l(k)ᵀ P(k) v_l(k) = Σ_k tr(S_k P(k))`, the hat matrix's trace.
    hat_trace: f64,
    samples: usize,
}

/// The residuals of `model` on `data` and the hat matrix's trace with the row covariances:
/// in parallel over fixed chunks of steps (each step's `A`, `B`, `P` read once for all
/// trajectories), then summed in chunk order, so the result does not depend on the thread
/// count.
fn residual_pass(
    sizes: impl ResidualSums,
    data: &Dataset,
    model: &LtvModel,
    row_covariance: &[f64],
) -> ResidualPass {
    let p = model.n_states();
    let n = model.horizon();
    let chunks: Vec<(Vec<f64>, f64)> = (0..n.div_ceil(STEP_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let steps = chunk * STEP_CHUNK..((chunk + 1) * STEP_CHUNK).min(n);
            sizes.add_steps(steps, data, model, row_covariance)
        })
        .collect();
    let mut pass = ResidualPass {
        scatter: DMatrix::zeros(p, p),
        hat_trace: 0.0,
        samples: data.trajectories().iter().map(|t| t.len()).sum(),
    };
    for (scatter, hat) in &chunks {
        pass.scatter += DMatrix::from_column_slice(p, p, scatter);
        pass.hat_trace += hat;
    }
    pass
}

/// The residual pass over a range of steps, for sizes known at run time or at compile time
/// (where the sample's vectors are fixed-size arrays that stay in registers): `Σ e eᵀ`
/// (column-major `p x p`) and `Σ vᵀ P(k) v`.
trait ResidualSums: Copy + Sync {
    fn add_steps(
        self,
        steps: std::ops::Range<usize>,
        data: &Dataset,
        model: &LtvModel,
        row_covariance: &[f64],
    ) -> (Vec<f64>, f64);
}

impl ResidualSums for (usize, usize) {
    fn add_steps(
        self,
        steps: std::ops::Range<usize>,
        data: &Dataset,
        model: &LtvModel,
        row_covariance: &[f64],
    ) -> (Vec<f64>, f64) {
        let (p, q) = self;
        let d = p + q;
        let (mut scatter, mut hat) = (vec![0.0; p * p], 0.0);
        let (mut e, mut v) = (vec![0.0; p], vec![0.0; d]);
        for k in steps {
            let pk = &row_covariance[k * d * d..(k + 1) * d * d];
            for t in data.trajectories().iter().filter(|t| k < t.len()) {
                let (xs, us) = (t.x().as_slice(), t.u().as_slice());
                let (x, u) = (&xs[k * p..(k + 1) * p], &us[k * q..(k + 1) * q]);
                one_step_residual(model, k, (x, u, &xs[(k + 1) * p..(k + 2) * p]), &mut e);
                v[..p].copy_from_slice(x);
                v[p..].copy_from_slice(u);
                for j in 0..p {
                    for i in 0..p {
                        scatter[i + j * p] += e[i] * e[j];
                    }
                }
                hat += (0..d)
                    .map(|j| v[j] * (0..d).map(|i| pk[i + j * d] * v[i]).sum::<f64>())
                    .sum::<f64>();
            }
        }
        (scatter, hat)
    }
}

impl<const P: usize, const Q: usize> ResidualSums for (Const<P>, Const<Q>) {
    fn add_steps(
        self,
        steps: std::ops::Range<usize>,
        data: &Dataset,
        model: &LtvModel,
        row_covariance: &[f64],
    ) -> (Vec<f64>, f64) {
        let d = P + Q;
        let mut scatter = [[0.0; P]; P];
        let mut hat = 0.0;
        for k in steps {
            let (a_k, b_k) = (model.a_slice(k), model.b_slice(k));
            let a: [[f64; P]; P] = std::array::from_fn(|j| std::array::from_fn(|i| a_k[i + j * P]));
            let b: [[f64; P]; Q] = std::array::from_fn(|j| std::array::from_fn(|i| b_k[i + j * P]));
            let pk = &row_covariance[k * d * d..(k + 1) * d * d];
            for t in data.trajectories().iter().filter(|t| k < t.len()) {
                let xs = &t.x().as_slice()[k * P..(k + 2) * P];
                let us = &t.u().as_slice()[k * Q..(k + 1) * Q];
                let x: [f64; P] = std::array::from_fn(|i| xs[i]);
                let u: [f64; Q] = std::array::from_fn(|i| us[i]);
                let mut e: [f64; P] = std::array::from_fn(|i| xs[P + i]);
                for j in 0..P {
                    for i in 0..P {
                        e[i] -= a[j][i] * x[j];
                    }
                }
                for j in 0..Q {
                    for i in 0..P {
                        e[i] -= b[j][i] * u[j];
                    }
                }
                for j in 0..P {
                    for i in 0..P {
                        scatter[j][i] += e[i] * e[j];
                    }
                }
                let v = |i: usize| if i < P { x[i] } else { u[i - P] };
                let mut quadratic = 0.0;
                for j in 0..d {
                    let mut pv = 0.0;
                    for i in 0..d {
                        pv += pk[i + j * d] * v(i);
                    }
                    quadratic += v(j) * pv;
                }
                hat += quadratic;
            }
        }
        (scatter.iter().flatten().copied().collect(), hat)
    }
}

/// Steps per parallel task of the residual pass.
const STEP_CHUNK: usize = 2048;

/// The estimate with the structure of `mode`.
fn structured(sigma: DMatrix<f64>, mode: CovarianceMode) -> DMatrix<f64> {
    let p = sigma.nrows();
    match mode {
        CovarianceMode::Full => sigma,
        CovarianceMode::Diagonal => DMatrix::from_diagonal(&sigma.diagonal()),
        CovarianceMode::Isotropic => DMatrix::identity(p, p) * (sigma.trace() / p as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Cosmic, CosmicStats, CosmicWorkspace, Lambda};
    use super::*;
    use crate::data::Trajectory;
    use crate::linalg::block_tridiag::PARALLEL_MIN_BLOCKS;

    /// A long horizon takes the streamed fit; its pivots and so its uncertainty are bitwise
    /// those of the stored statistics' solve.
    #[test]
    fn the_streamed_fit_gives_the_stored_solve_uncertainty() {
        let n = PARALLEL_MIN_BLOCKS + 37;
        let runs = (0..3)
            .map(|l| {
                let value =
                    |i: usize, k: usize| ((i * 31 + k * 17 + l * 7) % 23) as f64 / 11.5 - 1.0;
                let u = DMatrix::from_fn(1, n, |i, k| value(i + 5, k));
                let x = DMatrix::from_fn(2, n + 1, |i, k| value(i, k) + 0.3 * value(i + 2, k + 1));
                Trajectory::new(x, u).unwrap()
            })
            .collect();
        let data = Dataset::new(runs, 0.1, 0.0).unwrap();
        let noise = Noise::Estimated(CovarianceMode::Full);
        let (fit, streamed) = Cosmic::new(0.3)
            .unwrap()
            .fit_with_uncertainty(&data, &noise)
            .unwrap();
        let stats = CosmicStats::from_dataset(&data).unwrap();
        let lambda = Lambda::Scalar(0.3);
        let weights = lambda.weights(n).unwrap();
        let mut ws = CosmicWorkspace::default();
        let stored = stats
            .solve_weights(&lambda, &weights, 0.1, &mut ws)
            .unwrap();
        assert_eq!(stored.model, fit.model);
        let pivots = ws.block.into_pivots();
        let expected =
            CosmicUncertainty::new(&data, &stored.model, &weights, &pivots, &noise).unwrap();
        assert_eq!(streamed, expected);
    }
}
