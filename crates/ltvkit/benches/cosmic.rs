//! COSMIC timings: statistics, solve, fit (both), the fit with its uncertainty, and a 25-value λ sweep, for p=2, q=1 and
//! p=6, q=3 with N in {1e3, 1e4, 1e5} steps and L in {1, 10, 100} trajectories. The counter is
//! the number of steps N, so divan's throughput column reads as steps per second (time per step
//! = 1 / throughput).
//!
//! Fresh memory: a COSMIC fit over 1e5 steps touches about 30 MB of fresh statistics, pivots and
//! model; with 4 KiB pages the faults cost about 0.5 ms per MB on the 2-vCPU development VM, so
//! the big buffers ask for transparent huge pages (`linalg::buffer`).
//!
//! Run: `cargo bench -p ltvkit --bench cosmic` (filter e.g. `-- fit`; one case only with e.g.
//! `LTVKIT_BENCH_CASE='p2q1 N=1e5 L=10'`, since divan filters by function, not argument).

use std::fmt;

use divan::counter::ItemsCount;
use divan::Bencher;
use ltvkit::identify::cosmic::{Cosmic, CosmicStats, CosmicWorkspace, Lambda, Noise};
use ltvkit::prelude::*;
use ltvkit::{Dataset, Trajectory};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

#[derive(Clone, Copy, Debug)]
struct Case {
    p: usize,
    q: usize,
    steps: usize,
    runs: usize,
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "p{}q{} N={:e} L={}",
            self.p, self.q, self.steps as f64, self.runs
        )
    }
}

/// All combinations (the largest, p=6, q=3, N=1e5, L=100, holds 0.7 GB of data), or the one
/// named by `LTVKIT_BENCH_CASE`.
fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    for (p, q) in [(2, 1), (6, 3)] {
        for steps in [1_000, 10_000, 100_000] {
            for runs in [1, 10, 100] {
                let case = Case { p, q, steps, runs };
                if std::env::var("LTVKIT_BENCH_CASE").map_or(true, |c| c == case.to_string()) {
                    out.push(case);
                }
            }
        }
    }
    out
}

/// Random data of the requested size (the cost does not depend on the values).
fn dataset(case: Case) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let trajectories = (0..case.runs)
        .map(|_| {
            let x = DMatrix::from_fn(case.p, case.steps + 1, |_, _| rng.random_range(-1.0..1.0));
            let u = DMatrix::from_fn(case.q, case.steps, |_, _| rng.random_range(-1.0..1.0));
            Trajectory::new(x, u).unwrap()
        })
        .collect();
    Dataset::new(trajectories, 0.01, 0.0).unwrap()
}

#[divan::bench(args = cases(), sample_count = 20)]
fn stats(bencher: Bencher, case: Case) {
    let data = dataset(case);
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| CosmicStats::from_dataset(&data).unwrap());
}

#[divan::bench(args = cases(), sample_count = 20)]
fn solve(bencher: Bencher, case: Case) {
    let stats = CosmicStats::from_dataset(&dataset(case)).unwrap();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| stats.solve(&Lambda::Scalar(1.0), 0.01).unwrap());
}

/// The solve with a warm [`CosmicWorkspace`] (what each step of a λ sweep costs).
#[divan::bench(args = cases(), sample_count = 20)]
fn solve_reuse(bencher: Bencher, case: Case) {
    let stats = CosmicStats::from_dataset(&dataset(case)).unwrap();
    let mut ws = CosmicWorkspace::default();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench_local(|| {
            stats
                .solve_with(&Lambda::Scalar(1.0), 0.01, &mut ws)
                .unwrap()
        });
}

/// `Cosmic::fit`: the statistics computed tile by tile inside the solve, pivots, solution and
/// model in fresh memory.
#[divan::bench(args = cases(), sample_count = 20)]
fn fit(bencher: Bencher, case: Case) {
    let data = dataset(case);
    let cosmic = Cosmic::new(1.0).unwrap();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| cosmic.fit(&data).unwrap());
}

/// [`Cosmic::fit_with_uncertainty`]: the fit from stored statistics, the diagonal blocks of the
/// inverse from its factorization, the residuals and the noise covariance.
#[divan::bench(args = cases(), sample_count = 20)]
fn fit_uncertainty(bencher: Bencher, case: Case) {
    let data = dataset(case);
    let cosmic = Cosmic::new(1.0).unwrap();
    bencher.counter(ItemsCount::new(case.steps)).bench(|| {
        cosmic
            .fit_with_uncertainty(&data, &Noise::default())
            .unwrap()
    });
}

/// Statistics into fresh memory, then solved inside them ([`CosmicStats::into_fit`]).
#[divan::bench(args = cases(), sample_count = 20)]
fn fit_in_place(bencher: Bencher, case: Case) {
    let data = dataset(case);
    bencher.counter(ItemsCount::new(case.steps)).bench(|| {
        CosmicStats::from_dataset(&data)
            .unwrap()
            .into_fit(&Lambda::Scalar(1.0), 0.01)
            .unwrap()
    });
}

/// The fit with storage kept across calls ([`CosmicStats::clear`] and a [`CosmicWorkspace`]):
/// what repeated fits in one process cost once the memory is not returned to the OS and
/// faulted in again on every call (only the returned model is fresh memory).
#[divan::bench(args = cases(), sample_count = 20)]
fn fit_reuse(bencher: Bencher, case: Case) {
    let data = dataset(case);
    let mut stats = CosmicStats::new(case.p, case.q);
    let mut ws = CosmicWorkspace::default();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench_local(|| {
            stats.clear();
            stats.accumulate_chunk(data.trajectories()).unwrap();
            stats
                .solve_with(&Lambda::Scalar(1.0), 0.01, &mut ws)
                .unwrap()
        });
}

/// The default tuning grid, logspace(-6, 6, 25), on precomputed statistics.
#[divan::bench(args = cases(), sample_count = 10)]
fn sweep25(bencher: Bencher, case: Case) {
    let stats = CosmicStats::from_dataset(&dataset(case)).unwrap();
    let lambdas: Vec<Lambda> = (0..25)
        .map(|i| Lambda::Scalar(10f64.powf(-6.0 + 0.5 * i as f64)))
        .collect();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| stats.sweep(&lambdas, 0.01));
}

/// The same sweep reduced on the fly ([`CosmicStats::sweep_with`]): each model is summarized
/// (here trivially, by its horizon) and dropped, so memory is reused across λ as in tuning.
#[divan::bench(args = cases(), sample_count = 10)]
fn sweep25_reduced(bencher: Bencher, case: Case) {
    let stats = CosmicStats::from_dataset(&dataset(case)).unwrap();
    let lambdas: Vec<Lambda> = (0..25)
        .map(|i| Lambda::Scalar(10f64.powf(-6.0 + 0.5 * i as f64)))
        .collect();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| stats.sweep_with(&lambdas, 0.01, |_, fit| fit.model.horizon()));
}
