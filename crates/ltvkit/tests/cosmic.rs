//! COSMIC against independent computations: a dense solve of the full normal equations assembled
//! from the raw data, the gradient of f evaluated from the raw data, exact recovery of a known
//! system, the time-invariant limit, and the algebra of the sufficient statistics.

use ltvkit::identify::cosmic::{
    regularizer, Cosmic, CosmicDiagnostics, CosmicParams, CosmicWorkspace, Lambda,
};
use ltvkit::identify::lti::LtiParams;
use ltvkit::identify::StepStatistics;
use ltvkit::prelude::*;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.01;

/// The COSMIC fit for `lambda` from `stats`.
fn solve(
    stats: &StepStatistics,
    lambda: &Lambda,
    dt: f64,
) -> ltvkit::Result<Fit<CosmicDiagnostics>> {
    cosmic(lambda)?.fit_statistics(stats, dt)
}

/// [`solve`] with a reused workspace.
fn solve_with(
    stats: &StepStatistics,
    lambda: &Lambda,
    dt: f64,
    ws: &mut CosmicWorkspace,
) -> ltvkit::Result<Fit<CosmicDiagnostics>> {
    cosmic(lambda)?.fit_statistics_with(stats, dt, ws)
}

/// Every λ of `lambdas` solved on `stats` at once.
fn sweep(
    stats: &StepStatistics,
    lambdas: &[Lambda],
    dt: f64,
) -> Vec<ltvkit::Result<Fit<CosmicDiagnostics>>> {
    let grid: Vec<CosmicParams> = lambdas
        .iter()
        .map(|l| CosmicParams { lambda: l.clone() })
        .collect();
    Cosmic::fit_grid_statistics(&grid, stats, dt)
}

/// The COSMIC fit for `lambda` of the data (solved inside its statistics below 4096 steps).
fn fit_data(data: &Dataset, lambda: &Lambda) -> ltvkit::Result<Fit<CosmicDiagnostics>> {
    cosmic(lambda)?.fit(&data.view())
}

fn cosmic(lambda: &Lambda) -> ltvkit::Result<Cosmic> {
    CosmicParams {
        lambda: lambda.clone(),
    }
    .check()
}

/// The cost terms of `model` on `stats`.
fn cost(
    stats: &StepStatistics,
    model: &LtvModel,
    lambda: &Lambda,
) -> ltvkit::Result<ltvkit::identify::CosmicCost> {
    cosmic(lambda)?.cost(stats, model)
}

/// A dataset of the given runs.
fn runs(trajectories: &[Trajectory]) -> Dataset {
    Dataset::new(trajectories.to_vec(), DT, 0.0).unwrap()
}

fn uniform(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

/// Random (not dynamics-consistent) data: the least-squares problem does not care. The first
/// trajectory has `n` steps, the others random lengths in 1..=n (ragged).
fn random_dataset(seed: u64, p: usize, q: usize, n: usize, l: usize) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let trajectories = (0..l)
        .map(|i| {
            let len = if i == 0 { n } else { rng.random_range(1..=n) };
            Trajectory::new(uniform(&mut rng, p, len + 1), uniform(&mut rng, q, len)).unwrap()
        })
        .collect();
    Dataset::new(trajectories, DT, 0.0).unwrap()
}

/// Index of entry (i, j) of C(k) in the stacked unknown vector.
fn index(k: usize, i: usize, j: usize, d: usize, p: usize) -> usize {
    (k * p + j) * d + i
}

fn regressor(t: &Trajectory, k: usize) -> DVector<f64> {
    let p = t.n_states();
    let mut v = DVector::zeros(p + t.n_inputs());
    v.rows_mut(0, p).copy_from(&t.state(k));
    v.rows_mut(p, t.n_inputs()).copy_from(&t.input(k));
    v
}

