//! `ltvkit identify`: fits through the binary, the JSON summary, and clean errors.

mod common;

use std::fs;

use common::{
    fails_keeping_output, fails_with, json, ltvkit, ltvkit_line, ok, predict_json, simulate,
};
use ltvkit_io as io;

fn predict_mean(dir: &std::path::Path, model: &str, data: &str) -> f64 {
    predict_json(dir, model, data)["mean"].as_f64().unwrap()
}

#[test]
fn cosmic_beats_time_invariant_least_squares_on_ltv() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &[]);
    simulate(d, "ltv", "test", "test.csv", &[]);
    let out = ok(&ltvkit_line(
        d,
        "identify --method cosmic --data train.npz --lambda 1e-2 --out cosmic.npz --json",
    ));
    let summary = json(&out);
    assert_eq!(summary["method"], "cosmic");
    assert_eq!(summary["hyperparameters"]["lambda"], 1e-2);
    assert_eq!(summary["trajectories"], 40);
    assert_eq!(summary["horizon"], 1000);
    assert!(summary["fit_seconds"].as_f64().unwrap() >= 0.0);
    ok(&ltvkit_line(
        d,
        "identify --method lti --data train.npz --out lti.npz",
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
    let out = ok(&ltvkit_line(d, "identify --method cosmic --data train.npz --lambda 1 --trajectories 1 --out one.npz --json"));
    let summary = json(&out);
    assert_eq!(summary["trajectories"], 1);
}

#[test]
fn identify_errors_are_one_line_and_keep_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "validation", "val.npz", &[]);
    // One free-response trajectory: u ≡ 0, so [x; u] cannot span R^3.
    fs::write(
        d.join("zero_u.csv"),
        "trajectory,k,t,x1,x2,u1\n0,0,0,1,0,0\n0,1,0.1,0.9,-0.1,0\n0,2,0.2,0.8,-0.2,0\n0,3,0.3,0.7,-0.25,\n",
    )
    .unwrap();
    let cases: &[(&[&str], &[&str])] = &[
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
            &["unknown field `rho`", "expected `lambda`"],
        ),
        (
            &["--method", "lti", "--data", "val.npz", "--set", "ridge"],
            &["`ridge` is not of the form key=value"],
        ),
        (
            &["--method", "lti", "--data", "val.npz", "--set", "ridge=abc"],
            &["`ridge`", "invalid type: string \"abc\", expected f64"],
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
            &[
                "invalid value 'magic' for '--method",
                "expected one of cosmic, tv",
            ],
        ),
    ];
    for (args, needles) in cases {
        let mut all = vec!["identify"];
        all.extend_from_slice(args);
        fails_keeping_output(d, &all, "model.npz", needles);
    }
    let run = ltvkit_line(d, "identify --method lti --data val.npz --out m.csv");
    fails_with(&run, &["models are stored as .npz"]);
}

#[test]
fn tuning_picks_the_grid_minimum_and_equals_a_direct_fit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &[]);
    simulate(d, "ltv", "validation", "val.npz", &[]);
    let out = ok(&ltvkit_line(d, "identify --method cosmic --data train.npz --tune val.npz --grid -4:2:7 --out tuned.npz --json"));
    let v = json(&out);
    let grid = v["tuning"]["grid"].as_array().unwrap();
    assert_eq!(grid.len(), 7);
    let lambdas: Vec<f64> = grid
        .iter()
        .map(|p| p["hyperparameters"]["lambda"].as_f64().unwrap())
        .collect();
    for (i, l) in lambdas.iter().enumerate() {
        let expected = 10f64.powi(i as i32 - 4);
        assert!(
            (l - expected).abs() <= 1e-12 * expected,
            "grid point {i}: {l}"
        );
    }
    let losses: Vec<f64> = grid.iter().map(|p| p["loss"].as_f64().unwrap()).collect();
    let best = (0..7)
        .min_by(|&a, &b| losses[a].total_cmp(&losses[b]))
        .unwrap();
    assert_eq!(v["tuning"]["best"], best);
    assert_eq!(v["hyperparameters"], grid[best]["hyperparameters"]);
    assert_eq!(
        v["tuning"]["validation_loss"].as_f64().unwrap(),
        losses[best]
    );
    // The chosen point's validation loss is what predict reports for the tuned model.
    let p = predict_json(d, "tuned.npz", "val.npz");
    assert_eq!(p["mean"].as_f64().unwrap(), losses[best]);
    // Nothing is refitted: a direct fit at the chosen λ writes the identical file.
    let chosen = lambdas[best].to_string();
    ok(&ltvkit(
        d,
        &[
            "identify",
            "--method",
            "cosmic",
            "--data",
            "train.npz",
            "--lambda",
            &chosen,
            "--out",
            "direct.npz",
        ],
    ));
    assert_eq!(
        fs::read(d.join("tuned.npz")).unwrap(),
        fs::read(d.join("direct.npz")).unwrap()
    );
    // Human output marks the chosen point.
    let human = ok(&ltvkit_line(
        d,
        "identify --method cosmic --data train.npz --tune val.npz --grid -4:2:7 --out tuned.npz",
    ));
    assert_eq!(
        human.lines().filter(|l| l.starts_with('*')).count(),
        1,
        "{human}"
    );
}

