//! LTVModels ADMM: one solve on a single trajectory (N = 200, 1000 and 1e5, p = 2, q = 1,
//! tolerance 1e-6), the 17-point λ sweep of the tuning grid with warm starts (and cold, for
//! comparison), and clarabel on the same problem as a second-order-cone program. From 1000
//! steps on, a cold solve first tries the active set from the time-invariant model; on these
//! oscillators (one jump) it certifies the optimum with no ADMM iteration.
//!
//! Before the timings, `main` prints the objective accuracy of each solver against the lowest
//! objective found (clarabel at 1e-10, or ADMM's certified optimum if lower), so that the speed
//! ratio is read at equal accuracy, and the sweep's CPU time and iterations warm and cold.
//!
//! The warm-started sweep took about half the CPU time of independent solves at nearly the same
//! iteration count (the gain is in the statistics, factorizations and polish attempts not
//! repeated); walking the grid from the smallest λ up was the better order (descending took 1.5x
//! the iterations).

use std::sync::OnceLock;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};
use divan::Bencher;
use ltvkit::identify::tv::{self, DifferenceOrder, Tv, TvParams, TvStatus};
use ltvkit::prelude::*;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const N: usize = 1000;
const LAMBDA: f64 = 1e-3;

fn main() {
    report();
    divan::main();
}

/// The N = 1000 problem.
fn dataset() -> &'static Dataset {
    static DATA: OnceLock<Dataset> = OnceLock::new();
    DATA.get_or_init(|| oscillator(N))
}

/// The same system over other horizons: N = 200 and N = 1e5.
fn dataset_of(n: usize) -> &'static Dataset {
    static SHORT: OnceLock<Dataset> = OnceLock::new();
    static LONG: OnceLock<Dataset> = OnceLock::new();
    match n {
        200 => SHORT.get_or_init(|| oscillator(200)),
        100_000 => LONG.get_or_init(|| oscillator(100_000)),
        N => dataset(),
        _ => panic!("no dataset of horizon {n}"),
    }
}

/// A damped 2-state oscillator (position, velocity) whose stiffness and input gain jump at
/// n/2, driven by white noise, with process noise 1e-2. At λ = 1e-3 the TV solution has its
/// change at the jump (the tuning grid's interesting range is 1e-4 .. 1e-2).
fn oscillator(n: usize) -> Dataset {
    {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let dt = 0.05;
        let system = |k: usize| {
            let (w, g) = if k < n / 2 { (2.0, 1.0) } else { (3.5, 0.6) };
            // Symplectic Euler of x'' = -w² x - c x' + g u (c = 0.5): stable, det A = 1 - c dt.
            let c = 0.5;
            let a = DMatrix::from_row_slice(
                2,
                2,
                &[
                    1.0 - w * w * dt * dt,
                    dt * (1.0 - c * dt),
                    -w * w * dt,
                    1.0 - c * dt,
                ],
            );
            let b = DMatrix::from_row_slice(2, 1, &[g * dt * dt, g * dt]);
            (a, b)
        };
        let mut x = DMatrix::zeros(2, n + 1);
        let u = DMatrix::from_fn(1, n, |_, _| rng.sample::<f64, _>(StandardNormal));
        x[(0, 0)] = 1.0;
        for k in 0..n {
            let (a, b) = system(k);
            let next = &a * x.column(k) + &b * u.column(k);
            for i in 0..2 {
                x[(i, k + 1)] = next[i] + 1e-2 * rng.sample::<f64, _>(StandardNormal);
            }
        }
        Dataset::new(vec![Trajectory::new(x, u).unwrap()], dt, 0.0).unwrap()
    }
}

fn params(lambda: f64, tol: f64) -> TvParams {
    TvParams {
        lambda,
        eps_abs: tol,
        eps_rel: tol,
        max_iter: 1_000_000,
        ..TvParams::default()
    }
}

fn grid() -> Vec<f64> {
    (0..17).map(|i| 10f64.powf(-6.0 + 0.5 * i as f64)).collect()
}

/// The clarabel SOCP of the same problem (variables `[vec C(k).., t_r..]`).
struct Socp {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    constant: f64,
}

