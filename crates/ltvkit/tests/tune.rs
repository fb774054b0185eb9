//! Grid search with a fake method whose best point is known: the scalar model
//! `x(k+1) = a x(k) + u(k)` fitted as "the grid value a", validated on data from `a = 0.8`.

use ltvkit::data::DatasetView;
use ltvkit::identify::{Fit, Method, Params};
use ltvkit::tune::tune;
use ltvkit::{Dataset, Error, LtvModel, Trajectory};
use nalgebra::DMatrix;
use proptest::prelude::*;
use serde::{Deserialize, Serialize};

const TRUE_A: f64 = 0.8;
const STEPS: usize = 20;
/// The grid value whose "fit" has the wrong state count, so that scoring it fails.
const WRONG_SHAPE: f64 = 42.0;

fn scalar_model(a: f64) -> LtvModel {
    LtvModel::time_invariant(
        DMatrix::from_element(1, 1, a),
        DMatrix::from_element(1, 1, 1.0),
        STEPS,
        0.1,
    )
    .unwrap()
}

/// The fake method: its model is the grid value; it fails for negative `a`, diverges for huge
/// `a`, and has two states at [`WRONG_SHAPE`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct GivenParams {
    a: f64,
}

struct Given(GivenParams);

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct GivenGrid {
    a: Vec<f64>,
}

impl Params for GivenParams {
    type Method = Given;
    fn check(&self) -> ltvkit::Result<Given> {
        Ok(Given(self.clone()))
    }
}

impl Method for Given {
    type Params = GivenParams;
    type Diagnostics = ();
    type Grid = GivenGrid;
    const NAME: &'static str = "given";
    const SUMMARY: &'static str = "the grid value as the model";

    fn params(&self) -> &GivenParams {
        &self.0
    }

    fn fit(&self, _data: &DatasetView) -> ltvkit::Result<Fit<()>> {
        let a = self.0.a;
        if a < 0.0 {
            return Err(Error::InvalidParameter {
                name: "a".into(),
                reason: format!("negative ({a})"),
            });
        }
        let model = if a == WRONG_SHAPE {
            LtvModel::time_invariant(DMatrix::identity(2, 2), DMatrix::zeros(2, 1), STEPS, 0.1)?
        } else {
            scalar_model(a)
        };
        Ok(Fit {
            model,
            diagnostics: (),
        })
    }

    fn describe(params: &GivenParams) -> String {
        format!("a={}", params.a)
    }

    fn grid(_base: &GivenParams, grid: &GivenGrid) -> Vec<GivenParams> {
        grid.a.iter().map(|&a| GivenParams { a }).collect()
    }
}

fn points(values: &[f64]) -> Vec<GivenParams> {
    Given::grid(&GivenParams::default(), &GivenGrid { a: values.to_vec() })
}

/// Tunes over `values` with `validation()` as both the training (unused) and validation data.
fn run(values: &[f64]) -> ltvkit::Result<ltvkit::tune::Tuned<GivenParams, ()>> {
    let data = validation();
    tune::<Given>(&points(values), &data.view(), &data.view())
}

/// Hand rollout of the scalar system, independent of `LtvModel::rollout`.
fn simulate(a: f64, x0: f64, u: &[f64]) -> Vec<f64> {
    let mut x = vec![x0];
    for &uk in u {
        x.push(a * x.last().unwrap() + uk);
    }
    x
}

fn inputs(l: usize) -> Vec<f64> {
    (0..STEPS)
        .map(|k| ((k * (l + 1)) as f64 * 0.37).sin())
        .collect()
}

fn validation() -> Dataset {
    let trajectories = (0..3)
        .map(|l| {
            let u = inputs(l);
            let x = simulate(TRUE_A, l as f64 - 1.0, &u);
            Trajectory::new(
                DMatrix::from_row_slice(1, STEPS + 1, &x),
                DMatrix::from_row_slice(1, STEPS, &u),
            )
            .unwrap()
        })
        .collect();
    Dataset::new(trajectories, 0.1, 0.0).unwrap()
}

