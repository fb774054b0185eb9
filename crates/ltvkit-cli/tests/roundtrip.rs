//! File formats round-trip bit for bit: datasets through .npz, .csv and .parquet (ragged lengths, free
//! flags, extreme magnitudes, subnormals, signed zeros), models through .npz; and writes are
//! atomic.

mod common;

use std::fs;

use nalgebra::{DMatrix, DMatrixView};
use proptest::prelude::*;

use ltvkit::{Dataset, LtvModel, Trajectory};
use ltvkit_io::{self as io, atomic::write_atomically};

use common::{ltvkit, ok, simulate};

/// Finite doubles of every kind: normal of any exponent, subnormal, ±0.
fn any_finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        2 => prop::num::f64::NORMAL,
        1 => prop::num::f64::SUBNORMAL,
        1 => prop::num::f64::ZERO,
    ]
}

/// A dataset with `lengths[l]` steps per trajectory, p states, q inputs, random values.
fn dataset_strategy(uniform: bool) -> impl Strategy<Value = Dataset> {
    (1usize..4, 0usize..3, 1usize..5, 1usize..8)
        .prop_flat_map(move |(p, q, l, n)| {
            let lengths = if uniform {
                Just(vec![n; l]).boxed()
            } else {
                prop::collection::vec(1usize..8, l).boxed()
            };
            (Just((p, q)), lengths)
        })
        .prop_flat_map(|((p, q), lengths)| {
            let trajectories: Vec<_> = lengths
                .iter()
                .map(|&n| {
                    (
                        prop::collection::vec(any_finite(), p * (n + 1)),
                        prop::collection::vec(any_finite(), q * n),
                        any::<bool>(),
                    )
                        .prop_map(move |(x, u, free)| {
                            (
                                DMatrix::from_vec(p, n + 1, x),
                                DMatrix::from_vec(q, n, u),
                                free,
                            )
                        })
                })
                .collect();
            (trajectories, 1e-4..10.0f64)
        })
        .prop_map(|(trajectories, dt)| Dataset::from_parts(trajectories, dt, 0.0).unwrap())
}

fn assert_bitwise_equal(a: &Dataset, b: &Dataset) {
    assert_eq!(a.dt().to_bits(), b.dt().to_bits(), "dt");
    assert_eq!(a.t0().to_bits(), b.t0().to_bits(), "t0");
    assert_eq!(a.len(), b.len());
    for (l, (ta, tb)) in a.trajectories().iter().zip(b.trajectories()).enumerate() {
        assert_eq!(ta.is_free(), tb.is_free(), "free flag of trajectory {l}");
        assert_eq!(ta.x().shape(), tb.x().shape(), "x shape of trajectory {l}");
        assert_eq!(ta.u().shape(), tb.u().shape(), "u shape of trajectory {l}");
        let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(ta.x()), bits(tb.x()), "x of trajectory {l}");
        assert_eq!(bits(ta.u()), bits(tb.u()), "u of trajectory {l}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn npz_dataset_round_trip_is_bit_exact(data in dataset_strategy(true), t0 in prop_oneof![Just(0.0), -5.0..5.0f64]) {
        let data = data.with_t0(t0).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.npz");
        io::write_dataset(&path, &data).unwrap();
        assert_bitwise_equal(&data, &io::read_dataset(&path).unwrap());
    }

    #[test]
    fn csv_dataset_round_trip_is_bit_exact(data in dataset_strategy(false)) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.csv");
        io::write_dataset(&path, &data).unwrap();
        assert_bitwise_equal(&data, &io::read_dataset(&path).unwrap());
    }

    #[test]
    fn parquet_dataset_round_trip_is_bit_exact(data in dataset_strategy(false)) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.parquet");
        io::write_dataset(&path, &data).unwrap();
        assert_bitwise_equal(&data, &io::read_dataset(&path).unwrap());
    }

    #[test]
    fn csv_with_nonzero_start_time_keeps_values_and_t0(data in dataset_strategy(false), t0 in -100.0..100.0f64) {
        let data = data.with_t0(t0).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.csv");
        io::write_dataset(&path, &data).unwrap();
        let back = io::read_dataset(&path).unwrap();
        // dt is recovered from the t column: exact when t0 = 0, within rounding otherwise.
        prop_assert!((back.dt() - data.dt()).abs() <= 1e-12 * (data.dt() + t0.abs()), "dt {} vs {}", back.dt(), data.dt());
        let exact = back.with_dt(data.dt()).unwrap();
        assert_bitwise_equal(&data, &exact);
    }

    #[test]
    fn npz_model_round_trip_is_bit_exact(
        (p, q, n) in (1usize..5, 0usize..4, 1usize..20),
        seed in any::<u64>(),
        dt in 1e-4..1.0f64,
    ) {
        // Deterministic values of every magnitude from the seed (the shapes vary via proptest).
        let mut state = seed | 1;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f64::from_bits(state);
            if v.is_finite() { v } else { (state >> 11) as f64 }
        };
        let a: Vec<_> = (0..n).map(|_| DMatrix::from_fn(p, p, |_, _| next())).collect();
        let b: Vec<_> = (0..n).map(|_| DMatrix::from_fn(p, q, |_, _| next())).collect();
        let model = LtvModel::new(a, b, dt).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.npz");
        io::write_model(&path, &model).unwrap();
        let back = io::read_model(&path).unwrap();
        prop_assert_eq!(back.dt().to_bits(), model.dt().to_bits());
        for k in 0..n {
            let bits = |m: DMatrixView<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(back.a(k).shape(), model.a(k).shape());
            prop_assert_eq!(bits(back.a(k)), bits(model.a(k)));
            prop_assert_eq!(back.b(k).shape(), model.b(k).shape());
            prop_assert_eq!(bits(back.b(k)), bits(model.b(k)));
        }
    }
}

