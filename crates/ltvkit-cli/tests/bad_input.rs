//! Bad input never panics: every case exits non-zero with one `error:` line naming the problem,
//! and a pre-existing output file is left untouched.

mod common;

use std::fs;
use std::path::Path;

use common::{
    dataset_arrays, fails_keeping_output, fails_with, ltvkit, ltvkit_line, ok, write_npz,
    write_small_model, Arr, Sentinel,
};

/// Converts `input` to a CSV over a sentinel and checks the failure names `needles`.
fn convert_fails(dir: &Path, input: &Path, needles: &[&str]) {
    let out = Sentinel::new(dir, "out.csv");
    let run = ltvkit(dir, &["convert", input.to_str().unwrap(), out.arg()]);
    fails_with(&run, needles);
    out.assert_intact();
}

/// Runs `predict` with `model` and `data` and checks the failure.
fn predict_fails(dir: &Path, model: &Path, data: &Path, needles: &[&str]) {
    let run = ltvkit(
        dir,
        &[
            "predict",
            "--model",
            model.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
        ],
    );
    fails_with(&run, needles);
}

fn valid_dataset(dir: &Path, name: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    let (x, u, dt) = dataset_arrays(2, 3, 2, 1);
    write_npz(&path, &[("x", x), ("u", u), ("dt", dt)]);
    path
}

#[test]
fn truncated_empty_and_non_npz_files() {
    let dir = tempfile::tempdir().unwrap();
    let good = valid_dataset(dir.path(), "good.npz");
    let bytes = fs::read(&good).unwrap();
    for cut in [bytes.len() / 2, bytes.len() - 10, 30] {
        let truncated = dir.path().join(format!("cut{cut}.npz"));
        fs::write(&truncated, &bytes[..cut]).unwrap();
        convert_fails(
            dir.path(),
            &truncated,
            &[&format!("cut{cut}.npz"), "not a valid .npz"],
        );
    }
    let text = dir.path().join("text.npz");
    fs::write(&text, "trajectory,k,t,x1\n0,0,0,1\n").unwrap();
    convert_fails(dir.path(), &text, &["text.npz", "not a valid .npz"]);
    let empty = dir.path().join("empty.npz");
    fs::write(&empty, "").unwrap();
    convert_fails(dir.path(), &empty, &["empty.npz", "not a valid .npz"]);
    let missing = dir.path().join("missing.npz");
    convert_fails(dir.path(), &missing, &["missing.npz", "cannot open"]);
}

#[test]
fn corrupt_array_inside_a_valid_zip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("corrupt.npz");
    // A zip entry named x.npy whose content is not an .npy file.
    let mut zip = npyz::zip::ZipWriter::new(fs::File::create(&path).unwrap());
    zip.start_file("x.npy", Default::default()).unwrap();
    std::io::Write::write_all(&mut zip, b"\x93NUMPY garbage").unwrap();
    zip.finish().unwrap();
    convert_fails(
        dir.path(),
        &path,
        &["corrupt.npz", "array `x`", "truncated or corrupt"],
    );
}

/// The `.npy` bytes of a float64 array.
fn npy_f64(shape: &[u64], data: &[f64]) -> Vec<u8> {
    use npyz::WriterBuilder;
    let mut bytes = Vec::new();
    let mut w = npyz::WriteOptions::<f64>::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut bytes)
        .begin_nd()
        .unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
    bytes
}

/// An uncompressed archive of the given `.npy` entries (as `numpy.savez` writes them).
fn write_stored(path: &Path, entries: &[(&str, Vec<u8>)]) {
    let mut zip = npyz::zip::ZipWriter::new(fs::File::create(path).unwrap());
    let stored = npyz::zip::write::FileOptions::default()
        .compression_method(npyz::zip::CompressionMethod::Stored);
    for (name, bytes) in entries {
        zip.start_file(format!("{name}.npy"), stored).unwrap();
        std::io::Write::write_all(&mut zip, bytes).unwrap();
    }
    zip.finish().unwrap();
}

