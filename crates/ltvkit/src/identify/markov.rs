//! Generalized Markov parameters of an LTV system and their direct least-squares estimate.
//!
//! For `x(k+1) = A_k x(k) + B_k u(k)`, `y(k) = C_k x(k) + D_k u(k)` started from `x(0) = 0`, the
//! output is `y(k) = D_k u(k) + Σ_{i<k} h_{k,i} u(i)` with the generalized Markov parameters
//! `h_{k,i} = C_k A_{k-1} ⋯ A_{i+1} B_i`. They are what the TVERA realization needs, and they can
//! be read off an ensemble of forced runs from rest by one least-squares problem per step.
//!
//! In ltvkit the outputs are the full state (`y = x`, so `C_k = I`, `D_k = 0`), but the estimators
//! keep `D_k` as an unknown, as the classical methods do.

use nalgebra::{DMatrix, DMatrixView};
use rayon::prelude::*;

use crate::data::{DatasetView, TrajectoryView};
use crate::error::{Error, Result};

mod bidiagonal;
mod forced_columns;
mod lstsq;
mod svd;
mod truncated_svd;

pub(crate) use forced_columns::ForcedColumns;
pub(crate) use lstsq::StepRegression;
pub(crate) use svd::Svd;
pub(crate) use truncated_svd::TruncatedSvd;

/// Singular values below `RCOND · σ_max` count as zero in the least-squares and
/// pseudo-inverse solves: it keeps noisy or rank-deficient data (observer regressors with more
/// lags than the state needs) finite, and is far below any singular value of exact data.
pub const RCOND: f64 = 1e-10;

/// `h_{k,i}` for every output step `k = 0..=N` and lags `k - i = 1..=max_lag`, plus `D_k`.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovParameters {
    outputs: usize,
    inputs: usize,
    max_lag: usize,
    /// `rows[k] = [h_{k,k-1}, h_{k,k-2}, …, h_{k,k-max_lag}]` (`m x max_lag·r`); blocks with
    /// `i < 0` are zero.
    rows: Vec<DMatrix<f64>>,
    /// `D_k` (`m x r`) for `k = 0..N-1` (no input is recorded at the last output step).
    feedthrough: Vec<DMatrix<f64>>,
}

impl MarkovParameters {
    /// Validates the block shapes: `rows` has `N + 1` entries of `m x max_lag·r`, `feedthrough`
    /// `N` entries of `m x r`.
    pub fn new(
        outputs: usize,
        inputs: usize,
        max_lag: usize,
        rows: Vec<DMatrix<f64>>,
        feedthrough: Vec<DMatrix<f64>>,
    ) -> Result<Self> {
        if rows.len() != feedthrough.len() + 1 {
            return Err(Error::shape(
                "Markov parameter steps",
                format!(
                    "{} output steps (feedthrough steps + 1)",
                    feedthrough.len() + 1
                ),
                rows.len(),
            ));
        }
        for (k, row) in rows.iter().enumerate() {
            if row.shape() != (outputs, max_lag * inputs) {
                return Err(Error::shape(
                    format!("Markov parameters at step {k}"),
                    format!("{outputs} x {}", max_lag * inputs),
                    format!("{} x {}", row.nrows(), row.ncols()),
                ));
            }
        }
        for (k, d) in feedthrough.iter().enumerate() {
            if d.shape() != (outputs, inputs) {
                return Err(Error::shape(
                    format!("feedthrough D at step {k}"),
                    format!("{outputs} x {inputs}"),
                    format!("{} x {}", d.nrows(), d.ncols()),
                ));
            }
        }
        Ok(MarkovParameters {
            outputs,
            inputs,
            max_lag,
            rows,
            feedthrough,
        })
    }

    /// Number of outputs m.
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// Number of inputs r.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// The largest lag `k - i` stored.
    pub fn max_lag(&self) -> usize {
        self.max_lag
    }

    /// The data horizon N (output steps run `0..=N`).
    pub fn horizon(&self) -> usize {
        self.feedthrough.len()
    }

