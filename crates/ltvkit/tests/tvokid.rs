//! TVOKID/TVERA: observer Markov parameters, their recursion to system Markov parameters, and
//! the realization, on ensembles of random known LTV systems.

mod tvera_support;

use ltvkit::identify::tvera::Junction;
use ltvkit::identify::tvera::TveraParams;
use ltvkit::identify::tvokid::{Tvokid, TvokidParams};
use ltvkit::metrics::prediction_loss;
use ltvkit::nalgebra::DMatrix;
use ltvkit::prelude::*;
use tvera_support::{
    eigenvalue_distance, ensemble, oscillator, physical_errors, random_system,
    raw_output_transition, raw_step_invariant, transition, true_markov,
};

const SHAPES: [(usize, usize); 4] = [(2, 1), (2, 2), (3, 1), (3, 2)];

/// A long horizon (far beyond any regression window) with enough runs for observer order `o`.
fn long_horizon_case(n: usize, r: usize, o: usize, seed: u64) -> (LtvModel, Dataset, Tvokid) {
    let horizon = 200;
    let truth = random_system(n, r, horizon, seed);
    let forced = (o + 1) * r + n + 6;
    let data = ensemble(&truth, forced, 2 * n + 4, 1.0, 0.0, seed + 100);
    let tvokid = TvokidParams {
        future_steps: 4,
        past_steps: 4,
        order: Some(n),
        observer_order: o,
    }
    .check()
    .unwrap();
    (truth, data, tvokid)
}

fn worst(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |m: f64, &v| m.max(v))
}

#[test]
fn observer_route_recovers_markov_parameters_on_a_long_horizon() {
    // With one, four and five states too: the recursion's blocks are compiled for each m up to
    // four and for any m beyond.
    let shapes = SHAPES.iter().chain(&[(1, 1), (4, 1), (5, 2)]);
    for (case, &(n, r)) in shapes.enumerate() {
        // o = ceil(n/m) = 1 with full-state outputs (the deadbeat minimum), and more lags than
        // needed (rank-deficient regressors, minimum-norm observer parameters).
        for o in [1, 3, 10] {
            let (truth, data, tvokid) = long_horizon_case(n, r, o, 50 + case as u64);
            let markov = tvokid.markov_parameters(&data.view()).unwrap();
            let reference = true_markov(&truth, markov.max_lag());
            let err = markov.max_relative_error(&reference, 1..=truth.horizon(), markov.max_lag());
            assert!(
                err < 1e-8,
                "n={n} r={r} o={o}: Markov relative error {err:e}"
            );
            for k in 0..truth.horizon() {
                assert!(markov.feedthrough(k).norm() < 1e-8, "D_{k} should vanish");
            }
        }
    }
}

#[test]
fn realized_model_matches_the_true_system_at_every_realized_step() {
    for (case, &(n, r)) in SHAPES.iter().enumerate() {
        let (truth, data, tvokid) = long_horizon_case(n, r, 2, 60 + case as u64);
        let Fit {
            model,
            diagnostics: summary,
        } = tvokid.fit(&data.view()).unwrap();
        assert_eq!(model.horizon(), truth.horizon());
        assert_eq!(summary.copied_steps, tvokid.hankel(1).future);
        let (ea, eb) = physical_errors(&model, &truth, summary.realized_steps);
        assert!(
            worst(&ea) < 1e-6 && worst(&eb) < 1e-6,
            "n={n} r={r}: A err {:e}, B err {:e}",
            worst(&ea),
            worst(&eb)
        );
        let real = tvokid.realize(&data.view(), Junction::Transform).unwrap();
        for k in 0..real.a.len() {
            let d = eigenvalue_distance(&raw_step_invariant(&real, k), &truth.a(k).clone_owned());
            assert!(d < 1e-6, "n={n} r={r} step {k}: eigenvalue distance {d:e}");
        }
        let q = tvokid.hankel(1).past;
        let d = eigenvalue_distance(
            &raw_output_transition(&real, 1, q + 5),
            &transition(&truth, q + 5, 1),
        );
        assert!(d < 1e-6, "transition across the junction: {d:e}");
    }
}

