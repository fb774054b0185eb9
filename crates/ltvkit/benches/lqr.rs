//! LQR design (N = 1000, p = 2, q = 1; target <= 100 µs). The closed loop on the paper's plants
//! is benchmarked in the `ltvkit-bench` crate (`benches/tracking.rs`).

use divan::Bencher;
use ltvkit::control::{design, design_with, Lqr, LqrWeights, LqrWorkspace};
use ltvkit::LtvModel;
use nalgebra::DMatrix;

fn main() {
    divan::main();
}

const STEPS: usize = 1000;

/// A slowly varying spring-mass-damper-like model (first-order discretization, dt = 0.01).
fn model() -> LtvModel {
    let dt = 0.01;
    let (a, b): (Vec<_>, Vec<_>) = (0..STEPS)
        .map(|k| {
            let spring = 2.0 * (1.0 + 0.2 * (0.5 * k as f64 * dt).sin());
            (
                DMatrix::from_row_slice(2, 2, &[1.0, dt, -spring * dt, 1.0 - 0.5 * dt]),
                DMatrix::from_row_slice(2, 1, &[0.5 * dt * dt, dt]),
            )
        })
        .unzip();
    LtvModel::new(a, b, dt).unwrap()
}

fn reference() -> DMatrix<f64> {
    DMatrix::from_fn(2, STEPS + 1, |i, k| {
        let t = k as f64 * 0.01;
        if i == 0 {
            2.0 * (0.6 * t).sin()
        } else {
            1.2 * (0.6 * t).cos()
        }
    })
}

/// The paper's weights: `Q = H = diag(1, 0.1)`, `R = 1e-3`.
fn weights() -> LqrWeights {
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[1.0, 0.1]));
    LqrWeights::new(q.clone(), DMatrix::from_element(1, 1, 1e-3), q).unwrap()
}

#[divan::bench]
fn design_allocating(bencher: Bencher) {
    let (m, r) = (model(), reference());
    let w = weights();
    bencher.bench(|| design(&m, &w, &r).unwrap());
}

#[divan::bench]
fn design_into_workspace(bencher: Bencher) {
    let (m, r) = (model(), reference());
    let w = weights();
    let mut ws = LqrWorkspace::new(2, 1);
    let mut out = Lqr::zeros(2, 1, STEPS);
    bencher.bench_local(|| design_with(&m, &w, &r, &mut ws, &mut out).unwrap());
}
