//! `ltvkit identify`: fits through the binary, the JSON summary, and clean errors.

mod common;

use std::fs;

use common::{fails_with, ltvkit, ok, Sentinel};
use ltvkit_cli::io;

fn predict_mean(dir: &std::path::Path, model: &str, data: &str) -> f64 {
    let out = ok(&ltvkit(
        dir,
        &["predict", "--model", model, "--data", data, "--json"],
    ));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    v["mean"].as_f64().unwrap()
}

#[test]
fn cosmic_beats_time_invariant_least_squares_on_ltv() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&ltvkit(
        d,
        &[
            "simulate",
            "--scenario",
            "ltv",
            "--split",
            "train",
            "--out",
            "train.npz",
        ],
    ));
    ok(&ltvkit(
        d,
        &[
            "simulate",
            "--scenario",
            "ltv",
            "--split",
            "test",
            "--out",
            "test.csv",
        ],
    ));
    let out = ok(&ltvkit(
        d,
        &[
            "identify",
            "--method",
            "cosmic",
            "--data",
            "train.npz",
            "--lambda",
            "1e-2",
            "--out",
            "cosmic.npz",
            "--json",
        ],
    ));
    assert_eq!(out.trim().lines().count(), 1);
    let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["method"], "cosmic");
    assert_eq!(summary["hyperparameters"]["lambda"], 1e-2);
    assert_eq!(summary["trajectories"], 40);
    assert_eq!(summary["horizon"], 1000);
    assert!(summary["fit_seconds"].as_f64().unwrap() >= 0.0);
    ok(&ltvkit(
        d,
        &[
            "identify",
            "--method",
            "lti",
            "--data",
            "train.npz",
            "--out",
            "lti.npz",
        ],
    ));
    let model = io::read_model(&d.join("lti.npz")).unwrap();
    assert!(
        model.variation().iter().all(|&v| v == 0.0),
        "lti is time-invariant"
    );
    let cosmic = predict_mean(d, "cosmic.npz", "test.csv");
    let lti = predict_mean(d, "lti.npz", "test.csv");
    assert!(
        cosmic.is_finite() && cosmic < 0.1,
        "cosmic test loss {cosmic}"
    );
    assert!(lti > 3.0 * cosmic, "lti {lti} vs cosmic {cosmic}");
    // Single-trajectory fit on the first trajectory only.
    let out = ok(&ltvkit(
        d,
        &[
            "identify",
            "--method",
            "cosmic",
            "--data",
            "train.npz",
            "--lambda",
            "1",
            "--trajectories",
            "1",
            "--out",
            "one.npz",
            "--json",
        ],
    ));
    let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["trajectories"], 1);
}

#[test]
fn identify_errors_are_one_line_and_keep_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&ltvkit(
        d,
        &[
            "simulate",
            "--scenario",
            "ltv",
            "--split",
            "validation",
            "--out",
            "val.npz",
        ],
    ));
    // One free-response trajectory: u ≡ 0, so [x; u] cannot span R^3.
    fs::write(
        d.join("zero_u.csv"),
        "trajectory,k,t,x1,x2,u1\n0,0,0,1,0,0\n0,1,0.1,0.9,-0.1,0\n0,2,0.2,0.8,-0.2,0\n0,3,0.3,0.7,-0.25,\n",
    )
    .unwrap();
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["--method", "cosmic", "--data", "val.npz"],
            &["needs --lambda"],
        ),
        (
            &["--method", "cosmic", "--data", "val.npz", "--lambda", "0"],
            &["lambda", "> 0"],
        ),
        (
            &["--method", "cosmic", "--data", "val.npz", "--lambda", "-2"],
            &["lambda", "> 0"],
        ),
        (
            &[
                "--method", "cosmic", "--data", "val.npz", "--lambda", "1", "--set", "lambda=2",
            ],
            &["give λ once"],
        ),
        (
            &[
                "--method", "cosmic", "--data", "val.npz", "--lambda", "1", "--set", "rho=2",
            ],
            &["unknown --set key `rho`", "accepted keys: lambda"],
        ),
        (
            &["--method", "lti", "--data", "val.npz", "--set", "ridge"],
            &["`ridge` is not of the form key=value"],
        ),
        (
            &["--method", "lti", "--data", "val.npz", "--set", "ridge=abc"],
            &["--set ridge=abc", "expected a number"],
        ),
        (
            &["--method", "lti", "--data", "val.npz", "--set", "ridge=-1"],
            &["ridge", ">= 0"],
        ),
        (
            &["--method", "lti", "--data", "val.npz", "--lambda", "1"],
            &["--lambda does not apply to lti"],
        ),
        (
            &[
                "--method",
                "cosmic",
                "--data",
                "zero_u.csv",
                "--lambda",
                "1",
            ],
            &["zero_u.csv", "rank-deficient", "rank 2, 3 needed"],
        ),
        (
            &[
                "--method",
                "cosmic",
                "--data",
                "val.npz",
                "--lambda",
                "1",
                "--trajectories",
                "13",
            ],
            &["holds only 12"],
        ),
        (
            &[
                "--method",
                "cosmic",
                "--data",
                "absent.npz",
                "--lambda",
                "1",
            ],
            &["absent.npz", "cannot open"],
        ),
        (
            &["--method", "magic", "--data", "val.npz"],
            &["unknown method `magic`"],
        ),
    ];
    for (args, needles) in cases {
        let out = Sentinel::new(d, "model.npz");
        let mut all = vec!["identify"];
        all.extend_from_slice(args);
        all.extend(["--out", out.arg()]);
        fails_with(&ltvkit(d, &all), needles);
        out.assert_intact();
    }
    let run = ltvkit(
        d,
        &[
            "identify", "--method", "lti", "--data", "val.npz", "--out", "m.csv",
        ],
    );
    fails_with(&run, &["models are stored as .npz"]);
}