#[test]
fn the_junction_transformation_matters_for_tvokid_too() {
    let (truth, data, tvokid) = long_horizon_case(3, 1, 2, 70);
    let q = tvokid.hankel(1).past;
    let skipped = tvokid.realize(&data.view(), Junction::Skip).unwrap();
    let model = skipped.physical(truth.horizon(), truth.dt()).unwrap();
    let (ea, eb) = physical_errors(&model, &truth, skipped.a.len());
    assert!(ea[q - 1].max(eb[q - 1]) > 1e-2);
    assert!(worst(&ea[q..]) < 1e-6 && worst(&eb[q..]) < 1e-6);
}

#[test]
fn observer_markov_parameters_reproduce_the_outputs() {
    // Independent of the recursion: the per-step observer model must predict y(k) of a fresh
    // run from its own inputs and outputs.
    let truth = random_system(2, 1, 60, 80);
    let data = ensemble(&truth, 20, 4, 1.0, 0.0, 81);
    let fresh = ensemble(&truth, 1, 0, 1.0, 0.0, 82);
    let tvokid = TvokidParams {
        future_steps: 3,
        past_steps: 3,
        order: Some(2),
        observer_order: 4,
    }
    .check()
    .unwrap();
    let observer = tvokid.observer_markov(&data.view()).unwrap();
    let run = &fresh.trajectories()[0];
    for k in 1..=60 {
        let mut y = if k < 60 {
            observer.feedthrough(k) * run.u().column(k)
        } else {
            nalgebra::DVector::zeros(2)
        };
        for j in 1..=4.min(k) {
            y += observer.input_terms(k).columns(j - 1, 1) * run.u().column(k - j);
            y -= observer.output_terms(k).columns(2 * (j - 1), 2) * run.x().column(k - j);
        }
        let err = (&y - run.x().column(k)).norm() / run.x().column(k).norm().max(1e-12);
        assert!(err < 1e-8, "step {k}: observer prediction error {err:e}");
    }
}

#[test]
fn noisy_ensembles_give_finite_models_with_sensible_predictions() {
    let truth = oscillator(1000);
    let data = ensemble(&truth, 40, 40, 4.0, 1e-3, 5);
    let test = ensemble(&truth, 8, 0, 4.0, 0.0, 6);
    let Fit {
        model,
        diagnostics: summary,
    } = TvokidParams {
        future_steps: 10,
        past_steps: 10,
        observer_order: 10,
        ..Default::default()
    }
    .check()
    .unwrap()
    .fit(&data.view())
    .unwrap();
    assert_eq!(model.horizon(), 1000);
    assert_eq!(summary.copied_steps, 10);
    let loss = ltvkit::metrics::prediction_loss(&model, &test.view()).unwrap();
    assert_eq!(loss.diverged, 0);
    assert!(loss.mean.is_finite(), "{loss:?}");
}

