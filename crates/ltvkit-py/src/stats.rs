//! COSMIC's per-step sufficient statistics: accumulate shards anywhere, merge, solve.

use std::borrow::Cow;
use std::sync::{Mutex, MutexGuard, TryLockError};

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use ltvkit::identify::{Cosmic, CosmicGrid, CosmicParams, CosmicStats, FitSummary, Method, Params};

use crate::data::{data_arg, split_arg};
use crate::error::{raise, OrRaise};
use crate::fit::{PyFit, PyTuned};
use crate::json::to_json;
use crate::threads::compute;

/// The sufficient statistics of COSMIC's least squares, per step: they add across
/// trajectories, so shards of a dataset can be reduced on different workers, merged, and
/// solved for any λ without the data. Picklable; ``to_bytes`` is a stable format.
///
/// Parameters
/// ----------
/// n_states, n_inputs : int
///     The dimensions of the trajectories to come (``n_states >= 1``).
#[pyclass(name = "CosmicStats", module = "ltvkit", frozen)]
pub struct PyCosmicStats {
    /// Locked while an update or merge runs with the GIL released; other calls meanwhile raise.
    inner: Mutex<CosmicStats>,
}

impl PyCosmicStats {
    fn of(stats: CosmicStats) -> Self {
        PyCosmicStats {
            inner: Mutex::new(stats),
        }
    }

    /// The statistics, or `LtvkitError` while another thread updates them.
    fn lock(&self) -> PyResult<MutexGuard<'_, CosmicStats>> {
        match self.inner.try_lock() {
            Ok(stats) => Ok(stats),
            Err(TryLockError::WouldBlock) => Err(raise(
                "CosmicStats: another thread is updating these statistics",
            )),
            Err(TryLockError::Poisoned(poisoned)) => Ok(poisoned.into_inner()),
        }
    }
}

#[pymethods]
impl PyCosmicStats {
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
        Ok(PyCosmicStats::of(CosmicStats::new(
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
        let stats = compute(py, || CosmicStats::from_dataset(&data)).or_raise()?;
        Ok(PyCosmicStats::of(stats))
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
        let stats: &mut CosmicStats = &mut guard;
        compute(py, || stats.accumulate_chunk(data.trajectories())).or_raise()
    }

    /// Adds the statistics of another shard (same states and inputs); ``s.merge(s)`` doubles
    /// them.
    fn merge(&self, py: Python<'_>, other: &Bound<'_, PyCosmicStats>) -> PyResult<()> {
        let other = other.get();
        let (mut guard, copy);
        let other: &CosmicStats = if std::ptr::eq(self, other) {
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

    /// The COSMIC fit for the smoothness weight ``lambda_`` (a float, or ``N-1`` per-step
    /// weights; default 0.1), as ``ltvkit.cosmic`` on all the data.
    #[pyo3(signature = (lambda_ = None, *, dt = 1.0))]
    fn solve(
        &self,
        py: Python<'_>,
        lambda_: Option<&Bound<'_, PyAny>>,
        dt: f64,
    ) -> PyResult<PyFit> {
        let mut given = serde_json::Map::new();
        if let Some(l) = lambda_.filter(|l| !l.is_none()) {
            given.insert("lambda".into(), to_json(l, "lambda_")?);
        }
        let params: CosmicParams = serde_json::from_value(serde_json::Value::Object(given))
            .map_err(|_| raise("lambda_: expected a float > 0 or N-1 per-step floats > 0"))?;
        let method = params.check().or_raise()?;
        let guard = self.lock()?;
        let stats: &CosmicStats = &guard;
        let fit = compute(py, || stats.solve(&method.params().lambda, dt)).or_raise()?;
        PyFit::new(py, "cosmic", FitSummary::of::<Cosmic>(&params, fit))
    }

    /// λ tuned on these statistics: every λ of ``grid`` (``{"lambda": {"start", "stop",
    /// "points"}}`` in log10, default COSMIC's grid) solved on them and scored by its
    /// prediction loss on ``validation`` (an ``(x, u)`` tuple or a ``Dataset``), as
    /// ``ltvkit.tune("cosmic", ...)`` does on the data.
    #[pyo3(signature = (validation, *, grid = None, dt = None))]
    fn tune(
        &self,
        py: Python<'_>,
        validation: &Bound<'_, PyAny>,
        grid: Option<&Bound<'_, PyAny>>,
        dt: Option<f64>,
    ) -> PyResult<PyTuned> {
        let grid: CosmicGrid = match grid {
            Some(g) if !g.is_none() => serde_json::from_value(to_json(g, "grid")?)
                .map_err(|e| raise(format!("grid: {e}")))?,
            _ => CosmicGrid::default(),
        };
        let validation = split_arg(validation, "validation", dt)?;
        let guard = self.lock()?;
        let stats: &CosmicStats = &guard;
        let dt = validation.dt();
        let tuned = compute(py, || stats.tune(&grid, &validation, dt)).or_raise()?;
        PyTuned::new(py, "cosmic", tuned)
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

    /// The statistics as bytes in a stable format (``CosmicStats.from_bytes`` reads them).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        Ok(PyBytes::new(py, &self.lock()?.to_bytes()))
    }

    /// Reads ``to_bytes`` output; corrupt bytes raise ``LtvkitError``.
    #[staticmethod]
    fn from_bytes(data: Cow<'_, [u8]>) -> PyResult<Self> {
        Ok(PyCosmicStats::of(
            CosmicStats::from_bytes(&data).or_raise()?,
        ))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let rebuild = py
            .import("ltvkit._native")?
            .getattr("cosmic_stats_from_bytes")?;
        let bytes = slf.get().to_bytes(py)?;
        PyTuple::new(py, [rebuild, PyTuple::new(py, [bytes])?.into_any()])
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> PyResult<bool> {
        match other.cast::<PyCosmicStats>() {
            Ok(other) if std::ptr::eq(self, other.get()) => Ok(true),
            Ok(other) => Ok(*self.lock()? == *other.get().lock()?),
            Err(_) => Ok(false),
        }
    }

    fn __repr__(&self) -> PyResult<String> {
        let stats = self.lock()?;
        Ok(format!(
            "CosmicStats({} trajectories, horizon {}, {} states, {} inputs)",
            stats.trajectories(),
            stats.horizon(),
            stats.n_states(),
            stats.n_inputs()
        ))
    }
}

fn merge_into(py: Python<'_>, stats: &mut CosmicStats, other: &CosmicStats) -> PyResult<()> {
    compute(py, || stats.merge(other)).or_raise()
}

/// Rebuilds statistics from their bytes (the pickle constructor).
#[pyfunction]
pub fn cosmic_stats_from_bytes(data: Cow<'_, [u8]>) -> PyResult<PyCosmicStats> {
    PyCosmicStats::from_bytes(data)
}
