//! The paper's closed loop: four runs on the true plant with the controller designed, and the
//! whole `track` (design, four runs in parallel, statistics).

use divan::Bencher;
use ltvkit::control::design;
use ltvkit_paper::config::{ControlConfig, PlantConfig};
use ltvkit_paper::plant::{Plant, Scenario};
use ltvkit_paper::tracking::{reference as tracking_reference, run, track, weights};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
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
