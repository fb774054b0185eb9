//! `identify` over several files (a list, a directory, a glob) streams them into COSMIC's
//! statistics: the same model as one file holding all the trajectories, and named errors.

mod common;

use std::path::Path;

use common::{fails_keeping_output, json, ltvkit, ltvkit_line, ok};
use ltvkit::nalgebra::DMatrix;
use ltvkit::Dataset;
use ltvkit_io as io;

/// `count` runs of a slowly varying oscillator; runs `3 i .. 3 i + 3` have `n - 7 i` steps (a
/// shard's runs are of one length, as .npz holds them).
fn runs(count: usize, n: usize, seed: usize, dt: f64) -> Dataset {
    let parts = (0..count).map(|l| {
        let steps = n - (l / 3) * 7;
        let u = DMatrix::from_fn(1, steps, |_, k| {
            (((k * 7919 + (l + seed) * 104_729) % 1000) as f64 / 500.0) - 1.0
        });
        let mut x = DMatrix::zeros(2, steps + 1);
        x[(0, 0)] = 0.1 * l as f64 - 0.4;
        for k in 0..steps {
            let w = 0.3 + 0.2 * k as f64 / n as f64;
            let (p, v) = (x[(0, k)], x[(1, k)]);
            x[(0, k + 1)] = p + 0.1 * v;
            x[(1, k + 1)] = -w * p + 0.9 * v + 0.1 * u[(0, k)];
        }
        (x, u, false)
    });
    Dataset::from_parts(parts, dt, 0.0).unwrap()
}

fn subset(data: &Dataset, range: std::ops::Range<usize>) -> Dataset {
    Dataset::new(data.trajectories()[range].to_vec(), data.dt(), 0.0).unwrap()
}

/// The whole dataset as `all.csv` (ragged), and in four shards under `shards/` (three .npz, one .csv).
fn files(dir: &Path) {
    let all = runs(12, 120, 0, 0.1);
    io::write_dataset(&dir.join("all.csv"), &all).unwrap();
    std::fs::create_dir(dir.join("shards")).unwrap();
    for (i, name) in ["a.npz", "b.npz", "c.csv", "d.npz"].iter().enumerate() {
        io::write_dataset(
            &dir.join("shards").join(name),
            &subset(&all, 3 * i..3 * i + 3),
        )
        .unwrap();
    }
    io::write_dataset(&dir.join("val.npz"), &runs(3, 100, 7, 0.1)).unwrap();
}

fn relative(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

fn model(dir: &Path, name: &str) -> ltvkit::LtvModel {
    io::read_model(&dir.join(name)).unwrap()
}

#[test]
fn streamed_files_give_the_model_of_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    files(d);
    for (method, extra) in [
        ("cosmic", vec!["--lambda", "0.3"]),
        ("cosmic", vec!["--lambda", "auto"]),
        ("lti", vec![]),
    ] {
        let mut one = vec![
            "identify", "--method", method, "--data", "all.csv", "--out", "one.npz",
        ];
        one.extend(&extra);
        ok(&ltvkit(d, &one));
        let mut many = vec![
            "identify", "--method", method, "--data", "shards", "--out", "many.npz", "--json",
        ];
        many.extend(&extra);
        let summary = json(&ok(&ltvkit(d, &many)));
        assert_eq!(summary["trajectories"], 12);
        assert_eq!(summary["files"].as_array().unwrap().len(), 4);
        let (a, b) = (model(d, "one.npz"), model(d, "many.npz"));
        assert!(
            relative(a.a_flat(), b.a_flat()) < 1e-12 && relative(a.b_flat(), b.b_flat()) < 1e-12,
            "{method} {extra:?}"
        );
        assert_eq!(a.dt(), b.dt());
    }
    // Files listed one by one, and a glob (which leaves the .csv shard out).
    let cosmic = "identify --method cosmic --lambda 0.3";
    ok(&ltvkit_line(
        d,
        &format!(
            "{cosmic} --data shards/a.npz shards/b.npz shards/c.csv shards/d.npz --out list.npz"
        ),
    ));
    ok(&ltvkit_line(
        d,
        &format!("{cosmic} --data all.csv --out one.npz"),
    ));
    assert!(relative(model(d, "list.npz").a_flat(), model(d, "one.npz").a_flat()) < 1e-12);
    let all = io::read_dataset(&d.join("all.csv")).unwrap();
    let npz_only = Dataset::new(
        [&all.trajectories()[0..6], &all.trajectories()[9..12]].concat(),
        0.1,
        0.0,
    )
    .unwrap();
    io::write_dataset(&d.join("npz_only.csv"), &npz_only).unwrap();
    ok(&ltvkit_line(
        d,
        &format!("{cosmic} --data shards/*.npz --out glob.npz"),
    ));
    ok(&ltvkit_line(
        d,
        &format!("{cosmic} --data npz_only.csv --out one.npz"),
    ));
    assert!(relative(model(d, "glob.npz").a_flat(), model(d, "one.npz").a_flat()) < 1e-12);
}

