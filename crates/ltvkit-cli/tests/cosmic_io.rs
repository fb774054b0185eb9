//! `ltvkit cosmic-io`: the library's Output-COSMIC through the binary (bitwise), its model
//! file and its errors.

mod common;

use common::{fails_keeping_output, json, ltvkit_line, ok, write_npz, Arr};
use ltvkit::identify::cosmic_io::CosmicIoParams;
use ltvkit::identify::{Method, Params};
use ltvkit::nalgebra::DMatrix;
use ltvkit_io as io;

/// Position-only runs (`y` = the first of two states) of a slowly varying oscillator.
fn outputs(n: usize, runs: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut y, mut u) = (Vec::new(), Vec::new());
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..runs {
        let (mut p, mut v) = (uniform(), 0.0);
        y.push(p);
        for k in 0..n {
            let w = 0.3 + 0.1 * k as f64 / n as f64;
            let uk = uniform();
            (p, v) = (p + 0.1 * v, -w * p + 0.9 * v + 0.1 * uk);
            y.push(p);
            u.push(uk);
        }
    }
    (y, u)
}

/// Writes [`outputs`] as an archive whose sampled array is named `key`.
fn write_outputs(path: &std::path::Path, key: &str, n: usize, runs: usize, dt: f64) {
    let (y, u) = outputs(n, runs);
    let (runs, n) = (runs as u64, n as u64);
    write_npz(
        path,
        &[
            (key, Arr::F64(vec![runs, n + 1, 1], y)),
            ("u", Arr::F64(vec![runs, n, 1], u)),
            ("dt", Arr::F64(vec![], vec![dt])),
        ],
    );
}

#[test]
fn the_model_file_is_the_librarys_fit() {
    let dir = tempfile::tempdir().unwrap();
    write_outputs(&dir.path().join("y.npz"), "y", 300, 4, 0.1);
    let fit_args = "cosmic-io --data y.npz --h 1,0 --lambda 1";
    let out = ok(&ltvkit_line(
        dir.path(),
        &format!("{fit_args} --out m.npz --json"),
    ));
    let summary = json(&out);
    let data = io::npz::read_outputs(&dir.path().join("y.npz")).unwrap();
    let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    let fit = CosmicIoParams::new(h, 1.0)
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap();
    let model = io::read_model(&dir.path().join("m.npz")).unwrap();
    assert_eq!(model, fit.model);
    assert_eq!(summary["iterations"], fit.diagnostics.iterations);
    assert_eq!(
        summary["status"],
        serde_json::to_value(fit.diagnostics.status).unwrap()
    );
    let costs: Vec<f64> = summary["cost"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    // JSON's decimal round trip (serde_json's parser) may move the last bit.
    assert_eq!(costs.len(), fit.diagnostics.cost.len());
    for (got, want) in costs.iter().zip(&fit.diagnostics.cost) {
        assert!((got - want).abs() <= 1e-15 * want.abs(), "{got} vs {want}");
    }
    let human = ok(&ltvkit_line(
        dir.path(),
        &format!("{fit_args} --out m2.npz"),
    ));
    assert!(human.contains("iterations, J = "), "{human}");
}

#[test]
fn bad_input_is_named_and_keeps_the_output() {
    let dir = tempfile::tempdir().unwrap();
    write_outputs(&dir.path().join("y.npz"), "y", 40, 1, 1.0);
    write_outputs(&dir.path().join("x.npz"), "x", 40, 1, 1.0);
    let base = ["cosmic-io", "--data", "y.npz"];
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["--h", "1,0;0"], vec!["--h", "row 1"]),
        (vec!["--h", "1,zero"], vec!["--h", "invalid float"]),
        (vec!["--h", "1,0;0,1"], vec!["H", "2 x 2", "1 rows"]),
        (
            vec!["--h", "1,0", "--noise-cov", "-1"],
            vec!["noise covariance R"],
        ),
        (vec!["--h", "1,0", "--tolerance", "0"], vec!["tolerance"]),
        (
            vec!["--h", "1,0", "--max-iterations", "0"],
            vec!["max_iterations"],
        ),
        (vec!["--h", "1,0", "--lambda", "-2"], vec!["lambda"]),
    ];
    for (extra, needles) in cases {
        let mut args = base.to_vec();
        args.extend(extra);
        fails_keeping_output(dir.path(), &args, "m.npz", &needles);
    }
    fails_keeping_output(
        dir.path(),
        &["cosmic-io", "--data", "x.npz", "--h", "1,0"],
        "m.npz",
        &["x.npz", "missing array `y`"],
    );
    fails_keeping_output(
        dir.path(),
        &["cosmic-io", "--data", "y.csv", "--h", "1,0"],
        "m.npz",
        &["y.csv", ".npz"],
    );
}
