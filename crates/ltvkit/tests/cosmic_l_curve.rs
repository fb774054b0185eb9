//! The L-curve corner against dense solves over the same grid: each point's fidelity and
//! unweighted variation, the curvature of their logs by central differences, its maximum.

use ltvkit::identify::cosmic::l_curve;
use ltvkit::identify::{Cosmic, CosmicGrid, CosmicParams, Method, StepStatistics, Training};
use ltvkit::nalgebra::{DMatrix, DVector};
use ltvkit::tune::LogGrid;
use ltvkit::{Dataset, Trajectory};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn noisy_data(seed: u64, p: usize, q: usize, n: usize, runs: usize, noise: f64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = DMatrix::from_fn(p, p, |i, j| if i == j { 0.8 } else { 0.0 })
        + DMatrix::from_fn(p, p, |_, _| rng.random_range(-0.15..0.15));
    let b = DMatrix::from_fn(p, q, |_, _| rng.random_range(-1.0..1.0));
    let trajectories = (0..runs)
        .map(|_| {
            let u = DMatrix::from_fn(q, n, |_, _| rng.random_range(-1.0..1.0));
            let mut x = DMatrix::zeros(p, n + 1);
            for k in 0..n {
                let a = &base * (1.0 + 0.2 * (k as f64 / n as f64 * 5.0).sin());
                let w = DVector::from_fn(p, |_, _| noise * rng.random_range(-1.0..1.0));
                let next = a * x.column(k) + &b * u.column(k) + w;
                x.set_column(k + 1, &next);
            }
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    Dataset::new(trajectories, 1.0, 0.0).unwrap()
}

/// Fidelity `1/(2N) Σ ‖e‖²` (from the residuals) and variation `Σ ‖ΔC‖²` of the dense solve.
fn dense_terms(data: &Dataset, lambda: f64) -> (f64, f64) {
    let (p, q, n) = (data.n_states(), data.n_inputs(), data.horizon());
    let d = p + q;
    let mut m = DMatrix::zeros(n * d, n * d);
    let mut rhs = DMatrix::zeros(n * d, p);
    let regressor = |t: &Trajectory, k: usize| {
        DVector::from_iterator(
            d,
            t.x()
                .column(k)
                .iter()
                .chain(t.u().column(k).iter())
                .copied(),
        )
    };
    for t in data.trajectories() {
        for k in 0..t.len() {
            let v = regressor(t, k);
            let mut block = m.view_mut((k * d, k * d), (d, d));
            block += &v * v.transpose() / n as f64;
            let mut r = rhs.view_mut((k * d, 0), (d, p));
            r += &v * t.x().column(k + 1).transpose() / n as f64;
        }
    }
    for k in 1..n {
        for i in 0..d {
            let (a, b) = ((k - 1) * d + i, k * d + i);
            m[(a, a)] += lambda;
            m[(b, b)] += lambda;
            m[(a, b)] -= lambda;
            m[(b, a)] -= lambda;
        }
    }
    let c = m.lu().solve(&rhs).unwrap();
    let mut fidelity = 0.0;
    for t in data.trajectories() {
        for k in 0..t.len() {
            let e = t.x().column(k + 1) - c.view((k * d, 0), (d, p)).transpose() * regressor(t, k);
            fidelity += e.norm_squared();
        }
    }
    let variation: f64 = (1..n)
        .map(|k| (c.view((k * d, 0), (d, p)) - c.view(((k - 1) * d, 0), (d, p))).norm_squared())
        .sum();
    (fidelity / (2.0 * n as f64), variation)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn the_corner_is_the_dense_maximum_curvature(
        seed in any::<u64>(),
        p in 1usize..3,
        q in 1usize..3,
        n in 10usize..30,
        runs in 2usize..5,
        noise in 0.01f64..0.2,
    ) {
        let data = noisy_data(seed, p, q, n, runs, noise);
        let grid = LogGrid { start: -4.0, stop: 3.0, points: 15 };
        let curve = l_curve(&StepStatistics::from_view(&data.view()).unwrap(), &grid).unwrap();
        let dense: Vec<(f64, f64)> = grid.values().iter().map(|&l| dense_terms(&data, l)).collect();
        // The library's fidelity is a difference of sums, accurate to a small multiple of
        // ε cond Σ‖x'‖²/(2N) however small the residual; the dense one is a sum of squared
        // residuals of an LU solve.
        let scale: f64 = data
            .trajectories()
            .iter()
            .map(|t| t.x().columns(1, t.len()).norm_squared())
            .sum::<f64>()
            / (2.0 * n as f64);
        for (j, (f, v)) in dense.iter().enumerate() {
            prop_assert!((curve.fidelity[j] - f).abs() <= 1e-6 * f + 1e-9 * scale, "fidelity at {}: {} vs {}", j, curve.fidelity[j], f);
            prop_assert!((curve.variation[j] - v).abs() <= 1e-6 * v.max(1e-300), "variation at {}: {} vs {}", j, curve.variation[j], v);
        }
        // The curvature of (log10 F, log10 V), by central differences over the grid index.
        let (lf, lv): (Vec<f64>, Vec<f64>) = dense.iter().map(|(f, v)| (f.log10(), v.log10())).unzip();
        let kappa: Vec<f64> = (0..lf.len())
            .map(|j| {
                if j == 0 || j + 1 == lf.len() {
                    return 0.0;
                }
                let (f1, f2) = (lf[j + 1] - lf[j - 1], lv[j + 1] - lv[j - 1]);
                let (s1, s2) = (lf[j + 1] + lf[j - 1] - 2.0 * lf[j], lv[j + 1] + lv[j - 1] - 2.0 * lv[j]);
                (0.5 * f1 * s2 - 0.5 * f2 * s1).abs() / (0.25 * (f1 * f1 + f2 * f2)).powf(1.5)
            })
            .collect();
        let best = kappa.iter().copied().fold(0.0, f64::max);
        prop_assert!(kappa[curve.corner] >= best * (1.0 - 1e-6), "corner {} has curvature {} < max {}", curve.corner, kappa[curve.corner], best);
    }
}

#[test]
fn the_fit_is_at_the_corner_and_small_grids_are_refused() {
    let data = noisy_data(1, 2, 1, 40, 4, 0.05);
    let grid = LogGrid {
        start: -5.0,
        stop: 5.0,
        points: 21,
    };
    let view = data.view();
    let (chosen, fit, curve) = Cosmic::fit_l_curve(
        &CosmicParams::default(),
        Some(&CosmicGrid { lambda: grid }),
        Training::Data(&view),
    )
    .unwrap();
    assert_eq!(chosen.lambda, curve.corner_lambda().into());
    assert_eq!(curve.lambda.len(), 21);
    assert!(curve.corner > 0 && curve.corner < 20);
    let at_corner = Cosmic::new(curve.corner_lambda()).unwrap();
    assert_eq!(fit.model, at_corner.fit(&view).unwrap().model);
    let err = l_curve(
        &StepStatistics::from_view(&view).unwrap(),
        &LogGrid {
            start: -1.0,
            stop: 1.0,
            points: 2,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("at least 3 points"), "{err}");
}
