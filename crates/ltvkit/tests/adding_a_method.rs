//! `docs/methods.md`, "Adding a method", followed step by step for a method that exists only in
//! this test: per-window least squares (one time-invariant `(A, B)` per window of `window` steps,
//! from the shared statistics). Registered next to the built-in methods, it is fitted and tuned
//! through the same registry, JSON and `tune` as they are.

use ltvkit::data::DatasetView;
use ltvkit::identify::{Fit, Method, Params, Registry, StepStatistics, Training};
use ltvkit::nalgebra::DMatrix;
use ltvkit::prelude::*;
use ltvkit::tune::tune;
use serde::{Deserialize, Serialize};
use serde_json::json;

// Step 1: the parameters, a serde struct whose default works without tuning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct WindowParams {
    /// Steps per window.
    window: usize,
}

impl Default for WindowParams {
    fn default() -> Self {
        WindowParams { window: 50 }
    }
}

impl Params for WindowParams {
    type Method = Windowed;

    fn check(&self) -> ltvkit::Result<Windowed> {
        if self.window == 0 {
            return Err(Error::param("window", "must be at least 1"));
        }
        Ok(Windowed(self.clone()))
    }
}

// Step 2: the method, with its diagnostics and its grid.
struct Windowed(WindowParams);

#[derive(Debug, Clone, PartialEq, Serialize)]
struct WindowDiagnostics {
    windows: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct WindowGrid {
    window: Vec<usize>,
}

impl Default for WindowGrid {
    fn default() -> Self {
        WindowGrid {
            window: vec![10, 25, 50, 100],
        }
    }
}

impl Method for Windowed {
    type Params = WindowParams;
    type Diagnostics = WindowDiagnostics;
    type Grid = WindowGrid;
    const NAME: &'static str = "window";
    const SUMMARY: &'static str = "one time-invariant (A, B) per window of steps";

    fn params(&self) -> &WindowParams {
        &self.0
    }

    fn fit(&self, data: &DatasetView) -> ltvkit::Result<Fit<WindowDiagnostics>> {
        let stats = StepStatistics::from_view(data)?;
        let (p, d, n) = (stats.n_states(), stats.regressors(), stats.horizon());
        let w = self.0.window;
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
            model: LtvModel::new(a, b, data.dt())?,
            diagnostics: WindowDiagnostics {
                windows: n.div_ceil(w),
            },
        })
    }

    fn describe(params: &WindowParams) -> String {
        format!("window={}", params.window)
    }

    fn grid(_base: &WindowParams, grid: &WindowGrid) -> Vec<WindowParams> {
        grid.window
            .iter()
            .map(|&window| WindowParams { window })
            .collect()
    }
}

/// A system that switches every 50 steps, and noise-free runs of it.
fn switching(runs: std::ops::Range<usize>) -> (LtvModel, Dataset) {
    let n = 200;
    let a = |k: usize| {
        let s = if (k / 50).is_multiple_of(2) {
            0.2
        } else {
            -0.3
        };
        DMatrix::from_row_slice(2, 2, &[0.9, s, 0.0, 0.8])
    };
    let truth = LtvModel::new(
        (0..n).map(a).collect(),
        vec![DMatrix::from_row_slice(2, 1, &[0.0, 1.0]); n],
        0.1,
    )
    .unwrap();
    let data = runs
        .map(|l| {
            let u = DMatrix::from_fn(1, n, |_, k| ((k * (l + 2)) as f64 * 0.61).sin());
            let x0 = DMatrix::from_column_slice(2, 1, &[l as f64 * 0.1, -0.2]);
            Trajectory::new(truth.rollout(x0.column(0), &u).unwrap(), u).unwrap()
        })
        .collect();
    (truth.clone(), Dataset::new(data, 0.1, 0.0).unwrap())
}

#[test]
fn the_method_fits_and_tunes_through_the_core() {
    let (truth, train) = switching(0..4);
    let (_, validation) = switching(4..6);
    let fit = WindowParams::default()
        .check()
        .unwrap()
        .fit(&train.view())
        .unwrap();
    assert_eq!(fit.diagnostics.windows, 4);
    for k in [0, 49, 50, 199] {
        assert!((fit.model.a(k) - truth.a(k)).amax() < 1e-10, "step {k}");
    }
    let grid = Windowed::grid(&WindowParams::default(), &WindowGrid::default());
    let tuned = tune::<Windowed>(&grid, &train.view(), &validation.view()).unwrap();
    // Windows that divide the switching period are exact; 100 straddles two regimes.
    assert!(tuned.validation().mean < 1e-10);
    assert!(tuned.points[3].loss() > 1e-3);
    assert!(tuned.best < 3, "an exact window is chosen");
}

// Step 3: one registry entry.
#[test]
fn the_registered_method_is_reached_by_name_and_json() {
    let mut registry = Registry::builtin();
    registry.register::<Windowed>();
    assert_eq!(
        registry.names(),
        ["cosmic", "tv", "tvera", "tvokid", "lti", "window"]
    );
    let method = registry.get("window").unwrap();
    assert_eq!(method.default_params(), json!({"window": 50}));
    let (truth, train) = switching(0..4);
    let (_, validation) = switching(4..6);
    let (train, validation) = (train.view(), validation.view());
    let fit = method
        .fit(&json!({"window": 25}), Training::Data(&train))
        .unwrap();
    assert_eq!(fit.description, "window=25");
    assert_eq!(fit.diagnostics, json!({"windows": 8}));
    assert!((fit.model.a(120) - truth.a(120)).amax() < 1e-10);
    let tuned = method
        .tune(
            &json!({}),
            &json!({"window": [100, 50]}),
            Training::Data(&train),
            &validation,
        )
        .unwrap();
    assert_eq!(
        (tuned.best, tuned.fit.description.as_str()),
        (1, "window=50")
    );
    let err = method
        .fit(&json!({"width": 3}), Training::Data(&train))
        .unwrap_err();
    assert!(err.to_string().contains("unknown field `width`"), "{err}");
    let err = method
        .fit(&json!({"window": 0}), Training::Data(&train))
        .unwrap_err();
    assert!(err.to_string().contains("`window`"), "{err}");
}
