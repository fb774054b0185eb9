//! A synthetic but fully populated `StudyResults` for the report tests: five scenarios, eight
//! models each, with a diverged model, a failed one and one without residuals.

use crate::config::Config;
use crate::plant::Scenario;
use crate::study::{
    GridPoint, LambdaPoint, ModelId, ModelResults, ScenarioResults, Schedule, StageTiming,
    StudyResults,
};
use ltvkit::metrics::{mean_std, PredictionLoss, TrackingStats};

/// (model, base loss): the base loss is scaled per scenario below.
pub const MODELS: [(ModelId, f64); 8] = [
    (ModelId::Tvera, 0.71),
    (ModelId::Tvokid, 0.52),
    (ModelId::Tv, 0.37),
    (ModelId::CosmicSingle, 0.36),
    (ModelId::Cosmic, 0.012),
    (ModelId::Lti, 0.9),
    (ModelId::Linearization, 0.02),
    (ModelId::NominalLti, 1.3),
];

fn loss(per_trajectory: Vec<f64>) -> PredictionLoss {
    let (mean, std) = mean_std(&per_trajectory);
    let diverged = per_trajectory.iter().filter(|v| v.is_infinite()).count();
    PredictionLoss {
        mean,
        std,
        per_trajectory,
        diverged,
    }
}

fn model(si: usize, mi: usize, steps: usize, time: &[f64], reference: &[f64]) -> ModelResults {
    let (id, base) = MODELS[mi];
    // In NL the LTVModels method wins (as in the paper); elsewhere COSMIC does.
    let base = if si == 1 && id == ModelId::Tv {
        0.005
    } else {
        base
    };
    let scale = 1.0 + 0.25 * si as f64;
    let per_trajectory: Vec<f64> = (0..12)
        .map(|l| base * scale * (1.0 + 0.1 * ((l * 7 + mi) % 5) as f64))
        .collect();
    let mut m = ModelResults {
        model: id,
        hyperparameters: match id {
            ModelId::Cosmic | ModelId::CosmicSingle | ModelId::Tv => "lambda=1e-2".to_string(),
            ModelId::Tvera => "p=q=10".to_string(),
            ModelId::Tvokid => "o=10".to_string(),
            _ => String::new(),
        },
        grid_edge: (id == ModelId::Tvokid).then(|| "o = 10 at the upper edge of its grid".into()),
        tuning: vec![
            GridPoint {
                hyperparameters: "a".into(),
                validation_loss: base,
                error: None,
            },
            GridPoint {
                hyperparameters: "b".into(),
                validation_loss: f64::INFINITY,
                error: Some("rank deficient".into()),
            },
        ],
        test_loss: Some(loss(per_trajectory)),
        failure: None,
        residuals: {
            let mut r: Vec<f64> = (0..12 * steps)
                .map(|i| base * (0.01 + ((i * 7919) % 1000) as f64 / 500.0))
                .collect();
            r.sort_by(f64::total_cmp);
            r
        },
        tracking: Some(TrackingStats::from_errors(
            &(0..100)
                .map(|i| (0.17 + 0.01 * mi as f64) * (1.0 + (i % 3) as f64 * 0.1) * scale)
                .collect::<Vec<_>>(),
        )),
        responses: (0..4)
            .map(|ic| {
                time.iter()
                    .zip(reference)
                    .map(|(t, r)| r + (ic as f64 - 1.0) * (-2.0 * t).exp())
                    .collect()
            })
            .collect(),
        fit_seconds: 0.01 * (mi + 1) as f64,
    };
    // Time-invariant tracks much worse in the reconfiguration scenarios, as in the paper.
    if id == ModelId::NominalLti && si >= 3 {
        m.tracking = Some(TrackingStats::from_errors(&[13.0, 14.0, 15.0]));
    }
    // TVERA diverges on NLD; TVOKID fails on reconfig; the time-invariant fit has no residuals on LTV.
    if id == ModelId::Tvera && si == 2 {
        let mut l = loss(vec![0.5, f64::INFINITY, 0.7]);
        l.diverged = 1;
        m.test_loss = Some(l);
        m.residuals.push(f64::INFINITY);
        m.tracking = Some(TrackingStats::from_errors(&[f64::INFINITY]));
    }
    if id == ModelId::Tvokid && si == 4 {
        m.test_loss = None;
        m.failure = Some("too few forced runs: need 12, have 8".into());
        m.residuals.clear();
        m.tracking = None;
        m.responses.clear();
    }
    if id == ModelId::Lti && si == 0 {
        m.residuals.clear();
    }
    m
}

pub fn results(steps: usize) -> StudyResults {
    let config = Config::default();
    let dt = config.plant.dt;
    let scenarios = Scenario::ALL
        .iter()
        .enumerate()
        .map(|(si, &scenario)| {
            let time: Vec<f64> = (0..=steps).map(|k| k as f64 * dt).collect();
            let reference: Vec<f64> = time
                .iter()
                .map(|t| 2.0 * (0.6 * t).sin() + 0.5 * (1.7 * t).sin())
                .collect();
            let sched_t = &time[..steps];
            let reconfig = si >= 3;
            let reconfiguration_times: Vec<f64> = if reconfig {
                (1..5).map(|i| 2.0 * i as f64).collect()
            } else {
                Vec::new()
            };
            let frame = |t: f64| ((t / 2.0).floor() as usize) % 5;
            ScenarioResults {
                scenario,
                models: (0..MODELS.len())
                    .map(|mi| model(si, mi, steps, &time, &reference))
                    .collect(),
                schedule: Schedule {
                    time: sched_t.to_vec(),
                    mass: sched_t
                        .iter()
                        .map(|&t| {
                            if reconfig {
                                1.0 + 0.1 * frame(t) as f64
                            } else {
                                1.0
                            }
                        })
                        .collect(),
                    spring: sched_t
                        .iter()
                        .map(|&t| 2.0 * (0.75 * t + std::f64::consts::FRAC_PI_4).cos().powi(2))
                        .collect(),
                    damping: sched_t
                        .iter()
                        .map(|&t| 0.5 * (1.5 + (0.5 * t).cos()))
                        .collect(),
                },
                reconfiguration_times,
                variation_linearization: (1..steps)
                    .map(|k| {
                        if si == 3 && k % 200 != 0 {
                            0.0
                        } else {
                            1e-4 * (1.0 + (k as f64 * 0.01).sin().abs())
                        }
                    })
                    .collect(),
                variation_cosmic: (1..steps).map(|k| 1e-5 * (1.0 + (k % 17) as f64)).collect(),
                cosmic_sweep: (0..25)
                    .map(|i| {
                        let lambda = 10f64.powf(-6.0 + 0.5 * i as f64);
                        let data_fidelity = 1e-6 * (1.0 + lambda).sqrt();
                        let regularizer = 1e-2 / (1.0 + lambda);
                        LambdaPoint {
                            lambda,
                            data_fidelity,
                            regularizer,
                            total: data_fidelity + lambda * regularizer,
                            validation_loss: 0.01 * (1.0 + (lambda.log10() + 2.0).powi(2)),
                            tracking_rmse: if i == 3 {
                                None
                            } else {
                                Some(0.18 + 0.001 * i as f64)
                            },
                        }
                    })
                    .collect(),
                time,
                reference,
            }
        })
        .collect();
    StudyResults {
        config,
        quick: false,
        scenarios,
        timings: vec![
            StageTiming {
                stage: "datasets".into(),
                seconds: 1.25,
            },
            StageTiming {
                stage: "tuning".into(),
                seconds: 20.5,
            },
        ],
    }
}
