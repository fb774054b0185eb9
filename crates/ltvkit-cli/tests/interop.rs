//! NumPy interop: numpy reads the .npz (and .csv) files ltvkit writes and checks shapes,
//! dtypes and values; ltvkit reads .npz files numpy wrote (plain, compressed, Fortran order,
//! big-endian, bool flags). Needs `python3` with numpy: without it the test is skipped locally
//! and FAILS under CI (`CI` set), where `.ci/run` installs numpy first.

mod common;

use std::path::Path;
use std::process::Command;

use nalgebra::DMatrix;

use ltvkit::{Dataset, LtvModel};
use ltvkit_io as io;

use common::{ltvkit, ltvkit_line, ok, predict_json, simulate, u_value, x_value};

const L: usize = 3;
const N: usize = 5;
const P: usize = 2;
const Q: usize = 1;
const DT: f64 = 0.05;
const FREE: [bool; L] = [false, false, true];

fn reference_dataset() -> Dataset {
    let trajectories = (0..L).map(|l| {
        (
            DMatrix::from_fn(P, N + 1, |i, k| x_value(l, k, i)),
            DMatrix::from_fn(Q, N, |j, k| u_value(l, k, j)),
            FREE[l],
        )
    });
    Dataset::from_parts(trajectories, DT, 0.0).unwrap()
}

fn reference_model() -> LtvModel {
    let entry = |k: usize, i: usize, j: usize| k as f64 + i as f64 * 0.5 + j as f64 * 0.25;
    let a = (0..N)
        .map(|k| DMatrix::from_fn(P, P, |i, j| entry(k, i, j)))
        .collect();
    let b = (0..N)
        .map(|k| DMatrix::from_fn(P, Q, |i, j| -entry(k, i, j) - 100.0))
        .collect();
    LtvModel::new(a, b, DT).unwrap()
}

/// True when python3 can import numpy; panics under CI when it cannot.
fn numpy_available() -> bool {
    let found = Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !found {
        let ci = std::env::var("CI").map(|v| !v.is_empty() && v != "false" && v != "0");
        assert!(
            !ci.unwrap_or(false),
            "python3 with numpy is required under CI (python3 -m pip install numpy)"
        );
        eprintln!("SKIPPED: python3 with numpy not found (install numpy to run the interop test)");
    }
    found
}

fn python(mode: &str, dir: &Path) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interop.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(mode)
        .arg(dir)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "interop.py {mode} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn numpy_reads_ltvkit_files() {
    if !numpy_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    io::write_dataset(&d.join("data.npz"), &reference_dataset()).unwrap();
    io::write_dataset(&d.join("data.csv"), &reference_dataset()).unwrap();
    io::write_model(&d.join("model.npz"), &reference_model()).unwrap();
    simulate(
        d,
        "ltv",
        "ensemble",
        "sim.npz",
        &["--trajectories", "3", "--free", "2"],
    );
    ok(&ltvkit(d, &["convert", "sim.npz", "sim.csv"]));
    ok(&ltvkit_line(
        d,
        "baseline --scenario ltv --kind linearization --out lin.npz",
    ));
    python("check-ltvkit", d);
}

#[test]
fn ltvkit_reads_numpy_files() {
    if !numpy_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    python("write-numpy", d);
    let expected = reference_dataset();
    for name in ["np_data.npz", "np_variant.npz"] {
        let data = io::read_dataset(&d.join(name)).unwrap();
        assert_eq!(data, expected, "{name}");
        assert_eq!(data.dt().to_bits(), DT.to_bits(), "{name} dt");
    }
    let model = io::read_model(&d.join("np_model.npz")).unwrap();
    assert_eq!(model, reference_model());
    // And through the binary: predict reads both numpy files.
    let v = predict_json(d, "np_model.npz", "np_variant.npz");
    assert_eq!(v["trajectories"], 3);
}
