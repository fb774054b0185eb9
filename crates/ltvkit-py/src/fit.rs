//! The methods through the library's registry: keyword settings in (the serde names of the
//! method's parameters, as `identify --set` takes them), the method's result out.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::Value;

use ltvkit::identify::cosmic::{Cosmic, CosmicParams};
use ltvkit::identify::{
    params_from_json, AnyMethod, DataShape, FitSummary, Method, Params, Registry, TuneSummary,
};

use crate::data::{data_arg, split_arg, with_view};
use crate::error::{raise, OrRaise};
use crate::json::{settings, to_json, to_python};
use crate::model::PyModel;
use crate::threads::compute;
use crate::uncertainty::PyUncertainty;

/// A fitted model with what the method reports of the fit.
///
/// Attributes
/// ----------
/// method : str
///     The method's name (``cosmic``, ``tv``, ``tvera``, ``tvokid``, ``lti``).
/// model : Model
///     The identified model.
/// params : dict
///     Every hyperparameter, defaults filled in.
/// description : str
///     The tuned hyperparameters in short form, e.g. ``lambda=3e-2``.
/// diagnostics : dict
///     The method's diagnostics: COSMIC's cost terms, the LTVModels solver's iterations and
///     status, the TVERA/TVOKID Hankel singular values.
/// uncertainty : CosmicUncertainty or None
///     COSMIC's posterior standard deviations, when asked for (``cosmic(..., uncertainty=True)``).
#[pyclass(name = "Fit", module = "ltvkit", frozen)]
pub struct PyFit {
    #[pyo3(get)]
    method: String,
    #[pyo3(get)]
    model: Py<PyModel>,
    #[pyo3(get)]
    params: Py<PyAny>,
    #[pyo3(get)]
    description: String,
    #[pyo3(get)]
    diagnostics: Py<PyAny>,
    #[pyo3(get)]
    uncertainty: Option<Py<PyUncertainty>>,
}

#[pymethods]
impl PyFit {
    fn __repr__(&self) -> String {
        format!("Fit({}, {})", self.method, self.description)
    }
}

impl PyFit {
    pub fn new(py: Python<'_>, method: &str, fit: FitSummary) -> PyResult<Self> {
        Self::with_uncertainty(py, method, fit, None)
    }

    pub fn with_uncertainty(
        py: Python<'_>,
        method: &str,
        fit: FitSummary,
        uncertainty: Option<PyUncertainty>,
    ) -> PyResult<Self> {
        Ok(PyFit {
            uncertainty: uncertainty.map(|u| Py::new(py, u)).transpose()?,
            method: method.to_string(),
            model: Py::new(py, PyModel::new_shared(fit.model))?,
            params: to_python(py, &fit.params)?.unbind(),
            description: fit.description,
            diagnostics: to_python(py, &fit.diagnostics)?.unbind(),
        })
    }
}

/// A tuning run: the chosen fit and every grid point with its validation loss.
///
/// Attributes
/// ----------
/// best : Fit
///     The fit at the point of smallest mean validation loss (the first on ties).
/// best_index : int
///     Its index in ``points``.
/// points : list of dict
///     In grid order: ``params``, ``description``, ``loss`` (mean validation RMSE, inf when
///     the fit failed or diverged) and ``error`` (None, or why the point failed).
/// edge : str or None
///     Which chosen value lies on an edge of the grid (widen the grid then), e.g.
///     ``lambda = 1e-6 at the lower edge of its grid``.
#[pyclass(name = "Tuned", module = "ltvkit", frozen)]
pub struct PyTuned {
    #[pyo3(get)]
    best: Py<PyFit>,
    #[pyo3(get)]
    best_index: usize,
    #[pyo3(get)]
    points: Py<PyAny>,
    #[pyo3(get)]
    edge: Option<String>,
}

#[pymethods]
impl PyTuned {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Tuned({} points, best {}: {})",
            self.points.bind(py).len().unwrap_or(0),
            self.best_index,
            self.best.get().description
        )
    }
}

