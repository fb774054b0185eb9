//! TVERA with directly estimated Markov parameters, on ensembles of random known LTV systems.

mod tvera_support;

use ltvkit::identify::markov::MarkovParameters;
use ltvkit::identify::tvera::{realize, HankelShape, Junction, Tvera, TveraParams};
use ltvkit::prelude::*;
use nalgebra::DMatrix;
use tvera_support::{
    eigenvalue_distance, ensemble, oscillator, physical_errors, random_system,
    raw_output_transition, raw_step_invariant, transition, true_markov,
};

/// (states n, inputs r) of the acceptance cases.
const SHAPES: [(usize, usize); 4] = [(2, 1), (2, 2), (3, 1), (3, 2)];

/// A horizon the window covers completely: the direct regression is then exact.
fn short_horizon_case(n: usize, r: usize, seed: u64) -> (LtvModel, Dataset, Tvera) {
    let (p, q, horizon) = (3, 3, 14);
    let truth = random_system(n, r, horizon, seed);
    let forced = (horizon + 1) * r + 6;
    let data = ensemble(&truth, forced, 2 * n + 4, 1.0, 0.0, seed + 100);
    let tvera = TveraParams {
        future_steps: p,
        past_steps: q,
        order: Some(n),
        window: Some(horizon),
    }
    .check()
    .unwrap();
    (truth, data, tvera)
}

#[test]
fn direct_markov_parameters_are_exact_when_the_window_covers_the_past() {
    for (case, &(n, r)) in SHAPES.iter().enumerate() {
        let (truth, data, tvera) = short_horizon_case(n, r, 10 + case as u64);
        let markov = tvera.markov_parameters(&data.view()).unwrap();
        let reference = true_markov(&truth, markov.max_lag());
        let err = markov.max_relative_error(&reference, 1..=truth.horizon(), markov.max_lag());
        assert!(err < 1e-8, "n={n} r={r}: Markov relative error {err:e}");
        for k in 0..truth.horizon() {
            assert!(markov.feedthrough(k).norm() < 1e-9, "D_{k} should vanish");
        }
    }
}

#[test]
fn realized_model_matches_the_true_system_in_physical_coordinates() {
    for (case, &(n, r)) in SHAPES.iter().enumerate() {
        let (truth, data, tvera) = short_horizon_case(n, r, 20 + case as u64);
        let Fit {
            model,
            diagnostics: summary,
        } = tvera.fit(&data.view()).unwrap();
        let p = tvera.hankel(1).future;
        assert_eq!(model.horizon(), truth.horizon());
        assert_eq!(summary.realized_steps, truth.horizon() - p);
        assert_eq!(summary.copied_steps, p);
        let (ea, eb) = physical_errors(&model, &truth, summary.realized_steps);
        let (wa, wb) = (
            ea.iter().fold(0.0, |m: f64, &v| m.max(v)),
            eb.iter().fold(0.0, |m: f64, &v| m.max(v)),
        );
        assert!(
            wa < 1e-6 && wb < 1e-6,
            "n={n} r={r}: A err {wa:e}, B err {wb:e}"
        );
        // Copied steps repeat the last realized one.
        let last = summary.realized_steps - 1;
        for k in summary.realized_steps..model.horizon() {
            assert_eq!(model.a(k), model.a(last));
            assert_eq!(model.b(k), model.b(last));
        }
        // Singular values: n significant ones, the rest at rounding level.
        for s in &summary.hankel_singular_values {
            assert!(
                s[n - 1] > 1e-3 * s[0],
                "order-n singular value too small: {s:?}"
            );
            if s.len() > n {
                assert!(s[n] < 1e-9 * s[0], "rank above n: {s:?}");
            }
        }
    }
}

