//! The paper's study end to end: for every scenario generate the splits, tune and fit every
//! method, score it on the test split, design an LQR on it and run it on the true plant.
//!
//! Stages run one after another (so their timings mean something); inside a stage, grid points
//! and closed-loop runs go in parallel. Every random draw derives from the config's seed, so the
//! numbers are the same for any thread count.

use std::time::Instant;

use crate::baseline::{baseline, BaselineKind};
use crate::config::Config;
use crate::experiment::{generate, Split};
use crate::plant::{Plant, Scenario};
use crate::tracking::{reference, track};
use ltvkit::data::Dataset;
use ltvkit::error::Result;
use ltvkit::identify::cosmic::{CosmicStats, Lambda};
use ltvkit::identify::lti::LtiParams;
use ltvkit::identify::tv::{self, TvParams};
use ltvkit::identify::tvera::TveraParams;
use ltvkit::identify::tvokid::TvokidParams;
use ltvkit::identify::Identifier;
use ltvkit::metrics::{position_residuals, prediction_loss};
use ltvkit::model::LtvModel;
use ltvkit::tune::tune;

use super::results::*;
use ltvkit::progress::Progress;

/// The configuration `--quick` runs: fewer trajectories and small grids, same plants and horizon.
pub fn quick_config(config: &Config) -> Config {
    let mut c = config.clone();
    let s = &mut c.splits;
    s.train.forced = s.train.forced.min(10);
    s.validation.forced = s.validation.forced.min(4);
    s.validation.free = s.validation.free.min(2);
    s.test.forced = s.test.forced.min(4);
    s.test.free = s.test.free.min(2);
    s.ensemble.forced = s.ensemble.forced.min(30);
    s.ensemble.free = s.ensemble.free.min(20);
    let t = &mut c.tuning;
    t.cosmic_lambda.points = t.cosmic_lambda.points.min(7);
    t.tv_lambda.points = t.tv_lambda.points.min(5);
    t.tvera_pq.truncate(2);
    t.tvokid_order.truncate(2);
    t.tvokid_pq.truncate(1);
    c
}

/// The generated splits of one scenario and its true plant.
struct ScenarioData {
    scenario: Scenario,
    plant: Plant,
    train: Dataset,
    validation: Dataset,
    test: Dataset,
    ensemble: Dataset,
}

/// A method's outcome before evaluation.
struct Fitted {
    name: &'static str,
    key: &'static str,
    kind: ModelKind,
    model: std::result::Result<LtvModel, String>,
    hyperparameters: String,
    tuning: Vec<GridPoint>,
    seconds: f64,
}

/// Runs the whole study. `config` is used as given (apply [`quick_config`] first for `--quick`).
pub fn run_study(config: &Config, quick: bool, progress: &dyn Progress) -> Result<StudyResults> {
    config.validate()?;
    let mut timings = Vec::new();
    let mut timed = |stage: &str, started: Instant| {
        timings.push(StageTiming {
            stage: stage.to_string(),
            seconds: started.elapsed().as_secs_f64(),
        })
    };

    let started = Instant::now();
    progress.start("datasets", Scenario::ALL.len() as u64);
    let data = Scenario::ALL
        .iter()
        .map(|&scenario| {
            let d = ScenarioData {
                scenario,
                plant: Plant::new(scenario, &config.plant)?,
                train: generate(config, scenario, Split::Train)?,
                validation: generate(config, scenario, Split::Validation)?,
                test: generate(config, scenario, Split::Test)?,
                ensemble: generate(config, scenario, Split::Ensemble)?,
            };
            progress.advance();
            Ok(d)
        })
        .collect::<Result<Vec<_>>>()?;
    progress.finish();
    timed("datasets", started);

    let mut fitted: Vec<Vec<Fitted>> = data.iter().map(|_| Vec::new()).collect();
    let mut sweeps: Vec<Vec<LambdaPoint>> = data.iter().map(|_| Vec::new()).collect();
    type Stage<'a> = (
        &'a str,
        Box<dyn Fn(&ScenarioData, &mut Vec<LambdaPoint>) -> Fitted + 'a>,
    );
    let stages: Vec<Stage> = vec![
        (
            "COSMIC",
            Box::new(|d, sweep| fit_cosmic(config, d, &d.train, "COSMIC", "cosmic", Some(sweep))),
        ),
        (
            "COSMIC single trajectory",
            Box::new(|d, _| {
                let single = d.train.take(1);
                match single {
                    Ok(single) => fit_cosmic(
                        config,
                        d,
                        &single,
                        "COSMIC single trajectory",
                        "cosmic-single",
                        None,
                    ),
                    Err(e) => failed("COSMIC single trajectory", "cosmic-single", e.to_string()),
                }
            }),
        ),
        ("LTVModels", Box::new(|d, _| fit_tv(config, d))),
        ("TVERA", Box::new(|d, _| fit_tvera(config, d))),
        ("TVERA/TVOKID", Box::new(|d, _| fit_tvokid(config, d))),
        ("LTI least squares", Box::new(|d, _| fit_lti(d))),
    ];
    for (stage, fit) in &stages {
        let started = Instant::now();
        progress.start(stage, data.len() as u64);
        for (i, d) in data.iter().enumerate() {
            fitted[i].push(fit(d, &mut sweeps[i]));
            progress.advance();
        }
        progress.finish();
        timed(stage, started);
    }
    for (i, d) in data.iter().enumerate() {
        for kind in BaselineKind::ALL {
            let started = Instant::now();
            let model = baseline(&d.plant, kind).map_err(|e| e.to_string());
            fitted[i].push(Fitted {
                name: kind.label(),
                key: kind.name(),
                kind: ModelKind::Baseline,
                model,
                hyperparameters: String::new(),
                tuning: Vec::new(),
                seconds: started.elapsed().as_secs_f64(),
            });
        }
    }

    let started = Instant::now();
    let total: usize = fitted.iter().map(Vec::len).sum();
    progress.start("evaluation and tracking", total as u64);
    let mut scenarios = Vec::with_capacity(data.len());
    for ((d, models), sweep) in data.iter().zip(fitted).zip(sweeps) {
        scenarios.push(evaluate_scenario(config, d, models, sweep, progress)?);
    }
    progress.finish();
    timed("evaluation and tracking", started);

    Ok(StudyResults {
        config: config.clone(),
        quick,
        scenarios,
        timings,
    })
}