/// The Hessian H and the vector g of f(c) = ½ cᵀ H c - gᵀ c + const, assembled entry by entry
/// from the raw data (independently of the statistics and of the block structure).
fn dense_normal_equations(data: &Dataset, weights: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    let (p, q, n) = (data.n_states(), data.n_inputs(), data.horizon());
    let d = p + q;
    let size = n * d * p;
    let mut h = DMatrix::zeros(size, size);
    let mut g = DVector::zeros(size);
    let inv_n = 1.0 / n as f64;
    for t in data.trajectories() {
        for k in 0..t.len() {
            let v = regressor(t, k);
            let next = t.state(k + 1);
            for j in 0..p {
                for i in 0..d {
                    g[index(k, i, j, d, p)] += inv_n * v[i] * next[j];
                    for i2 in 0..d {
                        h[(index(k, i, j, d, p), index(k, i2, j, d, p))] += inv_n * v[i] * v[i2];
                    }
                }
            }
        }
    }
    for k in 1..n {
        let w = weights[k - 1];
        for j in 0..p {
            for i in 0..d {
                let (a, b) = (index(k, i, j, d, p), index(k - 1, i, j, d, p));
                h[(a, a)] += w;
                h[(b, b)] += w;
                h[(a, b)] -= w;
                h[(b, a)] -= w;
            }
        }
    }
    (h, g)
}

fn unknown_vector(model: &LtvModel) -> DVector<f64> {
    let (p, d) = (model.n_states(), model.n_states() + model.n_inputs());
    let mut c = DVector::zeros(model.horizon() * d * p);
    for k in 0..model.horizon() {
        let ck = model.stacked(k);
        for j in 0..p {
            for i in 0..d {
                c[index(k, i, j, d, p)] = ck[(i, j)];
            }
        }
    }
    c
}

/// ∇f at `model`, straight from the definition of f on the raw data (one d x p block per step).
fn gradient(data: &Dataset, model: &LtvModel, weights: &[f64]) -> Vec<DMatrix<f64>> {
    let n = model.horizon();
    let c: Vec<_> = (0..n).map(|k| model.stacked(k)).collect();
    let mut grad: Vec<DMatrix<f64>> = c.iter().map(|ck| ck * 0.0).collect();
    for t in data.trajectories() {
        for k in 0..t.len() {
            let v = regressor(t, k);
            let residual = c[k].transpose() * &v - t.state(k + 1);
            grad[k] += &v * residual.transpose() / n as f64;
        }
    }
    for k in 1..n {
        let step = (&c[k] - &c[k - 1]) * weights[k - 1];
        grad[k] += &step;
        grad[k - 1] -= &step;
    }
    grad
}

fn zero_model(p: usize, q: usize, n: usize) -> LtvModel {
    LtvModel::time_invariant(DMatrix::zeros(p, p), DMatrix::zeros(p, q), n, DT).unwrap()
}

fn block_norm(blocks: &[DMatrix<f64>]) -> f64 {
    blocks.iter().map(|b| b.norm_squared()).sum::<f64>().sqrt()
}

/// max |a - b| over all A(k), B(k), relative to the largest entry of `b`.
fn model_distance(a: &LtvModel, b: &LtvModel) -> f64 {
    let mut diff: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for k in 0..b.horizon() {
        diff = diff
            .max((a.a(k) - b.a(k)).amax())
            .max((a.b(k) - b.b(k)).amax());
        scale = scale.max(b.a(k).amax()).max(b.b(k).amax());
    }
    diff / scale
}

fn random_weights(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (1..n)
        .map(|_| 10f64.powf(rng.random_range(-2.0..1.0)))
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The block-tridiagonal solution equals a dense LU solve of the full normal equations to
    /// 1e-9 relative, and the gradient of f there is below 1e-9 of the gradient at zero. When the
    /// regressors cannot span R^d the solver says so with the rank.
    #[test]
    fn equals_dense_normal_equations(
        seed in any::<u64>(), p in 1usize..6, q in 1usize..4, n in 2usize..60, l in 1usize..8,
        per_step in any::<bool>(),
    ) {
        let data = random_dataset(seed, p, q, n, l);
        let d = p + q;
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
        let weights = if per_step { random_weights(&mut rng, n) } else { vec![10f64.powf(rng.random_range(-2.0..1.0)); n - 1] };
        let lambda = if per_step { Lambda::PerStep(weights.clone()) } else { Lambda::Scalar(weights[0]) };
        let stats = StepStatistics::from_view(&data.view()).unwrap();
        let samples: usize = data.trajectories().iter().map(Trajectory::len).sum();
        let result = solve(&stats, &lambda, DT);
        if samples < d {
            prop_assert_eq!(result.unwrap_err(), Error::RankDeficient { rank: samples, needed: d, step: None });
            return Ok(());
        }
        let fit = result.unwrap();
        let model = &fit.model;
        prop_assert_eq!(model.horizon(), n);
        prop_assert_eq!(&fit_data(&data, &lambda).unwrap(), &fit, "in-place solve differs");
        // The cost terms from the solve's energy equal those evaluated on the statistics.
        let cost = cost(&stats, model, &lambda).unwrap();
        let got = fit.diagnostics.cost;
        let scale = (0..n).map(|k| stats.target_sq(k)).sum::<f64>() / n as f64;
        prop_assert!((got.fidelity - cost.fidelity).abs() <= 1e-12 * scale, "fidelity {} vs {}", got.fidelity, cost.fidelity);
        prop_assert!((got.regularizer - cost.regularizer).abs() <= 1e-12 * cost.regularizer.max(1e-300));
        prop_assert!((got.penalty - cost.penalty).abs() <= 1e-12 * cost.penalty.max(1e-300));
        prop_assert_eq!(&fit.diagnostics.lambda, &lambda);
        let (h, g) = dense_normal_equations(&data, &weights);
        let dense = h.lu().solve(&g).unwrap();
        let err = (unknown_vector(model) - &dense).norm() / dense.norm();
        prop_assert!(err < 1e-9, "relative error to dense solve {err:e}");

        let grad = block_norm(&gradient(&data, model, &weights));
        let grad0 = block_norm(&gradient(&data, &zero_model(p, q, n), &weights));
        prop_assert!(grad < 1e-9 * grad0, "gradient {grad:e} vs {grad0:e} at zero");
    }
}