fn socp(data: &Dataset, lambda: f64) -> Socp {
    let (p, q) = (data.n_states(), data.n_inputs());
    let d = p + q;
    let dp = d * p;
    let n = data.horizon();
    let inv_n = 1.0 / n as f64;
    let tr = &data.trajectories()[0];
    let rows = n - 1;
    let nc = n * dp;
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    let mut lin = vec![0.0; nc + rows];
    let mut constant = 0.0;
    for k in 0..n {
        let v = DVector::from_iterator(
            d,
            tr.x()
                .column(k)
                .iter()
                .chain(tr.u().column(k).iter())
                .copied(),
        );
        let next = tr.x().column(k + 1);
        constant += 0.5 * inv_n * next.norm_squared();
        for j in 0..p {
            let base = k * dp + j * d;
            for a in 0..d {
                for b in a..d {
                    pi.push(base + a);
                    pj.push(base + b);
                    pv.push(v[a] * v[b] * inv_n);
                }
                lin[base + a] = -v[a] * next[j] * inv_n;
            }
        }
    }
    lin[nc..].fill(lambda);
    let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
    for r in 0..rows {
        let row0 = r * (1 + dp);
        ai.push(row0);
        aj.push(nc + r);
        av.push(-1.0);
        for e in 0..dp {
            ai.extend([row0 + 1 + e, row0 + 1 + e]);
            aj.extend([r * dp + e, (r + 1) * dp + e]);
            av.extend([1.0, -1.0]);
        }
    }
    let m = rows * (1 + dp);
    Socp {
        p: CscMatrix::new_from_triplets(nc + rows, nc + rows, pi, pj, pv),
        q: lin,
        a: CscMatrix::new_from_triplets(m, nc + rows, ai, aj, av),
        b: vec![0.0; m],
        cones: vec![SupportedConeT::SecondOrderConeT(1 + dp); rows],
        constant,
    }
}

fn clarabel_solve(s: &Socp, tol: Option<f64>) -> (Vec<DMatrix<f64>>, f64) {
    let mut settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    if let Some(t) = tol {
        settings.tol_gap_abs = t;
        settings.tol_gap_rel = t;
        settings.tol_feas = t;
    }
    let mut solver = DefaultSolver::new(&s.p, &s.q, &s.a, &s.b, &s.cones, settings).unwrap();
    solver.solve();
    let dp = 6;
    let n = s.q.len() / (dp + 1) + 1;
    let c = (0..n)
        .map(|k| DMatrix::from_column_slice(3, 2, &solver.solution.x[k * dp..(k + 1) * dp]))
        .collect();
    (c, solver.solution.obj_val + s.constant)
}

/// CPU time of this thread in seconds (Linux `/proc`, 10 ms ticks), immune to the wall-clock
/// noise of a shared machine; `None` elsewhere.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit(')').next()?.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Mean CPU time per call over at least one CPU second.
fn cpu_time_per_call(mut f: impl FnMut()) -> Option<f64> {
    let start = thread_cpu_seconds()?;
    let mut calls = 0;
    loop {
        f();
        calls += 1;
        let spent = thread_cpu_seconds()? - start;
        if spent >= 1.0 && calls >= 3 {
            return Some(spent / calls as f64);
        }
    }
}

fn report() {
    for n in [200, N] {
        accuracy_and_speed(dataset_of(n));
    }
    sweep_report(dataset());
}

/// The objective accuracy of ADMM (at several tolerances) and clarabel against the lowest
/// objective found, and the CPU time of each.
fn accuracy_and_speed(data: &Dataset) {
    let n = data.horizon();
    // The reference is the lowest objective found: clarabel at tight tolerances (independent
    // of the ADMM code) or the ADMM point whose optimality the support polish certified by the
    // subgradient conditions, whichever is lower.
    let (c_tight, _) = clarabel_solve(&socp(data, LAMBDA), Some(1e-10));
    let f_tight = tv::objective(&data.view(), &c_tight, LAMBDA, DifferenceOrder::First).unwrap();
    let f_admm = Tv::new(params(LAMBDA, 1e-6))
        .unwrap()
        .fit(&data.view())
        .unwrap()
        .diagnostics
        .objective;
    let f_ref = f_tight.min(f_admm);
    let rel = |f: f64| (f - f_ref).abs() / f_ref;
    eprintln!(
        "tv bench: N = {n}, p = 2, q = 1, λ = {LAMBDA:e}; f_ref = {f_ref:.12e} (lowest found; clarabel at 1e-10 is {:.1e} above it)",
        rel(f_tight)
    );
    let (c_cl, _) = clarabel_solve(&socp(data, LAMBDA), None);
    let clarabel_err =
        rel(tv::objective(&data.view(), &c_cl, LAMBDA, DifferenceOrder::First).unwrap());
    eprintln!("  clarabel (default tolerances): |f - f_ref|/f_ref = {clarabel_err:.2e}");
    let mut admm_err: f64 = 0.0;
    for tol in [1e-2, 1e-3, 1e-6] {
        let f = Tv::new(params(LAMBDA, tol))
            .unwrap()
            .fit(&data.view())
            .unwrap();
        admm_err = admm_err.max(rel(f.diagnostics.objective));
        eprintln!(
            "  ADMM tol {tol:e}: {} iterations, {} factorizations, certified {}, |f - f_ref|/f_ref = {:.2e}",
            f.diagnostics.iterations,
            f.diagnostics.factorizations,
            (f.diagnostics.status == TvStatus::Certified),
            rel(f.diagnostics.objective)
        );
    }
    let ms = |t: Option<f64>| t.map_or("n/a".to_string(), |t| format!("{:.2} ms", t * 1e3));
    let problem = socp(data, LAMBDA);
    let cl = cpu_time_per_call(|| {
        clarabel_solve(&problem, None);
    });
    eprintln!("  CPU time per solve: clarabel {}", ms(cl));
    // The ADMM objective error is at most clarabel's at every tolerance timed here (checked
    // above), so each ratio compares solves of equal or better accuracy.
    let accuracy = if admm_err <= clarabel_err {
        "ADMM objective error <= clarabel's"
    } else {
        "WARNING: ADMM objective error above clarabel's"
    };
    for tol in [1e-2, 1e-6] {
        let tv = Tv::new(params(LAMBDA, tol)).unwrap();
        let t = cpu_time_per_call(|| {
            tv.fit(&data.view()).unwrap();
        });
        let ratio = match (cl, t) {
            (Some(c), Some(t)) => format!("{:.1}x", c / t),
            _ => "n/a".into(),
        };
        eprintln!(
            "  CPU time per solve: ADMM tol {tol:e} {} (clarabel / ADMM = {ratio}; {accuracy})",
            ms(t)
        );
    }
}

