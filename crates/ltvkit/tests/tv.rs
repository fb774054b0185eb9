//! LTVModels (total-variation ADMM) against independent computations: clarabel on the same
//! SOCP, the subgradient optimality conditions, exact recovery of a single jump, and the
//! time-invariant least-squares limit.

mod tv_common;

use ltvkit::identify::tv::{
    self, DifferenceOrder, RefitParams, Tv, TvDiagnostics, TvParams, TvStatus,
};
use ltvkit::prelude::*;
use nalgebra::DMatrix;
use tv_common::*;

fn tight(lambda: f64, order: DifferenceOrder) -> TvParams {
    TvParams {
        lambda,
        order,
        eps_abs: 1e-9,
        eps_rel: 1e-9,
        max_iter: 200_000,
        ..TvParams::default()
    }
}

fn compare_with_clarabel(data: &Dataset, lambda: f64, order: DifferenceOrder) -> (f64, f64) {
    let fit = Tv::new(tight(lambda, order))
        .unwrap()
        .fit(&data.view())
        .unwrap();
    let (c_ref, f_ref) = clarabel_tv(data, lambda, order, 1e-10);
    let c = stacked(fit.penalized());
    // The reference objective recomputed from the data at clarabel's point (clarabel's own
    // value includes the slack of its epigraph variables).
    let f_ref_data = tv::objective(&data.view(), &c_ref, lambda, order).unwrap();
    assert!(
        (f_ref - f_ref_data).abs() <= 1e-6 * f_ref.abs(),
        "{f_ref} vs {f_ref_data}"
    );
    let rel = (fit.diagnostics.objective - f_ref_data).abs() / f_ref_data.abs();
    (rel, max_block_diff(&c, &c_ref))
}

#[test]
fn matches_clarabel_single_trajectory() {
    for (seed, lambda) in [(1, 1e-2), (2, 3e-2), (3, 1e-1), (4, 3e-3)] {
        let data = jump_dataset(seed, 2, 1, &[40], 0.05);
        let (rel, diff) = compare_with_clarabel(&data, lambda, DifferenceOrder::First);
        assert!(rel <= 1e-6, "seed {seed}: objective rel diff {rel:e}");
        assert!(diff <= 1e-4, "seed {seed}: solution diff {diff:e}");
    }
}

#[test]
fn matches_clarabel_many_trajectories_of_different_lengths() {
    for (seed, lambda) in [(11, 1e-2), (12, 1e-1), (13, 1e-3)] {
        let data = jump_dataset(seed, 2, 1, &[30, 30, 22], 0.05);
        let (rel, diff) = compare_with_clarabel(&data, lambda, DifferenceOrder::First);
        assert!(rel <= 1e-6, "seed {seed}: objective rel diff {rel:e}");
        assert!(diff <= 1e-4, "seed {seed}: solution diff {diff:e}");
    }
}

#[test]
fn matches_clarabel_second_differences() {
    for (seed, lambda) in [(21, 1e-2), (22, 1e-1)] {
        let data = jump_dataset(seed, 2, 1, &[30, 30], 0.05);
        let (rel, diff) = compare_with_clarabel(&data, lambda, DifferenceOrder::Second);
        assert!(rel <= 1e-6, "seed {seed}: objective rel diff {rel:e}");
        assert!(diff <= 1e-4, "seed {seed}: solution diff {diff:e}");
    }
}