#[test]
fn damaged_or_short_payload_of_an_uncompressed_array() {
    // Uncompressed float64 arrays are read straight into their values: a changed payload byte
    // must still fail the entry's CRC, and a payload shorter than its shape must be named.
    let dir = tempfile::tempdir().unwrap();
    let (Arr::F64(xs, xd), Arr::F64(us, ud), Arr::F64(ds, dd)) = dataset_arrays(2, 3, 2, 1) else {
        unreachable!("float64 arrays")
    };
    let (x, u, dt) = (npy_f64(&xs, &xd), npy_f64(&us, &ud), npy_f64(&ds, &dd));
    let good = dir.path().join("good.npz");
    write_stored(
        &good,
        &[("x", x.clone()), ("u", u.clone()), ("dt", dt.clone())],
    );
    let out = dir.path().join("good.csv");
    ok(&ltvkit(
        dir.path(),
        &["convert", good.to_str().unwrap(), out.to_str().unwrap()],
    ));

    let mut damaged = fs::read(&good).unwrap();
    let at = damaged
        .windows(x.len())
        .position(|w| w == x.as_slice())
        .expect("the stored payload of x")
        + x.len()
        - 3;
    damaged[at] ^= 0x40;
    let path = dir.path().join("damaged.npz");
    fs::write(&path, damaged).unwrap();
    convert_fails(
        dir.path(),
        &path,
        &["damaged.npz", "array `x`", "truncated or corrupt"],
    );

    let short = dir.path().join("short.npz");
    write_stored(
        &short,
        &[("x", x[..x.len() - 8].to_vec()), ("u", u), ("dt", dt)],
    );
    convert_fails(
        dir.path(),
        &short,
        &["short.npz", "array `x` holds 15 values", "needs 16"],
    );
}

#[test]
fn missing_arrays_and_wrong_file_kind() {
    let dir = tempfile::tempdir().unwrap();
    let (x, _, dt) = dataset_arrays(2, 3, 2, 1);
    let no_u = dir.path().join("no_u.npz");
    write_npz(&no_u, &[("x", x), ("dt", dt)]);
    convert_fails(
        dir.path(),
        &no_u,
        &["no_u.npz", "missing array `u`", "found: dt, x"],
    );
    let (x, u, _) = dataset_arrays(2, 3, 2, 1);
    let no_dt = dir.path().join("no_dt.npz");
    write_npz(&no_dt, &[("x", x), ("u", u)]);
    convert_fails(dir.path(), &no_dt, &["no_dt.npz", "missing array `dt`"]);

    let model = dir.path().join("model.npz");
    write_small_model(&model, 3);
    convert_fails(
        dir.path(),
        &model,
        &["model.npz", "looks like a model file"],
    );
    let data = valid_dataset(dir.path(), "data.npz");
    predict_fails(
        dir.path(),
        &data,
        &data,
        &["data.npz", "looks like a dataset file"],
    );
}

#[test]
fn wrong_shapes() {
    let dir = tempfile::tempdir().unwrap();
    type Case = (&'static str, Vec<(&'static str, Arr)>, Vec<&'static str>);
    let cases: Vec<Case> = vec![
        (
            "x2d.npz",
            vec![
                ("x", Arr::F64(vec![4, 2], vec![0.0; 8])),
                ("u", Arr::F64(vec![1, 3, 1], vec![0.0; 3])),
                ("dt", Arr::F64(vec![], vec![0.1])),
            ],
            vec!["array `x`", "(4, 2)", "3 dimensions"],
        ),
        (
            "u_steps.npz",
            vec![
                ("x", Arr::F64(vec![2, 4, 2], vec![0.0; 16])),
                ("u", Arr::F64(vec![2, 4, 1], vec![0.0; 8])),
                ("dt", Arr::F64(vec![], vec![0.1])),
            ],
            vec!["array `u`", "(2, 4, 1)", "expected (2, 3, q)"],
        ),
        (
            "u_count.npz",
            vec![
                ("x", Arr::F64(vec![2, 4, 2], vec![0.0; 16])),
                ("u", Arr::F64(vec![3, 3, 1], vec![0.0; 9])),
                ("dt", Arr::F64(vec![], vec![0.1])),
            ],
            vec!["array `u`", "(3, 3, 1)"],
        ),
        (
            "dt_vector.npz",
            vec![
                ("x", Arr::F64(vec![2, 4, 2], vec![0.0; 16])),
                ("u", Arr::F64(vec![2, 3, 1], vec![0.0; 6])),
                ("dt", Arr::F64(vec![2], vec![0.1, 0.1])),
            ],
            vec!["array `dt`", "(2,)", "scalar"],
        ),
        (
            "one_sample.npz",
            vec![
                ("x", Arr::F64(vec![2, 1, 2], vec![0.0; 4])),
                ("u", Arr::F64(vec![2, 0, 1], vec![])),
                ("dt", Arr::F64(vec![], vec![0.1])),
            ],
            vec!["array `x`", "N >= 1"],
        ),
        (
            "free_len.npz",
            vec![
                ("x", Arr::F64(vec![2, 4, 2], vec![0.0; 16])),
                ("u", Arr::F64(vec![2, 3, 1], vec![0.0; 6])),
                ("dt", Arr::F64(vec![], vec![0.1])),
                ("free", Arr::U8(vec![3], vec![0, 1, 0])),
            ],
            vec!["array `free`", "(3,)", "expected (2,)"],
        ),
        (
            "free_value.npz",
            vec![
                ("x", Arr::F64(vec![2, 4, 2], vec![0.0; 16])),
                ("u", Arr::F64(vec![2, 3, 1], vec![0.0; 6])),
                ("dt", Arr::F64(vec![], vec![0.1])),
                ("free", Arr::U8(vec![2], vec![0, 2])),
            ],
            vec!["array `free`[1] = 2"],
        ),
    ];
    for (name, arrays, needles) in cases {
        let path = dir.path().join(name);
        write_npz(&path, &arrays);
        let mut all = needles.clone();
        all.push(name);
        convert_fails(dir.path(), &path, &all);
    }
}

