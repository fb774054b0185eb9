//! Open-loop rollouts, the inner loop of every validation score during tuning: the study's
//! shape (p = 2, q = 1, N = 1000) and a larger one (p = 6, q = 3); one rollout alone, and the
//! validation score of 40 trajectories (`prediction_loss`, rollouts side by side).
//!
//! Run: `cargo bench -p ltvkit --bench rollout`.

use divan::Bencher;
use ltvkit::metrics::prediction_loss;
use ltvkit::{Dataset, LtvModel, Trajectory};
use nalgebra::DMatrix;

fn main() {
    divan::main();
}

/// A stable, slowly varying model of `n` steps.
fn model(p: usize, q: usize, n: usize) -> LtvModel {
    let a = (0..n)
        .map(|k| {
            DMatrix::from_fn(p, p, |i, j| {
                0.9 * f64::from(u8::from(i == j)) + 0.01 * ((i + 2 * j + k) as f64).sin()
            })
        })
        .collect();
    let b = (0..n)
        .map(|k| DMatrix::from_fn(p, q, |i, j| 0.1 * ((i + j + k) as f64).cos()))
        .collect();
    LtvModel::new(a, b, 0.01).unwrap()
}

#[divan::bench(args = [(2, 1), (6, 3)])]
fn rollout_n1000(bencher: Bencher, (p, q): (usize, usize)) {
    let n = 1000;
    let model = model(p, q, n);
    let u = DMatrix::from_fn(q, n, |i, k| ((i + k) as f64 * 0.1).sin());
    let x0 = DMatrix::from_element(p, 1, 0.5);
    bencher.bench(|| model.rollout(x0.column(0), &u).unwrap());
}

/// 40 recorded trajectories of 1000 steps (the model's own rollouts, offset), scored.
#[divan::bench(args = [(2, 1), (6, 3)])]
fn prediction_loss_40_runs(bencher: Bencher, (p, q): (usize, usize)) {
    let n = 1000;
    let model = model(p, q, n);
    let runs = (0..40)
        .map(|l| {
            let u = DMatrix::from_fn(q, n, |i, k| ((i + k + l) as f64 * 0.1).sin());
            let x0 = DMatrix::from_element(p, 1, 0.5 + 0.01 * l as f64);
            let x = model.rollout(x0.column(0), &u).unwrap().add_scalar(1e-3);
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    let data = Dataset::new(runs, 0.01, 0.0).unwrap();
    bencher.bench(|| prediction_loss(&model, &data.view()).unwrap());
}