/// Stationarity `∇g(C) + λ DᵀΓ = 0` with `Γ_r ∈ ∂‖(DC)_r‖_F`: Γ is the least-squares solution of
/// `DᵀΓ = -∇g/λ` computed densely here (D has full row rank), independently of the solver's dual.
/// Returns (stationarity residual, max ‖Γ_r‖ - 1, max misalignment on the active differences).
fn subgradient_check(
    data: &Dataset,
    c: &[DMatrix<f64>],
    lambda: f64,
    order: DifferenceOrder,
) -> (f64, f64, f64) {
    let (s, t, _) = step_stats(data);
    let n = c.len();
    let inv_n = 1.0 / n as f64;
    let grad: Vec<DMatrix<f64>> = (0..n).map(|k| (&s[k] * &c[k] - &t[k]) * inv_n).collect();
    let w: &[f64] = match order {
        DifferenceOrder::First => &[-1.0, 1.0],
        DifferenceOrder::Second => &[1.0, -2.0, 1.0],
    };
    let rows = n - (w.len() - 1);
    let mut dmat = DMatrix::zeros(rows, n);
    for r in 0..rows {
        for (i, &wi) in w.iter().enumerate() {
            dmat[(r, r + i)] = wi;
        }
    }
    let ddt = (&dmat * dmat.transpose()).cholesky().unwrap();
    let (d, p) = c[0].shape();
    let mut gamma = vec![DMatrix::zeros(d, p); rows];
    let mut stat_sq = 0.0;
    for i in 0..d {
        for j in 0..p {
            let g = nalgebra::DVector::from_fn(n, |k, _| grad[k][(i, j)] / lambda);
            let ge = ddt.solve(&(-(&dmat * &g)));
            let res = dmat.transpose() * &ge + &g;
            stat_sq += res.norm_squared();
            for r in 0..rows {
                gamma[r][(i, j)] = ge[r];
            }
        }
    }
    let mut norm_excess = f64::NEG_INFINITY;
    let mut misalign: f64 = 0.0;
    for r in 0..rows {
        let mut diff = DMatrix::zeros(d, p);
        for (i, &wi) in w.iter().enumerate() {
            diff += &c[r + i] * wi;
        }
        norm_excess = norm_excess.max(gamma[r].norm() - 1.0);
        if diff.norm() > 1e-4 {
            misalign = misalign.max((&gamma[r] - &diff / diff.norm()).norm());
        }
    }
    (stat_sq.sqrt(), norm_excess, misalign)
}

#[test]
fn subgradient_conditions_hold() {
    let cases = [
        (31, vec![60], 1e-2, DifferenceOrder::First),
        (32, vec![40, 40, 25], 3e-3, DifferenceOrder::First),
        (33, vec![50, 50], 1e-2, DifferenceOrder::Second),
    ];
    for (seed, lengths, lambda, order) in cases {
        let data = jump_dataset(seed, 2, 1, &lengths, 0.05);
        let fit = Tv::new(tight(lambda, order))
            .unwrap()
            .fit(&data.view())
            .unwrap();
        let (stat, excess, misalign) =
            subgradient_check(&data, &stacked(fit.penalized()), lambda, order);
        println!(
            "seed {seed}: stationarity {stat:.2e}, ‖Γ‖-1 {excess:.2e}, misalignment {misalign:.2e}"
        );
        // Γ = -(DDᵀ)⁻¹D∇g/λ amplifies the solver's error by cond(DDᵀ) (~N² for first and ~N⁴
        // for second differences), hence the looser bounds for second differences.
        let (norm_tol, align_tol) = match order {
            DifferenceOrder::First => (1e-6, 1e-5),
            DifferenceOrder::Second => (1e-4, 1e-3),
        };
        assert!(stat <= 1e-9, "seed {seed}: stationarity residual {stat:e}");
        assert!(
            excess <= norm_tol,
            "seed {seed}: ‖Γ_r‖ exceeds 1 by {excess:e}"
        );
        assert!(
            misalign <= align_tol,
            "seed {seed}: subgradient misaligned by {misalign:e}"
        );
    }
}

/// Noise-free data of a system whose (A, B) jumps once at step 100 of 200.
type System = (DMatrix<f64>, DMatrix<f64>);