#[test]
fn wrong_dtypes() {
    let dir = tempfile::tempdir().unwrap();
    let (_, u, dt) = dataset_arrays(2, 3, 2, 1);
    let f32_path = dir.path().join("f32.npz");
    write_npz(
        &f32_path,
        &[
            ("x", Arr::F32(vec![2, 4, 2], vec![0.0; 16])),
            ("u", u),
            ("dt", dt),
        ],
    );
    convert_fails(
        dir.path(),
        &f32_path,
        &["f32.npz", "array `x`", "float32", "expected float64"],
    );

    let (x, _, dt) = dataset_arrays(2, 3, 2, 1);
    let int_path = dir.path().join("int.npz");
    write_npz(
        &int_path,
        &[
            ("x", x),
            ("u", Arr::I64(vec![2, 3, 1], vec![0; 6])),
            ("dt", dt),
        ],
    );
    convert_fails(
        dir.path(),
        &int_path,
        &["int.npz", "array `u`", "int64", "expected float64"],
    );

    let (x, u, dt) = dataset_arrays(2, 3, 2, 1);
    let free_path = dir.path().join("free_float.npz");
    write_npz(
        &free_path,
        &[
            ("x", x),
            ("u", u),
            ("dt", dt),
            ("free", Arr::F64(vec![2], vec![0.0, 1.0])),
        ],
    );
    convert_fails(
        dir.path(),
        &free_path,
        &["free_float.npz", "array `free`", "float64", "uint8"],
    );

    let model = dir.path().join("model_f32.npz");
    write_npz(
        &model,
        &[
            ("a", Arr::F32(vec![3, 2, 2], vec![0.0; 12])),
            ("b", Arr::F64(vec![3, 2, 1], vec![0.0; 6])),
            ("dt", Arr::F64(vec![], vec![0.1])),
        ],
    );
    let data = valid_dataset(dir.path(), "data.npz");
    predict_fails(
        dir.path(),
        &model,
        &data,
        &["model_f32.npz", "array `a`", "float32"],
    );
}

#[test]
fn non_finite_values_name_trajectory_step_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let (x, u, dt) = dataset_arrays(2, 3, 2, 1);
    let Arr::F64(xs, mut xv) = x else {
        unreachable!()
    };
    // trajectory 1, step 2, state 2: index ((1 * 4) + 2) * 2 + 1
    xv[13] = f64::NAN;
    let nan = dir.path().join("nan.npz");
    write_npz(&nan, &[("x", Arr::F64(xs, xv)), ("u", u), ("dt", dt)]);
    convert_fails(
        dir.path(),
        &nan,
        &["nan.npz", "non-finite", "trajectory 1, step 2, x2"],
    );

    let (x, u, dt) = dataset_arrays(2, 3, 2, 1);
    let Arr::F64(us, mut uv) = u else {
        unreachable!()
    };
    uv[1] = f64::INFINITY; // trajectory 0, step 1
    let inf = dir.path().join("inf.npz");
    write_npz(&inf, &[("x", x), ("u", Arr::F64(us, uv)), ("dt", dt)]);
    convert_fails(
        dir.path(),
        &inf,
        &["inf.npz", "non-finite", "trajectory 0, step 1, u1"],
    );

    let (x, u, _) = dataset_arrays(2, 3, 2, 1);
    let zero_dt = dir.path().join("zero_dt.npz");
    write_npz(
        &zero_dt,
        &[("x", x), ("u", u), ("dt", Arr::F64(vec![], vec![0.0]))],
    );
    convert_fails(dir.path(), &zero_dt, &["zero_dt.npz", "dt"]);

    let model = dir.path().join("nan_model.npz");
    let mut b = vec![0.0; 6];
    b[4] = f64::NAN; // step 2
    write_npz(
        &model,
        &[
            ("a", Arr::F64(vec![3, 2, 2], vec![0.0; 12])),
            ("b", Arr::F64(vec![3, 2, 1], b)),
            ("dt", Arr::F64(vec![], vec![0.1])),
        ],
    );
    let data = valid_dataset(dir.path(), "data.npz");
    predict_fails(
        dir.path(),
        &model,
        &data,
        &["nan_model.npz", "non-finite", "model B(2)"],
    );
}