/// Tuning on the statistics of streamed files chooses what tuning on one file of all the runs
/// chooses, for every method that fits from statistics.
#[test]
fn tuning_over_streamed_files_is_tuning_on_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    files(d);
    for (method, grid) in [("cosmic", "-4:1:6"), ("lti", "0,1e-3,1")] {
        let tuned = |data: &str, out: &str| {
            let args = [
                "identify", "--method", method, "--data", data, "--tune", "val.npz", "--grid",
                grid, "--out", out, "--json",
            ];
            json(&ok(&ltvkit(d, &args)))
        };
        let (one, many) = (tuned("all.csv", "one.npz"), tuned("shards", "many.npz"));
        assert_eq!(one["tuning"]["best"], many["tuning"]["best"], "{method}");
        assert_eq!(one["hyperparameters"], many["hyperparameters"], "{method}");
        let (a, b) = (model(d, "one.npz"), model(d, "many.npz"));
        assert!(relative(a.a_flat(), b.a_flat()) < 1e-12, "{method}");
    }
}

#[test]
fn streamed_inputs_that_do_not_fit_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    files(d);
    std::fs::create_dir(d.join("empty")).unwrap();
    io::write_dataset(&d.join("slow.npz"), &runs(2, 50, 1, 0.2)).unwrap();
    let three = Dataset::from_parts(
        [(
            DMatrix::from_element(3, 11, 0.1),
            DMatrix::from_element(1, 10, 1.0),
            false,
        )],
        0.1,
        0.0,
    )
    .unwrap();
    io::write_dataset(&d.join("three.npz"), &three).unwrap();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["--method", "cosmic", "--data", "shards", "three.npz"],
            vec!["three.npz", "p = 3"],
        ),
        (
            vec!["--method", "cosmic", "--data", "shards", "slow.npz"],
            vec!["slow.npz", "dt = 0.2"],
        ),
        (
            vec![
                "--method", "cosmic", "--data", "shards", "--tune", "slow.npz",
            ],
            vec!["slow.npz", "dt = 0.2"],
        ),
        (
            vec![
                "--method", "cosmic", "--data", "shards", "--tune", "val.npz", "--lambda", "1",
            ],
            vec!["--lambda and --tune"],
        ),
        (
            vec!["--method", "cosmic", "--data", "empty"],
            vec!["empty", "no dataset files"],
        ),
        (
            vec!["--method", "cosmic", "--data", "shards/*.parquet"],
            vec!["*.parquet", "no dataset files"],
        ),
        (
            vec!["--method", "tv", "--data", "shards"],
            vec!["per-step statistics, which tv does not fit from"],
        ),
        (
            vec!["--method", "cosmic", "--data", "shards", "--uncertainty"],
            vec!["--uncertainty"],
        ),
        (
            vec![
                "--method",
                "cosmic",
                "--data",
                "shards",
                "--trajectories",
                "2",
            ],
            vec!["--trajectories"],
        ),
        (
            vec!["--method", "cosmic", "--data", "shards", "missing.npz"],
            vec!["missing.npz"],
        ),
    ];
    for (args, needles) in cases {
        let mut all = vec!["identify"];
        all.extend(args);
        fails_keeping_output(d, &all, "m.npz", &needles);
    }
}
