//! COSMIC's posterior uncertainty against a dense computation: the diagonal blocks of the
//! inverse of the assembled Hessian, the residuals of the dense solution, the same degrees of
//! freedom, for every noise structure; a known noise covariance, and bad ones.

use ltvkit::identify::{Cosmic, CovarianceMode, Noise};
use ltvkit::nalgebra::{DMatrix, DVector};
use ltvkit::{Dataset, Trajectory};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Noisy runs of a random slowly varying system, `lengths[l]` steps each.
fn noisy_data(seed: u64, p: usize, q: usize, lengths: &[usize]) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = lengths.iter().copied().max().unwrap();
    let base = DMatrix::from_fn(p, p, |i, j| if i == j { 0.7 } else { 0.0 })
        + DMatrix::from_fn(p, p, |_, _| rng.random_range(-0.2..0.2));
    let b = DMatrix::from_fn(p, q, |_, _| rng.random_range(-1.0..1.0));
    let a = |k: usize| &base * (1.0 + 0.1 * (k as f64 / n as f64 * 6.0).sin());
    let runs = lengths
        .iter()
        .map(|&len| {
            let u = DMatrix::from_fn(q, len, |_, _| rng.random_range(-1.0..1.0));
            let mut x = DMatrix::zeros(p, len + 1);
            x.set_column(0, &DVector::from_fn(p, |_, _| rng.random_range(-1.0..1.0)));
            for k in 0..len {
                let noise = DVector::from_fn(p, |_, _| 0.05 * rng.random_range(-1.0..1.0));
                let next = a(k) * x.column(k) + &b * u.column(k) + noise;
                x.set_column(k + 1, &next);
            }
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    Dataset::new(runs, 0.1, 0.0).unwrap()
}

/// `v = [x(k); u(k)]`.
fn regressor(t: &Trajectory, k: usize) -> DVector<f64> {
    let (x, u) = (t.x().column(k), t.u().column(k));
    DVector::from_iterator(x.len() + u.len(), x.iter().chain(u.iter()).copied())
}

/// Everything the uncertainty is made of, computed densely from the data.
struct Dense {
    row_covariance: Vec<DMatrix<f64>>,
    scatter: DMatrix<f64>,
    dof: f64,
}

fn dense(data: &Dataset, lambda: f64) -> Dense {
    let (p, q, n) = (data.n_states(), data.n_inputs(), data.horizon());
    let d = p + q;
    let mut gram = vec![DMatrix::<f64>::zeros(d, d); n];
    let mut cross = vec![DMatrix::<f64>::zeros(d, p); n];
    let mut samples = 0usize;
    for t in data.trajectories() {
        for k in 0..t.len() {
            let v = regressor(t, k);
            gram[k] += &v * v.transpose();
            cross[k] += &v * t.x().column(k + 1).transpose();
            samples += 1;
        }
    }
    // The Hessian of N f: blockdiag(S_k) + (Laplacian with weights N λ) ⊗ I.
    let w = n as f64 * lambda;
    let mut hessian = DMatrix::zeros(n * d, n * d);
    let mut rhs = DMatrix::zeros(n * d, p);
    for k in 0..n {
        let degree = [k > 0, k + 1 < n].iter().filter(|&&b| b).count() as f64;
        let block = &gram[k] + DMatrix::identity(d, d) * (degree * w);
        hessian.view_mut((k * d, k * d), (d, d)).copy_from(&block);
        rhs.view_mut((k * d, 0), (d, p)).copy_from(&cross[k]);
        if k > 0 {
            for i in 0..d {
                hessian[(k * d + i, (k - 1) * d + i)] = -w;
                hessian[((k - 1) * d + i, k * d + i)] = -w;
            }
        }
    }
    let inverse = hessian.clone().try_inverse().unwrap();
    let c = &inverse * rhs;
    let row_covariance: Vec<_> = (0..n)
        .map(|k| inverse.view((k * d, k * d), (d, d)).clone_owned())
        .collect();
    let mut scatter = DMatrix::zeros(p, p);
    for t in data.trajectories() {
        for k in 0..t.len() {
            let v = regressor(t, k);
            let ck = c.view((k * d, 0), (d, p));
            let e = t.x().column(k + 1) - ck.transpose() * v;
            scatter += &e * e.transpose();
        }
    }
    let hat: f64 = (0..n)
        .map(|k| (&gram[k] * &row_covariance[k]).trace())
        .sum();
    Dense {
        row_covariance,
        scatter,
        dof: samples as f64 - hat,
    }
}

fn relative(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn uncertainty_equals_the_dense_computation(
        seed in any::<u64>(),
        p in 1usize..4,
        q in 1usize..3,
        lengths in prop::collection::vec(8usize..25, 2..6),
        log_lambda in -3.0f64..2.0,
    ) {
        check_against_dense(seed, p, q, &lengths, 10f64.powf(log_lambda))?;
    }
}

/// Sizes beyond the compile-time ones (p > 6) take the runtime-size kernels.
#[test]
fn runtime_sizes_equal_the_dense_computation() {
    check_against_dense(5, 7, 4, &[9, 12, 10], 0.05).unwrap();
}

fn check_against_dense(
    seed: u64,
    p: usize,
    q: usize,
    lengths: &[usize],
    lambda: f64,
) -> std::result::Result<(), TestCaseError> {
    {
        let data = noisy_data(seed, p, q, lengths);
        let reference = dense(&data, lambda);
        let cosmic = Cosmic::new(lambda).unwrap();
        for mode in [
            CovarianceMode::Diagonal,
            CovarianceMode::Full,
            CovarianceMode::Isotropic,
        ] {
            let (fit, u) = cosmic
                .fit_with_uncertainty(&data.view(), &Noise::Estimated(mode))
                .unwrap();
            prop_assert_eq!(u.horizon(), data.horizon());
            for (k, dense_p) in reference.row_covariance.iter().enumerate() {
                let err = relative(&u.row_covariance(k).clone_owned(), dense_p);
                prop_assert!(err < 1e-9, "P({}) relative error {:e}", k, err);
            }
            let dof = u.degrees_of_freedom().unwrap();
            prop_assert!(
                (dof - reference.dof).abs() < 1e-9 * reference.dof,
                "dof {} vs {}",
                dof,
                reference.dof
            );
            let full = &reference.scatter / reference.dof;
            let expected = match mode {
                CovarianceMode::Full => full.clone(),
                CovarianceMode::Diagonal => DMatrix::from_diagonal(&full.diagonal()),
                CovarianceMode::Isotropic => DMatrix::identity(p, p) * (full.trace() / p as f64),
            };
            let err = relative(u.noise_covariance(), &expected);
            prop_assert!(
                err < 1e-9,
                "{:?} noise covariance relative error {:e}",
                mode,
                err
            );
            for k in 0..data.horizon() {
                let pk = &reference.row_covariance[k];
                for b in 0..p {
                    for a in 0..p {
                        let want = (expected[(b, b)] * pk[(a, a)]).sqrt();
                        prop_assert!((u.a_std(k)[(b, a)] - want).abs() <= 1e-9 * want);
                    }
                    for a in 0..q {
                        let want = (expected[(b, b)] * pk[(p + a, p + a)]).sqrt();
                        prop_assert!((u.b_std(k)[(b, a)] - want).abs() <= 1e-9 * want);
                    }
                }
            }
            // The model is the plain fit's, to rounding.
            let plain = cosmic.fit(&data.view()).unwrap().model;
            let a_err = (0..data.horizon())
                .map(|k| (fit.model.a(k) - plain.a(k)).amax())
                .fold(0.0, f64::max);
            prop_assert!(
                a_err < 1e-10,
                "model differs from the plain fit by {:e}",
                a_err
            );
        }
    }
    Ok(())
}

use ltvkit::prelude::*;

#[test]
fn a_known_noise_covariance_is_used_as_given_and_bad_ones_are_named() {
    let data = noisy_data(3, 2, 1, &[20, 20, 20]);
    let cosmic = Cosmic::new(0.1).unwrap();
    let sigma = DMatrix::from_row_slice(2, 2, &[0.01, 0.002, 0.002, 0.04]);
    let (_, u) = cosmic
        .fit_with_uncertainty(&data.view(), &Noise::Known(sigma.clone()))
        .unwrap();
    assert_eq!(u.noise_covariance(), &sigma);
    assert!(!u.noise_estimated() && u.degrees_of_freedom().is_none());
    assert!((u.noise_variance() - 0.025).abs() < 1e-15);
    let pk = u.row_covariance(5).clone_owned();
    assert!((u.b_std(5)[(1, 0)] - (0.04 * pk[(2, 2)]).sqrt()).abs() < 1e-15);
    let bad = [
        (DMatrix::from_row_slice(1, 1, &[1.0]), "(2, 2)"),
        (
            DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, f64::NAN, 1.0]),
            "entry (1, 0)",
        ),
        (
            DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]),
            "not symmetric",
        ),
        (
            DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]),
            "not positive semidefinite",
        ),
    ];
    for (sigma, named) in bad {
        let err = cosmic
            .fit_with_uncertainty(&data.view(), &Noise::Known(sigma))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("noise covariance") && err.contains(named),
            "{err}"
        );
    }
    assert!("diagonal".parse::<CovarianceMode>().is_ok());
    let err = "spherical"
        .parse::<CovarianceMode>()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("spherical") && err.contains("isotropic"),
        "{err}"
    );
}
