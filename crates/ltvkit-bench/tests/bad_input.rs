//! Absurd sizes in a configuration are errors naming the setting, never an allocation abort, a
//! capacity-overflow panic or an integer overflow.

use ltvkit::tune::{LogGrid, MAX_GRID_POINTS};
use ltvkit_bench::config::{Config, MAX_PLANT_NODES};
use ltvkit_bench::experiment::{generate_with, Split, MAX_DATASET_VALUES};
use ltvkit_bench::plant::{Plant, Scenario};

fn message<T: std::fmt::Debug>(r: ltvkit::Result<T>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn plant_sizes_beyond_the_node_budget_are_config_errors() {
    let mut tiny_dt = Config::default().plant;
    tiny_dt.dt = 1e-300;
    let err = message(Plant::new(Scenario::Ltv, &tiny_dt));
    assert!(
        err.contains("plant.horizon") && err.contains("too many"),
        "{err}"
    );

    let mut long = Config::default().plant;
    long.horizon = 1e7;
    let err = message(Plant::new(Scenario::Nl, &long));
    assert!(
        err.contains("1000000000 steps") && err.contains(&MAX_PLANT_NODES.to_string()),
        "{err}"
    );

    let mut substeps = Config::default().plant;
    substeps.substeps = usize::MAX;
    let err = message(Plant::new(Scenario::Reconfig, &substeps));
    assert!(err.contains("plant.substeps"), "{err}");

    // Just inside the budget still builds: 1000 steps of (2 * 16 000 + 1) nodes.
    let mut inside = Config::default().plant;
    inside.substeps = MAX_PLANT_NODES / 1000 / 2 - 1;
    assert!(Plant::new(Scenario::Ltv, &inside).is_ok());
}

#[test]
fn trajectory_counts_beyond_the_dataset_budget_are_errors() {
    let config = Config::default();
    for (forced, free) in [(usize::MAX, 0), (1, usize::MAX), (MAX_DATASET_VALUES, 0)] {
        let err = message(generate_with(
            &config,
            Scenario::Ltv,
            Split::Train,
            1,
            Some(forced),
            Some(free),
        ));
        assert!(
            err.contains("`trajectories`") && err.contains(&MAX_DATASET_VALUES.to_string()),
            "{err}"
        );
    }
}

#[test]
fn grid_validation_names_the_key() {
    let mut config = Config::default();
    config.tuning.tv_lambda.points = MAX_GRID_POINTS + 1;
    let err = message(config.validate());
    assert!(err.contains("tuning.tv_lambda.points"), "{err}");
    let nan = LogGrid {
        start: f64::NAN,
        stop: 1.0,
        points: 3,
    };
    let err = message(nan.validate("tuning.cosmic_lambda"));
    assert!(
        err.contains("tuning.cosmic_lambda") && err.contains("finite"),
        "{err}"
    );
}