    /// `h_{k,i}` (`m x r`). Panics unless `i < k <= N` and `k - i <= max_lag`.
    pub fn get(&self, k: usize, i: usize) -> DMatrixView<'_, f64> {
        assert!(i < k && k - i <= self.max_lag, "h_({k},{i}) not stored");
        self.rows[k].columns((k - i - 1) * self.inputs, self.inputs)
    }

    /// `[h_{k,k-1}, …, h_{k,k-max_lag}]` (`m x max_lag·r`).
    pub fn row(&self, k: usize) -> &DMatrix<f64> {
        &self.rows[k]
    }

    /// `D_k` for `k < N`.
    pub fn feedthrough(&self, k: usize) -> &DMatrix<f64> {
        &self.feedthrough[k]
    }

    /// Direct estimate across the forced runs: at each step `k`, `y(k)` is regressed on the last
    /// inputs `u(k), u(k-1), …, u(k-window)` (those that exist). Exact for noise-free data when
    /// the window covers the whole past (`window >= N`) and the runs excite every regressor;
    /// with a shorter window the older inputs act as noise on the estimate — the classical
    /// method's known weakness. Lags beyond `max_lag` are estimated but not stored.
    pub fn direct(ensemble: &Ensemble<'_>, window: usize, max_lag: usize) -> Result<Self> {
        let (m, r, n) = (ensemble.outputs, ensemble.inputs, ensemble.horizon);
        let forced = &ensemble.forced;
        let runs = forced.len();
        let columns = &ForcedColumns::new(forced);
        let solved: Vec<DMatrix<f64>> = (0..=n)
            .into_par_iter()
            .map_init(
                || StepRegression::new(runs, (window + 1) * r, m),
                |ws, k| {
                    let first = if k < n { 0 } else { 1 };
                    let lags = first..=window.min(k);
                    let regressors = lags
                        .clone()
                        .flat_map(|j| (0..r).map(move |c| columns.input((k - j) * r + c)));
                    ws.fill(regressors, (0..m).map(|s| columns.state(k * m + s)));
                    let theta = ws.solve(k)?;
                    // theta rows: lag `first + slot`, input c.
                    let mut row = DMatrix::zeros(m, max_lag * r + r);
                    for (slot, j) in lags.enumerate() {
                        if j > max_lag {
                            break;
                        }
                        for c in 0..r {
                            for o in 0..m {
                                row[(o, j * r + c)] = theta[(slot * r + c, o)];
                            }
                        }
                    }
                    Ok(row)
                },
            )
            .collect::<Result<_>>()?;
        // Column block 0 of each solved row is D_k (lag 0); the rest are lags 1..=max_lag.
        let mut rows = Vec::with_capacity(n + 1);
        let mut feedthrough = Vec::with_capacity(n);
        for (k, full) in solved.into_iter().enumerate() {
            if k < n {
                feedthrough.push(full.columns(0, r).into_owned());
            }
            rows.push(full.columns(r, max_lag * r).into_owned());
        }
        MarkovParameters::new(m, r, max_lag, rows, feedthrough)
    }

    /// Largest `‖ĥ_{k,i} - h_{k,i}‖_F / ‖h_{k,i}‖_F` over the steps `k` in `steps` and lags
    /// `1..=lags` (with `i >= 0`): how far an estimate is from a reference.
    pub fn max_relative_error(
        &self,
        reference: &MarkovParameters,
        steps: std::ops::RangeInclusive<usize>,
        lags: usize,
    ) -> f64 {
        let mut worst: f64 = 0.0;
        for k in steps {
            for lag in 1..=lags.min(k) {
                let (a, b) = (self.get(k, k - lag), reference.get(k, k - lag));
                let scale = b.norm().max(f64::MIN_POSITIVE);
                worst = worst.max((a - b).norm() / scale);
            }
        }
        worst
    }
}

/// An ensemble split into its forced runs (from `x0 = 0`) and free responses (`u = 0`), all
/// with the same number of steps N. Outputs are the recorded states.
#[derive(Debug, Clone)]
pub struct Ensemble<'a> {
    pub forced: Vec<TrajectoryView<'a>>,
    pub free: Vec<TrajectoryView<'a>>,
    /// Number of steps N of every run.
    pub horizon: usize,
    /// Outputs m (the state dimension).
    pub outputs: usize,
    /// Inputs r.
    pub inputs: usize,
}

