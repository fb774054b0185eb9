//! Residual diagnostics of any model on any dataset: are the one-step-ahead residuals white,
//! and uncorrelated with the inputs?
//!
//! The residuals are `e_l(k) = x_l(k+1) - A(k) x_l(k) - B(k) u_l(k)`. Per state `i`, the
//! normalized autocorrelation is `r_i(τ) = R_i(τ) / R_i(0)` with
//! `R_i(τ) = 1/M Σ_l Σ_k e_{l,i}(k) e_{l,i}(k+τ)` (lags within each trajectory, pooled over
//! trajectories, `M` the number of residuals), and the cross-correlation with input `j` at lag
//! `τ >= 0` (the input `τ` steps before) is `R_eu(τ) / sqrt(R_i(0) R_uu,j(0))`. A model that has
//! captured the dynamics leaves white residuals: under that hypothesis each correlation at a
//! nonzero lag is about normal with variance `1/M`, so the figure shows the 99 % band
//! `±2.58/sqrt(M)` (as the sid toolbox's `residual` does). A verdict from all those
//! correlations at once would fail white residuals more often than not (50 lags at 99 % each),
//! so the verdicts are portmanteau tests: per state the Box–Pierce statistic
//! `Q_i = M Σ_{τ=1}^{L} r_i(τ)²`, about χ² with `L` degrees of freedom, and per state and
//! input `M Σ_{τ=0}^{L} r_ij(τ)²`, about χ² with `L + 1`; each passes below its 99 % quantile.

use serde::Serialize;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::model::LtvModel;

/// The 99 % two-sided normal quantile of the figure's band.
pub const BAND_Z: f64 = 2.58;

/// The residual test of a model on a dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResidualTest {
    /// The largest lag tested.
    pub max_lag: usize,
    /// The number of residuals `M` (samples over all trajectories).
    pub samples: usize,
    /// `±2.58/sqrt(M)`.
    pub band: f64,
    /// `autocorrelation[i][τ]` for state `i` and `τ = 0..=max_lag` (`[i][0] = 1`).
    pub autocorrelation: Vec<Vec<f64>>,
    /// `cross_correlation[i][j][τ]` for state `i`, input `j`, `τ = 0..=max_lag`.
    pub cross_correlation: Vec<Vec<Vec<f64>>>,
    /// The root-mean-square residual of each state.
    pub rms: Vec<f64>,
    /// `Q_i = M Σ_{τ=1}^{L} r_i(τ)²` per state.
    pub whiteness_statistic: Vec<f64>,
    /// The 99 % quantile of χ² with `max_lag` degrees of freedom.
    pub whiteness_threshold: f64,
    /// `M Σ_{τ=0}^{L} r_ij(τ)²` per state and input.
    pub independence_statistic: Vec<Vec<f64>>,
    /// The 99 % quantile of χ² with `max_lag + 1` degrees of freedom.
    pub independence_threshold: f64,
    /// Every state's whiteness statistic lies below its threshold.
    pub white: bool,
    /// Every independence statistic lies below its threshold.
    pub independent: bool,
}

