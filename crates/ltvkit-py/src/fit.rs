//! The methods through the library's registry: keyword settings in (the serde names of the
//! method's parameters, as `identify --set` takes them), the method's result out.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::Value;

use ltvkit::identify::{
    AnyMethod, DataShape, FitSummary, LCurveSummary, Registry, Training, TuneSummary,
};

use crate::data::{split_arg, with_view};
use crate::error::{raise, OrRaise};
use crate::json::{settings, to_json, to_python};
use crate::model::PyModel;
use crate::threads::compute;
use crate::uncertainty::{NoiseArg, PyUncertainty};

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
/// ... call this): a `lambda_` of `"auto"` asks for the L-curve (over `grid`), `uncertainty`
/// or a `noise_cov` for the posterior uncertainty, of the methods that have them. The data are
/// read where they lie: numpy buffers in place, or a `Dataset`'s storage.
#[pyfunction]
#[pyo3(signature = (method, x, u = None, free = None, *, dt = None, uncertainty = false, noise_cov = None, covariance_mode = None, grid = None, **params))]
#[allow(clippy::too_many_arguments)]
pub fn fit(
    py: Python<'_>,
    method: &str,
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    free: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
    uncertainty: bool,
    noise_cov: Option<&Bound<'_, PyAny>>,
    covariance_mode: Option<&str>,
    grid: Option<&Bound<'_, PyAny>>,
    params: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyFit> {
    let registry = Registry::builtin();
    let entry = registry.get(method).or_raise()?;
    let mut params = settings(params)?;
    let auto = params.get("lambda").and_then(Value::as_str) == Some("auto");
    if auto {
        params.as_object_mut().map(|p| p.remove("lambda"));
    }
    let grid = match grid {
        Some(g) if !g.is_none() => Some(to_json(g, "grid")?),
        _ => None,
    };
    let noise_cov = noise_cov.filter(|n| !n.is_none());
    let uncertain = uncertainty || noise_cov.is_some() || covariance_mode.is_some();
    if auto && uncertain {
        return Err(raise("lambda_: 'auto' and uncertainty: choose lambda_ first, then ask for the uncertainty at it"));
    }
    if grid.is_some() && !auto {
        return Err(raise(
            "grid: only with lambda_='auto' (ltvkit.tune takes a validation grid)",
        ));
    }
    let noise = uncertain
        .then(|| NoiseArg::read(noise_cov, covariance_mode.unwrap_or("diagonal")))
        .transpose()?;
    let (summary, posterior) = with_view(x, u, free, dt, |data| {
        fits_in_memory(entry, &params, None, DataShape::of(data))?;
        let training = Training::Data(data);
        match &noise {
            Some(noise) => {
                let noise = noise.noise(data.n_states())?;
                let (fit, u) = entry
                    .fit_with_uncertainty(&params, data, &noise)
                    .or_raise()?;
                Ok((fit, Some(u)))
            }
            None if auto => {
                let LCurveSummary { mut fit, curve } = entry
                    .fit_l_curve(&params, grid.as_ref(), training)
                    .or_raise()?;
                fit.diagnostics["l_curve"] =
                    serde_json::to_value(&curve).map_err(|e| raise(e.to_string()))?;
                Ok((fit, None))
            }
            None => Ok((entry.fit(&params, training).or_raise()?, None)),
        }
    })?;
    let posterior = posterior.map(PyUncertainty::new);
    PyFit::with_uncertainty(py, method, summary, posterior)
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
    let (train, validation) = (train.view(), validation.view());
    fits_in_memory(entry, &params, Some(&grid), DataShape::of(&train))?;
    let tuned = compute(py, || {
        entry.tune(&params, &grid, Training::Data(&train), &validation)
    })
    .or_raise()?;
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
        let edges: Vec<String> = tuned.edges.iter().map(ToString::to_string).collect();
        Ok(PyTuned {
            edge: (!edges.is_empty()).then(|| edges.join("; ")),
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

/// What a method fits, in one line.
#[pyfunction]
pub fn method_summary(method: &str) -> PyResult<&'static str> {
    Ok(Registry::builtin().get(method).or_raise()?.summary())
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
