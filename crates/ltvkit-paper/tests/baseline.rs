//! The model-based baselines over the steps of a dataset.

use ltvkit::{Dataset, Trajectory};
use ltvkit_paper::baseline::{baseline, Baseline, BaselineKind};
use ltvkit_paper::config::Config;
use ltvkit_paper::experiment::{generate, Split};
use ltvkit_paper::plant::{Plant, Scenario};
use nalgebra::DMatrix;

#[test]
fn the_baseline_over_the_data_steps_is_the_plant_baseline() {
    let config = Config::default();
    for scenario in Scenario::ALL {
        let plant = Plant::new(scenario, &config.plant).unwrap();
        let data = generate(&config, scenario, Split::Validation).unwrap();
        for kind in BaselineKind::ALL {
            let id = Baseline::new(plant.clone(), kind);
            assert_eq!(id.kind(), kind);
            assert_eq!(id.fit(&data).unwrap(), baseline(&plant, kind).unwrap());
        }
    }
}

#[test]
fn data_starting_later_get_the_matching_slice() {
    let config = Config::default();
    let plant = Plant::new(Scenario::Reconfig, &config.plant).unwrap();
    let traj = Trajectory::new(DMatrix::zeros(2, 101), DMatrix::zeros(1, 100)).unwrap();
    let data = Dataset::new(vec![traj], config.plant.dt, 3.0).unwrap();
    let model = Baseline::new(plant.clone(), BaselineKind::Linearization)
        .fit(&data)
        .unwrap();
    let full = plant.linearization().unwrap();
    assert_eq!(model.horizon(), 100);
    for k in 0..100 {
        assert_eq!(model.a(k), full.a(300 + k));
        assert_eq!(model.b(k), full.b(300 + k));
    }
}

#[test]
fn foreign_data_are_rejected_by_name() {
    let config = Config::default();
    let plant = Plant::new(Scenario::Ltv, &config.plant).unwrap();
    let id = Baseline::new(plant, BaselineKind::NominalLti);
    let traj = |p, n| Trajectory::new(DMatrix::zeros(p, n + 1), DMatrix::zeros(1, n)).unwrap();

    let err = id
        .fit(&Dataset::new(vec![traj(3, 10)], 0.01, 0.0).unwrap())
        .unwrap_err();
    assert!(err.to_string().contains("states, inputs"), "{err}");
    let err = id
        .fit(&Dataset::new(vec![traj(2, 10)], 0.02, 0.0).unwrap())
        .unwrap_err();
    assert!(err.to_string().contains("dt"), "{err}");
    let err = id
        .fit(&Dataset::new(vec![traj(2, 10)], 0.01, 0.005).unwrap())
        .unwrap_err();
    assert!(err.to_string().contains("t0"), "{err}");
    let err = id
        .fit(&Dataset::new(vec![traj(2, 10)], 0.01, 9.95).unwrap())
        .unwrap_err();
    assert!(
        err.to_string().contains("plant horizon has 1000 steps"),
        "{err}"
    );
}
