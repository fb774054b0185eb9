//! COSMIC timings: statistics, the fit from statistics (fresh and reused storage), the fit of
//! trajectories, the fit with its uncertainty, and a 25-value λ sweep, for p=2, q=1 and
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
use ltvkit::identify::cosmic::{Cosmic, CosmicParams, CosmicWorkspace, Lambda, Noise};
use ltvkit::identify::StepStatistics;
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
    let view = data.view();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| StepStatistics::from_view(&view).unwrap());
}

#[divan::bench(args = cases(), sample_count = 20)]
fn solve(bencher: Bencher, case: Case) {
    let stats = StepStatistics::from_view(&dataset(case).view()).unwrap();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| cosmic().fit_statistics(&stats, 0.01).unwrap());
}

/// The solve with a warm [`CosmicWorkspace`] (what each step of a λ sweep costs).
#[divan::bench(args = cases(), sample_count = 20)]
fn solve_reuse(bencher: Bencher, case: Case) {
    let stats = StepStatistics::from_view(&dataset(case).view()).unwrap();
    let mut ws = CosmicWorkspace::default();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench_local(|| cosmic().fit_statistics_with(&stats, 0.01, &mut ws).unwrap());
}

/// `Cosmic::fit`: the statistics computed tile by tile inside the solve, pivots, solution and
/// model in fresh memory.
#[divan::bench(args = cases(), sample_count = 20)]
fn fit(bencher: Bencher, case: Case) {
    let data = dataset(case);
    let view = data.view();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| cosmic().fit(&view).unwrap());
}

/// [`Cosmic::fit_with_uncertainty`]: the fit from stored statistics, the diagonal blocks of the
/// inverse from its factorization, the residuals and the noise covariance.
#[divan::bench(args = cases(), sample_count = 20)]
fn fit_uncertainty(bencher: Bencher, case: Case) {
    let data = dataset(case);
    let view = data.view();
    bencher.counter(ItemsCount::new(case.steps)).bench(|| {
        cosmic()
            .fit_with_uncertainty(&view, &Noise::default())
            .unwrap()
    });
}

/// The fit with storage kept across calls ([`StepStatistics::clear`] and a [`CosmicWorkspace`]):
/// what repeated fits in one process cost once the memory is not returned to the OS and
/// faulted in again on every call (only the returned model is fresh memory).
#[divan::bench(args = cases(), sample_count = 20)]
fn fit_reuse(bencher: Bencher, case: Case) {
    let data = dataset(case);
    let view = data.view();
    let mut stats = StepStatistics::new(case.p, case.q);
    let mut ws = CosmicWorkspace::default();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench_local(|| {
            stats.clear();
            stats.accumulate(&view).unwrap();
            cosmic().fit_statistics_with(&stats, 0.01, &mut ws).unwrap()
        });
}

/// The default tuning grid, logspace(-6, 6, 25), on precomputed statistics.
#[divan::bench(args = cases(), sample_count = 10)]
fn sweep25(bencher: Bencher, case: Case) {
    let stats = StepStatistics::from_view(&dataset(case).view()).unwrap();
    let grid: Vec<CosmicParams> = (0..25)
        .map(|i| CosmicParams {
            lambda: Lambda::Scalar(10f64.powf(-6.0 + 0.5 * i as f64)),
        })
        .collect();
    bencher
        .counter(ItemsCount::new(case.steps))
        .bench(|| Cosmic::fit_grid_statistics(&grid, &stats, 0.01));
}

fn cosmic() -> Cosmic {
    Cosmic::new(1.0).unwrap()
}
