//! Dataset generation cost: every default split of every scenario, one plant step, and runs
//! simulated side by side.

use divan::{black_box, Bencher};
use ltvkit_bench::config::Config;
use ltvkit_bench::experiment::{generate, generate_on, Split};
use ltvkit_bench::plant::{Plant, Scenario, LANES};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

/// The whole study's data: 5 scenarios x 4 default splits (144 trajectories of 1000 steps each).
#[divan::bench(sample_count = 10)]
fn all_default_splits_of_all_scenarios() -> usize {
    let config = Config::default();
    let mut trajectories = 0;
    for scenario in Scenario::ALL {
        for split in Split::ALL {
            trajectories += generate(&config, scenario, split).unwrap().len();
        }
    }
    trajectories
}

/// One default split on a prebuilt plant, per scenario.
#[divan::bench(args = Scenario::ALL, sample_count = 20)]
fn train_split(bencher: Bencher, scenario: Scenario) {
    let config = Config::default();
    let plant = Plant::new(scenario, &config.plant).unwrap();
    bencher.bench(|| generate_on(&plant, &config, Split::Train, config.seed, None, None).unwrap());
}

/// Building a plant (schedule tabulated at every RK4 node of the horizon).
#[divan::bench(args = Scenario::ALL)]
fn plant_new(scenario: Scenario) -> Plant {
    Plant::new(scenario, &Config::default().plant).unwrap()
}

/// One sample period (10 RK4 substeps), per scenario.
#[divan::bench(args = Scenario::ALL)]
fn plant_step(bencher: Bencher, scenario: Scenario) {
    let plant = Plant::new(scenario, &Config::default().plant).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    bencher.bench_local(|| {
        plant.step(
            black_box(400),
            black_box([0.3, 0.1]),
            black_box(1.5),
            &mut rng,
        )
    });
}

/// [`LANES`] runs of 1000 sample periods side by side, per scenario (divide by `LANES` x 1000
/// for a run's step, against `plant_step`).
#[divan::bench(args = Scenario::ALL, sample_count = 20)]
fn simulate_lanes(bencher: Bencher, scenario: Scenario) {
    let plant = Plant::new(scenario, &Config::default().plant).unwrap();
    let u: Vec<Vec<f64>> = (0..LANES)
        .map(|i| {
            (0..plant.steps())
                .map(|k| ((k + i) as f64 * 0.01).sin())
                .collect()
        })
        .collect();
    let commands: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
    bencher.bench_local(|| {
        let mut rngs: Vec<ChaCha8Rng> = (0..LANES as u64).map(ChaCha8Rng::seed_from_u64).collect();
        plant
            .simulate_lanes(
                &[[0.3, 0.1]; LANES],
                &commands,
                &mut rngs.iter_mut().collect::<Vec<_>>(),
            )
            .unwrap()
    });
}

/// The L-LTV baseline: 1000 augmented-matrix exponentials.
#[divan::bench]
fn linearization(bencher: Bencher) {
    let plant = Plant::new(Scenario::Ltv, &Config::default().plant).unwrap();
    bencher.bench(|| plant.linearization().unwrap());
}