/// The 17-point sweep warm-started and as independent solves.
fn sweep_report(data: &Dataset) {
    let ms = |t: Option<f64>| t.map_or("n/a".to_string(), |t| format!("{:.2} ms", t * 1e3));
    let grid = grid();
    let sweep_params = params(1.0, 1e-6);
    let sweep = tv::sweep(&data.view(), &grid, &sweep_params);
    let warm: usize = sweep
        .iter()
        .map(|r| r.as_ref().unwrap().diagnostics.iterations)
        .sum();
    let cold_fits: Vec<_> = grid
        .iter()
        .map(|&l| Tv::new(params(l, 1e-6)).unwrap().fit(&data.view()).unwrap())
        .collect();
    let cold: usize = cold_fits.iter().map(|f| f.diagnostics.iterations).sum();
    let worst = sweep
        .iter()
        .zip(&cold_fits)
        .map(|(w, c)| {
            (w.as_ref().unwrap().diagnostics.objective - c.diagnostics.objective).abs()
                / c.diagnostics.objective.abs()
        })
        .fold(0.0, f64::max);
    let t_warm = cpu_time_per_call(|| {
        tv::sweep(&data.view(), &grid, &sweep_params);
    });
    let t_cold = cpu_time_per_call(|| {
        for &l in &grid {
            Tv::new(params(l, 1e-6)).unwrap().fit(&data.view()).unwrap();
        }
    });
    let speedup = match (t_warm, t_cold) {
        (Some(w), Some(c)) => format!("{:.2}x", c / w),
        _ => "n/a".into(),
    };
    eprintln!(
        "  17-point sweep (tol 1e-6): warm-started {warm} iterations, {} CPU; independent solves {cold} iterations, {} CPU (cold / warm = {speedup}); max objective difference {worst:.1e}",
        ms(t_warm),
        ms(t_cold)
    );
}

#[divan::bench(sample_count = 20, args = [200, 1000, 100_000])]
fn admm_single_trajectory(bencher: Bencher, n: usize) {
    let data = &dataset_of(n).view();
    let tv = Tv::new(params(LAMBDA, 1e-6)).unwrap();
    bencher.bench(|| tv.fit(divan::black_box(data)).unwrap());
}

/// Looser tolerances (the objective error of each is printed by the report).
#[divan::bench(sample_count = 20, args = [1e-2, 1e-3, 1e-4])]
fn admm_single_trajectory_tol(bencher: Bencher, tol: f64) {
    let data = &dataset().view();
    let tv = Tv::new(params(LAMBDA, tol)).unwrap();
    bencher.bench(|| tv.fit(divan::black_box(data)).unwrap());
}

#[divan::bench(sample_count = 10)]
fn admm_sweep_17_warm(bencher: Bencher) {
    let data = &dataset().view();
    let grid = grid();
    let p = params(1.0, 1e-6);
    bencher.bench(|| tv::sweep(divan::black_box(data), &grid, &p));
}

#[divan::bench(sample_count = 5)]
fn admm_sweep_17_cold(bencher: Bencher) {
    let data = &dataset().view();
    let grid = grid();
    bencher.bench(|| {
        grid.iter()
            .map(|&l| {
                Tv::new(params(l, 1e-6))
                    .unwrap()
                    .fit(divan::black_box(data))
            })
            .collect::<Vec<_>>()
    });
}

#[divan::bench(sample_count = 5, args = [200, 1000])]
fn clarabel_single_trajectory(bencher: Bencher, n: usize) {
    let data = dataset_of(n);
    let problem = socp(data, LAMBDA);
    bencher.bench(|| clarabel_solve(divan::black_box(&problem), None));
}