#[test]
fn tuning_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "validation", "val.npz", &[]);
    simulate(d, "ltv", "train", "train.npz", &["--trajectories", "3"]);
    let short = d.join("short.toml");
    fs::write(&short, "[plant]\nhorizon = 5.0\n").unwrap();
    simulate(
        d,
        "ltv",
        "train",
        "short.npz",
        &["--trajectories", "3", "--config", short.to_str().unwrap()],
    );
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["--method", "cosmic", "--tune", "val.npz", "--lambda", "1"],
            &["--lambda and --tune exclude each other"],
        ),
        (
            &["--method", "cosmic", "--tune", "val.npz", "--grid", "1:2"],
            &["--grid `1:2`", "a:b:n"],
        ),
        (
            &["--method", "cosmic", "--tune", "val.npz", "--grid", "a:2:3"],
            &["--grid `a:2:3`"],
        ),
        (
            &["--method", "cosmic", "--tune", "val.npz", "--grid", "0:1:0"],
            &["--grid `0:1:0`"],
        ),
        (
            &["--method", "cosmic", "--grid", "0:1:3", "--lambda", "1"],
            &["--grid needs --tune"],
        ),
        (
            &["--method", "cosmic", "--tune", "absent.npz"],
            &["absent.npz", "cannot open"],
        ),
    ];
    for (args, needles) in cases {
        let mut all = vec!["identify", "--data", "train.npz"];
        all.extend_from_slice(args);
        fails_keeping_output(d, &all, "model.npz", needles);
    }
    fails_keeping_output(
        d,
        &[
            "identify",
            "--method",
            "cosmic",
            "--data",
            "short.npz",
            "--tune",
            "val.npz",
        ],
        "model.npz",
        &["val.npz", "1000 steps", "500 steps of short.npz"],
    );
}