#[test]
fn wrong_model_shapes_and_mismatches() {
    let dir = tempfile::tempdir().unwrap();
    let data = valid_dataset(dir.path(), "data.npz");
    let square = dir.path().join("nonsquare.npz");
    write_npz(
        &square,
        &[
            ("a", Arr::F64(vec![3, 2, 3], vec![0.0; 18])),
            ("b", Arr::F64(vec![3, 2, 1], vec![0.0; 6])),
            ("dt", Arr::F64(vec![], vec![0.1])),
        ],
    );
    predict_fails(
        dir.path(),
        &square,
        &data,
        &["nonsquare.npz", "array `a`", "(3, 2, 3)"],
    );
    let bshape = dir.path().join("bshape.npz");
    write_npz(
        &bshape,
        &[
            ("a", Arr::F64(vec![3, 2, 2], vec![0.0; 12])),
            ("b", Arr::F64(vec![2, 2, 1], vec![0.0; 4])),
            ("dt", Arr::F64(vec![], vec![0.1])),
        ],
    );
    predict_fails(
        dir.path(),
        &bshape,
        &data,
        &["bshape.npz", "array `b`", "expected (3, 2, q)"],
    );
    let short = dir.path().join("short.npz");
    write_small_model(&short, 2);
    predict_fails(
        dir.path(),
        &short,
        &data,
        &["short.npz", "covers 2 steps", "trajectory 0"],
    );
    let (x, u, _) = dataset_arrays(2, 3, 2, 1);
    let other_dt = dir.path().join("other_dt.npz");
    write_npz(
        &other_dt,
        &[("x", x), ("u", u), ("dt", Arr::F64(vec![], vec![0.2]))],
    );
    let model = dir.path().join("model.npz");
    write_small_model(&model, 3);
    predict_fails(dir.path(), &model, &other_dt, &["dt = 0.1", "dt = 0.2"]);
    let (x, u, dt) = dataset_arrays(2, 3, 3, 1);
    let three = dir.path().join("three_states.npz");
    write_npz(&three, &[("x", x), ("u", u), ("dt", dt)]);
    predict_fails(dir.path(), &model, &three, &["p = 2", "p = 3"]);
}

const GOOD_CSV: &str =
    "trajectory,k,t,x1,x2,u1\n0,0,0,1,2,0.5\n0,1,0.1,1.5,2.5,0.25\n0,2,0.2,2,3,\n";