fn single_jump(seed: u64) -> (Dataset, [System; 2]) {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let first = random_system(&mut rng, 2, 1);
    let second = random_system(&mut rng, 2, 1);
    let (f, s) = (first.clone(), second.clone());
    let systems = move |k: usize| if k < 100 { f.clone() } else { s.clone() };
    let traj = simulate(&mut rng, &systems, 2, 1, 200, 0.0);
    (Dataset::new(vec![traj], 0.1, 0.0).unwrap(), [first, second])
}

#[test]
fn locates_a_single_jump_and_the_refit_recovers_both_systems() {
    for seed in [41, 42, 43] {
        let (data, truth) = single_jump(seed);
        let params = TvParams {
            refit: Some(RefitParams {
                threshold: 1e-2,
                window: 2,
            }),
            ..tight(1e-3, DifferenceOrder::First)
        };
        let fit = Tv::new(params).unwrap().fit(&data.view()).unwrap();
        let jumps = fit.penalized().variation();
        let (at, _) = jumps
            .iter()
            .enumerate()
            .fold((0, 0.0), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        let located = at + 1;
        assert!(
            located.abs_diff(100) <= 2,
            "seed {seed}: largest jump at step {located}"
        );
        assert_eq!(fit.diagnostics.change_points, vec![100], "seed {seed}");
        for k in [0, 57, 99, 100, 150, 199] {
            let (a, b) = &truth[usize::from(k >= 100)];
            let ea = (fit.model.a(k) - a).amax();
            let eb = (fit.model.b(k) - b).amax();
            assert!(
                ea <= 1e-6 && eb <= 1e-6,
                "seed {seed}, step {k}: A err {ea:e}, B err {eb:e}"
            );
        }
    }
}

/// Time-invariant least squares from the stacked regressors, by SVD.
fn lti_least_squares(data: &Dataset) -> DMatrix<f64> {
    let (p, q) = (data.n_states(), data.n_inputs());
    let rows: usize = data.trajectories().iter().map(|t| t.len()).sum();
    let mut v = DMatrix::zeros(rows, p + q);
    let mut y = DMatrix::zeros(rows, p);
    let mut i = 0;
    for t in data.trajectories() {
        for k in 0..t.len() {
            for a in 0..p {
                v[(i, a)] = t.x()[(a, k)];
                y[(i, a)] = t.x()[(a, k + 1)];
            }
            for a in 0..q {
                v[(i, p + a)] = t.u()[(a, k)];
            }
            i += 1;
        }
    }
    v.svd(true, true).solve(&y, 1e-14).unwrap()
}

#[test]
fn large_lambda_gives_the_time_invariant_least_squares_model() {
    for (seed, lengths) in [(51, vec![80]), (52, vec![50, 35, 50])] {
        let data = jump_dataset(seed, 2, 1, &lengths, 0.05);
        let c_ls = lti_least_squares(&data);
        // The smallest λ at which the constant model is optimal: max_r ‖Σ_{k<=r} ∇g_k‖.
        let (s, t, _) = step_stats(&data);
        let n = data.horizon();
        let mut partial = DMatrix::zeros(3, 2);
        let mut lambda_max: f64 = 0.0;
        for k in 0..n - 1 {
            partial += (&s[k] * &c_ls - &t[k]) / n as f64;
            lambda_max = lambda_max.max(partial.norm());
        }
        // Just above λ_max, and far beyond (where ρ must stay bounded for the C-step).
        for lambda in [2.0 * lambda_max, 1e12] {
            let fit = Tv::new(tight(lambda, DifferenceOrder::First))
                .unwrap()
                .fit(&data.view())
                .unwrap();
            for k in 0..n {
                let err = (fit.penalized().stacked(k) - &c_ls).amax();
                assert!(err <= 1e-6, "seed {seed}, λ {lambda:e}, step {k}: {err:e}");
            }
        }
    }
}

#[test]
fn warm_started_sweep_matches_independent_solves() {
    let data = jump_dataset(61, 2, 1, &[150], 0.05);
    let grid: Vec<f64> = (0..9).map(|i| 10f64.powf(-5.0 + 0.5 * i as f64)).collect();
    let params = tight(1.0, DifferenceOrder::First);
    let sweep = tv::sweep(&data.view(), &grid, &params);
    assert_eq!(sweep.len(), grid.len());
    // The method's grid fit is this sweep.
    let points: Vec<TvParams> = grid
        .iter()
        .map(|&lambda| TvParams { lambda, ..params })
        .collect();
    assert_eq!(Tv::fit_grid(&points, &data.view()), sweep);
    let (mut warm, mut cold) = (0, 0);
    for (&lambda, fit) in grid.iter().zip(&sweep) {
        let fit = fit.as_ref().unwrap();
        let alone = Tv::new(TvParams { lambda, ..params })
            .unwrap()
            .fit(&data.view())
            .unwrap();
        let rel = (fit.diagnostics.objective - alone.diagnostics.objective).abs()
            / alone.diagnostics.objective;
        assert!(rel <= 1e-7, "λ = {lambda:e}: {rel:e}");
        let f = tv::objective(
            &data.view(),
            &stacked(&fit.model),
            lambda,
            DifferenceOrder::First,
        )
        .unwrap();
        assert!(
            (f - fit.diagnostics.objective).abs() <= 1e-12 * f,
            "objective reported for the wrong λ"
        );
        warm += fit.diagnostics.iterations;
        cold += alone.diagnostics.iterations;
    }
    println!("sweep iterations: warm {warm}, cold {cold}");
    assert!(
        warm < cold,
        "warm starts took {warm} iterations, cold solves {cold}"
    );
}

#[test]
fn bad_input_gets_clear_errors() {
    for lambda in [0.0, -1.0, f64::NAN] {
        let err = Tv::new(TvParams {
            lambda,
            ..TvParams::default()
        })
        .unwrap_err();
        assert!(
            matches!(&err, Error::InvalidParameter { name, .. } if name == "lambda"),
            "{err}"
        );
    }
    let err = TvParams {
        alpha: 2.0,
        ..TvParams::default()
    }
    .check()
    .unwrap_err();
    assert!(err.to_string().contains("alpha"), "{err}");
    // The sweep reports a bad λ for its own grid point only.
    let data = jump_dataset(71, 2, 1, &[40], 0.05);
    let results = tv::sweep(&data.view(), &[1e-2, -1.0], &TvParams::default());
    assert!(results[0].is_ok());
    assert!(matches!(&results[1], Err(Error::InvalidParameter { .. })));
    // Iteration cap.
    let err = Tv::new(TvParams {
        max_iter: 3,
        anderson: 0,
        ..tight(1e-2, DifferenceOrder::First)
    })
    .unwrap()
    .fit(&data.view())
    .unwrap_err();
    match err {
        Error::NotConverged {
            iterations,
            primal,
            dual,
        } => {
            assert_eq!(iterations, 3);
            assert!(primal.is_finite() && dual.is_finite());
        }
        other => panic!("expected NotConverged, got {other}"),
    }
    // Regressors that never excite the second state direction nor the input.
    let x = DMatrix::from_fn(
        2,
        21,
        |i, k| if i == 0 { 0.9f64.powi(k as i32) } else { 0.0 },
    );
    let u = DMatrix::zeros(1, 20);
    let flat = Dataset::new(vec![ltvkit::Trajectory::new(x, u).unwrap()], 0.1, 0.0).unwrap();
    let err = Tv::new(TvParams::default())
        .unwrap()
        .fit(&flat.view())
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::RankDeficient {
                rank: 1,
                needed: 3,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn method_names_and_hyperparameters() {
    let tv = Tv::new(TvParams {
        lambda: 0.01,
        ..TvParams::default()
    })
    .unwrap();
    assert_eq!(Tv::NAME, "tv");
    assert_eq!(Tv::describe(tv.params()), "lambda=1e-2");
    let data = jump_dataset(81, 2, 1, &[30, 20], 0.05);
    let model = tv.fit(&data.view()).unwrap().model;
    assert_eq!(model.horizon(), 30);
    assert_eq!((model.n_states(), model.n_inputs()), (2, 1));
}

mod random_shapes {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]
        /// Random state / input counts, trajectory counts and lengths, λ and difference order.
        /// The objective must always agree; the solution is compared when it is unique for
        /// sure, i.e. the data term is strictly convex (every step has at least d = p + q
        /// trajectories). Otherwise the problem can be flat along some directions, where any
        /// two solvers may return different minimizers of equal objective.
        #[test]
        fn admm_matches_clarabel(
            p in 1usize..4,
            q in 0usize..3,
            n in 12usize..30,
            count in 1usize..7,
            ragged in any::<bool>(),
            log_lambda in -3.0f64..-1.0,
            second in any::<bool>(),
            seed in 0u64..10_000,
        ) {
            let order = if second { DifferenceOrder::Second } else { DifferenceOrder::First };
            let lengths: Vec<usize> =
                (0..count).map(|l| if ragged { n - (l * 3) % 7 } else { n }).collect();
            let data = jump_dataset(seed, p, q, &lengths, 0.05);
            let (rel, diff) = compare_with_clarabel(&data, 10f64.powf(log_lambda), order);
            prop_assert!(rel <= 1e-6, "objective rel diff {:e}", rel);
            let strictly_convex = count >= p + q && !(ragged && count > 1);
            if strictly_convex {
                prop_assert!(diff <= 1e-4, "solution diff {:e}", diff);
            }
        }
    }
}

/// Second differences with the refit: noise-free data of a system whose (A, B) drift linearly
/// in time and jump once at step 100; the refit (affine in time per segment) recovers it.
#[test]
fn second_differences_refit_recovers_piecewise_linear_dynamics() {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(91);
    let (a0, b0) = random_system(&mut rng, 2, 1);
    let (_, b1) = random_system(&mut rng, 2, 1);
    let (a2, b2) = random_system(&mut rng, 2, 1);
    let truth = move |k: usize| {
        let t = k as f64 / 200.0;
        if k < 100 {
            (&a0 * (1.0 - 0.3 * t), &b0 + &b1 * t)
        } else {
            (&a2 * (0.8 + 0.2 * t), &b2 - &b1 * t)
        }
    };
    let trajectories = (0..3)
        .map(|_| simulate(&mut rng, &truth, 2, 1, 200, 0.0))
        .collect();
    let data = Dataset::new(trajectories, 0.1, 0.0).unwrap();
    let params = TvParams {
        refit: Some(RefitParams {
            threshold: 1e-1,
            window: 2,
        }),
        ..tight(1e-3, DifferenceOrder::Second)
    };
    let fit = Tv::new(params).unwrap().fit(&data.view()).unwrap();
    // The jump must be found exactly; an extra split inside an affine piece is harmless
    // (both parts still fit exactly), so only membership is required.
    assert!(
        fit.diagnostics.change_points.contains(&100),
        "{:?}",
        fit.diagnostics.change_points
    );
    for k in [0, 40, 99, 100, 160, 199] {
        let (a, b) = truth(k);
        let ea = (fit.model.a(k) - a).amax();
        let eb = (fit.model.b(k) - b).amax();
        assert!(
            ea <= 1e-6 && eb <= 1e-6,
            "step {k}: A err {ea:e}, B err {eb:e}"
        );
    }
}

/// Horizons too short to have any difference: the problem is per-step least squares.
#[test]
fn horizons_without_differences_are_per_step_least_squares() {
    for (n, order) in [(1, DifferenceOrder::First), (2, DifferenceOrder::Second)] {
        let data = jump_dataset(101, 2, 1, &[n; 5], 0.05);
        let fit = Tv::new(tight(1e-2, order))
            .unwrap()
            .fit(&data.view())
            .unwrap();
        let (s, t, _) = step_stats(&data);
        for k in 0..n {
            let want = s[k].clone().cholesky().unwrap().solve(&t[k]);
            let err = (fit.model.stacked(k) - want).amax();
            assert!(err <= 1e-8, "N = {n}, step {k}: {err:e}");
        }
    }
}

/// The verified support polish makes the result exact even from a loose ADMM tolerance.
#[test]
fn loose_tolerance_is_polished_to_the_exact_optimum() {
    for (seed, lengths, lambda) in [(111, vec![60], 1e-2), (112, vec![40, 40], 3e-3)] {
        let data = jump_dataset(seed, 2, 1, &lengths, 0.05);
        let loose = TvParams {
            lambda,
            eps_abs: 1e-3,
            eps_rel: 1e-3,
            ..TvParams::default()
        };
        let fit = Tv::new(loose).unwrap().fit(&data.view()).unwrap();
        let (c_ref, _) = clarabel_tv(&data, lambda, DifferenceOrder::First, 1e-10);
        let f_ref = tv::objective(&data.view(), &c_ref, lambda, DifferenceOrder::First).unwrap();
        let rel = (fit.diagnostics.objective - f_ref) / f_ref;
        assert!(
            rel <= 1e-9,
            "seed {seed}: objective {:e} above clarabel's",
            rel
        );
        let (stat, excess, _) = subgradient_check(
            &data,
            &stacked(fit.penalized()),
            lambda,
            DifferenceOrder::First,
        );
        assert!(
            stat <= 1e-9 && excess <= 1e-9,
            "seed {seed}: {stat:e}, {excess:e}"
        );
    }
}

/// Fits `params` to `data` and asserts the result is certified and optimal
/// ([`assert_fit_is_certified_optimum`]); returns the fitted `[A B]ᵀ` per step and the ADMM
/// iterations spent.
fn assert_certified_optimum(
    seed: u64,
    data: &Dataset,
    params: TvParams,
) -> (Vec<DMatrix<f64>>, usize) {
    let fit = Tv::new(params).unwrap().fit(&data.view()).unwrap();
    let c = assert_fit_is_certified_optimum(&format!("seed {seed}"), data, &fit, params.lambda);
    (c, fit.diagnostics.iterations)
}

/// Asserts `fit` (first differences, at `lambda`) is certified and optimal, independently of
/// the solver's own certificate (clarabel's objective, dense subgradient check); returns its
/// `[A B]ᵀ` per step. `label` names the case in messages.
fn assert_fit_is_certified_optimum(
    label: &str,
    data: &Dataset,
    fit: &Fit<TvDiagnostics>,
    lambda: f64,
) -> Vec<DMatrix<f64>> {
    let c = stacked(fit.penalized());
    let (c_ref, _) = clarabel_tv(data, lambda, DifferenceOrder::First, 1e-10);
    let f_ref = tv::objective(&data.view(), &c_ref, lambda, DifferenceOrder::First).unwrap();
    let rel = (fit.diagnostics.objective - f_ref) / f_ref;
    println!(
        "{label}: certified {}, {} iterations, objective {rel:+.1e} vs clarabel",
        (fit.diagnostics.status == TvStatus::Certified),
        fit.diagnostics.iterations
    );
    assert!(
        (fit.diagnostics.status == TvStatus::Certified),
        "{label}: no certificate"
    );
    assert!(rel <= 1e-9, "{label}: objective {rel:e} above clarabel's");
    let (stat, excess, misalign) = subgradient_check(data, &c, lambda, DifferenceOrder::First);
    assert!(
        stat <= 1e-9 && excess <= 1e-8 && misalign <= 1e-6,
        "{label}: {stat:e}, {excess:e}, {misalign:e}"
    );
    c
}

/// Polish and check: at the default tolerance ADMM stops as soon as the support polish is
/// certified, often long before the tolerance is reached; the result is the exact optimum,
/// verified here independently of the solver's own certificate (dense subgradient check and
/// clarabel), on single- and multi-trajectory data.
#[test]
fn polish_and_check_gives_the_verified_optimum() {
    for (seed, lengths, lambda) in [
        (121, vec![80], 3e-3),
        (122, vec![50, 50], 1e-2),
        (123, vec![70, 40], 1e-3),
        (124, vec![120], 1e-2),
    ] {
        let data = jump_dataset(seed, 2, 1, &lengths, 0.05);
        let params = TvParams {
            lambda,
            ..TvParams::default()
        };
        assert_certified_optimum(seed, &data, params);
    }
}

/// At small λ nearly every step is a change: the polish certifies supports of hundreds of
/// segments, opened and merged in rounds, and its certificate allows for the rounding of the
/// subgradients' partial sums (large, cancelling terms at small λ). With a tight tolerance
/// ADMM runs long enough to fund the polish, which ends the solve far before that tolerance.
#[test]
fn small_lambda_with_a_change_at_most_steps_is_certified() {
    for (seed, lengths, lambda) in [(131, vec![300], 1e-5), (132, vec![250], 1e-4)] {
        let data = jump_dataset(seed, 2, 1, &lengths, 0.05);
        let params = TvParams {
            lambda,
            eps_abs: 1e-10,
            eps_rel: 1e-10,
            ..TvParams::default()
        };
        let (c, _) = assert_certified_optimum(seed, &data, params);
        let changes = c.windows(2).filter(|w| w[1] != w[0]).count();
        assert!(
            changes > lengths[0] / 2,
            "seed {seed}: only {changes} changes"
        );
    }
}

/// A cold solve over a long horizon starts with the active set from the time-invariant model
/// and, where the optimum has few changes against the horizon, certifies it without a single
/// ADMM iteration; the result is clarabel's optimum.
#[test]
fn long_horizons_with_few_changes_are_certified_without_admm() {
    for (seed, length, lambda) in [(141, 3000, 1e-2), (142, 4000, 1e-3)] {
        let data = jump_dataset(seed, 2, 1, &[length], 0.05);
        let params = TvParams {
            lambda,
            ..TvParams::default()
        };
        let (c, iterations) = assert_certified_optimum(seed, &data, params);
        let changes = c.windows(2).filter(|w| w[1] != w[0]).count();
        assert!(changes >= 1, "seed {seed}: the jump was not found");
        assert_eq!(iterations, 0, "seed {seed}: ADMM ran");
    }
}

/// In a sweep, the active set from the previous λ's support certifies neighbouring points
/// without ADMM (a cold solve this short always runs ADMM); each such point is clarabel's
/// optimum and meets the subgradient conditions.
#[test]
fn sweep_certifies_neighbours_from_the_previous_support() {
    for (seed, length) in [(151, 300), (152, 200)] {
        let data = jump_dataset(seed, 2, 1, &[length], 0.05);
        let grid: Vec<f64> = (0..9).map(|i| 10f64.powf(-5.0 + 0.5 * i as f64)).collect();
        let sweep = tv::sweep(&data.view(), &grid, &TvParams::default());
        let mut without_admm = 0;
        for (&lambda, fit) in grid.iter().zip(&sweep) {
            let fit = fit.as_ref().unwrap();
            if fit.diagnostics.iterations == 0 {
                without_admm += 1;
                let label = format!("seed {seed}, λ {lambda:e}");
                assert_fit_is_certified_optimum(&label, &data, fit, lambda);
            }
        }
        println!(
            "seed {seed}: {without_admm} of {} points without ADMM",
            grid.len()
        );
        assert!(
            without_admm >= 2,
            "seed {seed}: {without_admm} points without ADMM"
        );
    }
}