/// `--uncertainty` writes the library's standard deviations and noise covariance beside the
/// model (which model readers still read), and is refused where it does not apply.
#[test]
fn cosmic_uncertainty_goes_into_the_model_file() {
    use ltvkit::identify::{Cosmic, CovarianceMode, Method, Noise};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &[]);
    let out = ok(&ltvkit_line(
        d,
        "identify --method cosmic --data train.npz --lambda 1e-2 --uncertainty --covariance-mode full --out m.npz --json",
    ));
    let summary = json(&out);
    let data = io::read_dataset(&d.join("train.npz")).unwrap();
    let (fit, u) = Cosmic::new(1e-2)
        .unwrap()
        .fit_with_uncertainty(&data.view(), &Noise::Estimated(CovarianceMode::Full))
        .unwrap();
    assert_eq!(
        summary["uncertainty"]["degrees_of_freedom"].as_f64(),
        u.degrees_of_freedom()
    );
    let model = io::read_model(&d.join("m.npz")).unwrap();
    assert_eq!(model, fit.model);
    let mut npz = npyz::npz::NpzArchive::open(d.join("m.npz")).unwrap();
    let a_std = npz.by_name("a_std").unwrap().unwrap();
    assert_eq!(a_std.shape(), &[1000, 2, 2]);
    assert_eq!(a_std.into_vec::<f64>().unwrap(), u.a_std_row_major());
    let b_std = npz.by_name("b_std").unwrap().unwrap();
    assert_eq!(b_std.shape(), &[1000, 2, 1]);
    assert_eq!(b_std.into_vec::<f64>().unwrap(), u.b_std_row_major());
    let sigma: Vec<f64> = npz
        .by_name("noise_cov")
        .unwrap()
        .unwrap()
        .into_vec()
        .unwrap();
    assert_eq!(sigma, u.noise_covariance().transpose().as_slice());
    assert!(sigma[1] != 0.0, "full mode keeps the cross-covariance");
    // Tuned: the uncertainty at the chosen λ, the model the tuned fit's.
    simulate(d, "ltv", "validation", "val.npz", &[]);
    let tuned = json(&ok(&ltvkit_line(
        d,
        "identify --method cosmic --data train.npz --tune val.npz --uncertainty --out t.npz --json",
    )));
    let lambda = tuned["hyperparameters"]["lambda"].as_f64().unwrap();
    let (fit, u) = Cosmic::new(lambda)
        .unwrap()
        .fit_with_uncertainty(&data.view(), &Noise::Estimated(CovarianceMode::Diagonal))
        .unwrap();
    assert_eq!(io::read_model(&d.join("t.npz")).unwrap(), fit.model);
    let mut npz = npyz::npz::NpzArchive::open(d.join("t.npz")).unwrap();
    let a_std: Vec<f64> = npz.by_name("a_std").unwrap().unwrap().into_vec().unwrap();
    assert_eq!(a_std, u.a_std_row_major());
    fails_with(
        &ltvkit_line(
            d,
            "identify --method lti --data train.npz --uncertainty --out l.npz",
        ),
        &["lti gives no posterior uncertainty"],
    );
    fails_with(
        &ltvkit_line(
            d,
            "identify --method cosmic --data train.npz --uncertainty --covariance-mode round --out l.npz",
        ),
        &["round", "diagonal, full, isotropic"],
    );
    assert!(!d.join("l.npz").exists());
}

/// `--lambda auto` fits at the library's L-curve corner and reports the curve; it is refused
/// beside --tune and for other methods.
#[test]
fn lambda_auto_is_the_l_curve_corner() {
    use ltvkit::identify::cosmic::l_curve;
    use ltvkit::identify::{Cosmic, CosmicGrid, CosmicParams, Method, StepStatistics, Training};
    use ltvkit::tune::LogGrid;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "ltv", "train", "train.npz", &[]);
    simulate(d, "ltv", "validation", "val.npz", &[]);
    let out = ok(&ltvkit_line(
        d,
        "identify --method cosmic --data train.npz --lambda auto --grid -4:4:17 --out auto.npz --json",
    ));
    let summary = json(&out);
    let data = io::read_dataset(&d.join("train.npz")).unwrap();
    let grid = LogGrid {
        start: -4.0,
        stop: 4.0,
        points: 17,
    };
    let curve = l_curve(&StepStatistics::from_view(&data.view()).unwrap(), &grid).unwrap();
    assert_eq!(summary["l_curve"]["corner"], curve.corner);
    assert_eq!(summary["hyperparameters"]["lambda"], curve.corner_lambda());
    let model = io::read_model(&d.join("auto.npz")).unwrap();
    let (_, fit, _) = Cosmic::fit_l_curve(
        &CosmicParams::default(),
        Some(&CosmicGrid { lambda: grid }),
        Training::Data(&data.view()),
    )
    .unwrap();
    assert_eq!(model, fit.model);
    let text = ok(&ltvkit_line(
        d,
        "identify --method cosmic --data train.npz --lambda auto --out a2.npz",
    ));
    assert!(
        text.contains("L-curve over lambda") && text.contains("curvature"),
        "{text}"
    );
    fails_with(
        &ltvkit_line(
            d,
            "identify --method tv --data train.npz --lambda auto --out t.npz",
        ),
        &["tv has no L-curve"],
    );
    fails_with(
        &ltvkit_line(
            d,
            "identify --method cosmic --data train.npz --lambda auto --tune val.npz --out t.npz",
        ),
        &["--lambda auto and --tune exclude each other"],
    );
    fails_with(
        &ltvkit_line(
            d,
            "identify --method cosmic --data train.npz --lambda often --out t.npz",
        ),
        &["expected a number or `auto`", "often"],
    );
    fails_with(
        &ltvkit_line(
            d,
            "identify --method cosmic --data train.npz --lambda auto --grid 0:1:2 --out t.npz",
        ),
        &["at least 3 points"],
    );
    assert!(!d.join("t.npz").exists());
}

