//! Output-COSMIC against the published reference of the sid toolbox (`ltv_disc_io`), against
//! COSMIC when H = I, and on its error paths.

use ltvkit::identify::cosmic::{Cosmic, Lambda};
use ltvkit::identify::cosmic_io::{CosmicIoParams, CosmicIoStatus};
use ltvkit::identify::{Method, Params};
use ltvkit::nalgebra::DMatrix;
use ltvkit::Dataset;
use serde_json::Value;

/// The reference case: y (41 x 2), u (40), H (2 x 3), λ = 1e5, and the expected A (3 x 3 x
/// 40), B (3 x 1 x 40) and J per iteration, with relative tolerances 1e-2.
fn reference() -> Value {
    serde_json::from_str(include_str!("data/output_cosmic_reference.json")).unwrap()
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| match r {
            Value::Array(r) => r.iter().map(|x| x.as_f64().unwrap()).collect(),
            x => vec![x.as_f64().unwrap()],
        })
        .collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn relative(got: impl Iterator<Item = f64>, want: impl Iterator<Item = f64>) -> f64 {
    let (mut err, mut scale) = (0f64, 0f64);
    for (g, w) in got.zip(want) {
        err = err.max((g - w).abs());
        scale = scale.max(w.abs());
    }
    err / scale
}

fn reference_data() -> (Dataset, DMatrix<f64>) {
    let r = reference();
    let y = matrix(&r["input"]["Y"]);
    let u = matrix(&r["input"]["U"]);
    let data = Dataset::from_parts([(y.transpose(), u.transpose(), false)], 1.0, 0.0).unwrap();
    (data, matrix(&r["input"]["H"]))
}