#[test]
fn raw_realization_has_the_true_frame_independent_eigenvalues() {
    for (case, &(n, r)) in SHAPES.iter().enumerate() {
        let (truth, data, tvera) = short_horizon_case(n, r, 30 + case as u64);
        let real = tvera.realize(&data.view(), Junction::Transform).unwrap();
        let q = tvera.hankel(1).past;
        for k in 0..real.a.len() {
            let d = eigenvalue_distance(&raw_step_invariant(&real, k), &truth.a(k).clone_owned());
            assert!(d < 1e-6, "n={n} r={r} step {k}: eigenvalue distance {d:e}");
        }
        // Across the junction: from the free part into the forced part.
        let (k1, k2) = (0, q + 3);
        let d = eigenvalue_distance(
            &raw_output_transition(&real, k1, k2),
            &transition(&truth, k2, k1),
        );
        assert!(
            d < 1e-6,
            "n={n} r={r}: transition eigenvalue distance {d:e}"
        );
    }
}

#[test]
fn skipping_the_junction_transformation_breaks_the_model_at_the_junction() {
    for (case, &(n, r)) in SHAPES.iter().enumerate() {
        let (truth, data, tvera) = short_horizon_case(n, r, 20 + case as u64);
        let q = tvera.hankel(1).past;
        let skipped = tvera.realize(&data.view(), Junction::Skip).unwrap();
        let model = skipped.physical(truth.horizon(), truth.dt()).unwrap();
        let (ea, eb) = physical_errors(&model, &truth, skipped.a.len());
        // The step that crosses the junction is wrong; all others are still right.
        assert!(
            ea[q - 1].max(eb[q - 1]) > 1e-2,
            "n={n} r={r}: junction step error only {:e}/{:e}",
            ea[q - 1],
            eb[q - 1]
        );
        for k in (0..skipped.a.len()).filter(|&k| k != q - 1) {
            assert!(
                ea[k] < 1e-6 && eb[k] < 1e-6,
                "step {k} should not be affected"
            );
        }
        let d = eigenvalue_distance(
            &raw_output_transition(&skipped, 0, q + 3),
            &transition(&truth, q + 3, 0),
        );
        assert!(
            d > 1e-3,
            "n={n} r={r}: transition across the junction still matches ({d:e})"
        );
        // The transformation is a genuine change of frame, not the identity.
        let t = &skipped.summary.junction;
        assert!((t - DMatrix::identity(n, n)).norm() > 1e-2);
    }
}

#[test]
fn a_short_window_on_a_long_horizon_leaves_the_older_inputs_as_noise() {
    // The classical weakness of the direct route, kept visible: with w = p + q + 1 < N the
    // truncated past biases the estimate even on noise-free data.
    let truth = random_system(2, 1, 80, 7);
    let data = ensemble(&truth, 60, 8, 1.0, 0.0, 8);
    let tvera = TveraParams {
        future_steps: 3,
        past_steps: 3,
        order: Some(2),
        window: None,
    }
    .check()
    .unwrap();
    assert_eq!(tvera.window(), 7);
    let markov = tvera.markov_parameters(&data.view()).unwrap();
    let reference = true_markov(&truth, markov.max_lag());
    let early = markov.max_relative_error(&reference, 1..=7, 6);
    let late = markov.max_relative_error(&reference, 20..=80, 6);
    assert!(
        early < 1e-8,
        "the window covers the past up to step 7: {early:e}"
    );
    assert!(
        late > 1e-3,
        "older inputs should bias the estimate: {late:e}"
    );
}

#[test]
fn noisy_ensembles_give_finite_models_with_sensible_predictions() {
    let truth = oscillator(300);
    let data = ensemble(&truth, 40, 40, 4.0, 1e-3, 3);
    let test = ensemble(&truth, 8, 0, 4.0, 0.0, 4);
    let Fit {
        model,
        diagnostics: summary,
    } = TveraParams {
        future_steps: 10,
        past_steps: 10,
        ..Default::default()
    }
    .check()
    .unwrap()
    .fit(&data.view())
    .unwrap();
    assert_eq!(model.horizon(), 300);
    assert_eq!(summary.copied_steps, 10);
    let loss = ltvkit::metrics::prediction_loss(&model, &test.view()).unwrap();
    assert_eq!(loss.diverged, 0);
    assert!(loss.mean.is_finite(), "{loss:?}");
}

#[test]
fn identical_results_for_any_thread_count() {
    let (_, data, tvera) = short_horizon_case(3, 2, 40);
    let fit_with = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| tvera.fit(&data.view()).unwrap())
    };
    assert_eq!(fit_with(1), fit_with(3));
}

