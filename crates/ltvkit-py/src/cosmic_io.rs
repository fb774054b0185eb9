//! Output-COSMIC from Python: ``ltvkit.cosmic_io(y, u, h, ...)``.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use ltvkit::identify::cosmic_io::{CosmicIoDiagnostics, CosmicIoFit, CosmicIoParams};
use ltvkit::identify::CosmicParams;
use ltvkit::identify::{Method, Params};
use ltvkit::nalgebra::DMatrix;

use crate::arrays::{float_array_nd, rows_from_matrix, stack_rows, vector, weight};
use crate::data::outputs;
use crate::error::{raise, OrRaise};
use crate::json::settings;
use crate::model::PyModel;
use crate::threads::compute;

/// An Output-COSMIC fit.
///
/// Attributes
/// ----------
/// model : Model
///     The identified A(k), B(k) (n states, in the basis where ``y = h x``).
/// states : ndarray or list of ndarray
///     The estimated states, ``(L, N+1, n)`` when every trajectory has N steps, else a list of
///     ``(N_l+1, n)`` arrays.
/// cost : ndarray
///     The objective J after each iteration (one value when h has full column rank).
/// iterations : int
///     Alternating iterations run (0 when h has full column rank).
/// status : str
///     ``"states_recovered"`` (h has full column rank: one COSMIC fit on the least-squares
///     states), ``"converged"`` or ``"iteration_cap"``.
/// initialized_in_h_basis : bool
///     False when the initial LTI realization could not be brought to the basis of h.
#[pyclass(name = "CosmicIoFit", module = "ltvkit", frozen)]
pub struct PyCosmicIoFit {
    #[pyo3(get)]
    model: Py<PyModel>,
    #[pyo3(get)]
    states: Py<PyAny>,
    #[pyo3(get)]
    cost: Py<PyArray1<f64>>,
    #[pyo3(get)]
    iterations: usize,
    #[pyo3(get)]
    status: String,
    #[pyo3(get)]
    initialized_in_h_basis: bool,
}

#[pymethods]
impl PyCosmicIoFit {
    fn __repr__(&self) -> String {
        format!(
            "CosmicIoFit({}, {} iterations)",
            self.status, self.iterations
        )
    }
}

/// The Output-COSMIC fit of outputs `y` (as `x` is taken elsewhere) and inputs `u` with the
/// observation matrix `h` (what ``ltvkit.cosmic_io`` calls).
#[pyfunction]
#[pyo3(signature = (y, u, h, *, lambda_ = None, noise_cov = None, tolerance = None, max_iterations = None, dt = 1.0))]
#[allow(clippy::too_many_arguments)]
pub fn cosmic_io(
    py: Python<'_>,
    y: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
    h: &Bound<'_, PyAny>,
    lambda_: Option<&Bound<'_, PyAny>>,
    noise_cov: Option<&Bound<'_, PyAny>>,
    tolerance: Option<f64>,
    max_iterations: Option<usize>,
    dt: f64,
) -> PyResult<PyCosmicIoFit> {
    let kwargs = PyDict::new(py);
    if let Some(l) = lambda_ {
        kwargs.set_item("lambda_", l)?;
    }
    let lambda: CosmicParams = serde_json::from_value(settings(Some(&kwargs))?)
        .map_err(|e| raise(format!("lambda_: {e}")))?;
    let h_array = float_array_nd(h, "h", 2, "(ny, n)")?;
    let (ny, n) = (h_array.shape[0], h_array.shape[1]);
    let h = DMatrix::from_row_slice(ny, n, h_array.values());
    let noise = match noise_cov {
        Some(r) if !r.is_none() => Some(weight(r, "noise_cov", ny)?),
        _ => None,
    };
    let defaults = CosmicIoParams::new(h, lambda.lambda);
    let params = CosmicIoParams {
        noise,
        tolerance: tolerance.unwrap_or(defaults.tolerance),
        max_iterations: max_iterations.unwrap_or(defaults.max_iterations),
        ..defaults
    };
    let method = params.check().or_raise()?;
    let data = outputs(y, u, dt)?;
    let fit = compute(py, || method.fit(&data.view())).or_raise()?;
    PyCosmicIoFit::new(py, fit, data.is_uniform())
}

impl PyCosmicIoFit {
    fn new(py: Python<'_>, fit: CosmicIoFit, uniform: bool) -> PyResult<Self> {
        let CosmicIoFit {
            model,
            diagnostics:
                CosmicIoDiagnostics {
                    states,
                    cost,
                    iterations,
                    status,
                    initialized_in_h_basis,
                },
        } = fit;
        let states = if uniform {
            let (n, samples) = states[0].shape();
            stack_rows(py, states, (samples, n)).into_any().unbind()
        } else {
            let list = PyList::empty(py);
            for x in states {
                list.append(rows_from_matrix(py, x))?;
            }
            list.into_any().unbind()
        };
        Ok(PyCosmicIoFit {
            model: Py::new(py, PyModel::new_shared(model))?,
            states,
            cost: vector(py, cost).unbind(),
            iterations,
            status: serde_json::to_value(status)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            initialized_in_h_basis,
        })
    }
}
