//! The test-only method of the registry (`identify::windowed`, per-window least squares, the
//! `test-method` feature), which `docs/methods.md` ("Adding a method") follows step by step: its
//! module and one registry entry make it reachable by name through the registry's JSON, fitted
//! on trajectories or on statistics and tuned by the same `tune` as the built-in methods.

use ltvkit::identify::windowed::{Windowed, WindowedGrid, WindowedParams};
use ltvkit::identify::{Method, Params, Registry, StepStatistics, Training};
use ltvkit::nalgebra::DMatrix;
use ltvkit::prelude::*;
use ltvkit::tune::tune;
use serde_json::json;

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
    let (train, validation) = (train.view(), validation.view());
    let fit = WindowedParams::default()
        .check()
        .unwrap()
        .fit(&train)
        .unwrap();
    assert_eq!(fit.diagnostics.windows, 4);
    for k in [0, 49, 50, 199] {
        assert!((fit.model.a(k) - truth.a(k)).amax() < 1e-10, "step {k}");
    }
    let grid = Windowed::grid(&WindowedParams::default(), &WindowedGrid::default());
    let tuned = tune::<Windowed>(&grid, &train, &validation).unwrap();
    // Windows that divide the switching period are exact; 100 straddles two regimes.
    assert!(tuned.validation().mean < 1e-10);
    assert!(tuned.points[3].loss() > 1e-3);
    assert!(tuned.best < 3, "an exact window is chosen");
}

#[test]
fn the_registered_method_is_reached_by_name_and_json() {
    let registry = Registry::builtin();
    let method = registry.get("window").unwrap();
    assert_eq!(method.default_params(), json!({"window": 50}));
    assert!(method.fits_statistics());
    let (truth, train) = switching(0..4);
    let (_, validation) = switching(4..6);
    let (train, validation) = (train.view(), validation.view());
    let fit = method
        .fit(&json!({"window": 25}), Training::Data(&train))
        .unwrap();
    assert_eq!(fit.description, "window=25");
    assert_eq!(fit.diagnostics, json!({"windows": 8}));
    assert!((fit.model.a(120) - truth.a(120)).amax() < 1e-10);
    let stats = StepStatistics::from_view(&train).unwrap();
    let from_stats = method
        .fit(
            &json!({"window": 25}),
            Training::Statistics {
                stats: &stats,
                dt: train.dt(),
            },
        )
        .unwrap();
    assert_eq!(from_stats.model, fit.model);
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
    let edges: Vec<String> = tuned.edges.iter().map(ToString::to_string).collect();
    assert_eq!(edges, ["window = 50 at the lower edge of its grid"]);
    let err = method
        .fit(&json!({"width": 3}), Training::Data(&train))
        .unwrap_err();
    assert!(err.to_string().contains("unknown field `width`"), "{err}");
    let err = method
        .fit(&json!({"window": 0}), Training::Data(&train))
        .unwrap_err();
    assert!(err.to_string().contains("`window`"), "{err}");
}
