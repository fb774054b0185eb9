//! Why direct-Markov TVERA fails on the study's ensemble: its per-step regression of `x(k)` on
//! the last `w + 1` inputs treats everything older as noise, but the state those older inputs
//! built up is still there. The error of the estimated Markov parameters against the exact
//! ones of the LTV plant's linearization, along the horizon, for growing numbers of runs.

use nalgebra::DMatrix;
use serde::Serialize;

use super::median;

use crate::config::Config;
use crate::experiment::{dataset_bytes, generate_with, Split};
use crate::plant::{Plant, Scenario};
use ltvkit::data::Dataset;
use ltvkit::error::Result;
use ltvkit::identify::markov::MarkovParameters;
use ltvkit::identify::tvera::{Tvera, TveraParams, DEFAULT_HANKEL_SIZE};
use ltvkit::model::LtvModel;

/// Multiples of the configured number of forced ensemble runs.
pub const RUN_SCALES: [usize; 5] = [1, 2, 4, 8, 16];

/// The error a Markov estimate must stay under to count as usable.
pub const USABLE_ERROR: f64 = 0.1;

/// The direct estimate from one number of forced runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkovPoint {
    pub runs: usize,
    /// `‖Ĥ_k - H_k‖_F / ‖H_k‖_F` over the stored lags, for `k = 1..=N`.
    pub error: Vec<f64>,
    /// Median of `error` over the steps.
    pub median_error: f64,
}

/// The Markov-parameter study of TVERA on the LTV plant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkovStudy {
    /// The Hankel size p = q used, and the regression window w.
    pub hankel_size: usize,
    pub window: usize,
    pub points: Vec<MarkovPoint>,
    /// The median error of the same estimate with a window over the whole past, on the
    /// first [`FULL_WINDOW_STEPS`] steps of the plant: what the estimate gives when nothing
    /// is left out.
    pub full_window_error: f64,
}

/// The horizon of the whole-past check (it needs more runs than `w + 1` lags).
pub const FULL_WINDOW_STEPS: usize = 50;

impl MarkovStudy {
    /// The fewest runs whose median error is below [`USABLE_ERROR`], if any tried was enough.
    pub fn runs_needed(&self) -> Option<usize> {
        self.points
            .iter()
            .find(|p| p.median_error < USABLE_ERROR)
            .map(|p| p.runs)
    }
}

/// The exact `h_{k,i} = A_{k-1} ⋯ A_{i+1} B_i` of `model` for lags `1..=max_lag`, by the
/// recursion `h_{k,i} = A_{k-1} h_{k-1,i}`, `h_{k,k-1} = B_{k-1}`.
pub fn exact(model: &LtvModel, max_lag: usize) -> Result<MarkovParameters> {
    let (p, q, n) = (model.n_states(), model.n_inputs(), model.horizon());
    let mut rows = vec![DMatrix::zeros(p, max_lag * q)];
    for k in 1..=n {
        let previous = &rows[k - 1];
        let mut row = DMatrix::zeros(p, max_lag * q);
        row.columns_mut(0, q).copy_from(&model.b(k - 1));
        if max_lag > 1 {
            let older = model.a(k - 1) * previous.columns(0, (max_lag - 1) * q);
            row.columns_mut(q, (max_lag - 1) * q).copy_from(&older);
        }
        rows.push(row);
    }
    MarkovParameters::new(p, q, max_lag, rows, vec![DMatrix::zeros(p, q); n])
}

/// Bytes [`study`] holds at its peak, roughly: its largest ensemble and the largest prefix
/// copied from it (at most half of it), counted twice over as the study's datasets are.
pub fn study_bytes(config: &Config, scales: &[usize]) -> Option<u64> {
    let largest = largest_runs(config, scales)?;
    let free = config.splits.ensemble.free;
    let bytes = dataset_bytes(largest, free, config.plant.steps().ok()?).ok()?;
    bytes.checked_mul(3)
}

/// The forced runs of the largest ensemble: the configured ones times the largest scale.
fn largest_runs(config: &Config, scales: &[usize]) -> Option<usize> {
    let base = config.splits.ensemble.forced.max(1);
    base.checked_mul(scales.iter().copied().max().unwrap_or(1))
}