/// Mean over trajectories of `sqrt(1/N Σ_k (x̂ - x)²)`, by hand.
fn expected_loss(a: f64) -> f64 {
    let mut total = 0.0;
    for l in 0..3 {
        let u = inputs(l);
        let truth = simulate(TRUE_A, l as f64 - 1.0, &u);
        let model = simulate(a, l as f64 - 1.0, &u);
        let sum: f64 = (1..=STEPS).map(|k| (model[k] - truth[k]).powi(2)).sum();
        total += (sum / STEPS as f64).sqrt();
    }
    total / 3.0
}

#[test]
fn picks_the_known_best_point_and_records_failures() {
    let grid = vec![0.2, -1.0, 0.5, TRUE_A, 1e200, 1.1, TRUE_A + 1e-3];
    let result = run(&grid).unwrap();
    assert_eq!(result.best, 3);
    assert_eq!(result.params().a, TRUE_A);
    assert_eq!(result.fit().model, scalar_model(TRUE_A));
    assert!(result.validation().mean < 1e-14);
    assert_eq!(result.points.len(), grid.len());
    for (point, &a) in result.points.iter().zip(&grid) {
        assert_eq!(point.params.a, a);
    }
    let failed = &result.points[1];
    assert!(failed.outcome.is_err() && failed.loss() == f64::INFINITY);
    assert!(failed
        .outcome
        .as_ref()
        .unwrap_err()
        .to_string()
        .contains("negative"));
    let diverged = &result.points[4];
    assert!(diverged.outcome.is_ok() && diverged.loss() == f64::INFINITY);
    for i in [0, 2, 5, 6] {
        let expected = expected_loss(grid[i]);
        assert!(
            (result.points[i].loss() - expected).abs() <= 1e-12 * expected,
            "point {i}: {} vs {expected}",
            result.points[i].loss()
        );
    }
    assert_eq!(result.into_fit().model, scalar_model(TRUE_A));
}

#[test]
fn ties_go_to_the_first_point() {
    assert_eq!(run(&[0.3, 0.6, 1.0, 0.6]).unwrap().best, 1);
}

#[test]
fn no_usable_point_is_an_error_naming_each_point() {
    let err = run(&[-1.0, 1e200, -2.0]).unwrap_err();
    assert!(matches!(&err, Error::TuningFailed { reasons } if reasons.len() == 3));
    let msg = err.to_string();
    assert!(msg.contains("point 0") && msg.contains("negative"), "{msg}");
    assert!(msg.contains("point 1: model diverged"), "{msg}");
    assert!(run(&[]).is_err());
    let huge = vec![0.5; ltvkit::tune::MAX_GRID_POINTS + 1];
    let err = run(&huge).unwrap_err().to_string();
    assert!(
        err.contains("tuning grid") && err.contains("limit"),
        "{err}"
    );
}

#[test]
fn a_scoring_error_is_recorded_per_point() {
    // A model with two states cannot be scored on one-state data.
    let result = run(&[WRONG_SHAPE, 0.4]).unwrap();
    assert_eq!(result.best, 1);
    assert!(matches!(
        result.points[0].outcome.as_ref().unwrap_err(),
        Error::Shape { .. }
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn same_result_on_one_and_two_threads(grid in prop::collection::vec(-0.5f64..1.2, 1..12)) {
        prop_assume!(grid.iter().any(|&a| a >= 0.0));
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run(&grid).unwrap())
        };
        let (one, two) = (on(1), on(2));
        prop_assert_eq!(&one, &two);
        // The chosen point is the grid value closest in loss, i.e. a minimum of the hand loss.
        let best_hand = grid
            .iter()
            .filter(|&&a| a >= 0.0)
            .map(|&a| expected_loss(a))
            .fold(f64::INFINITY, f64::min);
        prop_assert!((one.validation().mean - best_hand).abs() <= 1e-12 * best_hand.max(1e-300));
    }
}