#[test]
fn names_and_hyperparameters() {
    let params = TveraParams {
        future_steps: 10,
        past_steps: 12,
        ..Default::default()
    };
    let tvera = params.check().unwrap();
    assert_eq!(Tvera::NAME, "tvera");
    assert_eq!(Tvera::describe(&params), "p=10 q=12");
    assert_eq!(tvera.window(), 23);
    assert_eq!(
        tvera.hankel(3).order,
        3,
        "the order defaults to the state count"
    );
    assert_eq!(TveraParams::default().window, None);
    // The serde form takes the paper's letters as aliases.
    let short: TveraParams = serde_json::from_str("{\"p\": 10, \"q\": 12}").unwrap();
    assert_eq!(short, params);
}

fn expect_err<T: std::fmt::Debug>(result: ltvkit::Result<T>, needle: &str) -> Error {
    let err = result.unwrap_err();
    assert!(err.to_string().contains(needle), "`{err}` lacks `{needle}`");
    err
}

#[test]
fn bad_parameters_and_data_are_clear_errors() {
    let params = TveraParams {
        future_steps: 3,
        past_steps: 3,
        order: Some(2),
        window: Some(10),
    };
    for (bad, needle) in [
        (
            TveraParams {
                future_steps: 0,
                ..params
            },
            "`future_steps`",
        ),
        (
            TveraParams {
                past_steps: 0,
                ..params
            },
            "`past_steps`",
        ),
        (
            TveraParams {
                order: Some(0),
                ..params
            },
            "`order`",
        ),
        (
            TveraParams {
                window: Some(5),
                ..params
            },
            "at least future_steps + past_steps = 6",
        ),
    ] {
        let err = bad.check().unwrap_err();
        assert!(err.to_string().contains(needle), "`{err}` lacks `{needle}`");
    }

    let truth = random_system(2, 1, 12, 1);
    let data = ensemble(&truth, 30, 6, 1.0, 0.0, 2);
    let fit = |p: TveraParams| p.check().unwrap().fit(&data.view());
    expect_err(
        fit(TveraParams {
            window: Some(13),
            ..params
        }),
        "longer than the data",
    );
    expect_err(
        fit(TveraParams {
            future_steps: 1,
            order: Some(3),
            window: Some(10),
            ..params
        }),
        "future_steps·m",
    );
    expect_err(
        fit(TveraParams {
            past_steps: 1,
            window: Some(10),
            ..params
        }),
        "past_steps·r",
    );
    expect_err(
        fit(TveraParams {
            order: Some(3),
            ..params
        }),
        "exceeds the 2 measured states",
    );
    expect_err(
        fit(TveraParams {
            future_steps: 6,
            past_steps: 6,
            window: Some(12),
            ..params
        }),
        "needs at least future_steps + past_steps + 1 = 13",
    );

    let few = ensemble(&truth, 10, 6, 1.0, 0.0, 2);
    let err = expect_err(
        params.check().unwrap().fit(&few.view()),
        "needs at least (w + 1)·r = 11",
    );
    assert!(matches!(
        err,
        Error::InsufficientData {
            needed: 11,
            got: 10,
            ..
        }
    ));

    let no_free = ensemble(&truth, 30, 0, 1.0, 0.0, 2);
    expect_err(
        params.check().unwrap().fit(&no_free.view()),
        "free responses",
    );
    let only_free = ensemble(&truth, 0, 6, 1.0, 0.0, 2);
    expect_err(
        params.check().unwrap().fit(&only_free.view()),
        "no forced runs",
    );

    let mut runs = data.trajectories().to_vec();
    let (x, mut u, free) = runs.pop().unwrap().into_parts();
    assert!(free);
    u[(0, 4)] = 1.0;
    runs.push(Trajectory::new(x, u).unwrap().with_free(true));
    let bad_free = Dataset::new(runs, data.dt(), 0.0).unwrap();
    expect_err(
        params.check().unwrap().fit(&bad_free.view()),
        "trajectory 35 free flag",
    );

    let mut runs = data.trajectories().to_vec();
    runs[3] = Trajectory::new(DMatrix::zeros(2, 11), DMatrix::zeros(1, 10)).unwrap();
    let ragged = Dataset::new(runs, data.dt(), 0.0).unwrap();
    expect_err(
        params.check().unwrap().fit(&ragged.view()),
        "trajectory 3 length",
    );
}