#[test]
fn csv_problems_name_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.csv");
    fs::write(&good, GOOD_CSV).unwrap();
    ok(&ltvkit(
        dir.path(),
        &["convert", good.to_str().unwrap(), "good.npz"],
    ));
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "no_t.csv",
            "trajectory,k,x1,x2,u1\n0,0,1,2,0.5\n0,1,1,2,\n",
            &["missing column `t`"],
        ),
        (
            "no_x1.csv",
            "trajectory,k,t,x2,u1\n0,0,0,2,0.5\n0,1,0.1,2,\n",
            &["missing column `x1`"],
        ),
        (
            "gap_u.csv",
            "trajectory,k,t,x1,u2\n0,0,0,2,0.5\n0,1,0.1,2,\n",
            &["missing column `u1`"],
        ),
        (
            "unknown.csv",
            "trajectory,k,t,x1,y1\n0,0,0,2,0.5\n0,1,0.1,2,\n",
            &["unknown column `y1`"],
        ),
        (
            "dup.csv",
            "trajectory,k,t,x1,x1\n0,0,0,2,0.5\n0,1,0.1,2,1\n",
            &["`x1` appears twice"],
        ),
        (
            "ragged.csv",
            "trajectory,k,t,x1,x2,u1\n0,0,0,1,2,0.5\n0,1,0.1,1.5\n0,2,0.2,2,3,\n",
            &["line 3", "4 fields", "header has 6", "ragged"],
        ),
        (
            "gap_k.csv",
            "trajectory,k,t,x1,u1\n0,0,0,1,0.5\n0,1,0.1,1,0.5\n0,3,0.3,1,\n",
            &["line 4", "jumps from k = 1 to k = 3"],
        ),
        (
            "start_k.csv",
            "trajectory,k,t,x1,u1\n0,1,0.1,1,0.5\n0,2,0.2,1,\n",
            &["line 2", "starts at k = 1"],
        ),
        (
            "nan.csv",
            "trajectory,k,t,x1,x2,u1\n0,0,0,1,2,0.5\n0,1,0.1,NaN,2.5,0.25\n0,2,0.2,2,3,\n",
            &["line 3", "`x1`", "NaN", "finite"],
        ),
        (
            "inf.csv",
            "trajectory,k,t,x1,u1\n0,0,0,1,inf\n0,1,0.1,1,\n",
            &["line 2", "`u1`", "inf"],
        ),
        (
            "text.csv",
            "trajectory,k,t,x1,u1\n0,0,0,abc,0.5\n0,1,0.1,1,\n",
            &["line 2", "`x1` = `abc` is not a number"],
        ),
        (
            "empty_u.csv",
            "trajectory,k,t,x1,u1\n0,0,0,1,\n0,1,0.1,1,0.5\n0,2,0.2,1,\n",
            &["line 2", "u cells are empty"],
        ),
        (
            "bad_t.csv",
            "trajectory,k,t,x1,u1\n0,0,0,1,0.5\n0,1,0.1,1,0.5\n0,2,0.25,1,0.5\n0,3,0.3,1,\n",
            &["line 4", "uniform sampling"],
        ),
        (
            "split.csv",
            "trajectory,k,t,x1,u1\n0,0,0,1,0.5\n0,1,0.1,1,\n1,0,0,1,0.5\n1,1,0.1,1,\n0,0,0,1,0.5\n",
            &["line 6", "trajectory 0 appears again"],
        ),
        (
            "single.csv",
            "trajectory,k,t,x1,u1\n0,0,0,1,0.5\n0,1,0.1,1,\n1,0,0,1,\n",
            &["trajectory 1 has a single row"],
        ),
        (
            "free_bad.csv",
            "trajectory,k,t,x1,u1,free\n0,0,0,1,0.5,0\n0,1,0.1,1,,1\n",
            &["line 3", "`free` changes"],
        ),
        (
            "header_only.csv",
            "trajectory,k,t,x1,u1\n",
            &["no data rows"],
        ),
        ("empty.csv", "", &["empty file"]),
    ];
    for (name, text, needles) in cases {
        let path = dir.path().join(name);
        fs::write(&path, text).unwrap();
        let mut all = needles.to_vec();
        all.push(name);
        let out = Sentinel::new(dir.path(), "out.npz");
        let run = ltvkit(dir.path(), &["convert", path.to_str().unwrap(), out.arg()]);
        fails_with(&run, &all);
        out.assert_intact();
    }
}

