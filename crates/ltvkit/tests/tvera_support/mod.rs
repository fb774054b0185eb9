//! Shared fixtures of the TVERA and TVOKID tests: random known LTV systems, their ensembles, and
//! the reference quantities computed by brute force from the true matrices.
#![allow(dead_code)]

use ltvkit::identify::markov::MarkovParameters;
use ltvkit::identify::tvera::Realization;
use ltvkit::{Dataset, LtvModel, Trajectory};
use nalgebra::{Complex, DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn gaussian(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| rng.sample::<f64, _>(StandardNormal))
}

/// A random LTV system with `A_k = Q_k diag(s_k)`, `Q_k` a random rotation-reflection and
/// `s_k ∈ [0.85, 1]`, so that every product of A's keeps a norm in `[0.85^len, 1]` (Markov
/// parameters neither explode nor vanish), and Gaussian `B_k`. Every step is drawn
/// independently: the realization gets no help from smoothness.
pub fn random_system(n: usize, r: usize, horizon: usize, seed: u64) -> LtvModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut a = Vec::with_capacity(horizon);
    let mut b = Vec::with_capacity(horizon);
    for _ in 0..horizon {
        let q = gaussian(&mut rng, n, n).qr().q();
        let s = DVector::from_fn(n, |_, _| rng.random_range(0.85..1.0));
        a.push(q * DMatrix::from_diagonal(&s));
        b.push(gaussian(&mut rng, n, r));
    }
    LtvModel::new(a, b, 0.01).unwrap()
}

/// A damped oscillator with slowly varying stiffness and damping (explicit Euler, dt = 0.01),
/// like the spring-mass-damper plants.
pub fn oscillator(horizon: usize) -> LtvModel {
    let dt = 0.01;
    let mut a = Vec::with_capacity(horizon);
    let mut b = Vec::with_capacity(horizon);
    for k in 0..horizon {
        let t = k as f64 * dt;
        let stiffness = 2.0 * (1.5 * 0.5 * t + std::f64::consts::FRAC_PI_4).cos().powi(2) + 0.5;
        let damping = 0.5 * (1.5 + (0.5 * t).cos());
        a.push(DMatrix::from_row_slice(
            2,
            2,
            &[1.0, dt, -stiffness * dt, 1.0 - damping * dt],
        ));
        b.push(DMatrix::from_row_slice(2, 1, &[0.0, dt]));
    }
    LtvModel::new(a, b, dt).unwrap()
}

/// Runs of `model`: `forced` from x0 = 0 with N(0, input_std²) inputs, `free` from x0 ~ N(0, 1)
/// with u = 0; every recorded state gets N(0, noise²) measurement noise.
pub fn ensemble(
    model: &LtvModel,
    forced: usize,
    free: usize,
    input_std: f64,
    noise: f64,
    seed: u64,
) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (n, r, horizon) = (model.n_states(), model.n_inputs(), model.horizon());
    let mut runs = Vec::with_capacity(forced + free);
    for l in 0..forced + free {
        let is_free = l >= forced;
        let (x0, u) = if is_free {
            (gaussian(&mut rng, n, 1), DMatrix::zeros(r, horizon))
        } else {
            (
                DMatrix::zeros(n, 1),
                gaussian(&mut rng, r, horizon) * input_std,
            )
        };
        let mut x = model.rollout(x0.column(0), &u).unwrap();
        if noise > 0.0 {
            x += gaussian(&mut rng, n, horizon + 1) * noise;
        }
        runs.push(Trajectory::new(x, u).unwrap().with_free(is_free));
    }
    Dataset::new(runs, model.dt(), 0.0).unwrap()
}

/// `Φ(k, i) = A_{k-1} ⋯ A_i` (identity for k = i), multiplied out step by step.
pub fn transition(model: &LtvModel, k: usize, i: usize) -> DMatrix<f64> {
    let n = model.n_states();
    let mut phi = DMatrix::identity(n, n);
    for j in i..k {
        phi = model.a(j) * phi;
    }
    phi
}

/// The true Markov parameters of a full-state-output model (`C = I`, `D = 0`):
/// `h_{k,i} = Φ(k, i+1) B_i`, each computed from scratch.
pub fn true_markov(model: &LtvModel, max_lag: usize) -> MarkovParameters {
    let (n, r, horizon) = (model.n_states(), model.n_inputs(), model.horizon());
    let mut rows = Vec::with_capacity(horizon + 1);
    for k in 0..=horizon {
        let mut row = DMatrix::zeros(n, max_lag * r);
        for lag in 1..=max_lag.min(k) {
            let i = k - lag;
            let h = transition(model, k, i + 1) * model.b(i);
            row.columns_mut((lag - 1) * r, r).copy_from(&h);
        }
        rows.push(row);
    }
    MarkovParameters::new(n, r, max_lag, rows, vec![DMatrix::zeros(n, r); horizon]).unwrap()
}

/// Largest `‖M̂ - M‖_F / ‖M‖_F` over paired matrices.
pub fn max_relative(estimated: &[DMatrix<f64>], truth: &[DMatrix<f64>]) -> f64 {
    assert_eq!(estimated.len(), truth.len());
    estimated
        .iter()
        .zip(truth)
        .map(|(e, t)| (e - t).norm() / t.norm().max(f64::MIN_POSITIVE))
        .fold(0.0, f64::max)
}

/// Largest distance between two eigenvalue sets, each estimated eigenvalue matched greedily to
/// the nearest unused true one, relative to the largest true magnitude.
pub fn eigenvalue_distance(estimated: &DMatrix<f64>, truth: &DMatrix<f64>) -> f64 {
    let est: Vec<Complex<f64>> = estimated.complex_eigenvalues().iter().copied().collect();
    let mut tru: Vec<Complex<f64>> = truth.complex_eigenvalues().iter().copied().collect();
    let scale = tru
        .iter()
        .map(|z| z.norm())
        .fold(f64::MIN_POSITIVE, f64::max);
    let mut worst: f64 = 0.0;
    for e in est {
        let (idx, d) = tru
            .iter()
            .enumerate()
            .map(|(i, t)| (i, (e - t).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        worst = worst.max(d / scale);
        tru.remove(idx);
    }
    worst
}

/// Physical-coordinate error of each realized step.
pub fn physical_errors(model: &LtvModel, truth: &LtvModel, steps: usize) -> (Vec<f64>, Vec<f64>) {
    (0..steps)
        .map(|k| {
            (
                max_relative(&[model.a(k).clone_owned()], &[truth.a(k).clone_owned()]),
                max_relative(&[model.b(k).clone_owned()], &[truth.b(k).clone_owned()]),
            )
        })
        .unzip()
}

/// `Ĉ_{k2} Â_{k2-1} ⋯ Â_{k1} Ĉ_{k1}⁻¹`: the raw realization's transition seen from the outputs,
/// similar to the true `Φ(k2, k1)` whatever the per-step frames (for order = state dimension).
pub fn raw_output_transition(real: &Realization, k1: usize, k2: usize) -> DMatrix<f64> {
    let mut phi = real.c[k1].clone().try_inverse().unwrap();
    for k in k1..k2 {
        phi = &real.a[k] * phi;
    }
    &real.c[k2] * phi
}

/// `Â_k Ĉ_k⁻¹ Ĉ_{k+1}`: built from the raw realization only, similar to `A_k` (with C = I) by the
/// frame at k + 1, so its eigenvalues do not depend on the frames.
pub fn raw_step_invariant(real: &Realization, k: usize) -> DMatrix<f64> {
    &real.a[k] * real.c[k].clone().try_inverse().unwrap() * &real.c[k + 1]
}