/// A smooth random LTV system with ‖A(k)‖₂ <= 0.9: `A(k) = A0 + 0.2 sin(0.1 k) A1` with
/// ‖A0‖₂ = 0.7, ‖A1‖₂ = 1, and `B(k) = B0 + 0.3 cos(0.07 k) B1`.
fn random_system(rng: &mut ChaCha8Rng, p: usize, q: usize, n: usize) -> LtvModel {
    let spectral = |m: &DMatrix<f64>| m.clone().svd(false, false).singular_values.max();
    let a0 = uniform(rng, p, p);
    let a0 = &a0 * (0.7 / spectral(&a0));
    let a1 = uniform(rng, p, p);
    let a1 = &a1 * (1.0 / spectral(&a1));
    let (b0, b1) = (uniform(rng, p, q), uniform(rng, p, q));
    let (a, b) = (0..n)
        .map(|k| {
            let t = k as f64;
            (
                &a0 + &a1 * (0.2 * (0.1 * t).sin()),
                &b0 + &b1 * (0.3 * (0.07 * t).cos()),
            )
        })
        .unzip();
    LtvModel::new(a, b, DT).unwrap()
}

fn simulate(rng: &mut ChaCha8Rng, model: &LtvModel, trajectories: usize) -> Dataset {
    let (p, q, n) = (model.n_states(), model.n_inputs(), model.horizon());
    let runs = (0..trajectories)
        .map(|_| {
            let x0 = uniform(rng, p, 1);
            let u = uniform(rng, q, n);
            let x = model.rollout(x0.column(0), &u).unwrap();
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    Dataset::new(runs, DT, 0.0).unwrap()
}

/// Largest condition number of the per-step Gram matrices S_k.
fn worst_step_condition(data: &Dataset) -> f64 {
    let stats = StepStatistics::from_view(&data.view()).unwrap();
    (0..stats.horizon())
        .map(|k| {
            let e = stats.gram(k).symmetric_eigen().eigenvalues;
            e.max() / e.min()
        })
        .fold(0.0, f64::max)
}

/// With λ = 1e-10 the minimizer is the exact per-step fit up to a bias of about
/// `N λ ‖S_k⁻¹‖ ‖Δ²C‖` (linear in λ; measured). That is negligible only when every step is well
/// excited: a random system can be poorly controllable and, with exactly L = p + q runs, some of
/// the N steps of a random experiment are nearly singular (cond(S_k) of 1e7 .. 1e11 seen), where
/// the bias reaches 1e-4 for any correct solver. So a draw of (system, experiment) is accepted
/// only when max_k cond(S_k) < 1e4 (bias below ~1e-7): the precondition is stated and checked.
#[test]
fn noise_free_data_recovers_the_system() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (p, q) in [(1, 1), (2, 1), (3, 2), (6, 3)] {
        // Square experiments (L = d) are well excited at every step often enough only for d <= 3.
        let square = if p + q <= 3 { Some(p + q) } else { None };
        for runs in square.into_iter().chain([p + q + 3, 2 * (p + q)]) {
            let (truth, data) = (0..200)
                .map(|_| {
                    let truth = random_system(&mut rng, p, q, 80);
                    let data = simulate(&mut rng, &truth, runs);
                    (truth, data)
                })
                .find(|(_, data)| worst_step_condition(data) < 1e4)
                .unwrap_or_else(|| panic!("no well-excited draw for p={p} q={q} L={runs}"));
            let model = Cosmic::new(1e-10).unwrap().fit(&data.view()).unwrap().model;
            let err = model_distance(&model, &truth);
            assert!(err < 1e-6, "p={p} q={q} L={runs}: {err:e}");
        }
    }
}

/// Autonomous data (no inputs, q = 0) are valid: the system is recovered, on the statistics
/// path and on the streamed one (N >= 4096), bitwise as by `StepStatistics::solve`.
#[test]
fn input_free_data_recover_the_autonomous_system() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    for n in [80, 4500] {
        // Rotations by a slowly varying angle: the state neither decays nor grows, so every
        // step stays excited without inputs.
        let a = (0..n)
            .map(|k| {
                let angle = 0.3 + 0.1 * (0.05 * k as f64).sin();
                let (s, c) = angle.sin_cos();
                DMatrix::from_row_slice(2, 2, &[c, -s, s, c])
            })
            .collect();
        let truth = LtvModel::new(a, vec![DMatrix::zeros(2, 0); n], DT).unwrap();
        let data = simulate(&mut rng, &truth, 5);
        assert!(worst_step_condition(&data) < 1e4);
        let model = Cosmic::new(1e-10).unwrap().fit(&data.view()).unwrap().model;
        assert_eq!(model.n_inputs(), 0);
        let err = model_distance(&model, &truth);
        assert!(err < 1e-6, "N={n}: {err:e}");
        let stats = StepStatistics::from_view(&data.view()).unwrap();
        assert_eq!(
            model,
            solve(&stats, &Lambda::Scalar(1e-10), DT).unwrap().model
        );
    }
}

