//! Grid search with a fake identifier whose best point is known: the scalar model
//! `x(k+1) = a x(k) + u(k)` fitted as "the grid value a", validated on data from `a = 0.8`.

use ltvkit::tune::tune;
use ltvkit::{Dataset, Error, LtvModel, Trajectory};
use nalgebra::DMatrix;
use proptest::prelude::*;

const TRUE_A: f64 = 0.8;
const STEPS: usize = 20;

fn scalar_model(a: f64) -> LtvModel {
    LtvModel::time_invariant(
        DMatrix::from_element(1, 1, a),
        DMatrix::from_element(1, 1, 1.0),
        STEPS,
        0.1,
    )
    .unwrap()
}

/// Hand rollout of the scalar system, independent of `LtvModel::rollout`.
fn simulate(a: f64, x0: f64, u: &[f64]) -> Vec<f64> {
    let mut x = vec![x0];
    for &uk in u {
        x.push(a * x.last().unwrap() + uk);
    }
    x
}

fn inputs(l: usize) -> Vec<f64> {
    (0..STEPS)
        .map(|k| ((k * (l + 1)) as f64 * 0.37).sin())
        .collect()
}

fn validation() -> Dataset {
    let trajectories = (0..3)
        .map(|l| {
            let u = inputs(l);
            let x = simulate(TRUE_A, l as f64 - 1.0, &u);
            Trajectory::new(
                DMatrix::from_row_slice(1, STEPS + 1, &x),
                DMatrix::from_row_slice(1, STEPS, &u),
            )
            .unwrap()
        })
        .collect();
    Dataset::new(trajectories, 0.1, 0.0).unwrap()
}

/// Mean over trajectories of `sqrt(1/N Σ_k (x̂ - x)²)`, by hand.
fn expected_loss(a: f64) -> f64 {
    let mut total = 0.0;
    for l in 0..3 {
        let u = inputs(l);
        let truth = simulate(TRUE_A, l as f64 - 1.0, &u);
        let model = simulate(a, l as f64 - 1.0, &u);
        let sum: f64 = (1..=STEPS).map(|k| (model[k] - truth[k]).powi(2)).sum();
        total += (sum / STEPS as f64).sqrt();
    }
    total / 3.0
}

/// The fake identifier: fails for negative `a`, diverges for huge `a`.
fn fit(a: &f64) -> ltvkit::Result<LtvModel> {
    if *a < 0.0 {
        return Err(Error::InvalidParameter {
            name: "a".into(),
            reason: format!("negative ({a})"),
        });
    }
    Ok(scalar_model(*a))
}

#[test]
fn picks_the_known_best_point_and_records_failures() {
    let grid = vec![0.2, -1.0, 0.5, TRUE_A, 1e200, 1.1, TRUE_A + 1e-3];
    let result = tune(&grid, fit, &validation()).unwrap();
    assert_eq!(result.best, 3);
    assert_eq!(result.params, TRUE_A);
    assert_eq!(result.model, scalar_model(TRUE_A));
    assert!(result.best_loss() < 1e-14);
    assert_eq!(result.points.len(), grid.len());
    for (point, &a) in result.points.iter().zip(&grid) {
        assert_eq!(point.params, a);
    }
    let failed = &result.points[1];
    assert!(!failed.succeeded() && failed.loss == f64::INFINITY);
    assert!(failed.outcome.as_ref().unwrap_err().contains("negative"));
    let diverged = &result.points[4];
    assert!(diverged.succeeded() && diverged.loss == f64::INFINITY);
    for i in [0, 2, 5, 6] {
        let expected = expected_loss(grid[i]);
        assert!(
            (result.points[i].loss - expected).abs() <= 1e-12 * expected,
            "point {i}: {} vs {expected}",
            result.points[i].loss
        );
    }
}

#[test]
fn ties_go_to_the_first_point() {
    let grid = vec![0.3, 0.6, 1.0, 0.6];
    let result = tune(&grid, fit, &validation()).unwrap();
    assert_eq!(result.best, 1);
}

#[test]
fn no_usable_point_is_an_error_naming_each_point() {
    let err = tune(&[-1.0, 1e200, -2.0], fit, &validation()).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("point 0") && msg.contains("negative"), "{msg}");
    assert!(msg.contains("point 1: model diverged"), "{msg}");
    assert!(tune(&[] as &[f64], fit, &validation()).is_err());
}

#[test]
fn a_scoring_error_is_recorded_per_point() {
    // A model with two states cannot be scored on one-state data.
    let wrong = |a: &f64| {
        if *a > 0.5 {
            LtvModel::time_invariant(DMatrix::identity(2, 2), DMatrix::zeros(2, 1), STEPS, 0.1)
        } else {
            Ok(scalar_model(*a))
        }
    };
    let result = tune(&[0.9, 0.4], wrong, &validation()).unwrap();
    assert_eq!(result.best, 1);
    assert!(result.points[0]
        .outcome
        .as_ref()
        .unwrap_err()
        .contains("shape"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn same_result_on_one_and_two_threads(grid in prop::collection::vec(-0.5f64..1.2, 1..12)) {
        prop_assume!(grid.iter().any(|&a| a >= 0.0));
        let data = validation();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| tune(&grid, fit, &data).unwrap())
        };
        let (one, two) = (run(1), run(2));
        prop_assert_eq!(&one, &two);
        // The chosen point is the grid value closest in loss, i.e. a minimum of the hand loss.
        let best_hand = grid
            .iter()
            .filter(|&&a| a >= 0.0)
            .map(|&a| expected_loss(a))
            .fold(f64::INFINITY, f64::min);
        prop_assert!((one.best_loss() - best_hand).abs() <= 1e-12 * best_hand.max(1e-300));
    }
}