/// The published case (partial H, 2 of 3 states observed): A, B and J at every iteration
/// within its tolerances (1e-2 relative; measured 6e-6 for A, 2e-5 for B, 1.1e-4 for J).
#[test]
fn reproduces_the_published_reference() {
    let r = reference();
    let (data, h) = reference_data();
    let fit = CosmicIoParams::new(h, 1e5)
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap();
    let tolerance = &r["tolerance"];
    let want =
        |key: &str, k: usize, i: usize, j: usize| r["output"][key][i][j][k].as_f64().unwrap();
    let index = |p: usize, q: usize| {
        (0..40).flat_map(move |k| (0..p).flat_map(move |i| (0..q).map(move |j| (k, i, j))))
    };
    let a = relative(
        index(3, 3).map(|(k, i, j)| fit.model.a(k)[(i, j)]),
        index(3, 3).map(|(k, i, j)| want("A", k, i, j)),
    );
    let b = relative(
        index(3, 1).map(|(k, i, j)| fit.model.b(k)[(i, j)]),
        index(3, 1).map(|(k, i, j)| want("B", k, i, j)),
    );
    assert!(a < tolerance["A_rel"].as_f64().unwrap(), "A: {a:e}");
    assert!(b < tolerance["B_rel"].as_f64().unwrap(), "B: {b:e}");
    let cost: Vec<f64> = r["output"]["Cost"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(fit.diagnostics.cost.len(), cost.len());
    for (t, (got, want)) in fit.diagnostics.cost.iter().zip(&cost).enumerate() {
        let rel = (got - want).abs() / want.abs();
        assert!(
            rel < tolerance["Cost_rel"].as_f64().unwrap(),
            "iteration {t}: {got} vs {want}"
        );
    }
    assert_eq!(
        (fit.diagnostics.status, fit.diagnostics.iterations),
        (CosmicIoStatus::Converged, 14)
    );
    assert!(fit.diagnostics.initialized_in_h_basis);
    // The states reproduce the outputs through H to the fit's accuracy.
    let h = matrix(&r["input"]["H"]);
    let y = matrix(&r["input"]["Y"]).transpose();
    assert!(
        (&h * &fit.diagnostics.states[0] - &y).amax() < 0.1,
        "{}",
        (&h * &fit.diagnostics.states[0] - &y).amax()
    );
}

fn ltv_runs(n: usize, count: usize, seed: u64) -> Dataset {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let parts: Vec<_> = (0..count)
        .map(|_| {
            let u = DMatrix::from_fn(1, n, |_, _| rng.random_range(-1.0..1.0));
            let mut x = DMatrix::zeros(2, n + 1);
            x[(0, 0)] = rng.random_range(-1.0..1.0);
            for k in 0..n {
                let w = 0.3 + 0.1 * (k as f64 / n as f64);
                let (p, v) = (x[(0, k)], x[(1, k)]);
                x[(0, k + 1)] = p + 0.1 * v;
                x[(1, k + 1)] =
                    -w * p + 0.9 * v + 0.1 * u[(0, k)] + 0.01 * rng.random_range(-1.0..1.0);
            }
            (x, u, false)
        })
        .collect();
    Dataset::from_parts(parts, 0.1, 0.0).unwrap()
}

/// The outputs `y = H x` of the runs, with their inputs.
fn observed(truth: &Dataset, h: &DMatrix<f64>) -> Dataset {
    let parts = truth
        .trajectories()
        .iter()
        .map(|t| (h * t.x(), t.u().clone(), false));
    Dataset::from_parts(parts, truth.dt(), 0.0).unwrap()
}

/// With H = I the states are the data and the model is COSMIC's, bitwise.
#[test]
fn identity_h_is_cosmic() {
    let data = ltv_runs(300, 4, 1);
    let fit = CosmicIoParams::new(DMatrix::identity(2, 2), 0.3)
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap();
    let cosmic = Cosmic::new(0.3).unwrap().fit(&data.view()).unwrap();
    assert_eq!(fit.model, cosmic.model);
    assert_eq!(fit.diagnostics.status, CosmicIoStatus::StatesRecovered);
    for (x, t) in fit.diagnostics.states.iter().zip(data.trajectories()) {
        assert_eq!(x, t.x());
    }
}

/// A tall H of full column rank recovers the states by weighted least squares (checked
/// against a dense solve) and fits COSMIC on them.
#[test]
fn full_rank_h_recovers_the_states() {
    let truth = ltv_runs(200, 3, 2);
    let h = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.5, 1.0, -0.2, 2.0]);
    let noise = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5]);
    let outputs = observed(&truth, &h);
    let params = CosmicIoParams {
        noise: Some(noise.clone()),
        ..CosmicIoParams::new(h.clone(), 0.3)
    };
    let fit = params.check().unwrap().fit(&outputs.view()).unwrap();
    let precision = noise.try_inverse().unwrap();
    for (x, t) in fit.diagnostics.states.iter().zip(outputs.trajectories()) {
        let dense = (h.transpose() * &precision * &h)
            .lu()
            .solve(&(h.transpose() * &precision * t.x()))
            .unwrap();
        assert!((x - &dense).amax() < 1e-10);
    }
    let cosmic = Cosmic::new(0.3).unwrap().fit(&truth.view()).unwrap();
    let rel = relative(
        fit.model.a_flat().iter().copied(),
        cosmic.model.a_flat().iter().copied(),
    );
    assert!(rel < 1e-8, "{rel:e}");
}

/// Position-only data of an LTV oscillator: the fit runs, J decreases to convergence or the
/// cap is reported, and the predicted positions follow the data.
#[test]
fn partial_observation_fits_and_reports_its_status() {
    let truth = ltv_runs(400, 6, 3);
    let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    let outputs = observed(&truth, &h);
    let fit = CosmicIoParams::new(h.clone(), 1.0)
        .check()
        .unwrap()
        .fit(&outputs.view())
        .unwrap();
    assert!(fit.diagnostics.cost.iter().all(|j| j.is_finite()));
    assert!(
        fit.diagnostics.cost.last().unwrap() < &fit.diagnostics.cost[0],
        "{:?}",
        fit.diagnostics.cost
    );
    for (x, t) in fit.diagnostics.states.iter().zip(outputs.trajectories()) {
        let fitted = &h * x;
        let rms = ((&fitted - t.x()).norm_squared() / t.x().len() as f64).sqrt();
        let scale = (t.x().norm_squared() / t.x().len() as f64).sqrt();
        assert!(rms < 0.05 * scale, "rms {rms} of {scale}");
    }
    let capped = CosmicIoParams {
        max_iterations: 2,
        ..CosmicIoParams::new(h, 1.0)
    };
    let capped = capped.check().unwrap().fit(&outputs.view()).unwrap();
    assert_eq!(
        (
            capped.diagnostics.status,
            capped.diagnostics.iterations,
            capped.diagnostics.cost.len()
        ),
        (CosmicIoStatus::IterationCap, 2, 2)
    );
}

