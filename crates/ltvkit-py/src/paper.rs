//! The paper's bench from Python: its plants, datasets, baselines, closed loop and the study.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use ltvkit::progress::NoProgress;
use ltvkit_bench::baseline::{baseline, BaselineKind};
use ltvkit_bench::experiment::{generate_with, Split};
use ltvkit_bench::study::{quick_config, reproduce, summarize};
use ltvkit_bench::tracking::track;
use ltvkit_bench::{config_file, report};
use ltvkit_bench::{Config, Plant, Scenario};

use crate::arrays::{rows_from_matrix, stack_rows, vector};
use crate::data::PyDataset;
use crate::error::{file_error, raise, OrRaise};
use crate::json::{to_json, to_python};
use crate::model::PyModel;
use crate::threads::compute;

/// The study's configuration: the defaults, a TOML file (as `ltvkit --config` reads), or a
/// dict of sections merged over the defaults (`{"plant": {"dt": 0.005}}`).
fn config_arg(config: Option<&Bound<'_, PyAny>>) -> PyResult<Config> {
    let Some(config) = config.filter(|c| !c.is_none()) else {
        return Ok(Config::default());
    };
    if config.is_instance_of::<PyDict>() {
        let value = to_json(config, "config")?;
        let config: Config =
            serde_json::from_value(value).map_err(|e| raise(format!("config: {e}")))?;
        config.validate().or_raise_in("config")?;
        return Ok(config);
    }
    let path: PathBuf = config
        .extract()
        .map_err(|_| raise("config: expected None, a dict or the path of a TOML file"))?;
    config_file::load(&path).map_err(file_error)
}

/// A seed: an integer in [0, 2^64), else the configuration's.
fn seed_arg(seed: Option<&Bound<'_, PyAny>>, config: &Config) -> PyResult<u64> {
    match seed.filter(|s| !s.is_none()) {
        Some(seed) => seed.extract().map_err(|_| {
            raise(format!(
                "seed: expected an integer in [0, 2^64), got {seed}"
            ))
        }),
        None => Ok(config.seed),
    }
}

