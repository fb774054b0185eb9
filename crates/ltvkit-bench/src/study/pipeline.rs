//! The paper's study end to end: for every scenario generate the splits, tune and fit every
//! method, score it on the test split, design an LQR on it and run it on the true plant.
//!
//! Every method is tuned by the core's [`tune`] on its validation split, exactly as
//! `ltvkit identify --tune` does. Stages run one after another (so their timings mean
//! something); inside a stage, the scenarios, grid points and closed-loop runs go in parallel
//! (a fit's own time is then its wall time beside the other scenarios'). Every random draw
//! derives from the config's seed, so the numbers are the same for any thread count.

use std::time::Instant;

use crate::baseline::{baseline, BaselineKind};
use crate::config::Config;
use crate::experiment::{generate, Split};
use crate::plant::{Plant, Scenario};
use crate::tracking::{reference, track};
use ltvkit::data::Dataset;
use ltvkit::error::Result;
use ltvkit::identify::{
    Cosmic, CosmicParams, Lambda, Lti, LtiParams, Method, Params, StepStatistics, Tv, Tvera, Tvokid,
};
use ltvkit::metrics::prediction_loss;
use ltvkit::model::LtvModel;
use ltvkit::progress::Progress;
use ltvkit::tune::{expand, tune, Tuned};
use rayon::prelude::*;

use super::residuals::position_residuals;
use super::results::*;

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

/// Bytes a study of `config` holds at its peak, roughly: every split of every scenario (the
/// study keeps them all) twice over (the models and the methods' workspaces are of the same
/// order), and the plants' precomputed RK4 nodes. `None` when the sizes overflow.
pub fn study_bytes(config: &Config) -> Option<u64> {
    let steps = config.plant.steps().ok()?;
    let s = &config.splits;
    let datasets = [&s.train, &s.validation, &s.test, &s.ensemble]
        .iter()
        .try_fold(0u64, |sum, split| {
            let bytes = crate::experiment::dataset_bytes(split.forced, split.free, steps).ok()?;
            sum.checked_add(bytes)
        })?
        .checked_mul(2)?;
    let nodes = (steps as u64)
        .checked_mul(2 * config.plant.substeps as u64 + 1)?
        .checked_mul(32)?;
    datasets
        .checked_add(nodes)?
        .checked_mul(Scenario::ALL.len() as u64)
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
    model_id: ModelId,
    model: std::result::Result<LtvModel, String>,
    hyperparameters: String,
    grid_edge: Option<String>,
    tuning: Vec<GridPoint>,
    seconds: f64,
}

impl Fitted {
    fn failed(model_id: ModelId, reason: String) -> Self {
        Fitted {
            model_id,
            model: Err(reason),
            hyperparameters: String::new(),
            grid_edge: None,
            tuning: Vec::new(),
            seconds: 0.0,
        }
    }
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
        .par_iter()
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
    for model_id in ModelId::ALL {
        if model_id.kind() == ModelKind::Baseline {
            continue;
        }
        let stage = model_id.name();
        let started = Instant::now();
        progress.start(stage, data.len() as u64);
        let outcomes: Vec<(Fitted, Option<Vec<LambdaPoint>>)> = data
            .par_iter()
            .map(|d| {
                let outcome = fit_method(config, model_id, d);
                progress.advance();
                outcome
            })
            .collect();
        for ((fits, sweep), (fit, cosmic_sweep)) in fitted.iter_mut().zip(&mut sweeps).zip(outcomes)
        {
            fits.push(fit);
            if let Some(points) = cosmic_sweep {
                *sweep = points;
            }
        }
        progress.finish();
        timed(stage, started);
    }
    for (i, d) in data.iter().enumerate() {
        for (kind, model_id) in [
            (BaselineKind::Linearization, ModelId::Linearization),
            (BaselineKind::NominalLti, ModelId::NominalLti),
        ] {
            let started = Instant::now();
            let model = baseline(&d.plant, kind).map_err(|e| e.to_string());
            fitted[i].push(Fitted {
                model_id,
                model,
                hyperparameters: String::new(),
                grid_edge: None,
                tuning: Vec::new(),
                seconds: started.elapsed().as_secs_f64(),
            });
        }
    }

    let started = Instant::now();
    let total: usize = fitted.iter().map(Vec::len).sum();
    progress.start("evaluation and tracking", total as u64);
    let scenarios = data
        .par_iter()
        .zip(fitted)
        .zip(sweeps)
        .map(|((d, models), sweep)| evaluate_scenario(config, d, models, sweep, progress))
        .collect::<Result<Vec<_>>>()?;
    progress.finish();
    timed("evaluation and tracking", started);

    Ok(StudyResults {
        config: config.clone(),
        quick,
        scenarios,
        timings,
    })
}

