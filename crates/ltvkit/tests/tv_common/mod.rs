//! Shared helpers of the TV tests: data generators and the clarabel reference solver.
#![allow(dead_code)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use ltvkit::identify::tv::DifferenceOrder;
use ltvkit::{Dataset, Trajectory};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub fn randn(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// A random stable `A` (spectral norm 0.9) and a random `B`.
pub fn random_system(rng: &mut ChaCha8Rng, p: usize, q: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let a = DMatrix::from_fn(p, p, |_, _| randn(rng));
    let a = &a * (0.9 / a.norm().max(1e-9));
    let b = DMatrix::from_fn(p, q, |_, _| randn(rng));
    (a, b)
}

/// Simulates `x(k+1) = A(k) x(k) + B(k) u(k) + noise w(k)` with white-noise inputs.
pub fn simulate(
    rng: &mut ChaCha8Rng,
    systems: &dyn Fn(usize) -> (DMatrix<f64>, DMatrix<f64>),
    p: usize,
    q: usize,
    n: usize,
    noise: f64,
) -> Trajectory {
    let mut x = DMatrix::zeros(p, n + 1);
    let u = DMatrix::from_fn(q, n, |_, _| randn(rng));
    for i in 0..p {
        x[(i, 0)] = randn(rng);
    }
    for k in 0..n {
        let (a, b) = systems(k);
        let next = &a * x.column(k) + &b * u.column(k);
        for i in 0..p {
            x[(i, k + 1)] = next[i] + noise * randn(rng);
        }
    }
    Trajectory::new(x, u).unwrap()
}

/// Noisy data of a system whose (A, B) jumps at `n / 2`; `lengths` gives each trajectory's N.
pub fn jump_dataset(seed: u64, p: usize, q: usize, lengths: &[usize], noise: f64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let horizon = *lengths.iter().max().unwrap();
    let first = random_system(&mut rng, p, q);
    let second = random_system(&mut rng, p, q);
    let systems = move |k: usize| {
        if k < horizon / 2 {
            first.clone()
        } else {
            second.clone()
        }
    };
    let trajectories = lengths
        .iter()
        .map(|&n| simulate(&mut rng, &systems, p, q, n, noise))
        .collect();
    Dataset::new(trajectories, 0.1, 0.0).unwrap()
}

/// `Σ_l v vᵀ` and `Σ_l v x'ᵀ` per step, computed the plain way.
pub fn step_stats(data: &Dataset) -> (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>, f64) {
    let (p, q) = (data.n_states(), data.n_inputs());
    let d = p + q;
    let n = data.horizon();
    let mut s = vec![DMatrix::zeros(d, d); n];
    let mut t = vec![DMatrix::zeros(d, p); n];
    let mut c = 0.0;
    for tr in data.trajectories() {
        for k in 0..tr.len() {
            let v = DVector::from_iterator(
                d,
                tr.x()
                    .column(k)
                    .iter()
                    .chain(tr.u().column(k).iter())
                    .copied(),
            );
            let next = tr.x().column(k + 1).into_owned();
            s[k] += &v * v.transpose();
            t[k] += &v * next.transpose();
            c += next.norm_squared();
        }
    }
    (s, t, c)
}

/// The TV problem as a second-order-cone program for clarabel:
/// variables `[vec C(0) .. vec C(N-1), t_0 .. t_{R-1}]`, quadratic data term in P,
/// `λ Σ t_r` linear, and cones `(t_r, vec (DC)_r) ∈ SOC`. Returns the solution and `f_TV` at it
/// (clarabel's objective plus the constant term).
pub fn clarabel_tv(
    data: &Dataset,
    lambda: f64,
    order: DifferenceOrder,
    tol: f64,
) -> (Vec<DMatrix<f64>>, f64) {
    let (p, q) = (data.n_states(), data.n_inputs());
    let d = p + q;
    let dp = d * p;
    let n = data.horizon();
    let (s, t, c) = step_stats(data);
    let w: &[f64] = match order {
        DifferenceOrder::First => &[-1.0, 1.0],
        DifferenceOrder::Second => &[1.0, -2.0, 1.0],
    };
    let rows = n.saturating_sub(w.len() - 1);
    let nc = n * dp;
    let nv = nc + rows;
    let inv_n = 1.0 / n as f64;
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    let mut lin = vec![0.0; nv];
    for k in 0..n {
        for j in 0..p {
            let base = k * dp + j * d;
            for a in 0..d {
                for b in a..d {
                    pi.push(base + a);
                    pj.push(base + b);
                    pv.push(s[k][(a, b)] * inv_n);
                }
                lin[base + a] = -t[k][(a, j)] * inv_n;
            }
        }
    }
    for r in 0..rows {
        lin[nc + r] = lambda;
    }
    let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
    let mut cones = Vec::with_capacity(rows);
    for r in 0..rows {
        let row0 = r * (1 + dp);
        ai.push(row0);
        aj.push(nc + r);
        av.push(-1.0);
        for e in 0..dp {
            for (i, &wi) in w.iter().enumerate() {
                ai.push(row0 + 1 + e);
                aj.push((r + i) * dp + e);
                av.push(-wi);
            }
        }
        cones.push(SupportedConeT::SecondOrderConeT(1 + dp));
    }
    let m = rows * (1 + dp);
    let pm = CscMatrix::new_from_triplets(nv, nv, pi, pj, pv);
    let am = CscMatrix::new_from_triplets(m, nv, ai, aj, av);
    let b = vec![0.0; m];
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol,
        max_iter: 500,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pm, &lin, &am, &b, &cones, settings).unwrap();
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel: {:?}",
        solver.solution.status
    );
    let x = &solver.solution.x;
    let sol = (0..n)
        .map(|k| DMatrix::from_column_slice(d, p, &x[k * dp..(k + 1) * dp]))
        .collect();
    (sol, solver.solution.obj_val + c * inv_n / 2.0)
}

/// Stacked C blocks of a model.
pub fn stacked(model: &ltvkit::LtvModel) -> Vec<DMatrix<f64>> {
    (0..model.horizon()).map(|k| model.stacked(k)).collect()
}

pub fn max_block_diff(a: &[DMatrix<f64>], b: &[DMatrix<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).amax())
        .fold(0.0, f64::max)
}
