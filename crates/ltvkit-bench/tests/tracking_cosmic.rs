//! The tuned COSMIC model against the linearization in closed loop (paper Table 2): tune λ on
//! the validation split, design the LQR on the chosen model, track on the true plant.

use ltvkit::identify::cosmic::{CosmicDiagnostics, CosmicParams, Lambda};
use ltvkit::identify::{Cosmic, Method};
use ltvkit::metrics::TrackingStats;
use ltvkit::tune::{tune, Tuned};
use ltvkit_bench::config::Config;
use ltvkit_bench::experiment::{generate, Split};
use ltvkit_bench::plant::{Plant, Scenario};
use ltvkit_bench::tracking::{track, Tracking};

fn tuned_cosmic(config: &Config, scenario: Scenario) -> Tuned<CosmicParams, CosmicDiagnostics> {
    let train = generate(config, scenario, Split::Train).unwrap();
    let validation = generate(config, scenario, Split::Validation).unwrap();
    let grid = Cosmic::grid(&CosmicParams::default(), &config.tuning.cosmic());
    tune::<Cosmic>(&grid, &train.view(), &validation.view()).unwrap()
}

fn compare(scenario: Scenario) -> (f64, Tracking, Tracking, Tracking) {
    let config = Config::default();
    let plant = Plant::new(scenario, &config.plant).unwrap();
    let tuned = tuned_cosmic(&config, scenario);
    let cosmic = track(&plant, &tuned.fit().model, &config.control, config.seed).unwrap();
    let linear = track(
        &plant,
        &plant.linearization().unwrap(),
        &config.control,
        config.seed,
    )
    .unwrap();
    let lti = track(
        &plant,
        &plant.nominal_lti().unwrap(),
        &config.control,
        config.seed,
    )
    .unwrap();
    let Lambda::Scalar(lambda) = tuned.params().lambda else {
        unreachable!("the grid is scalar")
    };
    (lambda, cosmic, linear, lti)
}

fn line(name: &str, s: &TrackingStats) -> String {
    format!(
        "{name:<14} mean |e| {:.4e}  std {:.4e}  RMSE {:.4e}",
        s.mean, s.std, s.rmse
    )
}

#[test]
fn tuned_cosmic_tracks_the_ltv_plant_within_twice_the_linearization() {
    let (lambda, cosmic, linear, lti) = compare(Scenario::Ltv);
    eprintln!("ltv, COSMIC λ = {lambda:e}");
    eprintln!("{}", line("COSMIC", &cosmic.stats));
    eprintln!("{}", line("Linearization", &linear.stats));
    eprintln!("{}", line("LTI", &lti.stats));
    assert!(cosmic.stats.mean <= 2.0 * linear.stats.mean, "mean");
    assert!(cosmic.stats.rmse <= 2.0 * linear.stats.rmse, "RMSE");
}
