//! Time-invariant least squares against a dense least-squares solve (SVD) of the stacked raw
//! regressors, exact recovery on noise-free LTI data, the ridge variant, and the contract.

use ltvkit::identify::lti::{Lti, LtiParams};
use ltvkit::identify::StepStatistics;
use ltvkit::prelude::*;
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.05;

fn uniform(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

fn random_dataset(seed: u64, p: usize, q: usize, n: usize, l: usize) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let runs = (0..l)
        .map(|i| {
            let len = if i == 0 { n } else { rng.random_range(1..=n) };
            Trajectory::new(uniform(&mut rng, p, len + 1), uniform(&mut rng, q, len)).unwrap()
        })
        .collect();
    Dataset::new(runs, DT, 0.0).unwrap()
}

/// Rows `[x(k)ᵀ u(k)ᵀ]` and targets `x(k+1)ᵀ` of every transition.
fn stacked_regression(data: &Dataset) -> (DMatrix<f64>, DMatrix<f64>) {
    let (p, q) = (data.n_states(), data.n_inputs());
    let rows: usize = data.trajectories().iter().map(Trajectory::len).sum();
    let mut v = DMatrix::zeros(rows, p + q);
    let mut y = DMatrix::zeros(rows, p);
    let mut r = 0;
    for t in data.trajectories() {
        for k in 0..t.len() {
            v.view_mut((r, 0), (1, p))
                .copy_from(&t.state(k).transpose());
            v.view_mut((r, p), (1, q))
                .copy_from(&t.input(k).transpose());
            y.row_mut(r).copy_from(&t.state(k + 1).transpose());
            r += 1;
        }
    }
    (v, y)
}

fn lti(ridge: f64) -> Lti {
    LtiParams { ridge }.check().unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn equals_dense_least_squares(seed in any::<u64>(), p in 1usize..6, q in 1usize..4, n in 5usize..60, l in 1usize..8) {
        let data = random_dataset(seed, p, q, n, l);
        let (v, y) = stacked_regression(&data);
        prop_assume!(v.nrows() >= 2 * (p + q));
        let c = v.clone().svd(true, true).solve(&y, 1e-14).unwrap();
        let model = lti(0.0).fit(&data.view()).unwrap().model;
        prop_assert_eq!(model.horizon(), n);
        let (a, b) = (c.rows(0, p).transpose(), c.rows(p, q).transpose());
        let scale = c.amax();
        for k in [0, n / 2, n - 1] {
            prop_assert!((model.a(k) - &a).amax() < 1e-9 * scale);
            prop_assert!((model.b(k) - &b).amax() < 1e-9 * scale);
        }
    }
}

#[test]
fn ridge_equals_dense_ridge_and_handles_rank_deficiency() {
    let data = random_dataset(3, 3, 2, 40, 3);
    let (v, y) = stacked_regression(&data);
    let ridge = 0.7;
    let normal = v.transpose() * &v + DMatrix::identity(5, 5) * ridge;
    let c = normal.cholesky().unwrap().solve(&(v.transpose() * &y));
    let (a, b) = lti(ridge)
        .solve(&StepStatistics::from_view(&data.view()).unwrap())
        .unwrap();
    assert!((a - c.rows(0, 3).transpose()).amax() < 1e-12);
    assert!((b - c.rows(3, 2).transpose()).amax() < 1e-12);

    // u ≡ 0: plain least squares refuses, ridge solves with B = 0.
    let x = uniform(&mut ChaCha8Rng::seed_from_u64(4), 2, 31);
    let free = Dataset::new(
        vec![Trajectory::new(x, DMatrix::zeros(1, 30)).unwrap()],
        DT,
        0.0,
    )
    .unwrap();
    assert_eq!(
        lti(0.0).fit(&free.view()).unwrap_err(),
        Error::RankDeficient {
            rank: 2,
            needed: 3,
            step: None
        }
    );
    let model = lti(1e-3).fit(&free.view()).unwrap().model;
    assert_eq!(model.b(0).amax(), 0.0);
}

#[test]
fn noise_free_lti_data_is_recovered_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let a = uniform(&mut rng, 3, 3) * 0.4;
    let b = uniform(&mut rng, 3, 2);
    let truth = LtvModel::time_invariant(a.clone(), b.clone(), 50, DT).unwrap();
    let runs = (0..3)
        .map(|_| {
            let u = uniform(&mut rng, 2, 50);
            let x0 = uniform(&mut rng, 3, 1);
            Trajectory::new(truth.rollout(x0.column(0), &u).unwrap(), u).unwrap()
        })
        .collect();
    let model = lti(0.0)
        .fit(&Dataset::new(runs, DT, 0.0).unwrap().view())
        .unwrap()
        .model;
    assert!((model.a(17) - a).amax() < 1e-12);
    assert!((model.b(17) - b).amax() < 1e-12);
    assert_eq!(model.dt(), DT);
}

#[test]
fn contract_and_bad_parameters() {
    let l = LtiParams::default().check().unwrap();
    assert_eq!(Lti::NAME, "lti");
    assert_eq!(Lti::describe(l.params()), "ridge=0");
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let err = LtiParams { ridge: bad }.check().unwrap_err();
        assert!(err.to_string().contains("ridge"), "{err}");
    }
    let empty = StepStatistics::new(2, 1);
    assert!(matches!(
        l.solve(&empty),
        Err(Error::InsufficientData { .. })
    ));
    assert!(matches!(
        lti(1.0).solve(&empty),
        Err(Error::InsufficientData { .. })
    ));
}
