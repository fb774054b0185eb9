//! `ltvkit identify` for the iterative and realization methods (tv, tvera, tvokid): their
//! `--set` keys, tuning grids and errors, through the binary.

mod common;

use common::{fails_keeping_output, json, ltvkit, ltvkit_line, ok, predict_json, simulate, Arr};

fn test_loss(dir: &std::path::Path, model: &str) -> f64 {
    predict_json(dir, model, "test.npz")["mean"]
        .as_f64()
        .unwrap_or(f64::INFINITY)
}

#[test]
fn tv_settings_go_through_the_parameter_struct() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(
        d,
        "inst-reconfig",
        "train",
        "train.npz",
        &["--trajectories", "4"],
    );
    simulate(d, "inst-reconfig", "test", "test.npz", &[]);
    let out = ok(&ltvkit_line(d, "identify --method tv --data train.npz --lambda 1e-3 --set order=second,refit.threshold=1e-2,max_iter=50000 --out tv.npz --json"));
    let v = json(&out);
    let h = &v["hyperparameters"];
    assert_eq!(h["lambda"], 1e-3);
    assert_eq!(h["order"], "second");
    assert_eq!(h["max_iter"], 50000);
    assert_eq!(h["refit"]["threshold"], 1e-2);
    assert_eq!(
        h["refit"]["window"], 2,
        "unnamed refit keys keep their defaults"
    );
    assert!(test_loss(d, "tv.npz").is_finite());

    let cases: &[(&[&str], &[&str])] = &[
        (
            &["--set", "foo=1", "--lambda", "1"],
            &["unknown field `foo`", "expected one of"],
        ),
        (
            &["--set", "order=third", "--lambda", "1"],
            &["unknown variant `third`"],
        ),
        (
            &["--set", "alpha=2.5", "--lambda", "1"],
            &["alpha", "(0, 2)"],
        ),
        (
            &["--set", "refit=maybe", "--lambda", "1"],
            &["`refit`", "invalid type: string \"maybe\""],
        ),
        (
            &["--set", "refit=false,refit.window=3", "--lambda", "1"],
            &["contradicts"],
        ),
        (&["--lambda", "0"], &["lambda", "> 0"]),
    ];
    for (args, needles) in cases {
        let mut all = vec!["identify", "--method", "tv", "--data", "train.npz"];
        all.extend_from_slice(args);
        fails_keeping_output(d, &all, "model.npz", needles);
    }
}

#[test]
fn tv_tuning_scores_every_lambda_of_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(
        d,
        "inst-reconfig",
        "train",
        "train.npz",
        &["--trajectories", "4"],
    );
    simulate(d, "inst-reconfig", "validation", "val.npz", &[]);
    let out = ok(&ltvkit_line(
        d,
        "identify --method tv --data train.npz --tune val.npz --grid -4:-1:4 --out tv.npz --json",
    ));
    let v = json(&out);
    let grid = v["tuning"]["grid"].as_array().unwrap();
    assert_eq!(grid.len(), 4);
    let losses: Vec<f64> = grid
        .iter()
        .map(|p| p["loss"].as_f64().unwrap_or(f64::INFINITY))
        .collect();
    let best = (0..4)
        .min_by(|&a, &b| losses[a].total_cmp(&losses[b]))
        .unwrap();
    assert_eq!(v["tuning"]["best"], best);
    assert_eq!(v["hyperparameters"], grid[best]["hyperparameters"]);
    let p = ok(&ltvkit_line(
        d,
        "predict --model tv.npz --data val.npz --json",
    ));
    assert_eq!(json(&p)["mean"].as_f64().unwrap(), losses[best]);
}

#[test]
fn realization_methods_fit_and_tune_on_the_ensemble() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "ensemble", "ens.npz", &[]);
    simulate(d, "ltv", "validation", "val.npz", &[]);
    simulate(d, "ltv", "test", "test.npz", &[]);
    let out = ok(&ltvkit_line(
        d,
        "identify --method tvokid --data ens.npz --set o=6,p=8,q=8 --out tvokid.npz --json",
    ));
    let v = json(&out);
    let h = &v["hyperparameters"];
    assert_eq!(
        (
            h["observer_order"].as_u64(),
            h["future_steps"].as_u64(),
            h["past_steps"].as_u64(),
        ),
        (Some(6), Some(8), Some(8))
    );
    // The order follows from the data (two states), and the fit says so.
    assert!(h["order"].is_null());
    assert_eq!(v["diagnostics"]["order"], 2);
    assert!(test_loss(d, "tvokid.npz").is_finite());
    let out = ok(&ltvkit_line(
        d,
        "identify --method tvera --data ens.npz --set p=10,q=10,n=2,w=25 --out tvera.npz --json",
    ));
    let h = json(&out)["hyperparameters"].clone();
    assert_eq!(
        (h["future_steps"].as_u64(), h["window"].as_u64()),
        (Some(10), Some(25))
    );
    assert!(test_loss(d, "tvera.npz").is_finite());

    // A bare grid sweeps the method's first grid key: the Hankel sizes for tvera, the observer
    // order (at each default size, 10 and 20) for tvokid.
    for (method, grid, key, expected) in [
        ("tvera", "4,6,8", "future_steps", vec![4, 6, 8]),
        ("tvokid", "4,6", "observer_order", vec![4, 6, 4, 6]),
        ("tvokid", "4;sizes=6,8", "past_steps", vec![6, 8]),
    ] {
        let out = ok(&ltvkit(
            d,
            &[
                "identify",
                "--method",
                method,
                "--data",
                "ens.npz",
                "--tune",
                "val.npz",
                "--grid",
                grid,
                "--out",
                "tuned.npz",
                "--json",
            ],
        ));
        let v = json(&out);
        let points = v["tuning"]["grid"].as_array().unwrap();
        let values: Vec<u64> = points
            .iter()
            .map(|p| p["hyperparameters"][key].as_u64().unwrap())
            .collect();
        assert_eq!(values, expected, "{method} --grid {grid}");
        let losses: Vec<f64> = points
            .iter()
            .map(|p| p["loss"].as_f64().unwrap_or(f64::INFINITY))
            .collect();
        let best = (0..losses.len())
            .min_by(|&a, &b| losses[a].total_cmp(&losses[b]))
            .unwrap();
        assert_eq!(v["tuning"]["best"], best, "{method}");
        assert_eq!(v["hyperparameters"], points[best]["hyperparameters"]);
    }
}

