//! Closed-loop tracking on the true plants: against the model rollout where the model is exact,
//! determinism, and the tracking figures of the linearization model on the default `ltv` plant.

use ltvkit::control::{design, Lqr, TrackingLaw};
use ltvkit::LtvModel;
use ltvkit_bench::config::{ControlConfig, PlantConfig};
use ltvkit_bench::plant::{Plant, Scenario};
use ltvkit_bench::tracking::{reference, track, weights};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The plant's own one-step map, probed: RK4 on a linear ODE under a held input is a linear map
/// of `(x, u)`, so for a disturbance-free linear plant these columns are its exact discretization.
fn probed_model(plant: &Plant) -> LtvModel {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (a, b) = (0..plant.steps())
        .map(|k| {
            let c1 = plant.step(k, [1.0, 0.0], 0.0, &mut rng);
            let c2 = plant.step(k, [0.0, 1.0], 0.0, &mut rng);
            let g = plant.step(k, [0.0, 0.0], 1.0, &mut rng);
            (
                DMatrix::from_row_slice(2, 2, &[c1[0], c2[0], c1[1], c2[1]]),
                DMatrix::from_row_slice(2, 1, &[g[0], g[1]]),
            )
        })
        .unzip();
    LtvModel::new(a, b, plant.dt()).unwrap()
}

/// `x(k+1) = A x + B u` on the model with `u = -K x + f` (optimal) or `u = -K (x - r)`
/// (error feedback), written out independently of the library.
fn model_closed_loop(
    model: &LtvModel,
    lqr: &Lqr,
    law: TrackingLaw,
    r: &DMatrix<f64>,
    x0: [f64; 2],
) -> DMatrix<f64> {
    let n = model.horizon();
    let mut x = DMatrix::zeros(2, n + 1);
    let mut xk = DVector::from_column_slice(&x0);
    x.set_column(0, &xk);
    for k in 0..n {
        let u = match law {
            TrackingLaw::Optimal => &lqr.f[k] - &lqr.k[k] * &xk,
            TrackingLaw::ErrorFeedback => -(&lqr.k[k] * (&xk - r.column(k))),
        };
        xk = model.a(k) * &xk + model.b(k) * u;
        x.set_column(k + 1, &xk);
    }
    x
}

/// The optimal law, the one the tracking tests below check.
fn optimal() -> ControlConfig {
    ControlConfig {
        law: TrackingLaw::Optimal,
        ..ControlConfig::default()
    }
}

fn assert_closed_loop_matches_model(
    plant: &Plant,
    model: &LtvModel,
    config: &ControlConfig,
    tol: f64,
) {
    let tracking = track(plant, model, config, 7).unwrap();
    let weights = weights(config, 1).unwrap();
    let r = reference(config, plant.dt(), model.horizon());
    let lqr = design(model, &weights, &r).unwrap();
    for (run, &x0) in tracking.runs.iter().zip(&config.initial_conditions) {
        let expected = model_closed_loop(model, &lqr, config.law, &r, x0);
        let diff = (&run.run.x - &expected).amax();
        eprintln!("x0 = {x0:?}: max |closed loop - model rollout| = {diff:e}");
        assert!(
            diff <= tol,
            "x0 = {x0:?}: closed loop vs model rollout {diff:e}"
        );
    }
}

#[test]
fn exact_discretization_closed_loop_equals_model_rollout() {
    // Default time-varying LTV plant, model = its own (linear) one-step map.
    let plant = Plant::new(Scenario::Ltv, &PlantConfig::default()).unwrap();
    let model = probed_model(&plant);
    assert_closed_loop_matches_model(&plant, &model, &optimal(), 1e-8);
    // The default, the paper's error-feedback law, likewise.
    let paper = ControlConfig::default();
    assert_eq!(paper.law, TrackingLaw::ErrorFeedback);
    assert_closed_loop_matches_model(&plant, &model, &paper, 1e-8);
}

#[test]
fn zoh_linearization_is_exact_for_constant_parameters() {
    // With ω_p = 0 the LTV plant is time invariant and its zero-order-hold linearization is
    // exact up to the RK4 truncation error.
    let config = PlantConfig {
        omega_p: 0.0,
        ..PlantConfig::default()
    };
    let plant = Plant::new(Scenario::Ltv, &config).unwrap();
    assert_closed_loop_matches_model(&plant, &plant.linearization().unwrap(), &optimal(), 1e-8);
}