/// Tunes and fits one method on one scenario, timed; for COSMIC also its λ sweep for the
/// figures (whose tracking runs are part of the stage, not of the fit).
fn fit_method(
    config: &Config,
    model_id: ModelId,
    d: &ScenarioData,
) -> (Fitted, Option<Vec<LambdaPoint>>) {
    let t = &config.tuning;
    let fit_started = Instant::now();
    let single = || d.train.take(1);
    let mut cosmic = None;
    let fit = match model_id {
        ModelId::Cosmic => {
            let tuned = tune_on::<Cosmic>(&t.cosmic(), &d.train, &d.validation);
            let fit = fitted_of::<Cosmic>(model_id, &tuned, &t.cosmic());
            cosmic = tuned.ok();
            fit
        }
        ModelId::CosmicSingle => match single() {
            Ok(one) => fitted_of::<Cosmic>(
                model_id,
                &tune_on::<Cosmic>(&t.cosmic(), &one, &d.validation),
                &t.cosmic(),
            ),
            Err(e) => Fitted::failed(model_id, e.to_string()),
        },
        ModelId::Tv => match single() {
            Ok(one) => fitted_of::<Tv>(
                model_id,
                &tune_on::<Tv>(&t.tv(), &one, &d.validation),
                &t.tv(),
            ),
            Err(e) => Fitted::failed(model_id, e.to_string()),
        },
        ModelId::Tvera => fitted_of::<Tvera>(
            model_id,
            &tune_on::<Tvera>(&t.tvera(), &d.ensemble, &d.validation),
            &t.tvera(),
        ),
        ModelId::Tvokid => fitted_of::<Tvokid>(
            model_id,
            &tune_on::<Tvokid>(&t.tvokid(), &d.ensemble, &d.validation),
            &t.tvokid(),
        ),
        ModelId::Lti => untuned::<Lti>(model_id, &LtiParams::default(), &d.train),
        ModelId::Linearization | ModelId::NominalLti => unreachable!("baselines"),
    };
    let fit = Fitted {
        seconds: fit_started.elapsed().as_secs_f64(),
        ..fit
    };
    let sweep = cosmic.map(|tuned| cosmic_sweep(config, d, &tuned));
    (fit, sweep)
}

/// The core's tuning of `M` over `grid` (the method's defaults for what it does not sweep).
fn tune_on<M: Method>(
    grid: &M::Grid,
    train: &Dataset,
    validation: &Dataset,
) -> Result<Tuned<M::Params, M::Diagnostics>> {
    tune::<M>(
        &expand::<M>(&M::Params::default(), grid)?,
        &train.view(),
        &validation.view(),
    )
}

/// The chosen model, the tuning record of every grid point, and whether the choice lies on an
/// edge of `grid`.
fn fitted_of<M: Method>(
    model_id: ModelId,
    tuned: &Result<Tuned<M::Params, M::Diagnostics>>,
    grid: &M::Grid,
) -> Fitted {
    let tuned = match tuned {
        Ok(tuned) => tuned,
        Err(e) => return Fitted::failed(model_id, e.to_string()),
    };
    let tuning = tuned
        .points
        .iter()
        .map(|p| GridPoint {
            hyperparameters: M::describe(&p.params),
            validation_loss: p.loss(),
            error: p.outcome.as_ref().err().map(|e| e.to_string()),
        })
        .collect();
    let hyperparameters = M::describe(tuned.params());
    Fitted {
        model_id,
        model: Ok(tuned.fit().model.clone()),
        hyperparameters,
        grid_edge: grid_edge::<M>(tuned.params(), grid),
        tuning,
        seconds: 0.0,
    }
}

/// The chosen values on an edge of the grid, in words (`o = 2 at the lower edge of its grid`).
fn grid_edge<M: Method>(params: &M::Params, grid: &M::Grid) -> Option<String> {
    let edges: Vec<String> = M::grid_edges(params, grid)
        .iter()
        .map(ToString::to_string)
        .collect();
    (!edges.is_empty()).then(|| edges.join("; "))
}

/// A method fitted with fixed hyperparameters (no tuning record).
fn untuned<M: Method>(model_id: ModelId, params: &M::Params, data: &Dataset) -> Fitted {
    let model = params
        .check()
        .and_then(|method| method.fit(&data.view()))
        .map(|fit| fit.model)
        .map_err(|e| e.to_string());
    Fitted {
        model_id,
        model,
        hyperparameters: String::new(),
        grid_edge: None,
        tuning: Vec::new(),
        seconds: 0.0,
    }
}

/// COSMIC's λ sweep for the figures: each λ's cost terms (the objective of its model on the
/// training statistics), validation loss and tracking RMSE.
fn cosmic_sweep(
    config: &Config,
    d: &ScenarioData,
    tuned: &Tuned<<Cosmic as Method>::Params, <Cosmic as Method>::Diagnostics>,
) -> Vec<LambdaPoint> {
    let Ok(stats) = StepStatistics::from_view(&d.train.view()) else {
        return Vec::new();
    };
    tuned
        .points
        .iter()
        .filter_map(|point| {
            let scored = point.outcome.as_ref().ok()?;
            let model = &scored.fit.model;
            let cosmic = CosmicParams {
                lambda: point.params.lambda.clone(),
            };
            let cost = cosmic.check().ok()?.cost(&stats, model).ok()?;
            let Lambda::Scalar(lambda) = point.params.lambda else {
                return None;
            };
            let tracking_rmse = track(&d.plant, model, &config.control, config.seed)
                .ok()
                .map(|t| t.stats.rmse);
            Some(LambdaPoint {
                lambda,
                data_fidelity: cost.fidelity,
                regularizer: cost.regularizer,
                total: cost.total,
                validation_loss: point.loss(),
                tracking_rmse,
            })
        })
        .collect()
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
            model: f.model_id,
            hyperparameters: f.hyperparameters,
            grid_edge: f.grid_edge,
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
                match f.model_id {
                    ModelId::Linearization => variation_linearization = model.variation(),
                    ModelId::Cosmic => variation_cosmic = model.variation(),
                    _ => {}
                }
                row.test_loss = Some(prediction_loss(&model, &d.test.view())?);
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
        scenario: d.scenario,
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
