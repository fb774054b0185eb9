//! The paper's closed loop: four runs on the true plant with the controller designed, one after
//! the other and side by side, and the whole `track` (design, the four runs, statistics).

use divan::Bencher;
use ltvkit::control::{design, Lqr};
use ltvkit_bench::config::{ControlConfig, PlantConfig};
use ltvkit_bench::plant::{Plant, Scenario};
use ltvkit_bench::tracking::{reference as tracking_reference, run, run_lanes, track, weights};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

/// The plant, the default control configuration, the reference and the designed controller.
fn designed(scenario: Scenario) -> (Plant, ControlConfig, DMatrix<f64>, Lqr) {
    let plant = Plant::new(scenario, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    let r = tracking_reference(&config, plant.dt(), model.horizon());
    let lqr = design(&model, &weights(&config, 1).unwrap(), &r).unwrap();
    (plant, config, r, lqr)
}

/// Four closed-loop runs (the default initial conditions) on the true plant, one after the
/// other, with the controller already designed; target <= 5 ms.
#[divan::bench(args = [Scenario::Ltv, Scenario::Nld])]
fn closed_loop_four_initial_conditions(bencher: Bencher, scenario: Scenario) {
    let (plant, config, r, lqr) = designed(scenario);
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

/// The same four runs side by side ([`run_lanes`], one group of lanes).
#[divan::bench(args = [Scenario::Ltv, Scenario::Nld])]
fn closed_loop_four_side_by_side(bencher: Bencher, scenario: Scenario) {
    let (plant, config, r, lqr) = designed(scenario);
    bencher.bench_local(|| {
        let mut rngs: Vec<ChaCha8Rng> = (0..config.initial_conditions.len())
            .map(|_| ChaCha8Rng::seed_from_u64(1))
            .collect();
        run_lanes(&plant, &lqr, &r, &config.initial_conditions, &mut rngs).unwrap()
    });
}

/// The whole `track`: LQR design plus the four runs side by side and the statistics.
#[divan::bench(args = [Scenario::Ltv, Scenario::Nld])]
fn track_design_and_four_runs(bencher: Bencher, scenario: Scenario) {
    let plant = Plant::new(scenario, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    bencher.bench_local(|| track(&plant, &model, &config, 1).unwrap());
}
