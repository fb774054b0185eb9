//! `ltvkit track`: closed-loop statistics on the true plant, the trajectories file, and errors.

mod common;

use std::fs;

use nalgebra::DMatrix;

use ltvkit::LtvModel;
use ltvkit_io as io;

use common::{fails_keeping_output, json, ltvkit, ltvkit_line, ok};

#[test]
fn linearization_tracks_ltv_and_the_runs_file_is_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&ltvkit_line(
        d,
        "baseline --scenario ltv --kind linearization --out lin.npz",
    ));
    let out = ok(&ltvkit_line(
        d,
        "track --model lin.npz --scenario ltv --json --out runs.npz",
    ));
    let v = json(&out);
    let (mean, std, rmse) = (
        v["mean"].as_f64().unwrap(),
        v["std"].as_f64().unwrap(),
        v["rmse"].as_f64().unwrap(),
    );
    assert!(mean > 0.0 && mean < 0.5, "mean |e| {mean}");
    // RMSE² = mean² + std² (population statistics of the same errors).
    assert!((rmse * rmse - (mean * mean + std * std)).abs() <= 1e-12 * rmse * rmse);
    assert_eq!(v["per_initial_condition"].as_array().unwrap().len(), 4);

    // The runs file: x1 - r1 recomputed from its arrays gives the reported statistics.
    let runs = io::read_dataset(&d.join("runs.npz")).unwrap();
    assert_eq!((runs.len(), runs.horizon()), (4, 1000));
    let mut npz = npyz::npz::NpzArchive::open(d.join("runs.npz")).unwrap();
    let reference: Vec<f64> = npz
        .by_name("reference")
        .unwrap()
        .unwrap()
        .into_vec()
        .unwrap();
    let stored: Vec<f64> = npz.by_name("error").unwrap().unwrap().into_vec().unwrap();
    let mut errors = Vec::new();
    for (l, t) in runs.trajectories().iter().enumerate() {
        assert_eq!(
            t.x()[(0, 0)],
            [-1.0, 0.0, 1.0, 2.0][l],
            "initial condition of run {l}"
        );
        for k in 0..=1000 {
            let e = (t.x()[(0, k)] - reference[2 * k]).abs();
            assert_eq!(e, stored[l * 1001 + k]);
            if k >= 1 {
                errors.push(e);
            }
        }
    }
    let own_mean = errors.iter().sum::<f64>() / errors.len() as f64;
    assert!(
        (own_mean - mean).abs() <= 1e-12 * mean,
        "{own_mean} vs {mean}"
    );
    // The reference is r1 = 2 sin(0.6 t) + 0.5 sin(1.7 t) of the default configuration.
    let t = 3.0f64;
    let r1 = 2.0 * (0.6 * t).sin() + 0.5 * (1.7 * t).sin();
    assert!((reference[2 * 300] - r1).abs() < 1e-12);

    // Deterministic: the same seed gives the same statistics; CSV output too.
    let again = ok(&ltvkit_line(
        d,
        "track --model lin.npz --scenario ltv --json --out runs.csv",
    ));
    assert_eq!(again, out);
    assert_eq!(io::read_dataset(&d.join("runs.csv")).unwrap(), runs);
}

#[test]
fn the_true_plant_penalizes_the_nominal_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let rmse = |kind: &str| {
        let model = format!("{kind}.npz");
        ok(&ltvkit(
            d,
            &[
                "baseline",
                "--scenario",
                "reconfig",
                "--kind",
                kind,
                "--out",
                &model,
            ],
        ));
        let out = ok(&ltvkit(
            d,
            &[
                "track",
                "--model",
                &model,
                "--scenario",
                "reconfig",
                "--json",
            ],
        ));
        let v = json(&out);
        v["rmse"].as_f64().unwrap()
    };
    let (lin, lti) = (rmse("linearization"), rmse("nominal-lti"));
    assert!(lin.is_finite() && lti.is_finite());
    assert!(lti > lin, "nominal-lti rmse {lti} vs linearization {lin}");
}

