//! The study over seeds: each run is the single-seed study, the summary is the mean and the
//! t interval of the runs' own numbers.

use ltvkit::progress::NoProgress;
use ltvkit_bench::published;
use ltvkit_bench::study::{
    quick_config, run_seeds, run_study, summarize, ModelId, ModelKind, ScenarioResults,
};
use ltvkit_bench::Config;

#[test]
fn the_summary_is_the_mean_and_interval_of_the_single_seed_studies() {
    let mut config = quick_config(&Config::default());
    config.seed = 1;
    let runs = run_seeds(&config, true, 3, &NoProgress).unwrap();
    let seeds: Vec<u64> = runs.iter().map(|r| r.config.seed).collect();
    assert_eq!(seeds, [1, 2, 3]);
    assert_eq!(runs.len(), 3);
    let mut second = config.clone();
    second.seed = 2;
    let alone = run_study(&second, true, &NoProgress).unwrap();
    for (a, b) in runs[1].scenarios.iter().zip(&alone.scenarios) {
        for (x, y) in a.models.iter().zip(&b.models) {
            // Everything but the timings.
            assert_eq!(
                (&x.hyperparameters, &x.test_loss, &x.tracking, &x.residuals),
                (&y.hyperparameters, &y.test_loss, &y.tracking, &y.residuals)
            );
        }
    }

    let summary = summarize(&runs);
    assert_eq!(
        summary.len(),
        runs[0].scenarios.len() * runs[0].scenarios[0].models.len()
    );
    for (si, s) in runs[0].scenarios.iter().enumerate() {
        let mut per_seed_best = Vec::new();
        for (mi, m) in s.models.iter().enumerate() {
            let cell = summary
                .iter()
                .find(|c| c.scenario == s.scenario && c.model == m.model)
                .unwrap();
            let values: Vec<f64> = runs
                .iter()
                .filter_map(|r| {
                    r.scenarios[si].models[mi]
                        .test_loss
                        .as_ref()
                        .map(|l| l.mean)
                })
                .filter(|v| v.is_finite())
                .collect();
            assert_eq!(cell.test_loss.finite + cell.test_loss.missing, 3);
            assert_eq!(cell.test_loss.finite, values.len());
            if values.len() == 3 {
                let mean = values.iter().sum::<f64>() / 3.0;
                let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
                let got = cell.test_loss.mean.unwrap();
                assert!((got - mean).abs() <= 1e-12 * mean.abs(), "{got} vs {mean}");
                let half = cell.test_loss.half_width.unwrap();
                assert!((half - 4.303 * sd / 3f64.sqrt()).abs() <= 1e-12 * half.max(1e-300));
            }
            if m.model.kind() == ModelKind::Baseline {
                assert_eq!(cell.best_identified, 0);
            }
            per_seed_best.push(cell.best_identified);
        }
        // Every seed has a best identified model (ties may give it to several).
        assert!(per_seed_best.iter().sum::<usize>() >= 3, "{}", s.scenario);
    }

    // The claims, counted again from the runs' own numbers.
    let claims = published::claims(&runs);
    assert_eq!(claims.len(), 4);
    assert!(claims.iter().all(|c| c.of == 3));
    let loss = |s: &ScenarioResults, id: ModelId| {
        let m = s.models.iter().find(|m| m.model == id).unwrap();
        m.test_loss.as_ref().map_or(f64::INFINITY, |l| l.mean)
    };
    let cosmic_best = runs
        .iter()
        .filter(|r| {
            r.scenarios.iter().all(|s| {
                s.models
                    .iter()
                    .filter(|m| m.model.kind() == ModelKind::Identified)
                    .all(|m| loss(s, ModelId::Cosmic) <= loss(s, m.model))
            })
        })
        .count();
    assert_eq!(claims[0].holds, cosmic_best);
    let mean = |s: &ScenarioResults, id: ModelId| {
        s.models
            .iter()
            .find(|m| m.model == id)
            .unwrap()
            .tracking
            .unwrap()
            .mean
    };
    let collapse = runs
        .iter()
        .filter(|r| {
            r.scenarios
                .iter()
                .filter(|s| s.scenario.is_reconfiguring())
                .all(|s| mean(s, ModelId::NominalLti) >= 10.0 * mean(s, ModelId::Cosmic))
        })
        .count();
    assert_eq!(claims[3].holds, collapse);
}

#[test]
fn no_seeds_is_an_error() {
    let err = run_seeds(&Config::default(), true, 0, &NoProgress).unwrap_err();
    assert!(err.to_string().contains("no seeds"), "{err}");
}