impl<'a> Ensemble<'a> {
    /// Splits the data; errors when there is no forced run, when the runs differ in length,
    /// when a run marked free has a nonzero input, or at a non-finite value.
    pub fn new(data: &DatasetView<'a>) -> Result<Self> {
        data.check_values()?;
        let horizon = match data.trajectories().first() {
            Some(t) => t.len(),
            None => {
                return Err(Error::insufficient(
                    "the ensemble has no trajectories",
                    1,
                    0,
                ))
            }
        };
        for (l, t) in data.trajectories().iter().enumerate() {
            if t.len() != horizon {
                return Err(Error::shape(
                    format!("ensemble trajectory {l} length"),
                    format!("{horizon} steps (as trajectory 0; ensemble runs share one window)"),
                    format!("{} steps", t.len()),
                ));
            }
            if t.is_free() {
                if let Some(k) = (0..t.len()).find(|&k| t.input(k).iter().any(|&v| v != 0.0)) {
                    return Err(Error::param(
                        format!("trajectory {l} free flag"),
                        format!(
                            "marks a free response but the input at step {k} is nonzero (free \
                             responses need u = 0)"
                        ),
                    ));
                }
            }
        }
        let ensemble = Ensemble {
            forced: data.forced().copied().collect(),
            free: data.free().copied().collect(),
            horizon,
            outputs: data.n_states(),
            inputs: data.n_inputs(),
        };
        if ensemble.forced.is_empty() {
            return Err(Error::insufficient(
                "the ensemble has no forced runs (trajectories with free = false)",
                1,
                0,
            ));
        }
        Ok(ensemble)
    }
}

/// A forced run starting farther from rest than this fraction of its RMS state is reported:
/// the estimators assume `x(0) = 0`, and a start of a few percent biases the Markov parameters
/// (measurement noise of a thousandth does not).
pub const REST_TOLERANCE: f64 = 0.05;

impl Ensemble<'_> {
    /// Doubts about the data that do not make the estimate impossible: forced runs that do not
    /// start from rest (farther than [`REST_TOLERANCE`] of their RMS state).
    pub fn warnings(&self) -> Vec<String> {
        let ratios: Vec<f64> = self
            .forced
            .iter()
            .map(|run| {
                let squared = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>();
                let start = squared(run.state(0)).sqrt();
                let n = run.len();
                let rms = ((1..=n).map(|k| squared(run.state(k))).sum::<f64>() / n as f64).sqrt();
                if rms > 0.0 {
                    start / rms
                } else if start > 0.0 {
                    f64::INFINITY
                } else {
                    0.0
                }
            })
            .collect();
        let off = ratios.iter().filter(|&&r| r > REST_TOLERANCE).count();
        if off == 0 {
            return Vec::new();
        }
        let worst = ratios.iter().copied().fold(0.0, f64::max);
        vec![format!(
            "{off} of {} forced runs do not start from rest: the largest |x(0)| is {:.1} % of \
             its run's RMS state; the Markov parameters assume forced runs from x(0) = 0, so \
             the realization is biased",
            self.forced.len(),
            100.0 * worst
        )]
    }
}

/// A deterministic test matrix with entries in [-0.5, 0.5), one per seed.
#[cfg(test)]
pub(crate) fn pseudo_random(rows: usize, cols: usize, seed: u64) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |i, j| {
        let h = ((i * 7 + j * 13) as u64)
            .wrapping_mul(2_654_435_761)
            .wrapping_add(seed * 97);
        (h % 1000) as f64 / 1000.0 - 0.5
    })
}

/// Moore–Penrose pseudo-inverse with the [`RCOND`] cut-off.
pub(crate) fn pinv(m: &DMatrix<f64>, step: usize) -> Result<DMatrix<f64>> {
    let svd = Svd::new(m, step)?;
    Ok(svd.pseudo_inverse(RCOND * svd.max()))
}