#[test]
fn model_layout_is_row_major_a_k_i_j() {
    // a[k, i, j] = A(k)[i, j]: check the raw array against the matrices.
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]);
    let b = DMatrix::from_row_slice(2, 1, &[5.0, 6.0]);
    let model = LtvModel::time_invariant(a, b, 2, 0.5).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.npz");
    io::write_model(&path, &model).unwrap();
    let mut npz = npyz::npz::NpzArchive::open(&path).unwrap();
    let a_raw: Vec<f64> = npz.by_name("a").unwrap().unwrap().into_vec().unwrap();
    assert_eq!(a_raw, [1.0, 2.0, 3.0, 4.0, 1.0, 2.0, 3.0, 4.0]);
    let b = npz.by_name("b").unwrap().unwrap();
    assert_eq!(b.shape(), &[2, 2, 1]);
    assert_eq!(b.into_vec::<f64>().unwrap(), [5.0, 6.0, 5.0, 6.0]);
}

#[test]
fn csv_layout_matches_the_documented_header() {
    let x = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 3.0, -1.0, -2.0, -3.0]);
    let u = DMatrix::from_row_slice(1, 2, &[0.5, 1e-300]);
    let data = Dataset::new(vec![Trajectory::new(x, u).unwrap()], 0.25, 0.0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.csv");
    io::write_dataset(&path, &data).unwrap();
    assert_eq!(
        fs::read_to_string(&path).unwrap(),
        "trajectory,k,t,x1,x2,u1\n0,0,0,1,-1,0.5\n0,1,0.25,2,-2,1e-300\n0,2,0.5,3,-3,\n"
    );
}

#[test]
fn convert_npz_csv_npz_through_the_binary_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(
        d,
        "nld",
        "ensemble",
        "a.npz",
        &["--trajectories", "3", "--free", "2"],
    );
    ok(&ltvkit(d, &["convert", "a.npz", "b.csv"]));
    ok(&ltvkit(d, &["convert", "b.csv", "c.npz"]));
    let a = io::read_dataset(&d.join("a.npz")).unwrap();
    assert_eq!(a.len(), 5);
    assert_eq!(a.trajectories().iter().filter(|t| t.is_free()).count(), 2);
    assert_bitwise_equal(&a, &io::read_dataset(&d.join("b.csv")).unwrap());
    // Same data, fixed zip timestamps: the archives are byte-identical.
    assert_eq!(
        fs::read(d.join("a.npz")).unwrap(),
        fs::read(d.join("c.npz")).unwrap()
    );
}

#[test]
fn failed_write_keeps_the_old_file_and_leaves_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("keep.npz");
    fs::write(&path, b"old").unwrap();
    let err = write_atomically(&path, |out| {
        std::io::Write::write_all(out, b"half").unwrap();
        Err(io::Error::format("test", "simulated failure"))
    })
    .unwrap_err();
    assert_eq!(err.to_string(), "test: simulated failure");
    assert_eq!(fs::read(&path).unwrap(), b"old");
    assert_eq!(
        fs::read_dir(dir.path()).unwrap().count(),
        1,
        "a temporary file was left"
    );
    write_atomically(&path, |out| {
        std::io::Write::write_all(out, b"new").map_err(|e| io::Error::io("test", "write failed", e))
    })
    .unwrap();
    assert_eq!(fs::read(&path).unwrap(), b"new");
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn hand_written_csv_variants_read_as_expected() {
    // Byte-order mark, CRLF line ends, spaces, reordered columns, 1-based trajectory ids, a free
    // column spelled true/false, u cells filled on the last row (ignored).
    let text = "\u{feff}k, trajectory ,t,u1,x2,x1,free\r\n\
                0,1,0.0,0.5,10,1,false\r\n\
                1,1,0.5,0.25,11,2,false\r\n\
                2,1,1.0,9,12,3,false\r\n\
                0,2,0,0,20,4,true\r\n\
                1,2,0.5,0,21,5,true\r\n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hand.csv");
    fs::write(&path, text).unwrap();
    let data = io::read_dataset(&path).unwrap();
    assert_eq!((data.dt(), data.t0(), data.len()), (0.5, 0.0, 2));
    let t0 = &data.trajectories()[0];
    assert_eq!(
        *t0.x(),
        DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 3.0, 10.0, 11.0, 12.0])
    );
    assert_eq!(*t0.u(), DMatrix::from_row_slice(1, 2, &[0.5, 0.25]));
    assert!(!t0.is_free() && data.trajectories()[1].is_free());
    assert_eq!(data.trajectories()[1].len(), 1);
}
