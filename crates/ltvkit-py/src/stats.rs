//! The per-step sufficient statistics: accumulate shards anywhere, merge, fit the methods that
//! fit from them.

use std::borrow::Cow;
use std::sync::{Mutex, MutexGuard, TryLockError};

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use serde_json::Value;

use ltvkit::identify::{Registry, StepStatistics, Training};

use crate::data::{data_arg, split_arg};
use crate::error::{raise, OrRaise};
use crate::fit::{PyFit, PyTuned};
use crate::json::{settings, to_json};
use crate::threads::compute;

/// The per-step sufficient statistics of the least squares of state data
/// (``S_k = sum_l v v'``, ``Theta_k = sum_l v x'``, ``sum_l |x'|^2`` with ``v = [x; u]``): they
/// add across trajectories, so shards of a dataset can be reduced on different workers,
/// merged, and fitted without the data by the methods that fit from them (``cosmic`` for any
/// λ, ``lti``). Picklable; ``to_bytes`` is a stable format.
///
/// Parameters
/// ----------
/// n_states, n_inputs : int
///     The dimensions of the trajectories to come (``n_states >= 1``).
#[pyclass(name = "StepStatistics", module = "ltvkit", frozen)]
pub struct PyStatistics {
    /// Locked while an update or merge runs with the GIL released; other calls meanwhile raise.
    inner: Mutex<StepStatistics>,
}

impl PyStatistics {
    fn of(stats: StepStatistics) -> Self {
        PyStatistics {
            inner: Mutex::new(stats),
        }
    }

    /// The statistics, or `LtvkitError` while another thread updates them.
    fn lock(&self) -> PyResult<MutexGuard<'_, StepStatistics>> {
        match self.inner.try_lock() {
            Ok(stats) => Ok(stats),
            Err(TryLockError::WouldBlock) => Err(raise(
                "StepStatistics: another thread is updating these statistics",
            )),
            Err(TryLockError::Poisoned(poisoned)) => Ok(poisoned.into_inner()),
        }
    }
}