/// Fits `method` on the data with the keyword settings (the Python functions `cosmic`, `tv`,
/// ... call this).
#[pyfunction]
#[pyo3(signature = (method, x, u = None, free = None, *, dt = None, **params))]
pub fn fit(
    py: Python<'_>,
    method: &str,
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    free: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
    params: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyFit> {
    let registry = Registry::builtin();
    let entry = registry.get(method).or_raise()?;
    let params = settings(params)?;
    if method == Cosmic::NAME && free.is_none_or(|f| f.is_none()) {
        return cosmic_in_place(py, entry, &params, x, u, dt);
    }
    let data = data_arg(x, u, free, dt)?;
    fits_in_memory(entry, &params, None, DataShape::of(&data))?;
    let summary = compute(py, || entry.fit(&params, &data)).or_raise()?;
    PyFit::new(py, method, summary)
}

/// COSMIC on the numpy buffers in place (or a `Dataset`'s storage), without the copy into a
/// dataset: the fit of `entry.fit`, bitwise.
fn cosmic_in_place(
    py: Python<'_>,
    entry: &dyn AnyMethod,
    settings: &Value,
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
) -> PyResult<PyFit> {
    let params: CosmicParams = params_from_json::<Cosmic>(settings).or_raise()?;
    let cosmic = params.check().or_raise()?;
    let fit = with_view(x, u, dt, |data| {
        fits_in_memory(entry, settings, None, DataShape::of_view(data))?;
        cosmic.fit_view(data).or_raise()
    })?;
    PyFit::new(py, Cosmic::NAME, FitSummary::of::<Cosmic>(&params, fit))
}

/// Refuses a fit or tuning run whose estimated working memory exceeds the limit
/// (`LTVKIT_MEMORY_LIMIT`, else the available memory), as `ltvkit identify` does.
fn fits_in_memory(
    entry: &dyn AnyMethod,
    params: &Value,
    grid: Option<&Value>,
    shape: DataShape,
) -> PyResult<()> {
    let need = entry.working_bytes(params, grid, shape).or_raise()?;
    let what = format!("{} on {} steps", entry.name(), shape.horizon);
    ltvkit_io::limits::check(&what, need).map_err(|e| raise(e.to_string()))
}

/// Tunes `method` on `train`, scoring each grid point on `validation`, with the same code the
/// paper's study and `identify --tune` use.
#[pyfunction]
#[pyo3(signature = (method, train, validation, *, grid = None, dt = None, **params))]
pub fn tune(
    py: Python<'_>,
    method: &str,
    train: &Bound<'_, PyAny>,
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
    let train = split_arg(train, "train", dt)?;
    let validation = split_arg(validation, "validation", dt)?;
    fits_in_memory(entry, &params, Some(&grid), DataShape::of(&train))?;
    let tuned = compute(py, || entry.tune(&params, &grid, &train, &validation)).or_raise()?;
    PyTuned::new(py, method, tuned)
}

impl PyTuned {
    pub fn new(py: Python<'_>, method: &str, tuned: TuneSummary) -> PyResult<Self> {
        let points = tuned
            .points
            .iter()
            .map(|point| {
                let dict = PyDict::new(py);
                dict.set_item("params", to_python(py, &point.params)?)?;
                dict.set_item("description", &point.description)?;
                dict.set_item("loss", point.loss)?;
                dict.set_item("error", point.error.as_ref().map(|e| e.to_string()))?;
                Ok(dict.into_any())
            })
            .collect::<PyResult<Vec<_>>>()?;
        Ok(PyTuned {
            edge: tuned.edge,
            best: Py::new(py, PyFit::new(py, method, tuned.fit)?)?,
            best_index: tuned.best,
            points: pyo3::types::PyList::new(py, points)?.into_any().unbind(),
        })
    }
}

/// The methods' names.
#[pyfunction]
pub fn methods() -> Vec<&'static str> {
    Registry::builtin().names()
}

/// A method's default hyperparameters (they work without tuning).
#[pyfunction]
pub fn default_params<'py>(py: Python<'py>, method: &str) -> PyResult<Bound<'py, PyAny>> {
    let registry = Registry::builtin();
    to_python(py, &registry.get(method).or_raise()?.default_params())
}

/// A method's default tuning grid.
#[pyfunction]
pub fn default_grid<'py>(py: Python<'py>, method: &str) -> PyResult<Bound<'py, PyAny>> {
    let registry = Registry::builtin();
    to_python(py, &registry.get(method).or_raise()?.default_grid())
}