/// A count of trajectories, if given: a non-negative integer.
fn count_arg(count: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<usize>> {
    count
        .filter(|c| !c.is_none())
        .map(|c| {
            c.extract()
                .map_err(|_| raise(format!("{name}: expected a non-negative integer, got {c}")))
        })
        .transpose()
}

fn parse<T: std::str::FromStr>(text: &str, name: &str) -> PyResult<T>
where
    T::Err: std::fmt::Display,
{
    text.parse().map_err(|e| raise(format!("{name}: {e}")))
}

/// The default configuration as a dict.
#[pyfunction]
pub fn paper_default_config(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_python(py, &serde_json::to_value(Config::default()).or_raise()?)
}

/// A dataset split of a scenario, as `ltvkit simulate` writes it.
#[pyfunction]
#[pyo3(signature = (scenario, split, *, seed = None, config = None, trajectories = None, free = None))]
pub fn paper_simulate(
    py: Python<'_>,
    scenario: &str,
    split: &str,
    seed: Option<&Bound<'_, PyAny>>,
    config: Option<&Bound<'_, PyAny>>,
    trajectories: Option<&Bound<'_, PyAny>>,
    free: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyDataset> {
    let (scenario, split): (Scenario, Split) =
        (parse(scenario, "scenario")?, parse(split, "split")?);
    let config = config_arg(config)?;
    let seed = seed_arg(seed, &config)?;
    let (trajectories, free) = (
        count_arg(trajectories, "trajectories")?,
        count_arg(free, "free")?,
    );
    let data = compute(py, || {
        generate_with(&config, scenario, split, seed, trajectories, free)
    })
    .or_raise_in(&format!("simulate {scenario} {split}"))?;
    Ok(PyDataset { inner: data.into() })
}

/// A plant-derived model: `linearization` (L-LTV) or `nominal-lti`.
#[pyfunction]
#[pyo3(signature = (scenario, kind, *, config = None))]
pub fn paper_baseline(
    py: Python<'_>,
    scenario: &str,
    kind: &str,
    config: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyModel> {
    let (scenario, kind): (Scenario, BaselineKind) =
        (parse(scenario, "scenario")?, parse(kind, "kind")?);
    let config = config_arg(config)?;
    let model = compute(py, || {
        Plant::new(scenario, &config.plant).and_then(|plant| baseline(&plant, kind))
    })
    .or_raise_in(&format!("baseline {scenario} {kind}"))?;
    Ok(PyModel::new_shared(model))
}

/// The LQR of the configuration designed on `model`, run on the true plant of `scenario` from
/// every initial condition, as `ltvkit track` runs it.
#[pyfunction]
#[pyo3(signature = (model, scenario, *, seed = None, config = None))]
pub fn paper_track<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    scenario: &str,
    seed: Option<&Bound<'py, PyAny>>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario: Scenario = parse(scenario, "scenario")?;
    let config = config_arg(config)?;
    let seed = seed_arg(seed, &config)?;
    let model = model.inner.clone();
    let context = format!("track on {scenario}");
    let result = compute(py, || {
        let plant = Plant::new(scenario, &config.plant)?;
        track(&plant, &model, &config.control, seed)
    })
    .or_raise_in(&context)?;
    let stats = |s: &ltvkit::metrics::TrackingStats| -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("mean", s.mean)?;
        d.set_item("std", s.std)?;
        d.set_item("rmse", s.rmse)?;
        d.set_item("diverged", !s.rmse.is_finite())?;
        Ok(d)
    };
    let out = PyDict::new(py);
    out.set_item("stats", stats(&result.stats)?)?;
    let per_run = result
        .per_run
        .iter()
        .map(&stats)
        .collect::<PyResult<Vec<_>>>()?;
    out.set_item("per_run", per_run)?;
    let n = model.horizon();
    let x = result.runs.iter().map(|r| r.run.x.clone()).collect();
    let u = result.runs.iter().map(|r| r.run.u.clone()).collect();
    out.set_item("x", stack_rows(py, x, (n + 1, model.n_states())))?;
    out.set_item("u", stack_rows(py, u, (n, model.n_inputs())))?;
    let errors: Vec<_> = result
        .runs
        .iter()
        .map(|r| vector(py, r.error.clone()))
        .collect();
    out.set_item("error", errors)?;
    out.set_item("reference", rows_from_matrix(py, result.reference))?;
    Ok(out)
}

/// The whole study (five plants, every method, LQR tracking), as `ltvkit paper` runs it; with
/// `out`, the same report directory is written. With `seeds` > 1 the study runs for the seed and
/// the ones after it: the result is the first seed's, with `over_seeds` (every cell's mean and
/// 95 % interval) and `seeds`, and `out` also gets `seeds.md`, `seeds.csv` and `data/seeds/`.
#[pyfunction]
#[pyo3(signature = (*, out = None, quick = false, seed = None, config = None, seeds = None))]
pub fn paper_run<'py>(
    py: Python<'py>,
    out: Option<PathBuf>,
    quick: bool,
    seed: Option<&Bound<'py, PyAny>>,
    config: Option<&Bound<'py, PyAny>>,
    seeds: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut config = config_arg(config)?;
    config.seed = seed_arg(seed, &config)?;
    let count = count_arg(seeds, "seeds")?.unwrap_or(1);
    if let Some(out) = &out {
        // Before the study, not after it: a directory that cannot be made fails at once.
        std::fs::create_dir_all(out)
            .map_err(|e| raise(format!("out: cannot create {}: {e}", out.display())))?;
    }
    if quick {
        config = quick_config(&config);
    }
    let study = compute(py, || -> Result<_, String> {
        let study =
            reproduce(&config, quick, count, &NoProgress).map_err(|e| format!("paper: {e}"))?;
        if let Some(out) = &out {
            report::write_study(&study, out).map_err(|e| format!("paper: {e}"))?;
        }
        Ok(study)
    })
    .map_err(raise)?;
    let runs = &study.runs;
    let tables = to_python(py, &serde_json::to_value(&runs[0]).or_raise()?)?;
    tables.set_item(
        "explanations",
        to_python(py, &serde_json::to_value(&study.explanations).or_raise()?)?,
    )?;
    if runs.len() > 1 {
        let seeds: Vec<u64> = runs.iter().map(|r| r.config.seed).collect();
        tables.set_item("seeds", seeds)?;
        tables.set_item(
            "over_seeds",
            to_python(py, &serde_json::to_value(summarize(runs)).or_raise()?)?,
        )?;
    }
    if let Some(out) = out {
        tables.set_item("report", PyString::new(py, &out.display().to_string()))?;
    }
    Ok(tables)
}
