//! TVERA and TVOKID/TVERA on an ensemble of 80 runs (40 forced, 40 free), N = 1000 steps,
//! p = q = o = 10, order 2: a damped oscillator with time-varying stiffness and damping and
//! 1e-3 measurement noise, like the `ltv` scenario's ensemble. Targets: TVERA <= 100 ms,
//! TVOKID+TVERA <= 200 ms.

use divan::Bencher;
use ltvkit::identify::tvera::TveraParams;
use ltvkit::identify::tvokid::TvokidParams;
use ltvkit::prelude::*;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn main() {
    divan::main();
}

/// p = q = 10 (the sizes of the module header), order from the data (2).
fn tvera_params() -> TveraParams {
    TveraParams {
        future_steps: 10,
        past_steps: 10,
        ..TveraParams::default()
    }
}

/// p = q = o = 10, order from the data (2).
fn tvokid_params() -> TvokidParams {
    TvokidParams {
        future_steps: 10,
        past_steps: 10,
        observer_order: 10,
        ..TvokidParams::default()
    }
}

fn oscillator(horizon: usize) -> LtvModel {
    let dt = 0.01;
    let (a, b) = (0..horizon)
        .map(|k| {
            let t = k as f64 * dt;
            let stiffness = 2.0 * (0.75 * t + std::f64::consts::FRAC_PI_4).cos().powi(2) + 0.5;
            let damping = 0.5 * (1.5 + (0.5 * t).cos());
            (
                DMatrix::from_row_slice(2, 2, &[1.0, dt, -stiffness * dt, 1.0 - damping * dt]),
                DMatrix::from_row_slice(2, 1, &[0.0, dt]),
            )
        })
        .unzip();
    LtvModel::new(a, b, dt).unwrap()
}

fn ensemble(forced: usize, free: usize, horizon: usize) -> Dataset {
    let model = oscillator(horizon);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut normal = |rows: usize, cols: usize, scale: f64| {
        DMatrix::from_fn(rows, cols, |_, _| {
            scale * rng.sample::<f64, _>(StandardNormal)
        })
    };
    let runs = (0..forced + free)
        .map(|l| {
            let is_free = l >= forced;
            let (x0, u) = if is_free {
                (normal(2, 1, 1.0), DMatrix::zeros(1, horizon))
            } else {
                (DMatrix::zeros(2, 1), normal(1, horizon, 4.0))
            };
            let x = model.rollout(x0.column(0), &u).unwrap() + normal(2, horizon + 1, 1e-3);
            Trajectory::new(x, u).unwrap().with_free(is_free)
        })
        .collect();
    Dataset::new(runs, model.dt(), 0.0).unwrap()
}

#[divan::bench(sample_count = 10)]
fn tvera_80_runs_n1000(bencher: Bencher) {
    let data = ensemble(40, 40, 1000);
    let data = data.view();
    let tvera = tvera_params().check().unwrap();
    bencher.bench(|| tvera.fit(divan::black_box(&data)).unwrap());
}

#[divan::bench(sample_count = 10)]
fn tvokid_tvera_80_runs_n1000(bencher: Bencher) {
    let data = ensemble(40, 40, 1000);
    let data = data.view();
    let tvokid = tvokid_params().check().unwrap();
    bencher.bench(|| tvokid.fit(divan::black_box(&data)).unwrap());
}

#[divan::bench(sample_count = 10)]
fn direct_markov_only(bencher: Bencher) {
    let data = ensemble(40, 40, 1000);
    let data = data.view();
    let tvera = tvera_params().check().unwrap();
    bencher.bench(|| tvera.markov_parameters(divan::black_box(&data)).unwrap());
}

#[divan::bench(sample_count = 10)]
fn tvokid_markov_only(bencher: Bencher) {
    let data = ensemble(40, 40, 1000);
    let data = data.view();
    let tvokid = tvokid_params().check().unwrap();
    bencher.bench(|| tvokid.markov_parameters(divan::black_box(&data)).unwrap());
}
