//! COSMIC's posterior uncertainty from Python: the fit and its standard deviations.

use numpy::{PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use ltvkit::identify::{
    Cosmic, CosmicParams, CosmicUncertainty, CovarianceMode, FitSummary, Method, Noise, Params,
};

use crate::arrays::{array3, rows_from_matrix, weight};
use crate::data::data_arg;
use crate::error::{raise, OrRaise};
use crate::fit::PyFit;
use crate::json::settings;
use crate::threads::compute;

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

/// The COSMIC fit with its uncertainty on ``Fit.uncertainty`` (what
/// ``ltvkit.cosmic(..., uncertainty=True)`` calls).
#[pyfunction]
#[pyo3(signature = (x, u = None, *, dt = None, lambda_ = None, noise_cov = None, covariance_mode = "diagonal"))]
pub fn cosmic_uncertainty(
    py: Python<'_>,
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
    lambda_: Option<&Bound<'_, PyAny>>,
    noise_cov: Option<&Bound<'_, PyAny>>,
    covariance_mode: &str,
) -> PyResult<PyFit> {
    let kwargs = PyDict::new(py);
    if let Some(l) = lambda_ {
        kwargs.set_item("lambda_", l)?;
    }
    let params: CosmicParams = serde_json::from_value(settings(Some(&kwargs))?)
        .map_err(|e| raise(format!("lambda_: {e}")))?;
    let cosmic: Cosmic = params.check().or_raise()?;
    let data = data_arg(x, u, None, dt)?;
    let p = data.n_states();
    let noise = match noise_cov {
        Some(sigma) if !sigma.is_none() => Noise::Known(weight(sigma, "noise_cov", p)?),
        _ => Noise::Estimated(
            covariance_mode
                .parse::<CovarianceMode>()
                .map_err(|e| raise(format!("covariance_mode: {e}")))?,
        ),
    };
    let (fit, uncertainty) =
        compute(py, || cosmic.fit_with_uncertainty(&data, &noise)).or_raise()?;
    let summary = FitSummary::of::<Cosmic>(cosmic.params(), fit);
    let uncertainty = PyUncertainty { inner: uncertainty };
    PyFit::with_uncertainty(py, "cosmic", summary, Some(uncertainty))
}