#[test]
fn reference_is_the_sum_of_sines_and_its_derivative() {
    let config = ControlConfig::default();
    let dt = 1e-3;
    let r = reference(&config, dt, 5000);
    assert_eq!(r.shape(), (2, 5001));
    for k in [0, 1, 1234, 5000] {
        let t = k as f64 * dt;
        let r1 = 2.0 * (0.6 * t).sin() + 0.5 * (1.7 * t).sin();
        assert!((r[(0, k)] - r1).abs() < 1e-15);
    }
    for k in 1..5000 {
        let central = (r[(0, k + 1)] - r[(0, k - 1)]) / (2.0 * dt);
        assert!((r[(1, k)] - central).abs() < 1e-5, "step {k}");
    }
}

#[test]
fn linearization_tracks_the_default_ltv_plant() {
    let plant = Plant::new(Scenario::Ltv, &PlantConfig::default()).unwrap();
    let config = optimal();
    let tracking = track(&plant, &plant.linearization().unwrap(), &config, 42).unwrap();
    let s = tracking.stats;
    eprintln!(
        "ltv / linearization: mean |e| = {:.6e}, std = {:.6e}, RMSE = {:.6e}",
        s.mean, s.std, s.rmse
    );
    for (i, r) in tracking.per_run.iter().enumerate() {
        eprintln!(
            "  x0 = {:?}: mean |e| = {:.6e}, RMSE = {:.6e}",
            config.initial_conditions[i], r.mean, r.rmse
        );
    }
    let lti = track(&plant, &plant.nominal_lti().unwrap(), &config, 42)
        .unwrap()
        .stats;
    eprintln!(
        "ltv / nominal LTI: mean |e| = {:.6e}, std = {:.6e}, RMSE = {:.6e}",
        lti.mean, lti.std, lti.rmse
    );
    let late = tracking
        .runs
        .iter()
        .flat_map(|r| r.error[500..].iter())
        .fold(0.0f64, |m, &e| m.max(e));
    eprintln!("  max |e| over t >= 5 s: {late:.3e}");
    // The statistics are those of the recorded errors (an independent recomputation).
    let errors: Vec<f64> = tracking
        .runs
        .iter()
        .flat_map(|r| {
            let x = &r.run.x;
            (1..x.ncols()).map(|k| (x[(0, k)] - tracking.reference[(0, k)]).abs())
        })
        .collect();
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    assert!((s.mean - mean).abs() <= 1e-12 * mean && (s.rmse - rmse).abs() <= 1e-12 * rmse);
    // Good tracking: the error is a small fraction of the reference amplitude (~2.5) and the
    // initial offsets (up to 2) are removed.
    assert!(s.mean < 0.1 && s.rmse < 0.3, "{s:?}");
    for run in &tracking.runs {
        let tail = &run.error[500..];
        assert!(
            tail.iter().all(|&e| e < 0.05),
            "late error {:e}",
            tail.iter().cloned().fold(0.0, f64::max)
        );
    }
}

#[test]
fn tracking_is_deterministic_and_independent_of_threads() {
    let plant = Plant::new(Scenario::Nld, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    let on = |threads: usize, seed: u64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| track(&plant, &model, &config, seed).unwrap())
    };
    let one = on(1, 3);
    assert_eq!(one, on(2, 3));
    // NLD's disturbance is random: another seed gives another realization.
    assert_ne!(one.runs[0].run.x, on(2, 4).runs[0].run.x);
}

