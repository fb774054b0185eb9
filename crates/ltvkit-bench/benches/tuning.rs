//! The study's tuning per scenario, as `ltvkit paper` runs it: LTVModels' 17-point λ sweep on
//! one training trajectory, and TVERA's and TVOKID's grids on the ensemble, each scored on the
//! validation split. The stage timings of the report are these summed over the five scenarios
//! (the scenarios run in parallel there).

use divan::Bencher;
use ltvkit::data::Dataset;
use ltvkit::identify::{Method, Tv, Tvera, Tvokid};
use ltvkit::tune::{expand, tune};
use ltvkit_bench::config::Config;
use ltvkit_bench::experiment::{generate, Split};
use ltvkit_bench::plant::Scenario;

fn main() {
    divan::main();
}

fn split(scenario: Scenario, split: Split) -> Dataset {
    generate(&Config::default(), scenario, split).unwrap()
}

fn tune_grid<M: Method>(grid: &M::Grid, train: &Dataset, validation: &Dataset) -> usize {
    let points = expand::<M>(&M::Params::default(), grid).unwrap();
    tune::<M>(&points, &train.view(), &validation.view())
        .unwrap()
        .best
}

#[divan::bench(args = Scenario::ALL, sample_count = 5)]
fn ltvmodels_sweep(bencher: Bencher, scenario: Scenario) {
    let (train, validation) = (
        split(scenario, Split::Train).take(1).unwrap(),
        split(scenario, Split::Validation),
    );
    let grid = Config::default().tuning.tv();
    bencher.bench(|| tune_grid::<Tv>(&grid, &train, &validation));
}

#[divan::bench(args = Scenario::ALL, sample_count = 5)]
fn tvera_grid(bencher: Bencher, scenario: Scenario) {
    let (ensemble, validation) = (
        split(scenario, Split::Ensemble),
        split(scenario, Split::Validation),
    );
    let grid = Config::default().tuning.tvera();
    bencher.bench(|| tune_grid::<Tvera>(&grid, &ensemble, &validation));
}

#[divan::bench(args = Scenario::ALL, sample_count = 5)]
fn tvokid_grid(bencher: Bencher, scenario: Scenario) {
    let (ensemble, validation) = (
        split(scenario, Split::Ensemble),
        split(scenario, Split::Validation),
    );
    let grid = Config::default().tuning.tvokid();
    bencher.bench(|| tune_grid::<Tvokid>(&grid, &ensemble, &validation));
}