#[test]
fn config_errors_name_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "top.toml",
            "sed = 3\n",
            &["line 1", "key `sed`", "unknown field `sed`"],
        ),
        (
            "plant.toml",
            "seed = 1\n\n[plant]\ndt = 0.01\ndtt = 0.02\n",
            &["line 5", "key `plant.dtt`", "unknown field `dtt`"],
        ),
        (
            "section.toml",
            "[plnt]\ndt = 0.01\n",
            &["unknown field `plnt`"],
        ),
        (
            "split.toml",
            "[splits.train]\nforcd = 3\n",
            &["key `splits.train.forcd`", "unknown field `forcd`"],
        ),
        (
            "type.toml",
            "[plant]\ndt = \"fast\"\n",
            &["line 2", "key `plant.dt`", "invalid type"],
        ),
        ("syntax.toml", "[plant\ndt = 0.01\n", &["line 1"]),
        (
            "grid.toml",
            "[tuning.cosmic_lambda]\npoints = 13\n",
            &[
                "line 1",
                "key `tuning.cosmic_lambda`",
                "missing field `start`",
            ],
        ),
        (
            "frame.toml",
            "[plant]\nframe_length = 2.005\n",
            &["plant.frame_length", "multiple of plant.dt"],
        ),
        (
            "horizon.toml",
            "[plant]\ndt = 0.03\n",
            &["plant.horizon", "multiple of plant.dt"],
        ),
        ("negative.toml", "[plant]\nmass = -1.0\n", &["plant.mass"]),
        // Sizes that used to abort on allocation (capacity overflow or out of memory).
        (
            "tiny_dt.toml",
            "[plant]\ndt = 1e-300\n",
            &["plant.horizon", "sample periods", "too many"],
        ),
        (
            "long.toml",
            "[plant]\nhorizon = 1e7\n",
            &["1000000000 steps", "integration nodes", "limit"],
        ),
        (
            "substeps.toml",
            "[plant]\nhorizon = 0.1\nframe_length = 0.1\nsubsteps = 100000000000\n",
            &[
                "plant.substeps = 100000000000",
                "integration nodes",
                "limit",
            ],
        ),
        (
            "grid_points.toml",
            "[tuning.tv_lambda]\nstart = -1.0\nstop = 1.0\npoints = 1000000000000\n",
            &["tuning.tv_lambda.points", "limit"],
        ),
        (
            "grid_nan.toml",
            "[tuning.cosmic_lambda]\nstart = nan\nstop = 1.0\npoints = 3\n",
            &["tuning.cosmic_lambda", "finite"],
        ),
    ];
    for (name, text, needles) in cases {
        let path = dir.path().join(name);
        fs::write(&path, text).unwrap();
        let mut all = needles.to_vec();
        all.push(name);
        for command in [
            vec!["simulate", "--scenario", "ltv", "--split", "train"],
            vec![
                "baseline",
                "--scenario",
                "reconfig",
                "--kind",
                "linearization",
            ],
        ] {
            let mut args = command.clone();
            args.extend(["--config", path.to_str().unwrap()]);
            fails_keeping_output(dir.path(), &args, "out.npz", &all);
        }
        fails_with(
            &ltvkit(dir.path(), &["config", "--config", path.to_str().unwrap()]),
            &all,
        );
    }
    let run = ltvkit(dir.path(), &["config", "--config", "absent.toml"]);
    fails_with(&run, &["absent.toml", "cannot read"]);
}

#[test]
fn bad_arguments_and_output_paths() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[&str])] = &[
        (
            "simulate --scenario ltx --split train",
            &["unknown scenario `ltx`"],
        ),
        (
            "simulate --scenario ltv --split tra",
            &["unknown split `tra`"],
        ),
        (
            "baseline --scenario ltv --kind exact",
            &["unknown baseline `exact`"],
        ),
        (
            "simulate --scenario ltv --split train --trajectories 0 --free 0",
            &["no trajectories"],
        ),
    ];
    for (line, needles) in cases {
        let args: Vec<&str> = line.split_whitespace().collect();
        fails_keeping_output(dir.path(), &args, "out.npz", needles);
    }
    let run = ltvkit_line(
        dir.path(),
        "simulate --scenario ltv --split train --out data.txt",
    );
    fails_with(&run, &["data.txt", "unsupported extension `.txt`"]);
    let run = ltvkit_line(
        dir.path(),
        "baseline --scenario ltv --kind nominal-lti --out m.csv",
    );
    fails_with(&run, &["m.csv", "models are stored as .npz"]);
    let run = ltvkit_line(
        dir.path(),
        "simulate --scenario ltv --split test --out no/such/dir/d.npz",
    );
    fails_with(&run, &["no/such/dir/d.npz", "cannot create output file"]);
    let run = ltvkit_line(dir.path(), "simulate --scenario ltv --split train --bogus");
    fails_with(&run, &["--bogus"]);
    // A report directory that is a file is refused before the study runs, the file kept.
    fs::write(dir.path().join("report.txt"), "keep me").unwrap();
    let run = ltvkit_line(dir.path(), "paper --quick --quiet --out report.txt");
    fails_with(&run, &["report.txt", "is a file, not a directory"]);
    assert!(common::stdout(&run).is_empty(), "no study ran");
    assert_eq!(
        fs::read_to_string(dir.path().join("report.txt")).unwrap(),
        "keep me"
    );
    assert!(!dir.path().join("data.txt").exists() && !dir.path().join("m.csv").exists());
}