#[test]
fn mismatched_model_or_config_is_a_named_error() {
    let plant = Plant::new(Scenario::Ltv, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    let coarse = model.with_dt(0.02).unwrap();
    let err = track(&plant, &coarse, &config, 0).unwrap_err().to_string();
    assert!(err.contains("dt"), "{err}");
    let three = LtvModel::time_invariant(DMatrix::identity(3, 3), DMatrix::zeros(3, 1), 1000, 0.01)
        .unwrap();
    let err = track(&plant, &three, &config, 0).unwrap_err().to_string();
    assert!(
        err.contains("model states") && err.contains("got 3"),
        "{err}"
    );
    // The horizon must be the plant's: shorter is an error as longer is.
    for steps in [10, 1001] {
        let other =
            LtvModel::time_invariant(DMatrix::identity(2, 2), DMatrix::zeros(2, 1), steps, 0.01)
                .unwrap();
        let err = track(&plant, &other, &config, 0).unwrap_err().to_string();
        assert!(
            err.contains(&format!("the model covers {steps} steps")),
            "{err}"
        );
    }
    let empty = ControlConfig {
        initial_conditions: vec![],
        ..ControlConfig::default()
    };
    let err = track(&plant, &model, &empty, 0).unwrap_err().to_string();
    assert!(err.contains("initial_conditions"), "{err}");
}

#[test]
fn track_uses_the_documented_closed_loop_stream() {
    use ltvkit_bench::experiment::{rng_for, stream, Split};
    use ltvkit_bench::tracking::run;
    let plant = Plant::new(Scenario::Nld, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    let tracking = track(&plant, &model, &config, 11).unwrap();
    let weights = weights(&config, 1).unwrap();
    let lqr = design(&model, &weights, &tracking.reference)
        .unwrap()
        .with_law(config.law, &tracking.reference)
        .unwrap();
    for (i, &x0) in config.initial_conditions.iter().enumerate() {
        let mut rng = rng_for(11, Scenario::Nld, Split::Test, i, stream::CLOSED_LOOP);
        let alone = run(&plant, &lqr, &tracking.reference, x0, &mut rng).unwrap();
        assert_eq!(alone, tracking.runs[i]);
    }
}

/// The closed loops run side by side are bitwise the library's closed loop of each run alone
/// (`control::simulate` on the plant's single step), in every scenario, for more runs than
/// lanes.
#[test]
fn side_by_side_closed_loops_are_the_library_closed_loop_of_each_run() {
    use ltvkit::control::{simulate, StepFn};
    use ltvkit_bench::tracking::run_lanes;
    let config = ControlConfig::default();
    let x0: Vec<[f64; 2]> = (0..7).map(|i| [i as f64 - 3.0, 0.2 * i as f64]).collect();
    for scenario in Scenario::ALL {
        let plant = Plant::new(scenario, &PlantConfig::default()).unwrap();
        let model = plant.linearization().unwrap();
        let reference = reference(&config, plant.dt(), model.horizon());
        let lqr = design(&model, &weights(&config, 1).unwrap(), &reference)
            .unwrap()
            .with_law(config.law, &reference)
            .unwrap();
        let mut rngs: Vec<ChaCha8Rng> = (0..x0.len() as u64)
            .map(ChaCha8Rng::seed_from_u64)
            .collect();
        let together = run_lanes(&plant, &lqr, &reference, &x0, &mut rngs).unwrap();
        for (i, x) in x0.iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
            let system = StepFn::new(2, 1, |k, x: &[f64], u: &[f64], next: &mut [f64]| {
                next.copy_from_slice(&plant.step(k, [x[0], x[1]], u[0], &mut rng));
            });
            let alone = simulate(&lqr, system, x).unwrap();
            let bits = |m: &DMatrix<f64>| -> Vec<u64> { m.iter().map(|v| v.to_bits()).collect() };
            assert_eq!(
                bits(&together[i].run.x),
                bits(&alone.x),
                "{scenario}, run {i}"
            );
            assert_eq!(
                bits(&together[i].run.u),
                bits(&alone.u),
                "{scenario}, run {i}"
            );
        }
    }
}

#[test]
fn side_by_side_closed_loops_reject_bad_inputs() {
    use ltvkit_bench::tracking::run_lanes;
    let plant = Plant::new(Scenario::Ltv, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    let config = ControlConfig::default();
    let reference = reference(&config, plant.dt(), model.horizon());
    let lqr = design(&model, &weights(&config, 1).unwrap(), &reference).unwrap();
    let mut one = vec![ChaCha8Rng::seed_from_u64(0)];
    let err = run_lanes(&plant, &lqr, &reference, &[[0.0; 2]; 2], &mut one).unwrap_err();
    assert!(
        err.to_string().contains("one per initial state (2)"),
        "{err}"
    );
    let mut two = vec![ChaCha8Rng::seed_from_u64(0), ChaCha8Rng::seed_from_u64(1)];
    let err = run_lanes(
        &plant,
        &lqr,
        &reference,
        &[[0.0; 2], [f64::NAN, 1.0]],
        &mut two,
    )
    .unwrap_err();
    assert!(err.to_string().contains("initial state"), "{err}");
}