/// The 99 % quantile of χ² with `k` degrees of freedom by the Wilson–Hilferty cube
/// approximation (0.8 % low at `k = 1`, within 0.25 % from `k = 2` on).
pub fn chi_square_99(k: usize) -> f64 {
    let k = k as f64;
    let z = 2.326_347_874;
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

/// The default largest lag: `min(25, N_min / 5)` for the shortest trajectory's `N_min` steps.
pub fn default_max_lag(data: &Dataset) -> usize {
    (shortest(data) / 5).min(25)
}

/// The steps of the shortest trajectory.
fn shortest(data: &Dataset) -> usize {
    data.trajectories()
        .iter()
        .map(|t| t.len())
        .min()
        .unwrap_or(0)
}

/// `out = x(k+1) - A(k) x(k) - B(k) u(k)` for one sample (`y` is `x(k+1)`), without allocating.
pub(crate) fn one_step_residual(
    model: &LtvModel,
    k: usize,
    (x, u, y): (&[f64], &[f64], &[f64]),
    out: &mut [f64],
) {
    let (p, q) = (model.n_states(), model.n_inputs());
    let (a, b) = (model.a_slice(k), model.b_slice(k));
    for (i, e) in out.iter_mut().enumerate().take(p) {
        let ax: f64 = (0..p).map(|j| a[i + j * p] * x[j]).sum();
        let bu: f64 = (0..q).map(|j| b[i + j * p] * u[j]).sum();
        *e = y[i] - ax - bu;
    }
}

/// The residuals as series: `[i][l]` is state `i`'s along trajectory `l`.
fn residual_series(model: &LtvModel, data: &Dataset) -> Vec<Vec<Vec<f64>>> {
    let (p, q) = (model.n_states(), model.n_inputs());
    let mut series = vec![Vec::with_capacity(data.len()); p];
    let mut e = vec![0.0; p];
    for t in data.trajectories() {
        let (xs, us) = (t.x().as_slice(), t.u().as_slice());
        let mut per_state: Vec<Vec<f64>> = vec![Vec::with_capacity(t.len()); p];
        for k in 0..t.len() {
            let sample = (
                &xs[k * p..(k + 1) * p],
                &us[k * q..(k + 1) * q],
                &xs[(k + 1) * p..(k + 2) * p],
            );
            one_step_residual(model, k, sample, &mut e);
            for (s, &v) in per_state.iter_mut().zip(&e) {
                s.push(v);
            }
        }
        for (all, one) in series.iter_mut().zip(per_state) {
            all.push(one);
        }
    }
    series
}

/// The whiteness and independence test of `model`'s residuals on `data` up to lag `max_lag`
/// (default [`default_max_lag`]).
pub fn residual_test(
    model: &LtvModel,
    data: &Dataset,
    max_lag: Option<usize>,
) -> Result<ResidualTest> {
    check_shapes(model, data)?;
    let shortest = shortest(data);
    let max_lag = max_lag.unwrap_or_else(|| default_max_lag(data));
    if max_lag == 0 || max_lag >= shortest {
        return Err(Error::param(
            "max lag",
            format!(
                "must be between 1 and the shortest trajectory's {shortest} steps less one, \
                 got {max_lag}"
            ),
        ));
    }
    let samples: usize = data.trajectories().iter().map(|t| t.len()).sum();
    let m = samples as f64;
    let errors = residual_series(model, data);
    // `inputs[j][l]`: input `j` along trajectory `l`.
    let inputs: Vec<Vec<Vec<f64>>> = (0..model.n_inputs())
        .map(|j| {
            data.trajectories()
                .iter()
                .map(|t| t.u().row(j).iter().copied().collect())
                .collect()
        })
        .collect();
    // R(τ) = 1/M Σ_l Σ_k a_l(k) b_l(k - τ).
    let lagged = |a: &[Vec<f64>], b: &[Vec<f64>], tau: usize| {
        let sum: f64 = a
            .iter()
            .zip(b)
            .map(|(a, b)| (tau..a.len()).map(|k| a[k] * b[k - tau]).sum::<f64>())
            .sum();
        sum / m
    };
    let p = model.n_states();
    let mut autocorrelation: Vec<Vec<f64>> = Vec::with_capacity(p);
    let mut cross_correlation: Vec<Vec<Vec<f64>>> = Vec::with_capacity(p);
    let mut rms = Vec::with_capacity(p);
    for (i, e) in errors.iter().enumerate() {
        let r0 = lagged(e, e, 0);
        if !(r0 > 0.0 && r0.is_finite()) {
            return Err(Error::param(
                "residuals",
                format!("state {i} has no residual variance ({r0:e}): the model fits it exactly"),
            ));
        }
        rms.push(r0.sqrt());
        autocorrelation.push((0..=max_lag).map(|tau| lagged(e, e, tau) / r0).collect());
        cross_correlation.push(
            inputs
                .iter()
                .map(|u| {
                    let norm = (r0 * lagged(u, u, 0)).sqrt();
                    (0..=max_lag)
                        .map(|tau| {
                            if norm > 0.0 {
                                lagged(e, u, tau) / norm
                            } else {
                                0.0
                            }
                        })
                        .collect()
                })
                .collect(),
        );
    }
    let band = BAND_Z / m.sqrt();
    let portmanteau = |r: &[f64]| m * r.iter().map(|v| v * v).sum::<f64>();
    let whiteness_statistic: Vec<f64> = autocorrelation
        .iter()
        .map(|r| portmanteau(&r[1..]))
        .collect();
    let independence_statistic: Vec<Vec<f64>> = cross_correlation
        .iter()
        .map(|per_input| per_input.iter().map(|r| portmanteau(r)).collect())
        .collect();
    let (whiteness_threshold, independence_threshold) =
        (chi_square_99(max_lag), chi_square_99(max_lag + 1));
    let white = whiteness_statistic.iter().all(|&q| q < whiteness_threshold);
    let independent = independence_statistic
        .iter()
        .flatten()
        .all(|&q| q < independence_threshold);
    Ok(ResidualTest {
        max_lag,
        samples,
        band,
        autocorrelation,
        cross_correlation,
        rms,
        whiteness_statistic,
        whiteness_threshold,
        independence_statistic,
        independence_threshold,
        white,
        independent,
    })
}

fn check_shapes(model: &LtvModel, data: &Dataset) -> Result<()> {
    if (model.n_states(), model.n_inputs()) != (data.n_states(), data.n_inputs()) {
        return Err(Error::shape(
            "model for the residuals (states, inputs)",
            format!("({}, {}) as the data", data.n_states(), data.n_inputs()),
            format!("({}, {})", model.n_states(), model.n_inputs()),
        ));
    }
    if model.horizon() < data.horizon() {
        return Err(Error::shape(
            "model horizon for the residuals",
            format!("at least the data's {} steps", data.horizon()),
            model.horizon(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::chi_square_99;

    /// Against the tabulated 99 % quantiles of χ².
    #[test]
    fn chi_square_quantiles_match_the_table() {
        for (k, table) in [
            (1, 6.635),
            (2, 9.210),
            (5, 15.086),
            (10, 23.209),
            (25, 44.314),
            (26, 45.642),
        ] {
            let q = chi_square_99(k);
            let tolerance = if k == 1 { 0.008 } else { 0.0025 };
            assert!(
                (q - table).abs() < tolerance * table,
                "k = {k}: {q} vs {table}"
            );
        }
    }
}
