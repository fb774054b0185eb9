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

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{Error, Result};
use crate::linalg::banded::laplacian::inverse_diagonal;
use crate::linalg::buffer::zeroed;
use crate::linalg::size::with_sizes;
use crate::linalg::size::Fixed;
use crate::model::LtvModel;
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
    /// The diagonal blocks of the normal matrix's inverse, `d x d` column-major, step after
    /// step: `P(k)` is `scale` times block `k` (the standard deviations and `P(k)` are derived
    /// when asked for, not stored).
    inverse_diagonal: Vec<f64>,
    scale: f64,
    noise_covariance: DMatrix<f64>,
    /// `sqrt(Σ_bb)`.
    noise_sd: Vec<f64>,
    noise_estimated: bool,
    degrees_of_freedom: Option<f64>,
}

impl CosmicUncertainty {
    /// The uncertainty of `model`, the COSMIC fit on `data` with the weights `weights`, whose
    /// factorization left the pivot inverses `pivots`; a known `noise` has been checked.
    pub(super) fn new(
        data: &DatasetView,
        model: &LtvModel,
        weights: &[f64],
        pivots: &[f64],
        noise: &Noise,
    ) -> Result<Self> {
        let (n, p, q) = (model.horizon(), model.n_states(), model.n_inputs());
        let d = p + q;
        // The diagonal blocks of the normal matrix's inverse, and with them the hat matrix's
        // trace `Σ_k tr(S_k P(k)) = tr(blockdiag(S_k / N) M⁻¹) = N d - tr((L ⊗ I) M⁻¹)`.
        let mut row_covariance = zeroed(n * d * d);
        let laplacian = inverse_diagonal(d, n, pivots, weights, &mut row_covariance);
        let hat_trace = (n * d) as f64 - laplacian;
        let (noise_covariance, degrees_of_freedom) = match noise {
            Noise::Known(sigma) => (sigma.clone(), None),
            Noise::Estimated(mode) => {
                let scatter = with_sizes!(p, q, |pn, qn| residual_scatter((pn, qn), data, model));
                let samples = data.trajectories().iter().map(|t| t.len()).sum();
                let dof = degrees_of_freedom(samples, hat_trace, n * d);
                (structured(scatter / dof, *mode), Some(dof))
            }
        };
        let noise_sd = (0..p)
            .map(|b| noise_covariance[(b, b)].max(0.0).sqrt())
            .collect();
        // The normal matrix is the Hessian over N.
        Ok(CosmicUncertainty {
            p,
            q,
            inverse_diagonal: row_covariance,
            scale: 1.0 / n as f64,
            noise_covariance,
            noise_sd,
            noise_estimated: matches!(noise, Noise::Estimated(_)),
            degrees_of_freedom,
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
        let d = self.p + self.q;
        self.inverse_diagonal.len() / (d * d)
    }

    /// `P(k)` (`(p+q) x (p+q)`): `Cov(vec C(k)) = Σ ⊗ P(k)` with `C(k) = [A(k)ᵀ; B(k)ᵀ]`.
    pub fn row_covariance(&self, k: usize) -> DMatrix<f64> {
        let d = self.p + self.q;
        DMatrix::from_column_slice(d, d, self.block(k)) * self.scale
    }

    fn block(&self, k: usize) -> &[f64] {
        let dd = (self.p + self.q) * (self.p + self.q);
        &self.inverse_diagonal[k * dd..(k + 1) * dd]
    }

    /// `sd = sqrt(Σ_bb) sqrt(P(k)_rr)` for row `r` of `C(k)` (column `r` of `[A(k) B(k)]`).
    fn sd(&self, k: usize, b: usize, r: usize) -> f64 {
        let d = self.p + self.q;
        let p_rr = self.block(k)[r + r * d] * self.scale;
        self.noise_sd[b] * p_rr.max(0.0).sqrt()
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
    pub fn a_std(&self, k: usize) -> DMatrix<f64> {
        DMatrix::from_fn(self.p, self.p, |b, a| self.sd(k, b, a))
    }

    /// The standard deviation of every entry of `B(k)`.
    pub fn b_std(&self, k: usize) -> DMatrix<f64> {
        DMatrix::from_fn(self.p, self.q, |b, a| self.sd(k, b, self.p + a))
    }

    /// The standard deviations of `A` as an `(N, p, p)` array in C order.
    pub fn a_std_row_major(&self) -> Vec<f64> {
        self.std_row_major(0..self.p)
    }

    /// The standard deviations of `B` as an `(N, p, q)` array in C order.
    pub fn b_std_row_major(&self) -> Vec<f64> {
        self.std_row_major(self.p..self.p + self.q)
    }

    /// Entry `(k, b, a)` is the sd of row `b` of column `columns[a]` of `[A(k) B(k)]`.
    fn std_row_major(&self, columns: std::ops::Range<usize>) -> Vec<f64> {
        let width = columns.len();
        let mut out = vec![0.0; self.horizon() * self.p * width];
        if width > 0 {
            out.par_chunks_mut(self.p * width)
                .enumerate()
                .for_each(|(k, block)| {
                    for (i, v) in block.iter_mut().enumerate() {
                        *v = self.sd(k, i / width, columns.start + i % width);
                    }
                });
        }
        out
    }

    /// All `P(k)` as an `(N, p+q, p+q)` array in C order (each `P(k)` is symmetric).
    pub fn row_covariance_row_major(&self) -> Vec<f64> {
        self.inverse_diagonal
            .iter()
            .map(|v| v * self.scale)
            .collect()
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

/// `Σ e eᵀ` (`p x p`) of the one-step residuals of `model` on `data`: in parallel over fixed
/// chunks of steps (each step's `A`, `B` read once for all trajectories), then summed in chunk
/// order, so the result does not depend on the thread count.
fn residual_scatter(
    sizes: impl ResidualSums,
    data: &DatasetView,
    model: &LtvModel,
) -> DMatrix<f64> {
    let p = model.n_states();
    let n = model.horizon();
    let chunks: Vec<Vec<f64>> = (0..n.div_ceil(STEP_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let steps = chunk * STEP_CHUNK..((chunk + 1) * STEP_CHUNK).min(n);
            sizes.add_steps(steps, data, model)
        })
        .collect();
    chunks.iter().fold(DMatrix::zeros(p, p), |sum, c| {
        sum + DMatrix::from_column_slice(p, p, c)
    })
}

/// The residual scatter over a range of steps, for sizes known at run time or at compile time
/// (where the sample's vectors are fixed-size arrays that stay in registers), column-major.
trait ResidualSums: Copy + Sync {
    fn add_steps(
        self,
        steps: std::ops::Range<usize>,
        data: &DatasetView,
        model: &LtvModel,
    ) -> Vec<f64>;
}

impl ResidualSums for (usize, usize) {
    fn add_steps(
        self,
        steps: std::ops::Range<usize>,
        data: &DatasetView,
        model: &LtvModel,
    ) -> Vec<f64> {
        let (p, q) = self;
        let mut scatter = vec![0.0; p * p];
        let mut e = vec![0.0; p];
        for k in steps {
            for t in data.trajectories().iter().filter(|t| k < t.len()) {
                let (xs, us) = (t.states(), t.inputs());
                let (x, u) = (&xs[k * p..(k + 1) * p], &us[k * q..(k + 1) * q]);
                one_step_residual(model, k, (x, u, &xs[(k + 1) * p..(k + 2) * p]), &mut e);
                for j in 0..p {
                    for i in 0..p {
                        scatter[i + j * p] += e[i] * e[j];
                    }
                }
            }
        }
        scatter
    }
}

impl<const P: usize, const Q: usize> ResidualSums for (Fixed<P>, Fixed<Q>) {
    fn add_steps(
        self,
        steps: std::ops::Range<usize>,
        data: &DatasetView,
        model: &LtvModel,
    ) -> Vec<f64> {
        let mut scatter = [[0.0; P]; P];
        for k in steps {
            let (a_k, b_k) = (model.a_slice(k), model.b_slice(k));
            let a: [[f64; P]; P] = std::array::from_fn(|j| std::array::from_fn(|i| a_k[i + j * P]));
            let b: [[f64; P]; Q] = std::array::from_fn(|j| std::array::from_fn(|i| b_k[i + j * P]));
            for t in data.trajectories().iter().filter(|t| k < t.len()) {
                let xs = &t.states()[k * P..(k + 2) * P];
                let us = &t.inputs()[k * Q..(k + 1) * Q];
                let mut e: [f64; P] = std::array::from_fn(|i| xs[P + i]);
                for j in 0..P {
                    for i in 0..P {
                        e[i] -= a[j][i] * xs[j];
                    }
                }
                for j in 0..Q {
                    for i in 0..P {
                        e[i] -= b[j][i] * us[j];
                    }
                }
                for j in 0..P {
                    for i in 0..P {
                        scatter[j][i] += e[i] * e[j];
                    }
                }
            }
        }
        scatter.iter().flatten().copied().collect()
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
    use super::super::{solve_weights, Cosmic, CosmicWorkspace, Lambda};
    use super::*;
    use crate::data::{Dataset, Trajectory};
    use crate::identify::{Method, StepStatistics};
    use crate::linalg::banded::laplacian::PARALLEL_MIN_BLOCKS;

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
        let data = data.view();
        let noise = Noise::Estimated(CovarianceMode::Full);
        let (fit, streamed) = Cosmic::new(0.3)
            .unwrap()
            .fit_with_uncertainty(&data, &noise)
            .unwrap();
        let stats = StepStatistics::from_view(&data).unwrap();
        let lambda = Lambda::Scalar(0.3);
        let weights = lambda.weights(n).unwrap();
        let mut ws = CosmicWorkspace::default();
        let stored = solve_weights(&stats, &lambda, &weights, 0.1, &mut ws).unwrap();
        assert_eq!(stored.model, fit.model);
        let pivots = ws.block.into_pivots();
        let expected =
            CosmicUncertainty::new(&data, &stored.model, &weights, &pivots, &noise).unwrap();
        assert_eq!(streamed, expected);
    }
}