fn failed(name: &'static str, key: &'static str, reason: String) -> Fitted {
    Fitted {
        name,
        key,
        kind: ModelKind::Identified,
        model: Err(reason),
        hyperparameters: String::new(),
        tuning: Vec::new(),
        seconds: 0.0,
    }
}

/// Scores every candidate on the validation split, keeps the lowest mean loss (first on ties).
fn choose<P: Clone + Send + Sync>(
    name: &'static str,
    key: &'static str,
    grid: &[P],
    describe: impl Fn(&P) -> String,
    fit: impl Fn(&P) -> Result<LtvModel> + Sync,
    validation: &Dataset,
    started: Instant,
) -> Fitted {
    let (model, hyperparameters, tuning) = match tune(grid, fit, validation) {
        Ok(result) => {
            let tuning = result
                .points
                .iter()
                .map(|p| GridPoint {
                    hyperparameters: describe(&p.params),
                    validation_loss: p.loss,
                    error: p.outcome.as_ref().err().cloned(),
                })
                .collect();
            (Ok(result.model), describe(&result.params), tuning)
        }
        Err(e) => (Err(e.to_string()), String::new(), Vec::new()),
    };
    Fitted {
        name,
        key,
        kind: ModelKind::Identified,
        model,
        hyperparameters,
        tuning,
        seconds: started.elapsed().as_secs_f64(),
    }
}

fn fit_cosmic(
    config: &Config,
    d: &ScenarioData,
    train: &Dataset,
    name: &'static str,
    key: &'static str,
    sweep: Option<&mut Vec<LambdaPoint>>,
) -> Fitted {
    let started = Instant::now();
    let stats = match CosmicStats::from_dataset(train) {
        Ok(s) => s,
        Err(e) => return failed(name, key, e.to_string()),
    };
    let grid = config.tuning.cosmic_lambda.values();
    // One solve per λ, shared by the tuning and the λ-sweep figure.
    let models = stats.sweep(&grid, train.dt());
    let indices: Vec<usize> = (0..grid.len()).collect();
    let fitted = choose(
        name,
        key,
        &indices,
        |&i| format!("lambda={:.0e}", grid[i]),
        |&i| models[i].clone(),
        &d.validation,
        started,
    );
    if let Some(sweep) = sweep {
        *sweep = grid
            .iter()
            .zip(&models)
            .zip(&fitted.tuning)
            .filter_map(|((&lambda, model), point)| {
                let model = model.as_ref().ok()?;
                let cost = stats.cost(model, &Lambda::Scalar(lambda)).ok()?;
                let tracking_rmse = track(&d.plant, model, &config.control, config.seed)
                    .ok()
                    .map(|t| t.stats.rmse);
                Some(LambdaPoint {
                    lambda,
                    data_fidelity: cost.fidelity,
                    regularizer: cost.regularizer,
                    total: cost.total,
                    validation_loss: point.validation_loss,
                    tracking_rmse,
                })
            })
            .collect();
    }
    fitted
}