/// Every bad setting or data is a named error, never a panic.
#[test]
fn bad_settings_and_data_are_named() {
    let (data, h) = reference_data();
    let message = |params: CosmicIoParams, data: &Dataset| match params.check() {
        Err(e) => e.to_string(),
        Ok(m) => m.fit(&data.view()).map(|_| ()).unwrap_err().to_string(),
    };
    let base = || CosmicIoParams::new(h.clone(), 1e5);
    let cases: Vec<(CosmicIoParams, &str)> = vec![
        (
            CosmicIoParams {
                h: DMatrix::zeros(0, 3),
                ..base()
            },
            "H",
        ),
        (
            CosmicIoParams {
                h: DMatrix::from_element(3, 3, 1.0),
                ..base()
            },
            "H",
        ),
        (
            CosmicIoParams {
                h: DMatrix::from_element(2, 3, f64::NAN),
                ..base()
            },
            "H",
        ),
        (
            CosmicIoParams {
                noise: Some(DMatrix::identity(3, 3)),
                ..base()
            },
            "noise covariance R",
        ),
        (
            CosmicIoParams {
                noise: Some(-DMatrix::identity(2, 2)),
                ..base()
            },
            "noise covariance R",
        ),
        (
            CosmicIoParams {
                noise: Some(DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0])),
                ..base()
            },
            "symmetric",
        ),
        (
            CosmicIoParams {
                tolerance: 0.0,
                ..base()
            },
            "tolerance",
        ),
        (
            CosmicIoParams {
                max_iterations: 0,
                ..base()
            },
            "max_iterations",
        ),
        (
            CosmicIoParams {
                lambda: Lambda::Scalar(-1.0),
                ..base()
            },
            "lambda",
        ),
    ];
    for (params, needle) in cases {
        let err = message(params, &data);
        assert!(err.contains(needle), "{needle}: {err}");
    }
    let short = data.trajectories()[0].clone().into_parts();
    let short = Dataset::from_parts(
        [(
            short.0.columns(0, 11).into_owned(),
            short.1.columns(0, 10).into_owned(),
            false,
        )],
        1.0,
        0.0,
    )
    .unwrap();
    let err = message(base(), &short);
    assert!(err.contains("at least 20 steps"), "{err}");
    let free = data.trajectories()[0].clone().into_parts();
    let free = Dataset::from_parts([(free.0, DMatrix::zeros(0, 40), false)], 1.0, 0.0).unwrap();
    let err = message(base(), &free);
    assert!(err.contains("needs inputs"), "{err}");
}

/// Output-COSMIC through the registry, its matrices as JSON (rows, or `"1 0; 0 1"` text), is
/// the fit of its parameters; its diagnostics carry no states (they are as large as the data).
#[test]
fn the_registry_fits_output_cosmic_from_json() {
    use ltvkit::identify::{Registry, Training};
    use serde_json::json;
    let truth = ltv_runs(150, 4, 7);
    let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    let outputs = observed(&truth, &h);
    let direct = CosmicIoParams {
        max_iterations: 5,
        ..CosmicIoParams::new(h, 0.3)
    }
    .check()
    .unwrap()
    .fit(&outputs.view())
    .unwrap();
    let registry = Registry::builtin();
    let method = registry.get("cosmic_io").unwrap();
    for h in [json!([[1, 0]]), json!("1 0")] {
        let params = json!({"h": h, "lambda": 0.3, "max_iterations": 5});
        let fit = method
            .fit(&params, Training::Data(&outputs.view()))
            .unwrap();
        assert_eq!(fit.model, direct.model);
        assert_eq!(fit.diagnostics["iterations"], direct.diagnostics.iterations);
        assert!(fit.diagnostics.get("states").is_none());
        assert_eq!(fit.params["h"], json!([[1.0, 0.0]]));
    }
    let err = method
        .fit(&json!({}), Training::Data(&outputs.view()))
        .unwrap_err();
    assert!(err.to_string().contains("`h`"), "{err}");
}
