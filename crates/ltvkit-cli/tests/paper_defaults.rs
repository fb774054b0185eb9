//! The default study, run once: `identify --tune` chooses what the study chooses, method by
//! method, on the same data (the default `ltv` splits, as `simulate` writes them).

mod common;

use std::fs;
use std::path::PathBuf;
use std::sync::OnceLock;

use common::{json, ltvkit, ok, predict_json, simulate};

/// The default report and the default `ltv` datasets, in one temporary directory.
struct Defaults {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

fn defaults() -> &'static Defaults {
    static DEFAULTS: OnceLock<Defaults> = OnceLock::new();
    DEFAULTS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().to_path_buf();
        ok(&ltvkit(&path, &["paper", "--quiet", "--out", "report"]));
        for split in ["train", "validation", "test", "ensemble"] {
            simulate(&path, "ltv", split, &format!("{split}.npz"), &[]);
        }
        Defaults { _dir: dir, path }
    })
}

fn report(name: &str) -> String {
    fs::read_to_string(defaults().path.join("report").join(name)).unwrap()
}

/// Table 1's (hyperparameters, mean) of the `ltv` row of `key`.
fn study_choice(key: &str) -> (String, String) {
    let csv = report("table1_prediction.csv");
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let row = reader
        .records()
        .map(Result::unwrap)
        .find(|r| &r[0] == "ltv" && &r[3] == key)
        .unwrap_or_else(|| panic!("no ltv/{key} row"));
    (row[5].to_string(), row[7].to_string())
}

/// `identify --tune` with the method's default grid on the study's data: the same
/// hyperparameters, and a model with the same test loss to the table's seven digits.
fn agrees_with_the_study(method: &str, key: &str, data: &str, extra: &[&str]) {
    let dir = &defaults().path;
    let model = format!("{key}.npz");
    let mut args = vec![
        "identify",
        "--method",
        method,
        "--data",
        data,
        "--tune",
        "validation.npz",
        "--out",
        &model,
        "--json",
    ];
    args.extend_from_slice(extra);
    let summary = json(&ok(&ltvkit(dir, &args)));
    let (hyperparameters, mean) = study_choice(key);
    assert_eq!(summary["description"], hyperparameters.as_str(), "{key}");
    let test = predict_json(dir, &model, "test.npz")["mean"]
        .as_f64()
        .unwrap();
    assert_eq!(format!("{test:.6e}"), mean, "{key}");
}

#[test]
fn cosmic_tunes_as_the_study() {
    agrees_with_the_study("cosmic", "cosmic", "train.npz", &[]);
}

#[test]
fn cosmic_on_one_trajectory_tunes_as_the_study() {
    agrees_with_the_study(
        "cosmic",
        "cosmic-single",
        "train.npz",
        &["--trajectories", "1"],
    );
}

#[test]
fn tv_tunes_as_the_study() {
    agrees_with_the_study("tv", "tv", "train.npz", &["--trajectories", "1"]);
}

#[test]
fn tvera_tunes_as_the_study() {
    agrees_with_the_study("tvera", "tvera", "ensemble.npz", &[]);
}

#[test]
fn tvokid_tunes_as_the_study() {
    agrees_with_the_study("tvokid", "tvokid", "ensemble.npz", &[]);
}

/// LTI least squares has no tuning in the study: its default fit is the study's row.
#[test]
fn lti_fits_as_the_study() {
    let dir = &defaults().path;
    ok(&ltvkit(
        dir,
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
    let test = predict_json(dir, "lti.npz", "test.npz")["mean"]
        .as_f64()
        .unwrap();
    assert_eq!(format!("{test:.6e}"), study_choice("lti").1);
}
