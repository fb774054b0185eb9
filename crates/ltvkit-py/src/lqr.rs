//! Finite-horizon LTV LQR with a tracking reference, on any model.

use std::sync::Arc;

use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use ltvkit::control::closed_loop::simulate;
use ltvkit::control::lqr::{design, Lqr, LqrWeights};
use ltvkit::LtvModel;

use crate::arrays::{
    float_array, float_array_nd, matrix_from_rows, rows_from_matrix, stack, vector, weight,
};
use crate::error::{raise, OrRaise};
use crate::model::PyModel;
use crate::threads::compute;

/// A designed LQR: ``u(k) = -K(k) x(k) + f(k)`` minimizes
/// ``1/2 (x_N - r_N)' Qf (x_N - r_N) + 1/2 sum_k [(x_k - r_k)' Q (x_k - r_k) + u_k' R u_k]``.
///
/// Attributes
/// ----------
/// gains : numpy.ndarray
///     ``(N, q, p)``: ``K(k)``.
/// feedforward : numpy.ndarray
///     ``(N, q)``: the affine tracking term ``f(k)``.
/// value_matrices, value_vectors, value_constants : numpy.ndarray
///     ``(N+1, p, p)``, ``(N+1, p)``, ``(N+1,)``: the optimal cost to go
///     ``V_k(x) = 1/2 x' P_k x - s_k' x + c_k``.
#[pyclass(name = "Lqr", module = "ltvkit", frozen)]
pub struct PyLqr {
    inner: Arc<Lqr>,
    model: Arc<LtvModel>,
}

#[pymethods]
impl PyLqr {
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l = &self.inner;
        stack(py, l.horizon(), (l.n_inputs(), l.n_states()), |k| {
            l.k[k].as_view()
        })
    }

    #[getter]
    fn feedforward<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows_from_matrix(py, columns(&self.inner.f, self.inner.n_inputs()))
    }

    #[getter]
    fn value_matrices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l = &self.inner;
        let p = l.n_states();
        stack(py, l.horizon() + 1, (p, p), |k| l.p[k].as_view())
    }

    #[getter]
    fn value_vectors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows_from_matrix(py, columns(&self.inner.s, self.inner.n_states()))
    }

    #[getter]
    fn value_constants<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, self.inner.c.clone())
    }

    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    /// Runs the controller in closed loop from ``x0`` for its horizon.
    ///
    /// Parameters
    /// ----------
    /// x0 : array_like
    ///     ``(p,)`` initial state.
    /// system : Model, optional
    ///     The system the loop runs on (e.g. the true plant); default the design model.
    ///
    /// Returns
    /// -------
    /// (numpy.ndarray, numpy.ndarray)
    ///     States ``(N+1, p)`` (non-finite from the step the loop diverged) and the commanded
    ///     inputs ``(N, q)``.
    #[pyo3(signature = (x0, system = None))]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        x0: &Bound<'py, PyAny>,
        system: Option<PyRef<'py, PyModel>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let x0 = float_array_nd(x0, "x0", 1, "(p,)")?.values().to_vec();
        let system = system.map_or_else(|| self.model.clone(), |m| m.inner.clone());
        let lqr = self.inner.clone();
        let run = compute(py, || simulate(&lqr, system.as_ref(), &x0)).or_raise_in("rollout")?;
        PyTuple::new(
            py,
            [
                rows_from_matrix(py, run.x).into_any(),
                rows_from_matrix(py, run.u).into_any(),
            ],
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "Lqr(horizon {}, {} states, {} inputs)",
            self.inner.horizon(),
            self.inner.n_states(),
            self.inner.n_inputs()
        )
    }
}

/// Vectors as the columns of one matrix.
fn columns(vectors: &[nalgebra::DVector<f64>], n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, vectors.len(), |i, k| vectors[k][i])
}

/// Designs the finite-horizon LQR on `model`.
///
/// Parameters
/// ----------
/// model : Model
/// q : float or array_like
///     State weight: a scalar (times the identity), the diagonal, or ``(p, p)``.
/// r : float or array_like
///     Input weight, likewise ``(q, q)``.
/// qf : float or array_like, optional
///     Terminal weight; default ``q``.
/// reference : array_like, optional
///     ``(N+1, p)`` states to track; default zero (regulation).
///
/// Returns
/// -------
/// Lqr
#[pyfunction]
#[pyo3(signature = (model, *, q, r, qf = None, reference = None))]
pub fn lqr(
    py: Python<'_>,
    model: PyRef<'_, PyModel>,
    q: &Bound<'_, PyAny>,
    r: &Bound<'_, PyAny>,
    qf: Option<&Bound<'_, PyAny>>,
    reference: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyLqr> {
    let model = model.inner.clone();
    let (p, m, n) = (model.n_states(), model.n_inputs(), model.horizon());
    if m == 0 {
        return Err(raise("model: has no inputs, there is nothing to control"));
    }
    let state_weight = weight(q, "q", p)?;
    let terminal = match qf {
        Some(qf) if !qf.is_none() => weight(qf, "qf", p)?,
        _ => state_weight.clone(),
    };
    let weights = LqrWeights::new(state_weight, weight(r, "r", m)?, terminal).or_raise()?;
    let reference = match reference {
        Some(r) if !r.is_none() => {
            let r = float_array(r, "reference")?;
            if r.shape != [n + 1, p] {
                return Err(raise(format!(
                    "reference: expected ({}, {p}) (horizon + 1, states), got shape {}",
                    n + 1,
                    r.shape_text()
                )));
            }
            matrix_from_rows(r.values(), n + 1, p)
        }
        _ => DMatrix::zeros(p, n + 1),
    };
    let designed = compute(py, || design(&model, &weights, &reference)).or_raise()?;
    Ok(PyLqr {
        inner: Arc::new(designed),
        model,
    })
}
