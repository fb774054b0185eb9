//! The LTV model `x(k+1) = A(k) x(k) + B(k) u(k)` from and to numpy.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::DVector;
use numpy::{PyArray1, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use pyo3::IntoPyObjectExt;

use ltvkit::metrics::prediction_loss;
use ltvkit::residuals::residual_test;
use ltvkit::LtvModel;
use ltvkit_io as io;

use crate::arrays::{array3, float_array, float_array_nd, matrix_from_rows, stack_rows, vector};
use crate::data::data_arg;
use crate::error::{file_error, raise, OrRaise};
use crate::json::to_python;
use crate::threads::compute;

/// A discrete linear time-varying model ``x(k+1) = A(k) x(k) + B(k) u(k)``.
///
/// Parameters
/// ----------
/// a : array_like
///     ``(N, p, p)``: ``a[k]`` is ``A(k)``.
/// b : array_like
///     ``(N, p, q)``: ``b[k]`` is ``B(k)``.
/// dt : float, default 1.0
///     The sample time the model was built for.
#[pyclass(name = "Model", module = "ltvkit", frozen)]
#[derive(Clone)]
pub struct PyModel {
    pub inner: Arc<LtvModel>,
}

impl PyModel {
    pub fn new_shared(model: LtvModel) -> Self {
        PyModel {
            inner: Arc::new(model),
        }
    }
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (a, b, dt = 1.0))]
    fn new(py: Python<'_>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>, dt: f64) -> PyResult<Self> {
        let a = float_array_nd(a, "a", 3, "(N, p, p)")?;
        let b = float_array_nd(b, "b", 3, "(N, p, q)")?;
        let (n, p) = (a.shape[0], a.shape[1]);
        if a.shape[2] != p {
            return Err(raise(format!(
                "a: expected (N, p, p), got shape {}",
                a.shape_text()
            )));
        }
        if b.shape[0] != n || b.shape[1] != p {
            return Err(raise(format!(
                "b: expected ({n}, {p}, q) to match a, got shape {}",
                b.shape_text()
            )));
        }
        let q = b.shape[2];
        let (a, b) = (a.values(), b.values());
        let model = compute(py, || LtvModel::from_row_major(a, b, p, q, dt)).or_raise()?;
        Ok(PyModel::new_shared(model))
    }

    /// ``(N, p, p)``: ``a[k]`` is ``A(k)``.
    #[getter]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let m = &self.inner;
        let values = compute(py, || m.a_row_major());
        array3(py, (m.horizon(), m.n_states(), m.n_states()), values)
    }

    /// ``(N, p, q)``: ``b[k]`` is ``B(k)``.
    #[getter]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let m = &self.inner;
        let values = compute(py, || m.b_row_major());
        array3(py, (m.horizon(), m.n_states(), m.n_inputs()), values)
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }

    /// Number of steps N.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }

    #[getter]
    fn n_inputs(&self) -> usize {
        self.inner.n_inputs()
    }

    /// Open-loop rollout.
    ///
    /// Parameters
    /// ----------
    /// x0 : array_like
    ///     Initial states, ``(p,)`` or ``(L, p)``.
    /// u : array_like
    ///     Inputs, ``(n, q)`` or ``(L, n, q)`` with ``n <= N``.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray
    ///     ``(n+1, p)`` or ``(L, n+1, p)``; a diverging rollout holds inf or nan from the step
    ///     it overflowed.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x0: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let x0 = float_array(x0, "x0")?;
        let u = float_array(u, "u")?;
        let batched = match (x0.shape.len(), u.shape.len()) {
            (1, 2) => false,
            (2, 3) => true,
            _ => {
                return Err(raise(format!(
                    "x0, u: expected (p,) with (n, q), or (L, p) with (L, n, q); got {} and {}",
                    x0.shape_text(),
                    u.shape_text()
                )))
            }
        };
        let count = if batched { x0.shape[0] } else { 1 };
        if batched && u.shape[0] != count {
            return Err(raise(format!(
                "x0, u: {count} initial states but {} input sequences",
                u.shape[0]
            )));
        }
        let (steps, q) = (u.shape[u.shape.len() - 2], u.shape[u.shape.len() - 1]);
        let p = *x0.shape.last().expect("x0 has at least one dimension");
        let model = self.inner.clone();
        if (p, q) != (model.n_states(), model.n_inputs()) {
            return Err(raise(format!(
                "x0, u: {p} states and {q} inputs, the model has {} and {}",
                model.n_states(),
                model.n_inputs()
            )));
        }
        let runs: Vec<(&[f64], &[f64])> = (0..count)
            .map(|l| {
                if batched {
                    (x0.item(l), u.item(l))
                } else {
                    (x0.values(), u.values())
                }
            })
            .collect();
        let states = compute(py, || {
            runs.iter()
                .map(|&(x0, u)| {
                    let x0 = DVector::from_column_slice(x0);
                    model.rollout(x0.as_view(), &matrix_from_rows(u, steps, q))
                })
                .collect::<ltvkit::Result<Vec<_>>>()
        })
        .or_raise()?;
        let out = stack_rows(py, states, (steps + 1, p));
        if batched {
            Ok(out.into_any())
        } else {
            out.call_method1("__getitem__", (0,))
        }
    }

    /// The residual diagnostics of the one-step-ahead residuals on ``x``, ``u`` (or a
    /// ``Dataset``): per state the normalized autocorrelation at lags ``0..max_lag``, the
    /// cross-correlation with each input at lags ``0..max_lag`` (the input that many steps
    /// before), their 99 % band ``2.58/sqrt(M)`` (``M`` residuals), ``white`` and
    /// ``independent`` (every correlation at a nonzero lag, every cross-correlation, inside the
    /// band), and the residuals' ``rms``.
    #[pyo3(signature = (x, u = None, *, max_lag = None))]
    fn residual_test<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
        max_lag: Option<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let data = data_arg(x, u, None, None)?;
        let model = self.inner.clone();
        let test = compute(py, || residual_test(&model, &data, max_lag)).or_raise()?;
        to_python(
            py,
            &serde_json::to_value(&test).map_err(|e| raise(e.to_string()))?,
        )
    }

    /// Per-trajectory prediction RMSE of the open-loop rollout from each true ``x(0)``.
    ///
    /// Parameters
    /// ----------
    /// x, u : array_like or Dataset
    ///     The trajectories, as for the methods (or a ``Dataset`` as ``x``).
    ///
    /// Returns
    /// -------
    /// numpy.ndarray
    ///     ``(L,)``: ``sqrt(1/N sum_k ||x_hat(k) - x(k)||^2)``, nan for a diverged rollout.
    #[pyo3(signature = (x, u = None))]
    fn loss<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let data = data_arg(x, u, None, None)?;
        let model = self.inner.clone();
        let loss = compute(py, || prediction_loss(&model, &data.view())).or_raise()?;
        let per_trajectory = loss
            .per_trajectory
            .into_iter()
            .map(|v| if v.is_finite() { v } else { f64::NAN })
            .collect();
        Ok(vector(py, per_trajectory))
    }

    /// Writes the model as .npz (arrays a, b, dt), the command line's format, atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let model = self.inner.clone();
        compute(py, || io::write_model(&path, &model)).map_err(file_error)
    }

    /// Pickled as its arrays (exact: the conversions copy values).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let model = slf.get();
        let args = PyTuple::new(
            py,
            [
                model.a(py).into_any(),
                model.b(py).into_any(),
                model.dt().into_bound_py_any(py)?,
            ],
        )?;
        PyTuple::new(py, [slf.get_type().into_any(), args.into_any()])
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyModel>()
            .is_ok_and(|o| *o.get().inner == *self.inner)
    }

    fn __repr__(&self) -> String {
        let m = &self.inner;
        format!(
            "Model(horizon {}, {} states, {} inputs, dt {})",
            m.horizon(),
            m.n_states(),
            m.n_inputs(),
            m.dt()
        )
    }
}

/// Reads a model file (.npz with arrays a, b, dt), as the command line writes them.
#[pyfunction]
pub fn load_model(py: Python<'_>, path: PathBuf) -> PyResult<PyModel> {
    let model = compute(py, || io::read_model(&path)).map_err(file_error)?;
    Ok(PyModel::new_shared(model))
}