#[test]
fn ragged_data_cannot_be_written_as_npz() {
    let dir = tempfile::tempdir().unwrap();
    let ragged = dir.path().join("ragged.csv");
    fs::write(
        &ragged,
        "trajectory,k,t,x1,u1\n0,0,0,1,0.5\n0,1,0.1,1,\n1,0,0,1,0.5\n1,1,0.1,1,0.5\n1,2,0.2,1,\n",
    )
    .unwrap();
    let out = Sentinel::new(dir.path(), "out.npz");
    let run = ltvkit(
        dir.path(),
        &["convert", ragged.to_str().unwrap(), out.arg()],
    );
    fails_with(
        &run,
        &[
            "out.npz",
            "equal-length",
            "trajectory 0 has 1 steps",
            "write .csv",
        ],
    );
    out.assert_intact();
}

/// Absurd sizes and non-finite settings are one-line errors: they used to abort on allocation,
/// overflow (a panic in debug builds), or silently read NaN as "automatic".
#[test]
fn absurd_sizes_and_non_finite_settings() {
    let dir = tempfile::tempdir().unwrap();
    let data = valid_dataset(dir.path(), "d.npz");
    let data = data.to_str().unwrap();
    let max = usize::MAX.to_string();
    let identify_fails = |method: &str, extra: &[&str], needles: &[&str]| {
        let mut args = vec!["identify", "--method", method, "--data", data];
        args.extend(extra);
        fails_keeping_output(dir.path(), &args, "m.npz", needles);
    };
    let cases: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        (
            "tv",
            vec!["--lambda", "0.1", "--set", "anderson=100000"],
            vec!["`anderson`", "at most 100", "100000"],
        ),
        (
            "tv",
            vec!["--lambda", "0.1", "--set", "rho=nan"],
            vec!["--set rho=nan", "finite number"],
        ),
        (
            "tv",
            vec!["--lambda", "NaN"],
            vec!["`lambda`", "finite and > 0", "NaN"],
        ),
        (
            "tv",
            vec!["--set", "lambda=inf"],
            vec!["--set lambda=inf", "finite number"],
        ),
        (
            "cosmic",
            vec!["--tune", data, "--grid", "1:0:0"],
            vec!["--grid `1:0:0`", "number of points", "between 1 and 10000"],
        ),
        (
            "cosmic",
            vec!["--tune", data, "--grid", "0:1:1000000000000"],
            vec!["--grid `0:1:1000000000000`", "between 1 and 10000"],
        ),
        (
            "tv",
            vec!["--tune", data, "--grid", "nan:1:3"],
            vec!["--grid `nan:1:3`", "finite"],
        ),
    ];
    for (method, extra, needles) in &cases {
        identify_fails(method, extra, needles);
    }
    let sizes = format!("p={max},q={max}");
    for method in ["tvera", "tvokid"] {
        identify_fails(
            method,
            &["--set", &sizes],
            &["the ensemble has 3 steps", "future_steps + past_steps + 1"],
        );
    }
    for (forced, free) in [(max.as_str(), "0"), ("1", max.as_str())] {
        fails_keeping_output(
            dir.path(),
            &[
                "simulate",
                "--scenario",
                "ltv",
                "--split",
                "train",
                "--trajectories",
                forced,
                "--free",
                free,
            ],
            "m.npz",
            &["`trajectories`", "limit", "values in one dataset"],
        );
    }
}

#[test]
fn an_output_that_is_also_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = valid_dataset(d, "train.npz");
    let before = fs::read(&data).unwrap();
    let path = data.to_str().unwrap();
    for args in [
        vec![
            "identify", "--method", "cosmic", "--lambda", "0.1", "--data", path, "--out", path,
        ],
        vec!["convert", path, path],
    ] {
        fails_with(&ltvkit(d, &args), &["train.npz", "also an input"]);
        assert_eq!(
            fs::read(&data).unwrap(),
            before,
            "{args:?} changed its input"
        );
    }
}

#[test]
fn control_settings_without_a_well_posed_lqr_are_config_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("q0.toml"), "[control]\nq_x = 0.0\n").unwrap();
    fs::write(d.join("noic.toml"), "[control]\ninitial_conditions = []\n").unwrap();
    for (file, field) in [
        ("q0.toml", "control.q_x"),
        ("noic.toml", "control.initial_conditions"),
    ] {
        let run = ltvkit(
            d,
            &[
                "paper", "--quick", "--quiet", "--config", file, "--out", "r",
            ],
        );
        fails_with(&run, &[file, field]);
        assert!(!d.join("r").exists(), "{file}: a report was written");
    }
}