#[test]
fn an_empty_realization_is_an_error_not_a_panic() {
    let (_, data, tvera) = short_horizon_case(2, 1, 3);
    let mut real = tvera.realize(&data.view(), Junction::Transform).unwrap();
    real.a.clear();
    let err = real.physical(14, 0.01).unwrap_err();
    assert!(err.to_string().contains("cannot cover 14 steps"), "{err}");
    // An empty dataset cannot reach `fit`: the constructor refuses it.
    let err = Dataset::new(vec![], 0.01, 0.0).unwrap_err();
    assert!(err.to_string().contains("no trajectories"), "{err}");
}

#[test]
fn realize_validates_its_inputs() {
    let (truth, data, tvera) = short_horizon_case(2, 1, 4);
    let markov = tvera.markov_parameters(&data.view()).unwrap();
    let view = data.view();
    let free: Vec<_> = view.free().copied().collect();
    let shape = tvera.hankel(2);
    let zero_q = HankelShape { past: 0, ..shape };
    let err = realize(&markov, &free, zero_q, Junction::Transform).unwrap_err();
    assert!(err.to_string().contains("`past_steps`"), "{err}");
    let too_wide = HankelShape {
        future: 5,
        past: 5,
        ..shape
    };
    let err = realize(&markov, &free, too_wide, Junction::Transform).unwrap_err();
    assert!(
        err.to_string()
            .contains("lags up to future_steps + past_steps = 10"),
        "{err}"
    );
    let short = ensemble(&random_system(2, 1, 5, 9), 0, 4, 1.0, 0.0, 9);
    let short_free: Vec<_> = short.view().free().copied().collect();
    let err = realize(&markov, &short_free, shape, Junction::Transform).unwrap_err();
    assert!(err.to_string().contains("free response 0"), "{err}");
    // The happy path agrees with the identifier.
    let real = realize(&markov, &free, shape, Junction::Transform).unwrap();
    assert_eq!(
        real,
        tvera.realize(&data.view(), Junction::Transform).unwrap()
    );
    assert_eq!(
        real.physical(truth.horizon(), truth.dt()).unwrap(),
        tvera.fit(&data.view()).unwrap().model
    );
}

#[test]
fn markov_parameter_blocks_are_validated() {
    let err = MarkovParameters::new(2, 1, 3, vec![DMatrix::zeros(2, 3); 4], vec![]).unwrap_err();
    assert!(err.to_string().contains("Markov parameter steps"), "{err}");
    let err = MarkovParameters::new(
        2,
        1,
        3,
        vec![DMatrix::zeros(2, 3), DMatrix::zeros(2, 2)],
        vec![DMatrix::zeros(2, 1)],
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("Markov parameters at step 1"),
        "{err}"
    );
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]

        /// Random shapes, horizons and Hankel sizes: the noise-free realization is exact.
        #[test]
        fn realization_is_exact_for_random_shapes(
            n in 1usize..=3,
            r in 1usize..=2,
            extra_p in 0usize..3,
            extra_q in 0usize..3,
            extra_steps in 1usize..6,
            seed in 0u64..1000,
        ) {
            let p = n.div_ceil(n) + extra_p;
            let q = n.div_ceil(r) + extra_q;
            let horizon = p + q + extra_steps;
            let truth = random_system(n, r, horizon, seed);
            let data = ensemble(&truth, (horizon + 1) * r + 4, n + 3, 1.0, 0.0, seed + 1);
            let tvera = TveraParams { future_steps: p, past_steps: q, order: Some(n), window: Some(horizon) }.check().unwrap();
            let Fit {
        model,
        diagnostics: summary,
    } = tvera.fit(&data.view()).unwrap();
            prop_assert_eq!(summary.realized_steps, horizon - p);
            let (ea, eb) = physical_errors(&model, &truth, summary.realized_steps);
            let worst = ea.iter().chain(&eb).fold(0.0f64, |m, &v| m.max(v));
            prop_assert!(worst < 1e-6, "worst relative error {:e}", worst);
        }
    }
}
