//! COSMIC's per-step sufficient statistics: accumulate shards anywhere, merge, solve.

use std::borrow::Cow;

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use ltvkit::identify::{Cosmic, CosmicParams, CosmicStats, FitSummary, Lambda, Method, Params};

use crate::data::data_arg;
use crate::error::{raise, OrRaise};
use crate::fit::PyFit;
use crate::json::to_json;
use crate::threads::compute;

/// The sufficient statistics of COSMIC's least squares, per step: they add across
/// trajectories, so shards of a dataset can be reduced on different workers, merged, and
/// solved for any λ without the data. Picklable; ``to_bytes`` is a stable format.
#[pyclass(name = "CosmicStats", module = "ltvkit")]
pub struct PyCosmicStats {
    inner: CosmicStats,
}

#[pymethods]
impl PyCosmicStats {
    /// Empty statistics for ``n_states`` states and ``n_inputs`` inputs.
    #[new]
    fn new(n_states: usize, n_inputs: usize) -> Self {
        PyCosmicStats {
            inner: CosmicStats::new(n_states, n_inputs),
        }
    }

    /// The statistics of the trajectories ``x``, ``u`` (or of a ``Dataset``).
    #[staticmethod]
    #[pyo3(signature = (x, u = None))]
    fn from_data(
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let data = data_arg(x, u, None, 1.0)?;
        let inner = compute(py, || CosmicStats::from_dataset(&data)).or_raise()?;
        Ok(PyCosmicStats { inner })
    }

    /// Adds the trajectories ``x``, ``u`` (or a ``Dataset``).
    #[pyo3(signature = (x, u = None))]
    fn update(
        &mut self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let data = data_arg(x, u, None, 1.0)?;
        let stats = &mut self.inner;
        compute(py, || stats.accumulate_chunk(data.trajectories())).or_raise()
    }

    /// Adds the statistics of another shard (same states and inputs).
    fn merge(&mut self, py: Python<'_>, other: PyRef<'_, PyCosmicStats>) -> PyResult<()> {
        let stats = &mut self.inner;
        let other = &other.inner;
        compute(py, || stats.merge(other)).or_raise()
    }

    /// The COSMIC fit for the smoothness weight ``lambda_`` (a float, or ``N-1`` per-step
    /// weights), as ``ltvkit.cosmic`` on all the data.
    #[pyo3(signature = (lambda_ = None, *, dt = 1.0))]
    fn solve(
        &self,
        py: Python<'_>,
        lambda_: Option<&Bound<'_, PyAny>>,
        dt: f64,
    ) -> PyResult<PyFit> {
        let params = match lambda_ {
            Some(l) if !l.is_none() => CosmicParams {
                lambda: serde_json::from_value::<Lambda>(to_json(l, "lambda_")?)
                    .map_err(|e| raise(format!("lambda_: {e}")))?,
            },
            _ => CosmicParams::default(),
        };
        let method = params.check().or_raise()?;
        let stats = &self.inner;
        let fit = compute(py, || stats.solve(&method.params().lambda, dt)).or_raise()?;
        PyFit::new(py, "cosmic", FitSummary::of::<Cosmic>(&params, fit))
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }

    #[getter]
    fn n_inputs(&self) -> usize {
        self.inner.n_inputs()
    }

    /// Number of steps covered (the longest trajectory).
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    /// Number of trajectories accumulated.
    #[getter]
    fn trajectories(&self) -> usize {
        self.inner.trajectories()
    }

    /// The statistics as bytes in a stable format (``CosmicStats.from_bytes`` reads them).
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Reads ``to_bytes`` output; corrupt bytes raise ``LtvkitError``.
    #[staticmethod]
    fn from_bytes(data: Cow<'_, [u8]>) -> PyResult<Self> {
        Ok(PyCosmicStats {
            inner: CosmicStats::from_bytes(&data).or_raise()?,
        })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let rebuild = py
            .import("ltvkit._native")?
            .getattr("cosmic_stats_from_bytes")?;
        let bytes = slf.borrow().to_bytes(py);
        PyTuple::new(py, [rebuild, PyTuple::new(py, [bytes])?.into_any()])
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyCosmicStats>()
            .is_ok_and(|o| o.borrow().inner == self.inner)
    }

    fn __repr__(&self) -> String {
        format!(
            "CosmicStats({} trajectories, horizon {}, {} states, {} inputs)",
            self.inner.trajectories(),
            self.inner.horizon(),
            self.inner.n_states(),
            self.inner.n_inputs()
        )
    }
}

/// Rebuilds statistics from their bytes (the pickle constructor).
#[pyfunction]
pub fn cosmic_stats_from_bytes(data: Cow<'_, [u8]>) -> PyResult<PyCosmicStats> {
    PyCosmicStats::from_bytes(data)
}