/// Near the span tolerance the streamed fit (N >= 4096), whose pooled Gram matrix is summed in
/// another order, leaves the rank decision to the statistics path: `fit` and
/// `StepStatistics::solve` agree on every input (u = x + ε noise, ε across the cutoff).
#[test]
fn borderline_rank_is_decided_as_by_the_statistics() {
    let n = 5000;
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let x = DMatrix::from_fn(1, n + 1, |_, _| rng.random_range(-1.0..1.0));
    let noise: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (mut accepted, mut rejected) = (0, 0);
    // Around the cutoff, 6e-12 apart, plus one value where the two sums' ranks differ.
    let scan = (0..200).map(|i| 1.978e-6 + 6e-12 * i as f64);
    for eps in scan.chain([1.978594529189356e-6]) {
        let u = DMatrix::from_fn(1, n, |_, k| x[(0, k)] + eps * noise[k]);
        let data = Dataset::new(vec![Trajectory::new(x.clone(), u).unwrap()], DT, 0.0).unwrap();
        let via_stats = solve(
            &StepStatistics::from_view(&data.view()).unwrap(),
            &Lambda::Scalar(1.0),
            DT,
        );
        let via_fit = Cosmic::new(1.0).unwrap().fit(&data.view());
        match (&via_stats, &via_fit) {
            (Ok(a), Ok(b)) => {
                assert_eq!(a, b, "eps={eps:e}");
                accepted += 1;
            }
            (Err(a), Err(b)) => {
                assert_eq!(a, b, "eps={eps:e}");
                rejected += 1;
            }
            _ => panic!(
                "eps={eps:e}: statistics {via_stats:?} vs fit {:?}",
                via_fit.is_ok()
            ),
        }
    }
    // The scan crosses the cutoff: both outcomes occur.
    assert!(
        accepted > 0 && rejected > 0,
        "{accepted} accepted, {rejected} rejected"
    );
}

/// λ = 1e12 makes all C(k) equal: the time-invariant least squares.
#[test]
fn huge_lambda_is_time_invariant_least_squares() {
    for (seed, p, q) in [(1, 2, 1), (2, 4, 2), (3, 1, 3)] {
        let data = random_dataset(seed, p, q, 60, 6);
        let stats = StepStatistics::from_view(&data.view()).unwrap();
        let cosmic = solve(&stats, &Lambda::Scalar(1e12), DT).unwrap().model;
        let lti = LtiParams::default()
            .check()
            .unwrap()
            .fit_statistics(&stats, DT)
            .unwrap()
            .model;
        let err = model_distance(&cosmic, &lti);
        assert!(err < 1e-6, "seed {seed}: {err:e}");
    }
}

