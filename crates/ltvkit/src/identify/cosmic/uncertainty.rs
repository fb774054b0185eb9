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

use super::{CosmicStats, CosmicWorkspace};
use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::model::{transpose_blocks, LtvModel};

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
    /// The uncertainty of `model`, the COSMIC fit on `stats` (of `data`) whose solve left its
    /// factorization in `ws`, with the weights `weights`.
    pub(super) fn new(
        stats: &CosmicStats,
        data: &Dataset,
        model: &LtvModel,
        weights: &[f64],
        ws: &CosmicWorkspace,
        noise: &Noise,
    ) -> Result<Self> {
        let (n, p, q) = (stats.horizon(), stats.n_states(), stats.n_inputs());
        let d = p + q;
        if let Noise::Known(sigma) = noise {
            check_known(sigma, p)?;
        }
        let mut row_covariance = vec![0.0; n * d * d];
        ws.block
            .inverse_diagonal(d, n, weights, &mut row_covariance);
        // The normal matrix is the Hessian over N.
        let scale = 1.0 / n as f64;
        row_covariance.iter_mut().for_each(|v| *v *= scale);
        let (noise_covariance, degrees_of_freedom) = match noise {
            Noise::Known(sigma) => (sigma.clone(), None),
            Noise::Estimated(mode) => {
                let dof = degrees_of_freedom(stats, &row_covariance);
                let sigma = residual_scatter(data, model) / dof;
                (structured(sigma, *mode), Some(dof))
            }
        };
        let noise_sd: Vec<f64> = (0..p)
            .map(|b| noise_covariance[(b, b)].max(0.0).sqrt())
            .collect();
        let (mut a_std, mut b_std) = (vec![0.0; n * p * p], vec![0.0; n * p * q]);
        for k in 0..n {
            let pk = &row_covariance[k * d * d..(k + 1) * d * d];
            let row_sd = |r: usize| pk[r + r * d].max(0.0).sqrt();
            for a in 0..p {
                for (b, sd) in noise_sd.iter().enumerate() {
                    a_std[k * p * p + b + a * p] = sd * row_sd(a);
                }
            }
            for a in 0..q {
                for (b, sd) in noise_sd.iter().enumerate() {
                    b_std[k * p * q + b + a * p] = sd * row_sd(p + a);
                }
            }
        }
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
fn check_known(sigma: &DMatrix<f64>, p: usize) -> Result<()> {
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

/// `ν = Σ_k L_k - Σ_k tr(S_k P(k))`; when that is not positive (more parameters than the data
/// pin down), the samples less `N d`, and at least 1.
fn degrees_of_freedom(stats: &CosmicStats, row_covariance: &[f64]) -> f64 {
    let (n, d) = (stats.horizon(), stats.regressors());
    let samples: usize = (0..n).map(|k| stats.count(k)).sum();
    let hat_trace: f64 = (0..n)
        .map(|k| {
            let s = stats.gram_slice(k);
            let pk = &row_covariance[k * d * d..(k + 1) * d * d];
            // tr(S P) of two symmetric blocks.
            s.iter().zip(pk).map(|(a, b)| a * b).sum::<f64>()
        })
        .sum();
    let dof = samples as f64 - hat_trace;
    if dof > 0.0 {
        return dof;
    }
    let fallback = samples as f64 - (n * d) as f64;
    if fallback > 0.0 {
        fallback
    } else {
        (samples as f64).max(1.0)
    }
}

/// `Σ_l Σ_k e eᵀ` of the one-step residuals of `model` on `data` (`p x p`): per trajectory in
/// parallel, then summed in trajectory order.
fn residual_scatter(data: &Dataset, model: &LtvModel) -> DMatrix<f64> {
    let (p, q) = (data.n_states(), data.n_inputs());
    let per_trajectory: Vec<Vec<f64>> = data
        .trajectories()
        .par_iter()
        .map(|t| {
            let (x, u) = (t.x().as_slice(), t.u().as_slice());
            let mut scatter = vec![0.0; p * p];
            let mut e = vec![0.0; p];
            for k in 0..t.len() {
                let (a, b) = (model.a_slice(k), model.b_slice(k));
                let (xk, uk) = (&x[k * p..(k + 1) * p], &u[k * q..(k + 1) * q]);
                e.copy_from_slice(&x[(k + 1) * p..(k + 2) * p]);
                for (j, &xj) in xk.iter().enumerate() {
                    for (ei, aij) in e.iter_mut().zip(&a[j * p..(j + 1) * p]) {
                        *ei -= aij * xj;
                    }
                }
                for (j, &uj) in uk.iter().enumerate() {
                    for (ei, bij) in e.iter_mut().zip(&b[j * p..(j + 1) * p]) {
                        *ei -= bij * uj;
                    }
                }
                for (j, &ej) in e.iter().enumerate() {
                    for (s, &ei) in scatter[j * p..(j + 1) * p].iter_mut().zip(&e) {
                        *s += ei * ej;
                    }
                }
            }
            scatter
        })
        .collect();
    let mut total = DMatrix::zeros(p, p);
    for s in &per_trajectory {
        total += DMatrix::from_column_slice(p, p, s);
    }
    total
}

/// The estimate with the structure of `mode`.
fn structured(sigma: DMatrix<f64>, mode: CovarianceMode) -> DMatrix<f64> {
    let p = sigma.nrows();
    match mode {
        CovarianceMode::Full => sigma,
        CovarianceMode::Diagonal => DMatrix::from_diagonal(&sigma.diagonal()),
        CovarianceMode::Isotropic => DMatrix::identity(p, p) * (sigma.trace() / p as f64),
    }
}
