//! End-to-end behaviour of the commands: config printing and merging, deterministic simulate,
//! baseline + predict figures, JSON output.

mod common;

use std::fs;

use nalgebra::DMatrix;

use ltvkit::LtvModel;
use ltvkit_bench::config_file;
use ltvkit_bench::Config;
use ltvkit_io as io;

use common::{ltvkit, ltvkit_env, ltvkit_line, ok, predict_json, simulate, stdout};

#[test]
fn config_prints_the_full_default_toml() {
    let dir = tempfile::tempdir().unwrap();
    let text = ok(&ltvkit(dir.path(), &["config"]));
    for section in [
        "[plant]",
        "[[plant.frames]]",
        "[excitation]",
        "[splits.ensemble]",
        "[control]",
        "[tuning",
        "seed = 42",
    ] {
        assert!(text.contains(section), "missing {section} in:\n{text}");
    }
    assert_eq!(
        config_file::parse("printed", &text).unwrap(),
        Config::default()
    );
}

#[test]
fn partial_config_overrides_only_what_it_names() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("partial.toml");
    fs::write(
        &path,
        "seed = 7\n[plant]\ndt = 0.02\n[splits.test]\nfree = 1\n",
    )
    .unwrap();
    let mut expected = Config {
        seed: 7,
        ..Config::default()
    };
    expected.plant.dt = 0.02;
    expected.splits.test.free = 1;
    assert_eq!(config_file::load(&path).unwrap(), expected);
    let printed = ok(&ltvkit(
        dir.path(),
        &["config", "--config", path.to_str().unwrap()],
    ));
    assert_eq!(config_file::parse("printed", &printed).unwrap(), expected);

    // The file drives simulate: dt 0.02 over the 10 s horizon gives 500 steps; 8 + 1 runs.
    let run = ltvkit(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "ltv",
            "--split",
            "test",
            "--config",
            path.to_str().unwrap(),
            "--out",
            "t.npz",
        ],
    );
    ok(&run);
    let data = io::read_dataset(&dir.path().join("t.npz")).unwrap();
    assert_eq!((data.len(), data.horizon(), data.dt()), (9, 500, 0.02));
}

#[test]
fn simulate_is_deterministic_across_runs_and_thread_counts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = |out: &'static str, seed: &'static str| {
        vec![
            "simulate",
            "--scenario",
            "nld",
            "--split",
            "validation",
            "--seed",
            seed,
            "--out",
            out,
        ]
    };
    ok(&ltvkit_env(
        d,
        &args("one.npz", "5"),
        &[("RAYON_NUM_THREADS", "1")],
    ));
    ok(&ltvkit_env(
        d,
        &args("two.npz", "5"),
        &[("RAYON_NUM_THREADS", "2")],
    ));
    ok(&ltvkit(d, &args("again.npz", "5")));
    ok(&ltvkit(d, &args("other.npz", "6")));
    let bytes = |name: &str| fs::read(d.join(name)).unwrap();
    assert_eq!(bytes("one.npz"), bytes("two.npz"));
    assert_eq!(bytes("one.npz"), bytes("again.npz"));
    assert_ne!(bytes("one.npz"), bytes("other.npz"));
    let data = io::read_dataset(&d.join("one.npz")).unwrap();
    assert_eq!(data.len(), 12);
    assert_eq!(
        data.trajectories().iter().filter(|t| t.is_free()).count(),
        4
    );
}

#[test]
fn simulate_counts_and_formats() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let common = [
        "simulate",
        "--scenario",
        "inst-reconfig",
        "--split",
        "ensemble",
        "--trajectories",
        "3",
        "--free",
        "2",
    ];
    let mut npz = common.to_vec();
    npz.extend(["--out", "e.npz"]);
    let summary = ok(&ltvkit(d, &npz));
    assert!(
        summary.contains("5 trajectories (3 forced, 2 free)"),
        "{summary}"
    );
    let mut csv = common.to_vec();
    csv.extend(["--out", "e.csv"]);
    ok(&ltvkit(d, &csv));
    let a = io::read_dataset(&d.join("e.npz")).unwrap();
    let b = io::read_dataset(&d.join("e.csv")).unwrap();
    assert_eq!(a, b);
    let flags: Vec<bool> = a.trajectories().iter().map(|t| t.is_free()).collect();
    assert_eq!(flags, [false, false, false, true, true]);
    // Free runs have u = 0; forced ones are excited.
    assert!(a.trajectories()[3].u().iter().all(|&v| v == 0.0));
    assert!(a.trajectories()[0].u().iter().any(|&v| v != 0.0));
}