#[test]
fn track_errors_are_one_line_and_keep_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let three = LtvModel::time_invariant(DMatrix::identity(3, 3), DMatrix::zeros(3, 1), 1000, 0.01)
        .unwrap();
    io::write_model(&d.join("three.npz"), &three).unwrap();
    let long = LtvModel::time_invariant(DMatrix::identity(2, 2), DMatrix::zeros(2, 1), 1500, 0.01)
        .unwrap();
    io::write_model(&d.join("long.npz"), &long).unwrap();
    let short =
        LtvModel::time_invariant(DMatrix::identity(2, 2), DMatrix::zeros(2, 1), 400, 0.01).unwrap();
    io::write_model(&d.join("short.npz"), &short).unwrap();
    let coarse =
        LtvModel::time_invariant(DMatrix::identity(2, 2), DMatrix::zeros(2, 1), 100, 0.1).unwrap();
    io::write_model(&d.join("coarse.npz"), &coarse).unwrap();
    let bad_control = d.join("control.toml");
    fs::write(&bad_control, "[control]\nr_ratio = 0.0\n").unwrap();
    ok(&ltvkit_line(
        d,
        "baseline --scenario ltv --kind linearization --out lin.npz",
    ));
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["--model", "three.npz", "--scenario", "ltv"],
            &["three.npz", "p = 3", "p = 2, q = 1"],
        ),
        (
            &["--model", "long.npz", "--scenario", "ltv"],
            &["long.npz", "covers 1500 steps", "1000 steps"],
        ),
        (
            &["--model", "short.npz", "--scenario", "ltv"],
            &["short.npz", "covers 400 steps", "1000 steps"],
        ),
        (
            &["--model", "coarse.npz", "--scenario", "ltv"],
            &["dt = 0.1", "dt = 0.01"],
        ),
        (
            &[
                "--model",
                "lin.npz",
                "--scenario",
                "ltv",
                "--config",
                bad_control.to_str().unwrap(),
            ],
            &["control.r_ratio"],
        ),
        (
            &["--model", "absent.npz", "--scenario", "ltv"],
            &["absent.npz", "cannot open"],
        ),
        (
            &["--model", "lin.npz", "--scenario", "moon"],
            &["unknown scenario `moon`"],
        ),
    ];
    for (args, needles) in cases {
        let mut all = vec!["track"];
        all.extend_from_slice(args);
        fails_keeping_output(d, &all, "runs.npz", needles);
    }
}

/// A model whose input acts the wrong way round: its LQR pushes the true plant away from the
/// reference. The run is the same verdict with or without `--out`: the statistics flagged as
/// diverged, exit status 1, and no file written.
#[test]
fn a_diverging_closed_loop_is_flagged_with_the_same_status_with_or_without_out() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&ltvkit_line(
        d,
        "baseline --scenario ltv --kind linearization --out lin.npz",
    ));
    let lin = io::read_model(&d.join("lin.npz")).unwrap();
    let (a, b): (Vec<_>, Vec<_>) = (0..lin.horizon())
        .map(|k| (lin.a(k).into_owned(), -lin.b(k)))
        .unzip();
    io::write_model(&d.join("wrong.npz"), &LtvModel::new(a, b, 0.01).unwrap()).unwrap();
    let mut codes = Vec::new();
    for line in [
        "track --model wrong.npz --scenario ltv",
        "track --model wrong.npz --scenario ltv --out runs.npz",
        "track --model wrong.npz --scenario ltv --json",
    ] {
        let out = ltvkit_line(d, line);
        let (stdout, stderr) = (common::stdout(&out), common::stderr(&out));
        codes.push(out.status.code());
        assert!(stderr.contains("closed loop diverged"), "{line}: {stderr}");
        if line.contains("--json") {
            assert_eq!(json(&stdout)["diverged"], serde_json::Value::Bool(true));
        } else {
            assert!(stdout.contains("mean diverged"), "{line}: {stdout}");
        }
    }
    assert!(codes.iter().all(|c| *c == Some(1)), "{codes:?}");
    assert!(!d.join("runs.npz").exists());
    let leftovers: Vec<_> = fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().contains("runs"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
