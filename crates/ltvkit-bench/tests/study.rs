//! The study pipeline on a short horizon: every scenario gets every model, the numbers it
//! reports agree with recomputing them from the parts, and a failing method is recorded rather
//! than aborting the study.

use ltvkit::identify::{Cosmic, Method, StepStatistics};
use ltvkit::metrics::prediction_loss;
use ltvkit::progress::NoProgress;
use ltvkit_bench::config::Config;
use ltvkit_bench::experiment::{generate, Split};
use ltvkit_bench::plant::Scenario;
use ltvkit_bench::study::{quick_config, run_study, ModelId, StudyResults};

fn short_config() -> Config {
    let mut c = quick_config(&Config::default());
    c.plant.horizon = 4.0;
    c
}

fn run(config: &Config) -> StudyResults {
    run_study(config, true, &NoProgress).expect("study runs")
}

#[test]
fn every_scenario_has_every_model_and_the_cosmic_row_is_reproducible() {
    let config = short_config();
    let results = run(&config);
    assert_eq!(results.scenarios.len(), Scenario::ALL.len());
    for s in &results.scenarios {
        let found: Vec<ModelId> = s.models.iter().map(|m| m.model).collect();
        assert_eq!(found, ModelId::ALL, "{:?}", s.scenario);
        assert_eq!(s.time.len(), 401);
        assert_eq!(s.reference.len(), 401);
        assert_eq!(s.cosmic_sweep.len(), config.tuning.cosmic_lambda.points);
    }
    assert!(results.timings.iter().any(|t| t.stage == "COSMIC"));

    // Recompute the LTV COSMIC row from its parts: tuned on validation, scored on test.
    let ltv = &results.scenarios[0];
    let row = &ltv.models[0];
    let train = generate(&config, Scenario::Ltv, Split::Train).unwrap();
    let validation = generate(&config, Scenario::Ltv, Split::Validation).unwrap();
    let test = generate(&config, Scenario::Ltv, Split::Test).unwrap();
    let stats = StepStatistics::from_view(&train.view()).unwrap();
    let best = config
        .tuning
        .cosmic_lambda
        .values()
        .into_iter()
        .map(|l| {
            let m = Cosmic::new(l)
                .unwrap()
                .fit_statistics(&stats, train.dt())
                .unwrap()
                .model;
            (prediction_loss(&m, &validation.view()).unwrap().mean, m)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap()
        .1;
    let expected = prediction_loss(&best, &test.view()).unwrap();
    assert_eq!(row.test_loss.as_ref().unwrap().mean, expected.mean);
    for (point, sweep) in row.tuning.iter().zip(&ltv.cosmic_sweep) {
        assert_eq!(point.validation_loss, sweep.validation_loss);
        let recomposed = sweep.data_fidelity + sweep.lambda * sweep.regularizer;
        assert!((recomposed - sweep.total).abs() <= 1e-12 * sweep.total.abs().max(1e-300));
    }
    assert!(row.tracking.unwrap().rmse.is_finite());
}

#[test]
fn a_method_that_cannot_fit_is_recorded_not_fatal() {
    let mut config = short_config();
    // Too few forced ensemble runs for any TVERA grid point.
    config.splits.ensemble.forced = 2;
    let results = run(&config);
    for s in &results.scenarios {
        let tvera = s.models.iter().find(|m| m.model == ModelId::Tvera).unwrap();
        assert!(tvera.test_loss.is_none());
        let reason = tvera.failure.as_deref().unwrap();
        assert!(reason.contains("forced runs"), "{reason}");
        let cosmic = s
            .models
            .iter()
            .find(|m| m.model == ModelId::Cosmic)
            .unwrap();
        assert!(cosmic.test_loss.is_some());
    }
}