/// The direct estimates for each run scale against the exact parameters.
pub fn study(config: &Config, scales: &[usize]) -> Result<MarkovStudy> {
    let base = config.splits.ensemble.forced.max(1);
    // The default size when the configured runs allow it (TVERA needs (w + 1) r runs).
    let size = DEFAULT_HANKEL_SIZE.min(base.saturating_sub(2) / 2).max(1);
    let tvera = Tvera::new(TveraParams {
        future_steps: size,
        past_steps: size,
        ..TveraParams::default()
    })?;
    let plant = Plant::new(Scenario::Ltv, &config.plant)?;
    let lag = 2 * size;
    let truth = exact(&plant.linearization()?, lag)?;
    // Runs are seeded by their index, so each smaller ensemble's forced runs are the first of
    // the largest one's: it is simulated once.
    let largest = largest_runs(config, scales).ok_or_else(|| {
        ltvkit::Error::param("run scales", "the largest ensemble's run count overflows")
    })?;
    let all = generate_with(
        config,
        Scenario::Ltv,
        Split::Ensemble,
        config.seed,
        Some(largest),
        None,
    )?;
    let points = scales
        .iter()
        .map(|&scale| {
            let runs = base * scale;
            let estimate = if runs == largest {
                tvera.markov_parameters(&all.view())?
            } else {
                tvera.markov_parameters(&first_forced(&all, runs)?.view())?
            };
            let error = errors(&estimate, &truth);
            Ok(MarkovPoint {
                runs,
                median_error: median(&error),
                error,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(MarkovStudy {
        hankel_size: size,
        window: tvera.window(),
        points,
        full_window_error: full_window_error(config, size)?,
    })
}

/// `data`'s first `runs` forced runs and all its free ones (the Markov estimate reads the forced
/// runs only; TVERA's checks count the free ones).
fn first_forced(data: &Dataset, runs: usize) -> Result<Dataset> {
    let forced = data.forced().into_iter().take(runs);
    let trajectories = forced.chain(data.free()).cloned().collect();
    Dataset::new(trajectories, data.dt(), data.t0())
}

/// The error of each step's estimate `k = 1..=N` against `truth`.
fn errors(estimate: &MarkovParameters, truth: &MarkovParameters) -> Vec<f64> {
    (1..=truth.horizon())
        .map(|k| {
            let scale = truth.row(k).norm().max(f64::MIN_POSITIVE);
            (estimate.row(k) - truth.row(k)).norm() / scale
        })
        .collect()
}

/// The median error with the window over the whole past, on a horizon of
/// [`FULL_WINDOW_STEPS`] with `4 (N + 1)` forced runs.
fn full_window_error(config: &Config, size: usize) -> Result<f64> {
    let mut c = config.clone();
    let steps = FULL_WINDOW_STEPS.max(2 * size + 1);
    c.plant.horizon = steps as f64 * c.plant.dt;
    c.plant.frame_length = c.plant.horizon;
    let plant = Plant::new(Scenario::Ltv, &c.plant)?;
    let truth = exact(&plant.linearization()?, 2 * size)?;
    let tvera = Tvera::new(TveraParams {
        future_steps: size,
        past_steps: size,
        window: Some(steps),
        ..TveraParams::default()
    })?;
    let runs = 4 * (steps + 1);
    let data = generate_with(&c, Scenario::Ltv, Split::Ensemble, c.seed, Some(runs), None)?;
    Ok(median(&errors(
        &tvera.markov_parameters(&data.view())?,
        &truth,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the products written out: `h_{k,k-3} = A_{k-1} A_{k-2} B_{k-3}`.
    #[test]
    fn exact_parameters_are_the_state_transition_products() {
        let a: Vec<DMatrix<f64>> = (0..6)
            .map(|k| DMatrix::from_row_slice(2, 2, &[0.9, 0.1 * k as f64, -0.2, 0.8]))
            .collect();
        let b: Vec<DMatrix<f64>> = (0..6)
            .map(|k| DMatrix::from_row_slice(2, 1, &[0.01 * k as f64, 1.0]))
            .collect();
        let model = LtvModel::new(a.clone(), b.clone(), 0.1).unwrap();
        let h = exact(&model, 3).unwrap();
        let k = 5;
        let by_hand = &a[4] * &a[3] * &b[2];
        assert!((h.get(k, k - 3) - by_hand).amax() < 1e-15);
        assert_eq!(h.get(k, k - 1).into_owned(), b[4]);
        assert!((h.get(2, 0) - &a[1] * &b[0]).amax() < 1e-15);
        // Lags reaching before step 0 are zero.
        assert!(h.row(2).columns(2, 1).iter().all(|&v| v == 0.0));
    }
}