fn stats_distance(a: &StepStatistics, b: &StepStatistics) -> f64 {
    assert_eq!(a.horizon(), b.horizon());
    assert_eq!(a.trajectories(), b.trajectories());
    let mut worst: f64 = 0.0;
    for k in 0..a.horizon() {
        assert_eq!(a.count(k), b.count(k), "count at step {k}");
        let g = (a.gram(k) - b.gram(k)).amax() / b.gram(k).amax();
        let c = (a.cross(k) - b.cross(k)).amax() / b.cross(k).amax();
        let t = (a.target_sq(k) - b.target_sq(k)).abs() / b.target_sq(k);
        worst = worst.max(g).max(c).max(t);
    }
    worst
}

#[test]
fn merged_shards_equal_the_whole() {
    let data = random_dataset(5, 3, 2, 5000, 23);
    let whole = StepStatistics::from_view(&data.view()).unwrap();
    let mut merged = StepStatistics::new(3, 2);
    for shard in data.trajectories().chunks(7) {
        let mut s = StepStatistics::new(3, 2);
        s.accumulate(&runs(shard).view()).unwrap();
        merged.merge(&s).unwrap();
    }
    assert!(stats_distance(&merged, &whole) < 1e-12);
    let mut one_by_one = StepStatistics::new(3, 2);
    for t in data.trajectories().iter().rev() {
        one_by_one
            .accumulate(&runs(std::slice::from_ref(t)).view())
            .unwrap();
    }
    assert!(stats_distance(&one_by_one, &whole) < 1e-12);
    // Independent check of one step: S_k and Θ_k from the regressors.
    let k = 17;
    let (mut s, mut th) = (DMatrix::zeros(5, 5), DMatrix::zeros(5, 3));
    for t in data.trajectories().iter().filter(|t| t.len() > k) {
        let v = regressor(t, k);
        s += &v * v.transpose();
        th += &v * t.state(k + 1).transpose();
    }
    assert!((whole.gram(k) - s).amax() < 1e-12 * whole.gram(k).amax());
    assert!((whole.cross(k) - th).amax() < 1e-12 * whole.cross(k).amax());
}

#[test]
fn permuting_trajectories_changes_nothing() {
    let data = random_dataset(9, 2, 1, 300, 12);
    let model = Cosmic::new(0.3).unwrap().fit(&data.view()).unwrap().model;
    let mut shuffled = data.trajectories().to_vec();
    shuffled.shuffle(&mut ChaCha8Rng::seed_from_u64(3));
    let permuted = Dataset::new(shuffled, DT, 0.0).unwrap();
    let other = Cosmic::new(0.3)
        .unwrap()
        .fit(&permuted.view())
        .unwrap()
        .model;
    assert!(model_distance(&other, &model) < 1e-12);
}

#[test]
fn zero_input_single_trajectory_is_rank_deficient() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let truth = random_system(&mut rng, 2, 1, 50);
    let x0 = uniform(&mut rng, 2, 1);
    let u = DMatrix::zeros(1, 50);
    let x = truth.rollout(x0.column(0), &u).unwrap();
    let data = Dataset::new(vec![Trajectory::new(x, u).unwrap()], DT, 0.0).unwrap();
    let expected = Error::RankDeficient {
        rank: 2,
        needed: 3,
        step: None,
    };
    assert_eq!(
        Cosmic::new(1.0).unwrap().fit(&data.view()).unwrap_err(),
        expected
    );
    let stats = StepStatistics::from_view(&data.view()).unwrap();
    assert_eq!(stats.span_rank(), 2);

    for r in sweep(&stats, &[Lambda::Scalar(1e-3), Lambda::Scalar(1.0)], DT) {
        assert_eq!(r.unwrap_err(), expected);
    }
    assert_eq!(
        LtiParams::default()
            .check()
            .unwrap()
            .fit(&data.view())
            .unwrap_err(),
        expected
    );
    assert!(expected.to_string().contains("rank 2, 3 needed"));
}

