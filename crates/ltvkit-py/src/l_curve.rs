//! λ by the L-curve from Python (``ltvkit.cosmic(..., lambda_="auto")``).

use pyo3::prelude::*;

use ltvkit::identify::cosmic::L_CURVE_GRID;
use ltvkit::identify::{Cosmic, CosmicParams, FitSummary, Lambda};
use ltvkit::tune::LogGrid;

use crate::data::data_arg;
use crate::error::{raise, OrRaise};
use crate::fit::PyFit;
use crate::json::to_json;
use crate::threads::compute;

/// The COSMIC fit at the corner of the L-curve over ``grid`` (``{"start", "stop", "points"}``
/// in log10, default logspace(-6, 6, 49)); the curve is in ``diagnostics["l_curve"]``.
#[pyfunction]
#[pyo3(signature = (x, u = None, *, dt = None, grid = None))]
pub fn cosmic_l_curve(
    py: Python<'_>,
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
    grid: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyFit> {
    let grid: LogGrid = match grid {
        Some(g) if !g.is_none() => serde_json::from_value(to_json(g, "grid")?).map_err(|e| {
            raise(format!(
                "grid: expected {{\"start\", \"stop\", \"points\"}} ({e})"
            ))
        })?,
        _ => L_CURVE_GRID,
    };
    let data = data_arg(x, u, None, dt)?;
    let (fit, curve) = compute(py, || Cosmic::fit_l_curve(&data, &grid)).or_raise()?;
    let params = CosmicParams {
        lambda: Lambda::Scalar(curve.corner_lambda()),
    };
    let mut summary = FitSummary::of::<Cosmic>(&params, fit);
    summary.diagnostics["l_curve"] =
        serde_json::to_value(&curve).map_err(|e| raise(e.to_string()))?;
    PyFit::new(py, "cosmic", summary)
}