fn fit_tv(config: &Config, d: &ScenarioData) -> Fitted {
    let (name, key) = ("LTVModels", "tv");
    let started = Instant::now();
    let single = match d.train.take(1) {
        Ok(s) => s,
        Err(e) => return failed(name, key, e.to_string()),
    };
    let lambdas = config.tuning.tv_lambda.values();
    let models = tv::sweep(&single, &lambdas, &TvParams::default());
    let indices: Vec<usize> = (0..lambdas.len()).collect();
    choose(
        name,
        key,
        &indices,
        |&i| format!("lambda={:.0e}", lambdas[i]),
        |&i| models[i].clone(),
        &d.validation,
        started,
    )
}

fn fit_tvera(config: &Config, d: &ScenarioData) -> Fitted {
    let started = Instant::now();
    let grid: Vec<TveraParams> = config
        .tuning
        .tvera_pq
        .iter()
        .map(|&pq| TveraParams {
            p: pq,
            q: pq,
            ..TveraParams::default()
        })
        .collect();
    choose(
        "TVERA",
        "tvera",
        &grid,
        |p| format!("p=q={}", p.p),
        |p| p.check()?.fit(&d.ensemble),
        &d.validation,
        started,
    )
}

fn fit_tvokid(config: &Config, d: &ScenarioData) -> Fitted {
    let started = Instant::now();
    let t = &config.tuning;
    let grid: Vec<TvokidParams> = t
        .tvokid_pq
        .iter()
        .flat_map(|&pq| {
            t.tvokid_order.iter().map(move |&o| TvokidParams {
                p: pq,
                q: pq,
                observer_order: o,
                ..TvokidParams::default()
            })
        })
        .collect();
    choose(
        "TVERA/TVOKID",
        "tvokid",
        &grid,
        |p| format!("o={} p=q={}", p.observer_order, p.p),
        |p| p.check()?.fit(&d.ensemble),
        &d.validation,
        started,
    )
}

fn fit_lti(d: &ScenarioData) -> Fitted {
    let started = Instant::now();
    let model = LtiParams::default()
        .check()
        .and_then(|lti| lti.fit(&d.train))
        .map_err(|e| e.to_string());
    Fitted {
        name: "LTI least squares",
        key: "lti",
        kind: ModelKind::Identified,
        model,
        hyperparameters: String::new(),
        tuning: Vec::new(),
        seconds: started.elapsed().as_secs_f64(),
    }
}

fn evaluate_scenario(
    config: &Config,
    d: &ScenarioData,
    fitted: Vec<Fitted>,
    cosmic_sweep: Vec<LambdaPoint>,
    progress: &dyn Progress,
) -> Result<ScenarioResults> {
    let plant = &d.plant;
    let steps = plant.steps();
    let dt = plant.dt();
    let mut models = Vec::with_capacity(fitted.len());
    let mut variation_linearization = Vec::new();
    let mut variation_cosmic = Vec::new();
    for f in fitted {
        let mut row = ModelResults {
            name: f.name.to_string(),
            key: f.key.to_string(),
            kind: f.kind,
            hyperparameters: f.hyperparameters,
            tuning: f.tuning,
            test_loss: None,
            failure: None,
            residuals: Vec::new(),
            tracking: None,
            responses: Vec::new(),
            fit_seconds: f.seconds,
        };
        match f.model {
            Ok(model) => {
                match f.key {
                    "linearization" => variation_linearization = model.variation(),
                    "cosmic" => variation_cosmic = model.variation(),
                    _ => {}
                }
                row.test_loss = Some(prediction_loss(&model, &d.test)?);
                row.residuals = position_residuals(&model, &d.test)?;
                match track(plant, &model, &config.control, config.seed) {
                    Ok(t) => {
                        row.tracking = Some(t.stats);
                        row.responses = t
                            .runs
                            .iter()
                            .map(|r| r.run.x.row(0).iter().copied().collect())
                            .collect();
                    }
                    Err(e) => row.failure = Some(format!("LQR design failed: {e}")),
                }
            }
            Err(reason) => row.failure = Some(reason),
        }
        models.push(row);
        progress.advance();
    }
    let schedule = {
        let params: Vec<_> = (0..steps).map(|k| plant.parameters_at_step(k)).collect();
        Schedule {
            time: (0..steps).map(|k| k as f64 * dt).collect(),
            mass: params.iter().map(|p| p.mass).collect(),
            spring: params.iter().map(|p| p.spring).collect(),
            damping: params.iter().map(|p| p.damping).collect(),
        }
    };
    let r = reference(&config.control, dt, steps);
    Ok(ScenarioResults {
        scenario: d.scenario.name().to_string(),
        label: d.scenario.label().to_string(),
        models,
        schedule,
        reconfiguration_times: plant.reconfiguration_times(),
        variation_linearization,
        variation_cosmic,
        cosmic_sweep,
        time: (0..=steps).map(|k| k as f64 * dt).collect(),
        reference: r.row(0).iter().copied().collect(),
    })
}