/// Data confined to a plane in R^3 after scaling: rank 2 regardless of units.
#[test]
fn span_check_is_scale_invariant() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let n = 40;
    let x = uniform(&mut rng, 2, n + 1) * 1e4;
    // u is an exact combination of the states, in tiny units.
    let u = DMatrix::from_fn(1, n, |_, k| 1e-6 * (x[(0, k)] - 2.0 * x[(1, k)]));
    let data = Dataset::new(vec![Trajectory::new(x.clone(), u).unwrap()], DT, 0.0).unwrap();
    assert_eq!(
        StepStatistics::from_view(&data.view()).unwrap().span_rank(),
        2
    );
    let u = uniform(&mut rng, 1, n) * 1e-6;
    let data = Dataset::new(vec![Trajectory::new(x, u).unwrap()], DT, 0.0).unwrap();
    assert_eq!(
        StepStatistics::from_view(&data.view()).unwrap().span_rank(),
        3
    );
}

#[test]
fn cost_terms_match_the_raw_data() {
    let data = random_dataset(21, 3, 2, 70, 5);
    let stats = StepStatistics::from_view(&data.view()).unwrap();
    let weights = random_weights(&mut ChaCha8Rng::seed_from_u64(2), 70);
    let lambda = Lambda::PerStep(weights.clone());
    let model = solve(&stats, &lambda, DT).unwrap().model;
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let perturbed = LtvModel::new(
        (0..model.horizon())
            .map(|k| model.a(k) + uniform(&mut rng, 3, 3) * 1e-3)
            .collect(),
        (0..model.horizon())
            .map(|k| model.b(k) + uniform(&mut rng, 3, 2) * 1e-3)
            .collect(),
        DT,
    )
    .unwrap();
    for m in [&model, &perturbed] {
        let (mut fid, mut reg, mut pen) = (0.0, 0.0, 0.0);
        for t in data.trajectories() {
            let v_next: Vec<_> = (0..t.len())
                .map(|k| (regressor(t, k), t.state(k + 1)))
                .collect();
            for (k, (v, next)) in v_next.iter().enumerate() {
                fid += (m.stacked(k).transpose() * v - next).norm_squared();
            }
        }
        fid /= 2.0 * 70.0;
        for k in 1..70 {
            let s = (m.stacked(k) - m.stacked(k - 1)).norm_squared();
            reg += 0.5 * s;
            pen += 0.5 * weights[k - 1] * s;
        }
        let cost = cost(&stats, m, &lambda).unwrap();
        assert!(
            (cost.fidelity - fid).abs() < 1e-12 * fid,
            "{} vs {fid}",
            cost.fidelity
        );
        assert!((cost.regularizer - reg).abs() < 1e-12 * reg);
        assert!((regularizer(m) - reg).abs() < 1e-12 * reg);
        assert!((cost.penalty - pen).abs() < 1e-12 * pen);
        assert!((cost.total - fid - pen).abs() < 1e-12 * cost.total);
    }
    let at_solution = cost(&stats, &model, &lambda).unwrap().total;
    assert!(at_solution < cost(&stats, &perturbed, &lambda).unwrap().total);
    let wrong = zero_model(3, 2, 69);
    assert!(matches!(
        cost(&stats, &wrong, &lambda),
        Err(Error::Shape { .. })
    ));
}

#[test]
fn sweep_equals_individual_solves_in_order() {
    let data = random_dataset(31, 2, 1, 400, 4);
    let stats = StepStatistics::from_view(&data.view()).unwrap();
    let lambdas: Vec<Lambda> = (0..25)
        .map(|i| Lambda::Scalar(10f64.powf(-6.0 + 0.5 * i as f64)))
        .collect();
    let swept = sweep(&stats, &lambdas, DT);
    assert_eq!(swept.len(), 25);
    let mut last: Option<(f64, f64)> = None;
    for (l, r) in lambdas.iter().zip(&swept) {
        let fit = r.as_ref().unwrap();
        assert_eq!(fit, &solve(&stats, l, DT).unwrap());
        // Regularized least squares: the data term grows and the variation shrinks with λ.
        let cost = cost(&stats, &fit.model, l).unwrap();
        if let Some((fid, reg)) = last {
            assert!(
                cost.fidelity >= fid * (1.0 - 1e-9),
                "fidelity not monotone at λ={l:?}"
            );
            assert!(
                cost.regularizer <= reg * (1.0 + 1e-6) + 1e-300,
                "variation not monotone at λ={l:?}"
            );
        }
        last = Some((cost.fidelity, cost.regularizer));
    }
    let mixed = sweep(&stats, &[1.0.into(), (-1.0).into(), f64::NAN.into()], DT);
    assert!(mixed[0].is_ok());
    assert!(matches!(mixed[1], Err(Error::InvalidParameter { .. })));
    assert!(matches!(mixed[2], Err(Error::InvalidParameter { .. })));
}

