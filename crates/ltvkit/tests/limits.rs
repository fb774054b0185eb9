//! Absurd sizes are errors before anything is allocated: statistics beyond their limit, tuning
//! grids beyond theirs, counters that would wrap.

use ltvkit::identify::statistics::MAX_STATS_VALUES;
use ltvkit::identify::{Cosmic, Method, Registry, StepStatistics, Training};
use ltvkit::nalgebra::DMatrix;
use ltvkit::{Dataset, Trajectory};
use serde_json::json;

fn data(p: usize, q: usize, n: usize) -> Dataset {
    let x = DMatrix::from_fn(p, n + 1, |i, k| ((i + 3 * k) as f64 * 0.7).sin());
    let u = DMatrix::from_fn(q, n, |i, k| ((2 * i + k) as f64 * 0.3).cos());
    Dataset::new(vec![Trajectory::new(x, u).unwrap()], 0.1, 0.0).unwrap()
}

#[test]
fn statistics_beyond_the_limit_are_refused_before_allocating() {
    // d = 40_000: one step's S_k and Θ_k hold 3.2e9 values, beyond 2^31.
    let wide = data(40_000, 0, 1);
    let err = Cosmic::new(0.1)
        .unwrap()
        .fit(&wide.view())
        .unwrap_err()
        .to_string();
    assert!(err.contains(&MAX_STATS_VALUES.to_string()), "{err}");
    let err = StepStatistics::from_view(&wide.view())
        .unwrap_err()
        .to_string();
    assert!(err.contains("data size"), "{err}");
    for method in ["lti", "tv"] {
        let err = Registry::builtin()
            .get(method)
            .unwrap()
            .fit(&json!({}), Training::Data(&wide.view()))
            .unwrap_err()
            .to_string();
        assert!(err.contains("data size"), "{method}: {err}");
    }
}

#[test]
fn tuning_grids_beyond_the_limit_are_refused_before_expanding() {
    let d = data(2, 1, 30);
    let registry = Registry::builtin();
    for (method, grid, culprit) in [
        (
            "cosmic",
            json!({"lambda": {"start": -6, "stop": 6, "points": 1_000_000_000_000u64}}),
            "lambda.points",
        ),
        (
            "tv",
            json!({"lambda": {"start": -6, "stop": 6, "points": u64::MAX}}),
            "lambda.points",
        ),
        (
            "tvokid",
            json!({"sizes": (1..=200).collect::<Vec<_>>(), "observer_order": (1..=100).collect::<Vec<_>>()}),
            "200 sizes x 100 observer orders",
        ),
    ] {
        let err = registry
            .get(method)
            .unwrap()
            .tune(&json!({}), &grid, Training::Data(&d.view()), &d.view())
            .unwrap_err()
            .to_string();
        assert!(err.contains(culprit), "{method}: {err}");
    }
}

#[test]
fn merged_trajectory_counts_do_not_wrap() {
    let stats = StepStatistics::from_view(&data(2, 1, 5).view()).unwrap();
    let mut bytes = stats.to_bytes();
    bytes[32..40].copy_from_slice(&u64::MAX.to_le_bytes()); // the trajectory count
    let mut full = StepStatistics::from_bytes(&bytes).unwrap();
    let err = full.merge(&stats).unwrap_err().to_string();
    assert!(err.contains("too many trajectories"), "{err}");
}
