//! The explaining experiments against what can be known without them: a jump-free
//! piecewise-constant plant is exactly its zero-order-hold linearization, the preset collapses
//! the time-invariant controller, the severity sweep's collapse comes with an unstable frame,
//! and TVERA's Markov error vanishes when nothing is left out of the regression window.

use ltvkit::control::TrackingLaw;
use ltvkit_bench::explain::jumps::ablation;
use ltvkit_bench::explain::markov_runs::study;
use ltvkit_bench::explain::probe::{probe, Probe};
use ltvkit_bench::explain::severity::{first_collapse, sweep, LAWS};
use ltvkit_bench::plant::Plant;
use ltvkit_bench::study::{quick_config, ModelId};
use ltvkit_bench::{Config, Preset, Scenario};

fn of(probes: &[Probe], model: ModelId) -> &Probe {
    probes.iter().find(|p| p.model == model).unwrap()
}

#[test]
fn without_jumps_the_piecewise_constant_plant_is_its_linearization() {
    let points = ablation(&quick_config(&Config::default())).unwrap();
    // Without jumps COSMIC comes near the paper's 0.02 and 0.01 on both plants.
    for p in points.iter().filter(|p| p.jump_std == 0.0) {
        let cosmic = of(&p.probes, ModelId::Cosmic).test_loss.unwrap();
        assert!(cosmic < 0.025, "{}: {cosmic}", p.scenario);
    }
    let off = points
        .iter()
        .find(|p| p.scenario == Scenario::InstReconfig && p.jump_std == 0.0)
        .unwrap();
    // Constant parameters inside each frame: zero-order hold is exact up to RK4's error.
    let linearization = of(&off.probes, ModelId::Linearization).test_loss.unwrap();
    assert!(linearization < 1e-9, "{linearization}");
    let with = points
        .iter()
        .find(|p| p.scenario == Scenario::InstReconfig && p.jump_std > 0.0)
        .unwrap();
    let jumped = of(&with.probes, ModelId::Linearization).test_loss.unwrap();
    assert!(jumped > 1e6 * linearization, "{jumped}");
}

#[test]
fn the_paper_severe_preset_collapses_the_time_invariant_controller() {
    let config = quick_config(&Preset::PaperSevere.config());
    for scenario in [Scenario::InstReconfig, Scenario::Reconfig] {
        let plant = Plant::new(scenario, &config.plant).unwrap();
        let probes = probe(&config, &plant, &LAWS).unwrap();
        for (i, law) in LAWS.into_iter().enumerate() {
            let mean = |model| of(&probes, model).tracking_mean[i].1.unwrap();
            let (cosmic, ti) = (mean(ModelId::Cosmic), mean(ModelId::NominalLti));
            assert!(ti >= 10.0 * cosmic, "{scenario} {law:?}: {ti} vs {cosmic}");
            assert!(ti < 1e3, "{scenario} {law:?}: finite, not diverged: {ti}");
        }
    }
}

#[test]
fn the_collapse_of_the_severity_sweep_comes_with_an_unstable_frame() {
    let points = sweep(&quick_config(&Config::default()), &[8.0, 10.0]).unwrap();
    for scenario in [Scenario::InstReconfig, Scenario::Reconfig] {
        let at = |s: f64| {
            points
                .iter()
                .find(|p| p.scenario == scenario && p.severity == s)
                .unwrap()
        };
        assert!(at(8.0).time_invariant_radius < 1.0);
        assert!(at(10.0).time_invariant_radius > 1.0);
        for law in [TrackingLaw::ErrorFeedback, TrackingLaw::Optimal] {
            let first = first_collapse(&points, scenario, law, 10.0).unwrap();
            assert_eq!(first.severity, 10.0, "{scenario} {law:?}");
        }
    }
}

#[test]
fn tvera_markov_error_is_the_window_not_the_runs() {
    let markov = study(&quick_config(&Config::default()), &[1, 4]).unwrap();
    assert!(
        markov.full_window_error < 0.05,
        "{}",
        markov.full_window_error
    );
    for p in &markov.points {
        assert!(p.median_error > 1.0, "{} runs: {}", p.runs, p.median_error);
        assert_eq!(p.error.len(), 1000);
    }
    assert_eq!(markov.runs_needed(), None);
}

/// The memory check of `paper` counts the explaining experiments, which run beside the
/// studies: their estimate covers what they would hold with every probe at once (the
/// Markov-runs ensemble with its largest prefix, a copy of half of it, and each plant
/// variant's three splits) without being far above it.
#[test]
fn the_memory_estimate_covers_the_explaining_experiments() {
    use ltvkit_bench::experiment::{generate, generate_with, Split};
    use ltvkit_bench::explain::explain_bytes;
    use ltvkit_bench::explain::jumps::JUMP_SCALES;
    use ltvkit_bench::explain::markov_runs::RUN_SCALES;
    use ltvkit_bench::explain::severity::SEVERITIES;
    let config = Config::default();
    let bytes = |runs: &[ltvkit::Trajectory]| -> u64 {
        runs.iter()
            .map(|t| 8 * (t.x().len() + t.u().len()) as u64)
            .sum()
    };
    let largest = config.splits.ensemble.forced * RUN_SCALES.iter().max().unwrap();
    let all = generate_with(
        &config,
        Scenario::Ltv,
        Split::Ensemble,
        config.seed,
        Some(largest),
        None,
    )
    .unwrap();
    let markov = bytes(all.trajectories()) + bytes(&all.trajectories()[..largest / 2]);
    let variant: u64 = [Split::Train, Split::Validation, Split::Test]
        .into_iter()
        .map(|split| {
            bytes(
                generate(&config, Scenario::Reconfig, split)
                    .unwrap()
                    .trajectories(),
            )
        })
        .sum();
    let variants = 2 * (SEVERITIES.len() + JUMP_SCALES.len() + 1) as u64;
    let held = markov + variants * variant;
    let estimate = explain_bytes(&config, false).unwrap();
    assert!(estimate >= held, "{estimate} bytes estimated, {held} held");
    assert!(
        estimate <= 3 * held,
        "{estimate} bytes estimated, {held} held"
    );
}