#[test]
fn method_contract() {
    let data = random_dataset(41, 2, 1, 100, 3);
    let params = CosmicParams {
        lambda: Lambda::Scalar(0.01),
    };
    let cosmic = params.check().unwrap();
    assert_eq!(Cosmic::NAME, "cosmic");
    assert_eq!(Cosmic::describe(&params), "lambda=1e-2");
    assert_eq!(CosmicParams::default().lambda, Lambda::Scalar(0.1));
    let fit = cosmic.fit(&data.view()).unwrap();
    let stats = StepStatistics::from_view(&data.view()).unwrap();
    assert_eq!(fit, solve(&stats, &Lambda::Scalar(0.01), DT).unwrap());
    assert_eq!(fit.model.dt(), DT);
    assert_eq!(fit.model.horizon(), 100);
    // Per-step λ through the parameters, and the serde form: a number or an array.
    let per_step: CosmicParams =
        serde_json::from_str(&format!("{{\"lambda\": {:?}}}", vec![0.01; 99])).unwrap();
    assert_eq!(
        per_step.check().unwrap().fit(&data.view()).unwrap().model,
        fit.model
    );
    let scalar: CosmicParams = serde_json::from_str("{\"lambda\": 0.01}").unwrap();
    assert_eq!(scalar, params);
    assert!(serde_json::from_str::<CosmicParams>("{\"lambda\": 1, \"rho\": 2}").is_err());
}

#[test]
fn bad_lambda_and_shapes_are_clear_errors() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = Cosmic::new(bad).unwrap_err();
        assert!(err.to_string().contains("lambda"), "{err}");
    }
    let data = random_dataset(51, 2, 1, 10, 2);
    let stats = StepStatistics::from_view(&data.view()).unwrap();
    let err = solve(&stats, &Lambda::PerStep(vec![1.0; 8]), DT).unwrap_err();
    assert!(matches!(err, Error::Shape { .. }), "{err}");
    let mut w = vec![1.0; 9];
    w[4] = 0.0;
    let err = solve(&stats, &Lambda::PerStep(w), DT).unwrap_err();
    assert!(err.to_string().contains("lambda[4]"), "{err}");
    let err = solve(&stats, &Lambda::Scalar(1.0), -1.0).unwrap_err();
    assert!(err.to_string().contains("dt"), "{err}");
    // The fit solved inside the statistics checks the same things before it overwrites them.
    let err = fit_data(&data, &Lambda::PerStep(vec![1.0; 8]));
    assert!(matches!(err.unwrap_err(), Error::Shape { .. }));

    let mut other = StepStatistics::new(3, 1);
    let err = other.accumulate(&data.view().take(1).unwrap()).unwrap_err();
    assert!(err.to_string().contains("trajectory 0"), "{err}");
    assert_eq!(
        other.horizon(),
        0,
        "a rejected trajectory leaves the statistics untouched"
    );
    assert!(matches!(other.merge(&stats), Err(Error::Shape { .. })));
    assert!(matches!(
        solve(&other, &Lambda::Scalar(1.0), DT),
        Err(Error::InsufficientData { .. })
    ));
    // A NaN can no longer reach the statistics: the trajectory constructor refuses it.
    let (x, mut u, _) = data.trajectories()[1].clone().into_parts();
    u[(0, 0)] = f64::NAN;
    assert!(matches!(
        Trajectory::new(x, u),
        Err(Error::NonFinite { .. })
    ));
}

/// One-step horizon: no smoothness term, plain per-step least squares.
#[test]
fn single_step_horizon_is_plain_least_squares() {
    let data = random_dataset(61, 2, 1, 1, 6);
    let model = Cosmic::new(1.0).unwrap().fit(&data.view()).unwrap().model;
    let lti = LtiParams::default()
        .check()
        .unwrap()
        .fit(&data.view())
        .unwrap();
    assert!(model_distance(&model, &lti.model) < 1e-12);
}

