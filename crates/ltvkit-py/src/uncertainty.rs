//! The posterior uncertainty of a fit (COSMIC's) from Python: its standard deviations.

use numpy::{PyArray2, PyArray3};
use pyo3::prelude::*;

use ltvkit::identify::{CosmicUncertainty, CovarianceMode, Noise};

use crate::arrays::{array3, rows_from_matrix, Weight};
use crate::error::raise;

/// The posterior uncertainty of a COSMIC fit: ``Cov(vec C(k)) = noise_cov ⊗ P(k)`` with
/// ``C(k) = [A(k)'; B(k)']``.
///
/// Attributes
/// ----------
/// a_std : ndarray, shape (N, p, p)
///     Standard deviation of every entry of ``A(k)``.
/// b_std : ndarray, shape (N, p, q)
///     Standard deviation of every entry of ``B(k)``.
/// row_covariance : ndarray, shape (N, p+q, p+q)
///     The row covariances ``P(k)``.
/// noise_cov : ndarray, shape (p, p)
///     The noise covariance, given or estimated from the one-step residuals.
/// noise_cov_estimated : bool
///     Whether ``noise_cov`` was estimated.
/// noise_variance : float
///     ``trace(noise_cov) / p``.
/// degrees_of_freedom : float or None
///     The effective degrees of freedom of the estimate (None for a given ``noise_cov``).
#[pyclass(name = "CosmicUncertainty", module = "ltvkit", frozen)]
pub struct PyUncertainty {
    inner: CosmicUncertainty,
}

impl PyUncertainty {
    /// `(N, p, q)`.
    fn shape(&self) -> (usize, usize, usize) {
        let u = &self.inner;
        (u.horizon(), u.n_states(), u.n_inputs())
    }
}

#[pymethods]
impl PyUncertainty {
    #[getter]
    fn a_std<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let (n, p, _) = self.shape();
        array3(py, (n, p, p), self.inner.a_std_row_major())
    }

    #[getter]
    fn b_std<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let (n, p, q) = self.shape();
        array3(py, (n, p, q), self.inner.b_std_row_major())
    }

    #[getter]
    fn row_covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let (n, p, q) = self.shape();
        array3(py, (n, p + q, p + q), self.inner.row_covariance_row_major())
    }

    #[getter]
    fn noise_cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        // Symmetric: its rows are its columns.
        rows_from_matrix(py, self.inner.noise_covariance().clone())
    }

    #[getter]
    fn noise_cov_estimated(&self) -> bool {
        self.inner.noise_estimated()
    }

    #[getter]
    fn noise_variance(&self) -> f64 {
        self.inner.noise_variance()
    }

    #[getter]
    fn degrees_of_freedom(&self) -> Option<f64> {
        self.inner.degrees_of_freedom()
    }

    fn __repr__(&self) -> String {
        let (n, p, q) = self.shape();
        format!(
            "CosmicUncertainty({n} steps, {p} states, {q} inputs, noise variance {:.3e})",
            self.inner.noise_variance()
        )
    }
}

impl PyUncertainty {
    pub fn new(inner: CosmicUncertainty) -> Self {
        PyUncertainty { inner }
    }
}

/// The noise covariance argument of a fit with uncertainty: given, or estimated with a
/// structure.
pub enum NoiseArg {
    Known(Weight),
    Estimated(CovarianceMode),
}

impl NoiseArg {
    /// `noise_cov` if given, else an estimate of the structure `covariance_mode`.
    pub fn read(noise_cov: Option<&Bound<'_, PyAny>>, covariance_mode: &str) -> PyResult<Self> {
        match noise_cov {
            Some(sigma) => Ok(NoiseArg::Known(Weight::read(sigma, "noise_cov")?)),
            None => Ok(NoiseArg::Estimated(
                covariance_mode
                    .parse::<CovarianceMode>()
                    .map_err(|e| raise(format!("covariance_mode: {e}")))?,
            )),
        }
    }

    /// The noise of data with `p` states: a given scalar, `p` variances or a `(p, p)` matrix,
    /// or the structure of the estimate.
    pub fn noise(&self, p: usize) -> PyResult<Noise> {
        match self {
            NoiseArg::Known(sigma) => Ok(Noise::Known(sigma.matrix(p)?)),
            NoiseArg::Estimated(mode) => Ok(Noise::Estimated(*mode)),
        }
    }
}