#[test]
fn a_choice_on_the_grid_edge_is_reported() {
    use ltvkit::identify::{Registry, Training};
    use serde_json::json;
    // Noise-free data: the smallest λ of any grid predicts best.
    let data = ltvkit_test_data();
    let data = data.view();
    let registry = Registry::builtin();
    let cosmic = registry.get("cosmic").unwrap();
    let grid = json!({"lambda": {"start": -8, "stop": -2, "points": 4}});
    let tuned = cosmic
        .tune(&json!({}), &grid, Training::Data(&data), &data)
        .unwrap();
    assert_eq!(tuned.best, 0);
    let edges: Vec<String> = tuned.edges.iter().map(ToString::to_string).collect();
    assert_eq!(edges, ["lambda = 1e-8 at the lower edge of its grid"]);
    let one = json!({"lambda": {"start": -8, "stop": -8, "points": 1}});
    let tuned = cosmic
        .tune(&json!({}), &one, Training::Data(&data), &data)
        .unwrap();
    assert!(tuned.edges.is_empty());
}

/// Runs of a slowly varying 2-state system from random states under random inputs.
fn ltvkit_test_data() -> ltvkit::Dataset {
    use ltvkit::nalgebra::DMatrix;
    let n = 80;
    let a = |k: usize| DMatrix::from_row_slice(2, 2, &[0.95, 0.1, -0.1 - 0.001 * k as f64, 0.9]);
    let runs = (0..6)
        .map(|l| {
            let u = DMatrix::from_fn(1, n, |_, k| ((k * (l + 2)) as f64 * 0.37).sin());
            let mut x = DMatrix::zeros(2, n + 1);
            x[(0, 0)] = l as f64 * 0.3 - 0.7;
            x[(1, 0)] = 0.5 - l as f64 * 0.2;
            for k in 0..n {
                let next =
                    a(k) * x.column(k) + DMatrix::from_row_slice(2, 1, &[0.0, 0.1]) * u[(0, k)];
                x.column_mut(k + 1).copy_from(&next);
            }
            ltvkit::Trajectory::new(x, u).unwrap()
        })
        .collect();
    ltvkit::Dataset::new(runs, 0.1, 0.0).unwrap()
}

/// Tuning on statistics (as reduced from shards) chooses what tuning on the data chooses, with
/// the same losses and bitwise the same model.
#[test]
fn cosmic_tuning_on_statistics_is_tuning_on_the_data() {
    use ltvkit::identify::cosmic::CosmicGrid;
    use ltvkit::identify::{Cosmic, Registry, StepStatistics, Training};
    use ltvkit::tune::LogGrid;
    let runs = |seed: u64, count: usize| {
        let parts = (0..count).map(|l| {
            let u = DMatrix::from_fn(1, 60, |_, k| {
                ((k * 7 + l * 3 + seed as usize) % 11) as f64 / 5.0 - 1.0
            });
            let mut x = DMatrix::zeros(2, 61);
            x[(0, 0)] = 0.3 * l as f64;
            for k in 0..60 {
                let w = 0.2 + 0.002 * k as f64;
                let (p, v) = (x[(0, k)], x[(1, k)]);
                x[(0, k + 1)] = p + 0.1 * v;
                x[(1, k + 1)] = -w * p + 0.95 * v + 0.1 * u[(0, k)];
            }
            (x, u, false)
        });
        Dataset::from_parts(parts, 0.1, 0.0).unwrap()
    };
    let (train, validation) = (runs(1, 6), runs(2, 3));
    let grid = CosmicGrid {
        lambda: LogGrid {
            start: -4.0,
            stop: 2.0,
            points: 7,
        },
    };
    let (train, validation) = (train.view(), validation.view());
    let stats = StepStatistics::from_view(&train).unwrap();
    let registry = Registry::builtin();
    let cosmic = registry.get(Cosmic::NAME).unwrap();
    let grid = serde_json::to_value(grid).unwrap();
    let params = cosmic.default_params();
    let on_stats = cosmic
        .tune(
            &params,
            &grid,
            Training::Statistics {
                stats: &stats,
                dt: train.dt(),
            },
            &validation,
        )
        .unwrap();
    let on_data = cosmic
        .tune(&params, &grid, Training::Data(&train), &validation)
        .unwrap();
    assert_eq!(on_stats.best, on_data.best);
    assert_eq!(on_stats.fit.model, on_data.fit.model);
    let losses =
        |t: &ltvkit::identify::TuneSummary| t.points.iter().map(|p| p.loss).collect::<Vec<_>>();
    assert_eq!(losses(&on_stats), losses(&on_data));
    assert_eq!(on_stats.edges, on_data.edges);
}
