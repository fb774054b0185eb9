//! Helpers shared by the integration tests: run the binary, check failures, write raw NPZ files.
#![allow(dead_code)]

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use npyz::npz::NpzWriter;
use npyz::WriterBuilder;

/// Runs `ltvkit` with `args` in `dir`.
pub fn ltvkit(dir: &Path, args: &[&str]) -> Output {
    ltvkit_env(dir, args, &[])
}

/// Runs `ltvkit` with extra environment variables.
pub fn ltvkit_env(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ltvkit"));
    cmd.args(args).current_dir(dir);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("the ltvkit binary runs")
}

pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Asserts a successful run and returns its stdout.
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "expected success, got {:?}\nstderr: {}",
        out.status,
        stderr(out)
    );
    stdout(out)
}

/// Asserts a clean failure: non-zero exit, exactly one stderr line starting with `error:`
/// that contains every needle, and no panic.
pub fn fails_with(out: &Output, needles: &[&str]) {
    let err = stderr(out);
    assert!(
        !out.status.success(),
        "expected failure, got success; stderr: {err}"
    );
    assert!(!err.contains("panicked"), "panic: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one stderr line, got: {err}");
    assert!(lines[0].starts_with("error:"), "not an error line: {err}");
    for needle in needles {
        assert!(
            lines[0].contains(needle),
            "stderr does not name `{needle}`: {err}"
        );
    }
}

/// A pre-existing output file whose content must survive a failed command.
pub struct Sentinel {
    pub path: PathBuf,
    content: Vec<u8>,
}

impl Sentinel {
    pub fn new(dir: &Path, name: &str) -> Sentinel {
        let path = dir.join(name);
        let content = format!("precious content of {name}").into_bytes();
        fs::write(&path, &content).unwrap();
        Sentinel { path, content }
    }

    pub fn arg(&self) -> &str {
        self.path.to_str().unwrap()
    }

    /// The file is unchanged and no temporary file was left beside it.
    pub fn assert_intact(&self) {
        assert_eq!(
            fs::read(&self.path).unwrap(),
            self.content,
            "{} was modified",
            self.path.display()
        );
        let dir = self.path.parent().unwrap();
        let leftovers: Vec<_> = fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    }
}

/// An array of any dtype for hand-made (possibly invalid) NPZ files.
pub enum Arr {
    F64(Vec<u64>, Vec<f64>),
    F32(Vec<u64>, Vec<f32>),
    I64(Vec<u64>, Vec<i64>),
    U8(Vec<u64>, Vec<u8>),
}

/// Writes an NPZ archive holding exactly `arrays`.
pub fn write_npz(path: &Path, arrays: &[(&str, Arr)]) {
    let mut npz = NpzWriter::create(path).unwrap();
    let options = npyz::zip::write::FileOptions::default();
    for (name, array) in arrays {
        match array {
            Arr::F64(shape, data) => put(&mut npz, name, options, shape, data),
            Arr::F32(shape, data) => put(&mut npz, name, options, shape, data),
            Arr::I64(shape, data) => put(&mut npz, name, options, shape, data),
            Arr::U8(shape, data) => put(&mut npz, name, options, shape, data),
        }
    }
    npz.zip_writer().finish().unwrap().flush().unwrap();
}

fn put<T: npyz::AutoSerialize + Copy, W: Write + std::io::Seek>(
    npz: &mut NpzWriter<W>,
    name: &str,
    options: npyz::zip::write::FileOptions,
    shape: &[u64],
    data: &[T],
) {
    let mut w = npz
        .array::<T>(name, options)
        .unwrap()
        .default_dtype()
        .shape(shape)
        .begin_nd()
        .unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
}

/// `x` values of the small reference dataset: distinct and exactly representable.
pub fn x_value(l: usize, k: usize, i: usize) -> f64 {
    (l * 100 + k * 10 + i) as f64 * 0.5 + 0.25
}

pub fn u_value(l: usize, k: usize, j: usize) -> f64 {
    -((l * 100 + k * 10 + j) as f64) * 0.125
}

/// The arrays of a valid dataset with L trajectories, N steps, p states, q inputs.
pub fn dataset_arrays(l: usize, n: usize, p: usize, q: usize) -> (Arr, Arr, Arr) {
    let mut x = Vec::new();
    for li in 0..l {
        for k in 0..=n {
            for i in 0..p {
                x.push(x_value(li, k, i));
            }
        }
    }
    let mut u = Vec::new();
    for li in 0..l {
        for k in 0..n {
            for j in 0..q {
                u.push(u_value(li, k, j));
            }
        }
    }
    (
        Arr::F64(vec![l as u64, n as u64 + 1, p as u64], x),
        Arr::F64(vec![l as u64, n as u64, q as u64], u),
        Arr::F64(vec![], vec![0.1]),
    )
}

/// A valid stable model file: A = 0.5 I, B = 1 (p = 2, q = 1), N steps, dt = 0.1.
pub fn write_small_model(path: &Path, n: usize) {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for _ in 0..n {
        a.extend([0.5, 0.0, 0.0, 0.5]);
        b.extend([1.0, 0.0]);
    }
    write_npz(
        path,
        &[
            ("a", Arr::F64(vec![n as u64, 2, 2], a)),
            ("b", Arr::F64(vec![n as u64, 2, 1], b)),
            ("dt", Arr::F64(vec![], vec![0.1])),
        ],
    );
}

/// Runs `ltvkit simulate --scenario S --split P [extra...] --out OUT` in `dir` and asserts it
/// succeeds.
pub fn simulate(dir: &Path, scenario: &str, split: &str, out: &str, extra: &[&str]) {
    let mut args = vec!["simulate", "--scenario", scenario, "--split", split];
    args.extend_from_slice(extra);
    args.extend(["--out", out]);
    ok(&ltvkit(dir, &args));
}

/// Runs `ltvkit` with a literal command line split on whitespace, e.g.
/// `ltvkit_line(dir, "baseline --scenario ltv --kind linearization --out lin.npz")`. Only for
/// arguments without spaces; build the slice for [`ltvkit`] otherwise.
pub fn ltvkit_line(dir: &Path, line: &str) -> Output {
    let args: Vec<&str> = line.split_whitespace().collect();
    ltvkit(dir, &args)
}

/// Parses a `--json` stdout, which must be exactly one JSON object on one line.
pub fn json(out: &str) -> serde_json::Value {
    assert_eq!(out.trim().lines().count(), 1, "one JSON object: {out}");
    serde_json::from_str(out).unwrap()
}

/// `ltvkit predict --model MODEL --data DATA --json` in `dir`: its JSON summary.
pub fn predict_json(dir: &Path, model: &str, data: &str) -> serde_json::Value {
    let out = ok(&ltvkit(
        dir,
        &["predict", "--model", model, "--data", data, "--json"],
    ));
    json(&out)
}

/// Runs `ltvkit ARGS --out NAME` in `dir` over a pre-existing `NAME` ([`Sentinel`]) and checks
/// a clean failure naming every needle that leaves `NAME` untouched.
pub fn fails_keeping_output(dir: &Path, args: &[&str], name: &str, needles: &[&str]) {
    let out = Sentinel::new(dir, name);
    let mut all = args.to_vec();
    all.extend(["--out", out.arg()]);
    fails_with(&ltvkit(dir, &all), needles);
    out.assert_intact();
}
