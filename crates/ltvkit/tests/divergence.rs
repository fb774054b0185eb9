//! A rollout or closed loop that leaves the divergence bound is reported as diverged (+inf),
//! never as a huge finite number.

use ltvkit::control::closed_loop::simulate;
use ltvkit::control::lqr::{design, LqrWeights};
use ltvkit::metrics::{prediction_loss, TrackingStats, DIVERGENCE_FACTOR};
use ltvkit::nalgebra::DMatrix;
use ltvkit::{Dataset, LtvModel, Trajectory};

fn scalar_model(a: f64, n: usize) -> LtvModel {
    LtvModel::time_invariant(
        DMatrix::from_element(1, 1, a),
        DMatrix::from_element(1, 1, 1.0),
        n,
        0.1,
    )
    .unwrap()
}

#[test]
fn a_finite_rollout_beyond_the_bound_is_diverged() {
    // x(k) = 2^k from x(0) = 1: 2^40 ≈ 1.1e12 stays finite but passes 1e6 times the data's scale.
    let data = Dataset::new(
        vec![
            Trajectory::new(DMatrix::from_element(1, 41, 1.0), DMatrix::zeros(1, 40)).unwrap(),
            Trajectory::new(DMatrix::zeros(1, 41), DMatrix::zeros(1, 40)).unwrap(),
        ],
        0.1,
        0.0,
    )
    .unwrap();
    let loss = prediction_loss(&scalar_model(2.0, 40), &data.view()).unwrap();
    assert_eq!(loss.per_trajectory[0], f64::INFINITY);
    assert_eq!(loss.per_trajectory[1], 0.0);
    assert_eq!(loss.diverged, 1);
    // Growth to 2^15 ≈ 3.3e4 is within the bound: a finite loss.
    let short = Dataset::new(
        vec![Trajectory::new(DMatrix::from_element(1, 16, 1.0), DMatrix::zeros(1, 15)).unwrap()],
        0.1,
        0.0,
    )
    .unwrap();
    let loss = prediction_loss(&scalar_model(2.0, 15), &short.view()).unwrap();
    assert!(loss.mean.is_finite() && loss.mean > 1e3, "{}", loss.mean);
}

#[test]
fn a_closed_loop_beyond_the_bound_is_diverged() {
    // The controller is designed for a stable plant and run on one that doubles every step.
    let n = 60;
    let weights = LqrWeights::new(
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_element(1, 1, 1e6),
        DMatrix::from_element(1, 1, 1.0),
    )
    .unwrap();
    let reference = DMatrix::zeros(1, n + 1);
    let lqr = design(&scalar_model(0.5, n), &weights, &reference).unwrap();
    let truth = scalar_model(2.0, n);
    let run = simulate(&lqr, &truth, &[1.0]).unwrap();
    assert!(
        run.x.iter().all(|v| v.is_finite()),
        "the run itself stays finite"
    );
    let errors = run.abs_error(&reference, 0).unwrap();
    let first = errors.iter().position(|e| e.is_infinite()).unwrap();
    assert!(run.x[(0, first)].abs() > DIVERGENCE_FACTOR);
    assert!(run.x[(0, first - 1)].abs() <= DIVERGENCE_FACTOR);
    assert_eq!(TrackingStats::from_errors(&errors).rmse, f64::INFINITY);
}