#[test]
fn realization_method_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &["--trajectories", "12"]);
    simulate(d, "ltv", "validation", "val.npz", &[]);
    let cases: &[(&[&str], &[&str])] = &[
        (&["--method", "tvera"], &["train.npz", "free"]),
        (&["--method", "tvokid"], &["train.npz", "free"]),
        (
            &["--method", "tvera", "--set", "n=2,order=2"],
            &["duplicate field `order`"],
        ),
        (
            &["--method", "tvokid", "--set", "o=0"],
            &["observer_order", "at least 1"],
        ),
        (
            &["--method", "tvokid", "--set", "o=-1"],
            &["`o`", "expected usize"],
        ),
        (
            &["--method", "tvera", "--set", "lambda=3"],
            &["unknown field `lambda`"],
        ),
        (
            &["--method", "tvera", "--lambda", "3"],
            &["--lambda does not apply to tvera"],
        ),
        (
            &["--method", "tvera", "--tune", "val.npz", "--grid", "4,x"],
            &["--grid `4,x`", "comma-separated"],
        ),
        (
            &[
                "--method", "tvokid", "--tune", "val.npz", "--grid", "-6:6:25",
            ],
            &["--grid `-6:6:25`", "`observer_order` is a list"],
        ),
    ];
    for (args, needles) in cases {
        let mut all = vec!["identify", "--data", "train.npz"];
        all.extend_from_slice(args);
        fails_keeping_output(d, &all, "model.npz", needles);
    }
}

/// The core's test-only method (registered in one line, with the `test-method` feature these
/// tests build with) goes through `identify`, `--tune` and streamed files like any other: the
/// command line has no code for it.
#[test]
fn the_test_only_method_needs_no_code_of_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &[]);
    simulate(d, "ltv", "validation", "val.npz", &[]);
    let help = ok(&ltvkit_line(d, "identify --help"));
    assert!(
        help.contains("window:") && help.contains("test-only"),
        "{help}"
    );
    let fit = json(&ok(&ltvkit_line(
        d,
        "identify --method window --data train.npz --set window=100 --out w.npz --json",
    )));
    assert_eq!(fit["description"], "window=100");
    assert_eq!(fit["diagnostics"]["windows"], 10);
    assert!(predict_json(d, "w.npz", "val.npz")["mean"]
        .as_f64()
        .unwrap()
        .is_finite());
    let tuned = json(&ok(&ltvkit_line(
        d,
        "identify --method window --data train.npz --tune val.npz --grid 50,100,200 --out t.npz --json",
    )));
    let points = tuned["tuning"]["grid"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    let best = tuned["tuning"]["best"].as_u64().unwrap() as usize;
    assert_eq!(tuned["hyperparameters"], points[best]["hyperparameters"]);
    fails_keeping_output(
        d,
        &[
            "identify",
            "--method",
            "window",
            "--data",
            "train.npz",
            "--set",
            "window=0",
        ],
        "bad.npz",
        &["`window`", "at least 1"],
    );
}

/// Output-COSMIC is a registry method: `identify` fits it from outputs with H as a
/// hyperparameter (rows of text), bitwise the `cosmic-io` command's model.
#[test]
fn output_cosmic_fits_through_identify() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &["--trajectories", "6"]);
    // The same runs as outputs y, as `cosmic-io` reads them.
    let data = ltvkit_io::read_dataset(&d.join("train.npz")).unwrap();
    let (l, n) = (data.len() as u64, data.horizon() as u64);
    let y: Vec<f64> = data
        .trajectories()
        .iter()
        .flat_map(|t| t.x().as_slice().to_vec())
        .collect();
    let u: Vec<f64> = data
        .trajectories()
        .iter()
        .flat_map(|t| t.u().as_slice().to_vec())
        .collect();
    common::write_npz(
        &d.join("outputs.npz"),
        &[
            ("y", Arr::F64(vec![l, n + 1, 2], y)),
            ("u", Arr::F64(vec![l, n, 1], u)),
            ("dt", Arr::F64(vec![], vec![data.dt()])),
        ],
    );
    ok(&ltvkit_line(
        d,
        "cosmic-io --data outputs.npz --h 1,0;0,1 --lambda 0.1 --out io.npz",
    ));
    let fit = json(&ok(&ltvkit(
        d,
        &[
            "identify",
            "--method",
            "cosmic_io",
            "--data",
            "train.npz",
            "--set",
            "h=1 0; 0 1",
            "--lambda",
            "0.1",
            "--out",
            "id.npz",
            "--json",
        ],
    )));
    assert_eq!(fit["diagnostics"]["status"], "states_recovered");
    assert_eq!(
        fit["hyperparameters"]["h"],
        serde_json::json!([[1.0, 0.0], [0.0, 1.0]])
    );
    let (a, b) = (
        ltvkit_io::read_model(&d.join("io.npz")).unwrap(),
        ltvkit_io::read_model(&d.join("id.npz")).unwrap(),
    );
    assert_eq!(a, b);
}