#[pymethods]
impl PyStatistics {
    #[new]
    fn new(n_states: &Bound<'_, PyAny>, n_inputs: &Bound<'_, PyAny>) -> PyResult<Self> {
        let dimension = |obj: &Bound<'_, PyAny>, name: &str, least: usize| -> PyResult<usize> {
            match obj.extract::<usize>() {
                Ok(n) if n >= least => Ok(n),
                _ => Err(raise(format!(
                    "{name}: expected an integer >= {least}, got {obj}"
                ))),
            }
        };
        Ok(PyStatistics::of(StepStatistics::new(
            dimension(n_states, "n_states", 1)?,
            dimension(n_inputs, "n_inputs", 0)?,
        )))
    }

    /// The statistics of the trajectories ``x``, ``u`` (or of a ``Dataset``).
    #[staticmethod]
    #[pyo3(signature = (x, u = None))]
    fn from_data(
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let data = data_arg(x, u, None, None)?;
        let stats = compute(py, || StepStatistics::from_view(&data.view())).or_raise()?;
        Ok(PyStatistics::of(stats))
    }

    /// Adds the trajectories ``x``, ``u`` (or a ``Dataset``).
    #[pyo3(signature = (x, u = None))]
    fn update(
        &self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let data = data_arg(x, u, None, None)?;
        let mut guard = self.lock()?;
        let stats: &mut StepStatistics = &mut guard;
        compute(py, || stats.accumulate(&data.view())).or_raise()
    }

    /// Adds the statistics of another shard (same states and inputs); ``s.merge(s)`` doubles
    /// them.
    fn merge(&self, py: Python<'_>, other: &Bound<'_, PyStatistics>) -> PyResult<()> {
        let other = other.get();
        let (mut guard, copy);
        let other: &StepStatistics = if std::ptr::eq(self, other) {
            copy = self.lock()?.clone();
            guard = self.lock()?;
            &copy
        } else {
            let theirs = other.lock()?;
            guard = self.lock()?;
            return merge_into(py, &mut guard, &theirs);
        };
        merge_into(py, &mut guard, other)
    }

    /// Fits ``method`` (one that fits from statistics: ``ltvkit.methods()`` tells) with the
    /// keyword hyperparameters, as ``ltvkit.<method>`` on all the data.
    #[pyo3(signature = (method, *, dt = 1.0, **params))]
    fn fit(
        &self,
        py: Python<'_>,
        method: &str,
        dt: f64,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyFit> {
        let registry = Registry::builtin();
        let entry = registry.get(method).or_raise()?;
        let params = settings(params)?;
        let guard = self.lock()?;
        let stats: &StepStatistics = &guard;
        let fit = compute(py, || {
            entry.fit(&params, Training::Statistics { stats, dt })
        })
        .or_raise()?;
        PyFit::new(py, method, fit)
    }

    /// ``method`` tuned on these statistics: every point of ``grid`` (default the method's)
    /// fitted on them and scored by its prediction loss on ``validation`` (an ``(x, u)`` tuple
    /// or a ``Dataset``), as ``ltvkit.tune(method, ...)`` does on the data.
    #[pyo3(signature = (method, validation, *, grid = None, dt = None, **params))]
    fn tune(
        &self,
        py: Python<'_>,
        method: &str,
        validation: &Bound<'_, PyAny>,
        grid: Option<&Bound<'_, PyAny>>,
        dt: Option<f64>,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyTuned> {
        let registry = Registry::builtin();
        let entry = registry.get(method).or_raise()?;
        let params = settings(params)?;
        let grid = match grid {
            Some(g) if !g.is_none() => to_json(g, "grid")?,
            _ => Value::Object(Default::default()),
        };
        let validation = split_arg(validation, "validation", dt)?;
        let validation = validation.view();
        let guard = self.lock()?;
        let stats: &StepStatistics = &guard;
        let dt = validation.dt();
        let tuned = compute(py, || {
            entry.tune(
                &params,
                &grid,
                Training::Statistics { stats, dt },
                &validation,
            )
        })
        .or_raise()?;
        PyTuned::new(py, method, tuned)
    }

    #[getter]
    fn n_states(&self) -> PyResult<usize> {
        Ok(self.lock()?.n_states())
    }

    #[getter]
    fn n_inputs(&self) -> PyResult<usize> {
        Ok(self.lock()?.n_inputs())
    }

    /// Number of steps covered (the longest trajectory).
    #[getter]
    fn horizon(&self) -> PyResult<usize> {
        Ok(self.lock()?.horizon())
    }

    /// Number of trajectories accumulated.
    #[getter]
    fn trajectories(&self) -> PyResult<usize> {
        Ok(self.lock()?.trajectories())
    }

    /// The statistics as bytes in a stable format (``StepStatistics.from_bytes`` reads them).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        Ok(PyBytes::new(py, &self.lock()?.to_bytes()))
    }

    /// Reads ``to_bytes`` output; corrupt bytes raise ``LtvkitError``.
    #[staticmethod]
    fn from_bytes(data: Cow<'_, [u8]>) -> PyResult<Self> {
        Ok(PyStatistics::of(
            StepStatistics::from_bytes(&data).or_raise()?,
        ))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let rebuild = py
            .import("ltvkit._native")?
            .getattr("statistics_from_bytes")?;
        let bytes = slf.get().to_bytes(py)?;
        PyTuple::new(py, [rebuild, PyTuple::new(py, [bytes])?.into_any()])
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> PyResult<bool> {
        match other.cast::<PyStatistics>() {
            Ok(other) if std::ptr::eq(self, other.get()) => Ok(true),
            Ok(other) => Ok(*self.lock()? == *other.get().lock()?),
            Err(_) => Ok(false),
        }
    }

    fn __repr__(&self) -> PyResult<String> {
        let stats = self.lock()?;
        Ok(format!(
            "StepStatistics({} trajectories, horizon {}, {} states, {} inputs)",
            stats.trajectories(),
            stats.horizon(),
            stats.n_states(),
            stats.n_inputs()
        ))
    }
}

fn merge_into(py: Python<'_>, stats: &mut StepStatistics, other: &StepStatistics) -> PyResult<()> {
    compute(py, || stats.merge(other)).or_raise()
}

/// Rebuilds statistics from their bytes (the pickle constructor).
#[pyfunction]
pub fn statistics_from_bytes(data: Cow<'_, [u8]>) -> PyResult<PyStatistics> {
    PyStatistics::from_bytes(data)
}

/// [`statistics_from_bytes`] under the name that pickles of the package's first releases
/// (whose class was `CosmicStats`) refer to.
#[pyfunction]
pub fn cosmic_stats_from_bytes(data: Cow<'_, [u8]>) -> PyResult<PyStatistics> {
    PyStatistics::from_bytes(data)
}
