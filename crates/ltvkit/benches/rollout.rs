//! Open-loop rollouts, the inner loop of every validation score during tuning: the study's
//! shape (p = 2, q = 1, N = 1000) and a larger one (p = 6, q = 3).
//!
//! Run: `cargo bench -p ltvkit --bench rollout`.

use divan::Bencher;
use ltvkit::LtvModel;
use nalgebra::DMatrix;

fn main() {
    divan::main();
}

#[divan::bench(args = [(2, 1), (6, 3)])]
fn rollout_n1000(bencher: Bencher, (p, q): (usize, usize)) {
    let n = 1000;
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
    let model = LtvModel::new(a, b, 0.01).unwrap();
    let u = DMatrix::from_fn(q, n, |i, k| ((i + k) as f64 * 0.1).sin());
    let x0 = DMatrix::from_element(p, 1, 0.5);
    bencher.bench(|| model.rollout(x0.column(0), &u).unwrap());
}