/// The README's comparison: on the paper's LTV plant the L-curve picks λ = 10 and predicts the
/// test runs at least twice as badly as validation tuning, on every seed quoted.
#[test]
fn the_l_curve_loses_to_validation_tuning_on_the_ltv_plant() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for seed in ["1", "2", "3", "4", "5", "42"] {
        for split in ["train", "validation", "test"] {
            simulate(d, "ltv", split, &format!("{split}.npz"), &["--seed", seed]);
        }
        let auto = json(&ok(&ltvkit_line(
            d,
            "identify --method cosmic --data train.npz --lambda auto --out auto.npz --json",
        )));
        assert_eq!(auto["hyperparameters"]["lambda"], 10.0, "seed {seed}");
        ok(&ltvkit_line(
            d,
            "identify --method cosmic --data train.npz --tune validation.npz --out tuned.npz",
        ));
        let (auto, tuned) = (
            predict_mean(d, "auto.npz", "test.npz"),
            predict_mean(d, "tuned.npz", "test.npz"),
        );
        assert!(
            (0.09..0.111).contains(&auto) && (0.01..0.022).contains(&tuned),
            "seed {seed}: auto {auto}, tuned {tuned}"
        );
    }
}

#[test]
fn cosmic_fits_a_mapped_archive_as_it_fits_the_same_data_read() {
    // `simulate` writes aligned payloads, which the fit borrows from the mapped file; the same
    // arrays written as numpy writes them (unaligned) are read into memory instead.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (split, extra) in [("train", vec![]), ("ensemble", vec!["--free", "3"])] {
        let aligned = format!("{split}.npz");
        simulate(d, "ltv", split, &aligned, &extra);
        let data = io::read_dataset(&d.join(&aligned)).unwrap();
        let (l, n, p, q) = (data.len(), data.horizon(), data.n_states(), data.n_inputs());
        let runs = data.trajectories();
        let x = runs.iter().flat_map(|t| t.x().iter().copied()).collect();
        let u = runs.iter().flat_map(|t| t.u().iter().copied()).collect();
        let free = runs.iter().map(|t| u8::from(t.is_free())).collect();
        let shape = |s: [usize; 3]| s.iter().map(|&v| v as u64).collect::<Vec<_>>();
        let unaligned = format!("{split}_numpy.npz");
        common::write_npz(
            &d.join(&unaligned),
            &[
                ("x", common::Arr::F64(shape([l, n + 1, p]), x)),
                ("u", common::Arr::F64(shape([l, n, q]), u)),
                ("dt", common::Arr::F64(vec![], vec![data.dt()])),
                ("free", common::Arr::U8(vec![l as u64], free)),
            ],
        );
        assert!(
            io::map_dataset(&d.join(&aligned)).is_some(),
            "{aligned} maps"
        );
        assert!(
            io::map_dataset(&d.join(&unaligned)).is_none(),
            "{unaligned} is read"
        );
        let mut outputs = Vec::new();
        for file in [&aligned, &unaligned] {
            let line = format!("identify --method cosmic --data {file} --out m_{file}");
            let said = ok(&ltvkit_line(d, &line));
            let first = said.lines().next().unwrap_or_default().to_string();
            assert!(
                first.ends_with(&format!("({})", describe(&data))),
                "{first}"
            );
            outputs.push(io::read_model(&d.join(format!("m_{file}"))).unwrap());
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(outputs[0].a_flat()),
            bits(outputs[1].a_flat()),
            "{split}"
        );
        assert_eq!(
            bits(outputs[0].b_flat()),
            bits(outputs[1].b_flat()),
            "{split}"
        );
    }
}

/// The description the command prints of a dataset.
fn describe(data: &ltvkit::Dataset) -> String {
    let free = data.trajectories().iter().filter(|t| t.is_free()).count();
    format!(
        "{} trajectories ({} forced, {free} free), N = {} steps, p = {}, q = {}, dt = {}",
        data.len(),
        data.len() - free,
        data.horizon(),
        data.n_states(),
        data.n_inputs(),
        data.dt()
    )
}
