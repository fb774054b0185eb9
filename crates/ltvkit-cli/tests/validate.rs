//! `ltvkit validate`: the library's residual test through the binary, its figure, its errors.

mod common;

use common::{fails_with, json, ltvkit_line, ok};
use ltvkit::nalgebra::{DMatrix, DVector};
use ltvkit::residuals::residual_test;
use ltvkit::{Dataset, LtvModel, Trajectory};
use ltvkit_io as io;

/// Runs of a varying system with white process noise, and the system.
fn varying(seed: u64, n: usize, runs: usize) -> (LtvModel, Dataset) {
    let a: Vec<DMatrix<f64>> = (0..n)
        .map(|k| {
            let s = (k as f64 / n as f64 * std::f64::consts::TAU).sin();
            DMatrix::from_row_slice(2, 2, &[0.9 + 0.08 * s, 0.1, -0.2 + 0.15 * s, 0.85])
        })
        .collect();
    let b = vec![DMatrix::from_row_slice(2, 1, &[0.0, 0.1]); n];
    let model = LtvModel::new(a, b, 0.5).unwrap();
    // Box–Muller on a xorshift stream: white Gaussian noise without a random-number crate.
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut normal =
        move || (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
    let trajectories = (0..runs)
        .map(|_| {
            let u = DMatrix::from_fn(1, n, |_, _| normal());
            let mut x = DMatrix::zeros(2, n + 1);
            for k in 0..n {
                let w = DVector::from_fn(2, |_, _| 0.05 * normal());
                let next = model.a(k) * x.column(k) + model.b(k) * u.column(k) + w;
                x.set_column(k + 1, &next);
            }
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    (model, Dataset::new(trajectories, 0.5, 0.0).unwrap())
}

#[test]
fn validate_reports_the_library_test_and_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, data) = varying(4, 300, 5);
    io::write_model(&d.join("true.npz"), &model).unwrap();
    io::write_dataset(&d.join("data.npz"), &data).unwrap();
    let frozen = LtvModel::time_invariant(
        model.a(150).clone_owned(),
        model.b(0).clone_owned(),
        300,
        0.5,
    )
    .unwrap();
    io::write_model(&d.join("frozen.npz"), &frozen).unwrap();
    let summary = json(&ok(&ltvkit_line(
        d,
        "validate --model true.npz --data data.npz --json --plot r.svg",
    )));
    let expected = residual_test(&model, &data, None).unwrap();
    // JSON text parses back to within an ulp or so.
    let close = |got: &serde_json::Value, want: f64| {
        (got.as_f64().unwrap() - want).abs() <= 1e-15 * want.abs().max(1.0)
    };
    for (i, r) in expected.autocorrelation.iter().enumerate() {
        for (tau, &v) in r.iter().enumerate() {
            assert!(
                close(&summary["autocorrelation"][i][tau], v),
                "state {i} lag {tau}"
            );
        }
        assert!(close(
            &summary["whiteness_statistic"][i],
            expected.whiteness_statistic[i]
        ));
    }
    assert_eq!(summary["samples"], expected.samples);
    assert_eq!(summary["white"], expected.white);
    assert_eq!(summary["independent"], expected.independent);
    assert_eq!(summary["white"], true);
    let svg = std::fs::read_to_string(d.join("r.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("autocorrelation") && svg.contains("99 % band")
    );
    let text = ok(&ltvkit_line(
        d,
        "validate --model frozen.npz --data data.npz --max-lag 10",
    ));
    assert!(text.contains("whiteness: fail"), "{text}");
    assert!(text.contains("lags 1..10"), "{text}");
    fails_with(
        &ltvkit_line(d, "validate --model true.npz --data data.npz --plot r.png"),
        &["--plot r.png", ".svg"],
    );
    fails_with(
        &ltvkit_line(d, "validate --model true.npz --data data.npz --max-lag 400"),
        &["max lag", "400"],
    );
}
