//! Per-window least squares: one time-invariant `(A, B)` per window of `window` steps, solved
//! from the pooled per-step statistics of the window. It exists to show (and test) that a
//! method is its module plus one registry entry: it is compiled and registered only with the
//! `test-method` feature, and every front end reaches it by name with no code of its own.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{Error, Result};
use crate::identify::statistics::StepStatistics;
use crate::identify::{DataShape, Fit, GridEdge, GridValue, Method, Params};
use crate::model::LtvModel;

/// Per-window least-squares hyperparameters (unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowedParams {
    /// Steps per window. Default 50.
    pub window: usize,
}

impl Default for WindowedParams {
    fn default() -> Self {
        WindowedParams { window: 50 }
    }
}

impl Params for WindowedParams {
    type Method = Windowed;

    fn check(&self) -> Result<Windowed> {
        if self.window == 0 {
            return Err(Error::param("window", "must be at least 1"));
        }
        Ok(Windowed {
            params: self.clone(),
        })
    }
}

/// Per-window least squares with validated parameters.
#[derive(Debug, Clone)]
pub struct Windowed {
    params: WindowedParams,
}

/// What a per-window fit reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindowedDiagnostics {
    pub windows: usize,
}

/// The window lengths a tuning run sweeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowedGrid {
    /// Default 10, 25, 50, 100.
    pub window: Vec<usize>,
}

impl Default for WindowedGrid {
    fn default() -> Self {
        WindowedGrid {
            window: vec![10, 25, 50, 100],
        }
    }
}

impl Method for Windowed {
    type Params = WindowedParams;
    type Diagnostics = WindowedDiagnostics;
    type Grid = WindowedGrid;
    const NAME: &'static str = "window";
    const SUMMARY: &'static str =
        "per-window least squares, one (A, B) per window of steps (a test-only method)";
    const FROM_STATISTICS: bool = true;

    fn params(&self) -> &WindowedParams {
        &self.params
    }

    /// The per-step statistics, and the model's blocks (one allocation each) twice over.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        shape.blocks(6)
    }

    fn fit(&self, data: &DatasetView) -> Result<Fit<WindowedDiagnostics>> {
        self.fit_statistics(&StepStatistics::from_view(data)?, data.dt())
    }

    fn fit_statistics(&self, stats: &StepStatistics, dt: f64) -> Result<Fit<WindowedDiagnostics>> {
        let (p, d, n) = (stats.n_states(), stats.regressors(), stats.horizon());
        let w = self.params.window;
        let (mut a, mut b) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for start in (0..n).step_by(w) {
            let steps = start..(start + w).min(n);
            let mut gram = DMatrix::zeros(d, d);
            let mut cross = DMatrix::zeros(d, p);
            for k in steps.clone() {
                gram += stats.gram(k);
                cross += stats.cross(k);
            }
            let c = gram
                .cholesky()
                .ok_or_else(|| {
                    Error::insufficient(
                        format!("window from step {start}: the regressors do not span R^{d}"),
                        d,
                        steps.len() * stats.trajectories(),
                    )
                })?
                .solve(&cross);
            for _ in steps {
                a.push(c.rows(0, p).transpose());
                b.push(c.rows(p, d - p).transpose());
            }
        }
        Ok(Fit {
            model: LtvModel::new(a, b, dt)?,
            diagnostics: WindowedDiagnostics {
                windows: n.div_ceil(w),
            },
        })
    }

    fn describe(params: &WindowedParams) -> String {
        format!("window={}", params.window)
    }

    fn grid_edges(params: &WindowedParams, grid: &WindowedGrid) -> Vec<GridEdge> {
        GridEdge::of("window", params.window, &grid.window, GridValue::Count)
            .into_iter()
            .collect()
    }

    fn grid(_base: &WindowedParams, grid: &WindowedGrid) -> Vec<WindowedParams> {
        grid.window
            .iter()
            .map(|&window| WindowedParams { window })
            .collect()
    }
}