#[test]
fn too_few_runs_and_bad_parameters_are_clear_errors() {
    let truth = random_system(2, 1, 40, 90);
    // (o + 1)·r + n = 4·1 + 2 = 6 runs needed for o = 3.
    let params = TvokidParams {
        future_steps: 3,
        past_steps: 3,
        order: Some(2),
        observer_order: 3,
    };
    let few = ensemble(&truth, 5, 4, 1.0, 0.0, 91);
    let err = params.check().unwrap().fit(&few.view()).unwrap_err();
    assert!(matches!(err, Error::InsufficientData { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("needs at least (o + 1)·r + n = 6 forced runs from rest")
            && err.to_string().ends_with("got 5"),
        "{err}"
    );
    let enough = ensemble(&truth, 6, 4, 1.0, 0.0, 91);
    assert!(params.check().unwrap().fit(&enough.view()).is_ok());

    let err = TvokidParams {
        observer_order: 0,
        ..params
    }
    .check()
    .unwrap_err();
    assert!(err.to_string().contains("`observer_order`"), "{err}");
    let err = TvokidParams {
        observer_order: 41,
        ..params
    }
    .check()
    .unwrap()
    .fit(&enough.view())
    .unwrap_err();
    assert!(err.to_string().contains("longer than the data"), "{err}");
    let err = TvokidParams {
        past_steps: 1,
        ..params
    }
    .check()
    .unwrap()
    .fit(&enough.view())
    .unwrap_err();
    assert!(err.to_string().contains("past_steps·r"), "{err}");
    let no_free = ensemble(&truth, 10, 0, 1.0, 0.0, 92);
    let err = params.check().unwrap().fit(&no_free.view()).unwrap_err();
    assert!(err.to_string().contains("free responses"), "{err}");
}

#[test]
fn names_and_hyperparameters() {
    let params = TvokidParams {
        future_steps: 10,
        past_steps: 10,
        observer_order: 10,
        ..Default::default()
    };
    let tvokid = params.check().unwrap();
    assert_eq!(Tvokid::NAME, "tvokid");
    assert_eq!(Tvokid::describe(&params), "o=10 p=q=10");
    assert_eq!(
        tvokid.hankel(4).order,
        4,
        "the order defaults to the state count"
    );
    let short: TvokidParams = serde_json::from_str("{\"o\": 10, \"p\": 10, \"q\": 10}").unwrap();
    assert_eq!(short, params);
    // The default grid: every observer order for every Hankel size, sizes outer.
    let grid = Tvokid::grid(&TvokidParams::default(), &Default::default());
    assert_eq!(grid.len(), 12);
    assert_eq!((grid[0].observer_order, grid[0].future_steps), (2, 10));
    assert_eq!((grid[11].observer_order, grid[11].past_steps), (15, 20));
}

#[test]
fn identical_results_for_any_thread_count() {
    let (_, data, tvokid) = long_horizon_case(3, 2, 3, 95);
    let fit_with = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| tvokid.fit(&data.view()).unwrap())
    };
    assert_eq!(fit_with(1), fit_with(4));
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]

        /// Random shapes, observer orders and Hankel sizes: noise-free TVOKID/TVERA is exact.
        #[test]
        fn tvokid_is_exact_for_random_shapes(
            n in 1usize..=3,
            r in 1usize..=2,
            o in 1usize..=4,
            extra_q in 0usize..3,
            horizon in 20usize..60,
            seed in 0u64..1000,
        ) {
            let (p, q) = (2, n.div_ceil(r) + extra_q);
            let truth = random_system(n, r, horizon, seed);
            let data = ensemble(&truth, (o + 1) * r + n + 3, n + 3, 1.0, 0.0, seed + 1);
            let tvokid = TvokidParams { future_steps: p, past_steps: q, order: Some(n), observer_order: o }.check().unwrap();
            let Fit {
        model,
        diagnostics: summary,
    } = tvokid.fit(&data.view()).unwrap();
            let (ea, eb) = physical_errors(&model, &truth, summary.realized_steps);
            let w = worst(&ea).max(worst(&eb));
            prop_assert!(w < 1e-6, "worst relative error {:e}", w);
        }
    }
}

