//! Dataset generation: split layout, noise model and bitwise determinism.

use ltvkit::Dataset;
use ltvkit_bench::config::Config;
use ltvkit_bench::experiment::{generate, generate_with, rng_for, stream, Split};
use ltvkit_bench::plant::{Plant, Scenario};
use rand::RngCore;

fn bits(d: &Dataset) -> Vec<u64> {
    d.trajectories()
        .iter()
        .flat_map(|t| t.x().iter().chain(t.u().iter()).map(|v| v.to_bits()))
        .collect()
}

#[test]
fn same_seed_gives_bitwise_identical_datasets_for_any_thread_count() {
    let config = Config::default();
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    for scenario in Scenario::ALL {
        for split in [Split::Train, Split::Validation] {
            let a = generate(&config, scenario, split).unwrap();
            let b = generate(&config, scenario, split).unwrap();
            let one = pool(1).install(|| generate(&config, scenario, split).unwrap());
            let two = pool(2).install(|| generate(&config, scenario, split).unwrap());
            let reference = bits(&a);
            assert_eq!(reference, bits(&b), "{scenario} {split}: two runs");
            assert_eq!(reference, bits(&one), "{scenario} {split}: 1 thread");
            assert_eq!(reference, bits(&two), "{scenario} {split}: 2 threads");
            let free: Vec<bool> = a.trajectories().iter().map(|t| t.is_free()).collect();
            assert_eq!(
                free,
                two.trajectories()
                    .iter()
                    .map(|t| t.is_free())
                    .collect::<Vec<_>>()
            );
        }
    }
}

#[test]
fn a_different_seed_gives_different_data() {
    let config = Config::default();
    let a = generate_with(&config, Scenario::Ltv, Split::Train, 1, Some(2), None).unwrap();
    let b = generate_with(&config, Scenario::Ltv, Split::Train, 2, Some(2), None).unwrap();
    assert_ne!(bits(&a), bits(&b));
}

#[test]
fn every_trajectory_split_scenario_and_purpose_has_its_own_stream() {
    let mut seen = std::collections::HashSet::new();
    for scenario in Scenario::ALL {
        for split in Split::ALL {
            for l in 0..50 {
                for s in [
                    stream::INITIAL_STATE,
                    stream::EXCITATION,
                    stream::PLANT,
                    stream::MEASUREMENT,
                ] {
                    let mut r = rng_for(42, scenario, split, l, s);
                    assert!(seen.insert((r.next_u64(), r.next_u64())));
                }
            }
        }
    }
}

#[test]
fn trajectories_draw_different_noise_excitation_and_initial_states() {
    let config = Config::default();
    let train = generate(&config, Scenario::Nld, Split::Train).unwrap();
    let quiet = Config {
        splits: ltvkit_bench::config::SplitsConfig {
            train: ltvkit_bench::config::SplitConfig {
                measurement_noise_std: 0.0,
                ..config.splits.train.clone()
            },
            ..config.splits.clone()
        },
        ..config.clone()
    };
    let clean = generate(&quiet, Scenario::Nld, Split::Train).unwrap();
    let noise = |l: usize| train.trajectories()[l].x() - clean.trajectories()[l].x();
    let (n0, n1) = (noise(0), noise(1));
    assert_ne!(n0, n1);
    assert_ne!(train.trajectories()[0].u(), train.trajectories()[1].u());
    assert_ne!(
        clean.trajectories()[0].x().column(0),
        clean.trajectories()[1].x().column(0)
    );
    // The noise stream is independent of the others: same inputs with or without noise.
    for (a, b) in train.trajectories().iter().zip(clean.trajectories()) {
        assert_eq!(a.u(), b.u());
    }
}

#[test]
fn measurement_noise_is_added_to_the_recorded_states_only() {
    let config = Config::default();
    let sigma = config.splits.train.measurement_noise_std;
    let mut quiet = config.clone();
    quiet.splits.train.measurement_noise_std = 0.0;
    for scenario in [Scenario::Ltv, Scenario::Nld, Scenario::Reconfig] {
        let noisy = generate(&config, scenario, Split::Train).unwrap();
        let clean = generate(&quiet, scenario, Split::Train).unwrap();
        let diffs: Vec<f64> = noisy
            .trajectories()
            .iter()
            .zip(clean.trajectories())
            .flat_map(|(a, b)| (a.x() - b.x()).iter().copied().collect::<Vec<_>>())
            .collect();
        let n = diffs.len() as f64;
        let mean = diffs.iter().sum::<f64>() / n;
        let std = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt();
        // If noise were fed back into the simulation the difference would grow far beyond it.
        let max = diffs.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        assert!(mean.abs() < 3e-5, "{scenario}: mean {mean}");
        assert!((std / sigma - 1.0).abs() < 0.02, "{scenario}: std {std}");
        assert!(max < 7.0 * sigma, "{scenario}: max {max}");
    }
}

#[test]
fn clean_splits_are_the_true_plant_simulation_of_the_recorded_inputs() {
    // Validation data are noise-free: re-simulating from x(0) with the recorded u and the
    // plant's own disturbance stream reproduces every state bitwise.
    let config = Config::default();
    for scenario in Scenario::ALL {
        let data = generate(&config, scenario, Split::Validation).unwrap();
        let plant = Plant::new(scenario, &config.plant).unwrap();
        for (l, t) in data.trajectories().iter().enumerate() {
            let x0 = [t.x()[(0, 0)], t.x()[(1, 0)]];
            let u: Vec<f64> = t.u().iter().copied().collect();
            let mut rng = rng_for(config.seed, scenario, Split::Validation, l, stream::PLANT);
            let states = plant.simulate(x0, &u, &mut rng);
            for (k, s) in states.iter().enumerate() {
                assert_eq!(
                    [t.x()[(0, k)], t.x()[(1, k)]],
                    *s,
                    "{scenario} traj {l} step {k}"
                );
            }
        }
    }
}