/// A huge bad cell or value is quoted by its beginning and its size, never whole.
#[test]
fn a_huge_bad_input_gives_a_short_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cell = "9".repeat(5_000_000) + "x";
    fs::write(
        d.join("huge.csv"),
        format!("trajectory,k,t,x1,x2,u1\n0,0,0,{cell},2,0.5\n0,1,0.1,1,2,\n"),
    )
    .unwrap();
    fs::write(d.join("huge.toml"), format!("seed = \"{cell}\"\n")).unwrap();
    for (args, needle) in [
        (vec!["convert", "huge.csv", "out.npz"], "column `x1`"),
        (vec!["config", "--config", "huge.toml"], "key `seed`"),
    ] {
        let out = ltvkit(d, &args);
        assert!(!out.status.success(), "{args:?}");
        let stderr = common::stderr(&out);
        assert!(
            stderr.contains(needle),
            "{args:?}: {}",
            &stderr[..stderr.len().min(300)]
        );
        assert!(
            stderr.contains(" bytes)"),
            "{args:?}: {}",
            &stderr[..stderr.len().min(300)]
        );
        assert!(
            stderr.len() < 1000,
            "{args:?}: a {}-byte error",
            stderr.len()
        );
    }
}

/// Inputs that are really there but too big are refused before any work, with the estimate,
/// the limit and how to change it; an output already there is kept.
#[test]
fn too_big_for_the_memory_limit_is_refused_up_front() {
    use common::ltvkit_env;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&ltvkit_line(
        d,
        "simulate --scenario ltv --split train --out train.npz",
    ));
    ok(&ltvkit_line(d, "convert train.npz train.csv"));
    fs::write(d.join("long.toml"), "[plant]\nhorizon = 15000.0\n").unwrap();
    let cases: &[(&[&str], &str, &[&str])] = &[
        (
            &["predict", "--model", "m.npz", "--data", "train.npz"],
            "1M",
            &[
                "train.npz",
                "array `x`",
                "would need about",
                "limit of 1.0 MiB",
                "LTVKIT_MEMORY_LIMIT",
            ],
        ),
        (
            &["convert", "train.csv", "again.npz"],
            "1M",
            &["train.csv", "would need about", "limit of 1.0 MiB"],
        ),
        (
            &[
                "simulate",
                "--scenario",
                "ltv",
                "--split",
                "train",
                "--trajectories",
                "200",
                "--out",
                "big.npz",
            ],
            "1M",
            &[
                "200 trajectories of 1000 steps",
                "9.2 MiB",
                "limit of 1.0 MiB",
            ],
        ),
        (
            &[
                "identify",
                "--method",
                "tv",
                "--data",
                "train.npz",
                "--out",
                "tv.npz",
            ],
            "3M",
            &[
                "identify --method tv on train.npz",
                "N = 1000 steps, p = 2, q = 1",
                "limit of 3.0 MiB",
            ],
        ),
        (
            &["paper", "--quiet", "--config", "long.toml", "--out", "r"],
            "8G",
            &["N = 1500000 steps", "GiB of memory", "limit of 8.0 GiB"],
        ),
        (
            &[
                "simulate",
                "--scenario",
                "ltv",
                "--split",
                "train",
                "--out",
                "small.npz",
            ],
            "lots",
            &["LTVKIT_MEMORY_LIMIT = `lots`: not a size"],
        ),
    ];
    write_small_model(&d.join("m.npz"), 1000);
    for (args, limit, needles) in cases {
        let sentinel = Sentinel::new(d, "kept.npz");
        let out = ltvkit_env(d, args, &[("LTVKIT_MEMORY_LIMIT", limit)]);
        fails_with(&out, needles);
        sentinel.assert_intact();
    }
    assert!(!d.join("r").exists(), "the study never started");
    // COSMIC's smaller working set fits where TV's does not.
    ok(&ltvkit_env(
        d,
        &[
            "identify",
            "--method",
            "cosmic",
            "--data",
            "train.npz",
            "--out",
            "c.npz",
        ],
        &[("LTVKIT_MEMORY_LIMIT", "3M")],
    ));
}
