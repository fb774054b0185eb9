//! LQR design (N = 1000, p = 2, q = 1; target <= 100 µs) and closed-loop tracking runs.

use divan::Bencher;
use ltvkit::control::{design, design_with, Lqr, LqrWorkspace};
use ltvkit::paper::config::{ControlConfig, PlantConfig};
use ltvkit::paper::plant::{Plant, Scenario};
use ltvkit::paper::tracking::{reference as tracking_reference, run, track, weights};
use ltvkit::LtvModel;
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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

#[divan::bench]
fn design_allocating(bencher: Bencher) {
    let (m, r) = (model(), reference());
    let w = weights(&ControlConfig::default(), 1).unwrap();
    bencher.bench(|| design(&m, &w, &r).unwrap());
}

#[divan::bench]
fn design_into_workspace(bencher: Bencher) {
    let (m, r) = (model(), reference());
    let w = weights(&ControlConfig::default(), 1).unwrap();
    let mut ws = LqrWorkspace::new(2, 1);
    let mut out = Lqr::zeros(2, 1, STEPS);
    bencher.bench_local(|| design_with(&m, &w, &r, &mut ws, &mut out).unwrap());
}

/// Four closed-loop runs (the default initial conditions) on the true plant, sequentially, with
/// the controller already designed; target <= 5 ms.
#[divan::bench(args = [Scenario::Ltv, Scenario::Nld])]
fn closed_loop_four_initial_conditions(bencher: Bencher, scenario: Scenario) {
    let plant = Plant::new(scenario, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    let r = tracking_reference(&config, plant.dt(), model.horizon());
    let lqr = design(&model, &weights(&config, 1).unwrap(), &r).unwrap();
    bencher.bench_local(|| {
        config
            .initial_conditions
            .iter()
            .map(|&x0| {
                let mut rng = ChaCha8Rng::seed_from_u64(1);
                run(&plant, &lqr, &r, x0, &mut rng).unwrap()
            })
            .collect::<Vec<_>>()
    });
}

/// The whole `track`: LQR design plus four runs in parallel and the statistics.
#[divan::bench(args = [Scenario::Ltv, Scenario::Nld])]
fn track_design_and_four_runs(bencher: Bencher, scenario: Scenario) {
    let plant = Plant::new(scenario, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    bencher.bench_local(|| track(&plant, &model, &config, 1).unwrap());
}