#[test]
fn recorded_inputs_are_the_unsaturated_commands() {
    let mut config = Config::default();
    config.excitation.amplitude = 20.0;
    let data = generate(&config, Scenario::Nl, Split::Test).unwrap();
    let limit = config.plant.saturation;
    let above = data
        .forced()
        .iter()
        .flat_map(|t| t.u().iter())
        .filter(|u| u.abs() > limit)
        .count();
    assert!(above > 100, "{above}");
}

#[test]
fn splits_have_forced_runs_first_then_free_responses() {
    let config = Config::default();
    for split in Split::ALL {
        let sc = split.config(&config.splits);
        let data = generate(&config, Scenario::Ltv, split).unwrap();
        assert_eq!(data.len(), sc.forced + sc.free, "{split}");
        assert_eq!(data.dt(), config.plant.dt);
        assert_eq!(data.t0(), 0.0);
        for (l, t) in data.trajectories().iter().enumerate() {
            assert_eq!(t.len(), 1000);
            assert_eq!(t.n_states(), 2);
            assert_eq!(t.n_inputs(), 1);
            let free = l >= sc.forced;
            assert_eq!(t.is_free(), free, "{split} trajectory {l}");
            if free {
                assert!(t.u().iter().all(|&u| u == 0.0));
                // x0 ~ U(-2, 2) per state, up to measurement noise.
                let bound = sc.free_x0_range + 6.0 * sc.measurement_noise_std;
                assert!(t.x().column(0).iter().all(|v| v.abs() <= bound));
            } else {
                assert!(t.u().iter().any(|&u| u != 0.0));
            }
        }
    }
}

#[test]
fn ensemble_forced_runs_start_at_rest_and_free_runs_spread_over_the_range() {
    let mut config = Config::default();
    config.splits.ensemble.measurement_noise_std = 0.0;
    let data = generate(&config, Scenario::Ltv, Split::Ensemble).unwrap();
    let forced = data.forced();
    assert_eq!(forced.len(), 40);
    assert!(forced
        .iter()
        .all(|t| t.x()[(0, 0)] == 0.0 && t.x()[(1, 0)] == 0.0));
    let x0: Vec<f64> = data
        .free()
        .iter()
        .flat_map(|t| t.x().column(0).iter().copied().collect::<Vec<_>>())
        .collect();
    assert_eq!(x0.len(), 80);
    assert!(x0.iter().all(|v| v.abs() <= 2.0));
    assert!(x0.iter().any(|&v| v > 1.0) && x0.iter().any(|&v| v < -1.0));
}

#[test]
fn forced_initial_states_have_the_configured_spread() {
    let config = Config::default();
    let data = generate_with(&config, Scenario::Ltv, Split::Test, 9, Some(400), Some(0)).unwrap();
    let x0: Vec<f64> = data
        .trajectories()
        .iter()
        .flat_map(|t| [t.x()[(0, 0)], t.x()[(1, 0)]])
        .collect();
    let std = (x0.iter().map(|v| v * v).sum::<f64>() / x0.len() as f64).sqrt();
    assert!((std - 0.5).abs() < 0.05, "{std}");
}

#[test]
fn count_overrides_and_trajectory_independence_of_counts() {
    let config = Config::default();
    let small = generate_with(
        &config,
        Scenario::Nld,
        Split::Validation,
        5,
        Some(3),
        Some(1),
    )
    .unwrap();
    assert_eq!(small.len(), 4);
    assert!(small.trajectories()[3].is_free() && !small.trajectories()[2].is_free());
    // A forced run's data depends only on its own index, not on how many runs there are.
    let big = generate_with(
        &config,
        Scenario::Nld,
        Split::Validation,
        5,
        Some(6),
        Some(0),
    )
    .unwrap();
    for l in 0..3 {
        assert_eq!(small.trajectories()[l], big.trajectories()[l]);
    }
    let err = generate_with(&config, Scenario::Ltv, Split::Test, 5, Some(0), Some(0)).unwrap_err();
    assert!(
        err.to_string().contains("split test has no trajectories"),
        "{err}"
    );
}

#[test]
fn invalid_configurations_are_rejected_by_name() {
    let mut config = Config::default();
    config.splits.validation.measurement_noise_std = -1.0;
    let err = generate(&config, Scenario::Ltv, Split::Validation)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("splits.validation.measurement_noise_std"),
        "{err}"
    );

    let mut config = Config::default();
    config.excitation.noise_std = f64::NAN;
    let err = generate(&config, Scenario::Ltv, Split::Train)
        .unwrap_err()
        .to_string();
    assert!(err.contains("excitation.noise_std"), "{err}");

    let mut config = Config::default();
    config.plant.frame_length = 1.234567;
    let err = generate(&config, Scenario::InstReconfig, Split::Train)
        .unwrap_err()
        .to_string();
    assert!(err.contains("frame_length"), "{err}");
}

#[test]
fn split_names_round_trip() {
    for s in Split::ALL {
        assert_eq!(s.name().parse::<Split>().unwrap(), s);
        assert_eq!(s.to_string(), s.name());
    }
    let err = "training".parse::<Split>().unwrap_err().to_string();
    assert!(err.contains("train, validation, test, ensemble"), "{err}");
}