/// The defaults work on a system the paper never saw: with three states and two inputs the
/// realization order follows from the data, and both realization methods recover a smoothly
/// varying system from a noise-free ensemble with no hyperparameter given (on the steps they
/// realize; the last `future_steps` copy the last realized one). TVERA's direct regression is
/// exact only as far as its 31-step window covers the system's memory (here 0.75^31 ≈ 1e-4).
#[test]
fn defaults_fit_a_three_state_two_input_system() {
    let horizon = 400;
    let a = |k: usize| {
        let s = 0.05 * (0.01 * k as f64).sin();
        DMatrix::from_row_slice(
            3,
            3,
            &[0.7, 0.1 + s, 0.0, -0.1, 0.65, 0.05, 0.0, -0.05, 0.72],
        )
    };
    let b = DMatrix::from_row_slice(3, 2, &[0.1, 0.0, 0.0, 0.1, 0.05, 0.05]);
    let truth = LtvModel::new((0..horizon).map(a).collect(), vec![b; horizon], 0.01).unwrap();
    let data = ensemble(&truth, 70, 8, 1.0, 0.0, 301);
    let realized = horizon - 20;
    let test = ensemble(&truth.steps(0..realized).unwrap(), 6, 0, 1.0, 0.0, 302);
    let tvokid = TvokidParams::default()
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap();
    assert_eq!(tvokid.diagnostics.order, 3);
    assert_eq!(tvokid.diagnostics.realized_steps, realized);
    assert!(tvokid.diagnostics.warnings.is_empty());
    let tvera = TveraParams::default()
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap();
    assert_eq!(tvera.diagnostics.order, 3);
    for (name, model, tol) in [
        ("tvokid", &tvokid.model, 1e-9),
        ("tvera", &tvera.model, 1e-3),
    ] {
        let loss = prediction_loss(model, &test.view()).unwrap().mean;
        eprintln!("{name} with defaults: test loss {loss:e}");
        assert!(loss < tol, "{name}: {loss:e}");
    }
}

/// Forced runs that do not start from rest are reported in the diagnostics.
#[test]
fn forced_runs_away_from_rest_are_a_warning() {
    let truth = random_system(2, 1, 40, 310);
    let data = ensemble(&truth, 20, 6, 1.0, 0.0, 311);
    let (mut runs, dt) = (data.clone().into_trajectories(), data.dt());
    for run in runs.iter_mut().filter(|r| !r.is_free()).take(3) {
        let (mut x, u, free) = run.clone().into_parts();
        x.column_mut(0).fill(0.5);
        *run = Trajectory::new(x, u).unwrap().with_free(free);
    }
    let shifted = Dataset::new(runs, dt, 0.0).unwrap();
    let params = TvokidParams {
        future_steps: 4,
        past_steps: 4,
        ..TvokidParams::default()
    };
    let clean = params.check().unwrap().fit(&data.view()).unwrap();
    assert!(clean.diagnostics.warnings.is_empty());
    let fit = params.check().unwrap().fit(&shifted.view()).unwrap();
    let warnings = &fit.diagnostics.warnings;
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].starts_with("3 of 20 forced runs do not start from rest"),
        "{warnings:?}"
    );
}

/// The grid's shared observer estimates and Markov recoveries (to the largest size's lags) give
/// what fitting each point on its own gives, bitwise,
/// including a point that fails its data checks.
#[test]
fn grid_fits_equal_independent_fits() {
    let truth = oscillator(300);
    let data = ensemble(&truth, 20, 12, 4.0, 1e-3, 11);
    let grid: Vec<TvokidParams> = [(4, 2), (6, 2), (4, 3), (8, 3), (6, 2), (4, 30)]
        .into_iter()
        .map(|(size, observer_order)| TvokidParams {
            future_steps: size,
            past_steps: size,
            observer_order,
            ..Default::default()
        })
        .collect();
    let shared = Tvokid::fit_grid(&grid, &data.view());
    assert_eq!(shared.len(), grid.len());
    for (params, shared) in grid.iter().zip(&shared) {
        let alone = params.check().unwrap().fit(&data.view());
        match (shared, &alone) {
            (Ok(a), Ok(b)) => {
                assert_eq!(a.model, b.model, "{params:?}");
                assert_eq!(a.diagnostics, b.diagnostics, "{params:?}");
            }
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
            _ => panic!(
                "{params:?}: grid {:?} vs alone {:?}",
                shared.is_ok(),
                alone.is_ok()
            ),
        }
    }
    assert!(
        shared[5].is_err(),
        "observer order 30 needs more forced runs than 20"
    );
}