#[test]
fn linearization_predicts_the_ltv_test_split_far_better_than_nominal_lti() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "test", "test.npz", &[]);
    ok(&ltvkit_line(
        d,
        "baseline --scenario ltv --kind linearization --out lin.npz",
    ));
    ok(&ltvkit_line(
        d,
        "baseline --scenario ltv --kind nominal-lti --out lti.npz",
    ));
    let loss = |model: &str| predict_json(d, model, "test.npz");
    let lin = loss("lin.npz");
    let lti = loss("lti.npz");
    for v in [&lin, &lti] {
        assert_eq!(v["per_trajectory"].as_array().unwrap().len(), 12);
        assert_eq!(v["diverged"], 0);
        assert!(v["std"].as_f64().unwrap() >= 0.0);
    }
    let (lin_mean, lti_mean) = (lin["mean"].as_f64().unwrap(), lti["mean"].as_f64().unwrap());
    assert!(lin_mean <= 0.05, "linearization loss {lin_mean}");
    assert!(
        lti_mean > 3.0 * lin_mean,
        "nominal-lti {lti_mean} vs linearization {lin_mean}"
    );
    // The JSON mean is the mean of the per-trajectory values.
    let per: Vec<f64> = lin["per_trajectory"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let mean = per.iter().sum::<f64>() / per.len() as f64;
    assert!((mean - lin_mean).abs() <= 1e-12 * lin_mean);
    // Human output carries the same figure.
    let human = ok(&ltvkit_line(d, "predict --model lin.npz --data test.npz"));
    assert!(human.contains(&format!("mean {lin_mean:.6e}")), "{human}");
}

#[test]
fn diverged_trajectories_are_null_in_json() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "validation", "val.npz", &[]);
    // An exploding model: A = 1e200 I overflows within two steps from any non-zero state.
    let n = 1000;
    let model = LtvModel::time_invariant(
        DMatrix::identity(2, 2) * 1e200,
        DMatrix::zeros(2, 1),
        n,
        0.01,
    )
    .unwrap();
    io::write_model(&d.join("boom.npz"), &model).unwrap();
    let v = predict_json(d, "boom.npz", "val.npz");
    assert_eq!(v["diverged"], 12);
    assert!(v["mean"].is_null() && v["std"].is_null());
    assert!(v["per_trajectory"]
        .as_array()
        .unwrap()
        .iter()
        .all(|x| x.is_null()));
    let human = stdout(&ltvkit_line(d, "predict --model boom.npz --data val.npz"));
    assert!(
        human.contains("diverged (12 of 12 trajectories)"),
        "{human}"
    );
}

#[test]
fn baseline_models_cover_the_horizon() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for scenario in ["ltv", "nl", "nld", "inst-reconfig", "reconfig"] {
        for kind in ["linearization", "nominal-lti"] {
            let out = format!("{scenario}-{kind}.npz");
            ok(&ltvkit(
                d,
                &[
                    "baseline",
                    "--scenario",
                    scenario,
                    "--kind",
                    kind,
                    "--out",
                    &out,
                ],
            ));
            let model = io::read_model(&d.join(&out)).unwrap();
            assert_eq!(
                (model.horizon(), model.n_states(), model.n_inputs()),
                (1000, 2, 1)
            );
            assert_eq!(model.dt(), 0.01);
            let varies = model.variation().iter().any(|&v| v > 0.0);
            assert_eq!(varies, kind == "linearization", "{scenario} {kind}");
        }
    }
}