/// A workspace reused across problems of different sizes and λ gives the same bits as fresh
/// solves, and a failed solve does not poison it; solving inside the statistics
/// (`into_model`) gives the same bits too, for scalar and per-step λ.
#[test]
fn reused_workspace_and_in_place_solves_match_fresh_solves() {
    let mut ws = CosmicWorkspace::default();
    for (seed, p, q, n) in [(1, 2, 1, 300), (2, 4, 2, 40), (3, 1, 1, 500), (4, 2, 1, 10)] {
        let data = random_dataset(seed, p, q, n, 3);
        let stats = StepStatistics::from_view(&data.view()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let per_step = Lambda::PerStep(random_weights(&mut rng, n));
        for l in [1e-4, 1.0, 1e4]
            .map(Lambda::Scalar)
            .into_iter()
            .chain([per_step])
        {
            let reused = solve_with(&stats, &l, DT, &mut ws).unwrap();
            let fresh = solve(&stats, &l, DT).unwrap();
            assert_eq!(reused, fresh);
            assert_eq!(fit_data(&data, &l).unwrap(), fresh);
        }
        assert!(solve_with(&stats, &Lambda::Scalar(0.0), DT, &mut ws).is_err());
    }
}

/// Horizons from 4096 steps on factor and solve the two halves of the block-tridiagonal system on
/// two threads: the solution still zeroes the gradient of f (from the raw data), and it is
/// bitwise the same with one and with two threads, also through a reused workspace.
#[test]
fn long_horizons_are_exact_and_thread_count_independent() {
    let data = random_dataset(21, 2, 1, 5001, 3);
    let weights = vec![0.3; data.horizon() - 1];
    let fit = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut stats = StepStatistics::from_view(&data.view()).unwrap();
                let fresh = solve(&stats, &Lambda::Scalar(0.3), DT).unwrap();
                // The identifier computes the statistics inside the solve at this horizon.
                let streamed = Cosmic::new(0.3).unwrap().fit(&data.view()).unwrap();
                assert_eq!(
                    fresh, streamed,
                    "{threads} threads: streaming changed the model"
                );
                // Refit through cleared statistics and a warm workspace.
                let mut ws = CosmicWorkspace::default();
                solve_with(&stats, &Lambda::Scalar(2.0), DT, &mut ws).unwrap();
                stats.clear();
                stats.accumulate(&data.view()).unwrap();
                let reused = solve_with(&stats, &Lambda::Scalar(0.3), DT, &mut ws).unwrap();
                assert_eq!(fresh, reused, "{threads} threads: reuse changed the model");
                fresh
            })
    };
    let one = fit(1);
    assert_eq!(one, fit(2), "thread count changed the model");
    let at_zero = block_norm(&gradient(
        &data,
        &zero_model(2, 1, data.horizon()),
        &weights,
    ));
    let at_solution = block_norm(&gradient(&data, &one.model, &weights));
    assert!(
        at_solution <= 1e-9 * at_zero,
        "gradient {at_solution:e} vs {at_zero:e} at zero"
    );
}

/// At long horizons (the streamed fit) rank-deficient data still give the statistics path's
/// error, with the rank.
#[test]
fn long_rank_deficient_horizon_is_the_same_clear_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let n = 6000;
    let x = uniform(&mut rng, 2, n + 1);
    let data = Dataset::new(
        vec![Trajectory::new(x, DMatrix::zeros(1, n)).unwrap()],
        DT,
        0.0,
    );
    let err = Cosmic::new(1.0)
        .unwrap()
        .fit(&data.unwrap().view())
        .unwrap_err();
    assert_eq!(
        err,
        Error::RankDeficient {
            rank: 2,
            needed: 3,
            step: None
        }
    );
}

/// Cleared statistics forget everything: refilled with smaller data they equal fresh ones.
#[test]
fn cleared_statistics_equal_fresh_ones() {
    let big = random_dataset(22, 2, 2, 300, 4);
    let small = random_dataset(23, 2, 2, 40, 3);
    let mut stats = StepStatistics::from_view(&big.view()).unwrap();
    stats.check_span().unwrap();
    stats.clear();
    assert_eq!((stats.horizon(), stats.trajectories()), (0, 0));
    stats.accumulate(&small.view()).unwrap();
    let fresh = StepStatistics::from_view(&small.view()).unwrap();
    assert_eq!(stats, fresh);
    assert_eq!(stats.pooled_gram(), fresh.pooled_gram());
    let lambda = Lambda::Scalar(0.5);
    assert_eq!(
        solve(&stats, &lambda, DT).unwrap(),
        solve(&fresh, &lambda, DT).unwrap()
    );
}
