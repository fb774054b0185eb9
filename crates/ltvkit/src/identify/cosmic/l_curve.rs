//! λ without validation data: the corner of the L-curve.
//!
//! Each λ of a grid gives a fit with a data fidelity `F` and an unweighted variation
//! `V = Σ_k ‖C(k) - C(k-1)‖²` (unweighted: λ already shapes the solution). Along the grid the
//! points `(log10 F, log10 V)` trace an L; its corner, the point of largest curvature
//! `|F' V'' - V' F''| / (F'² + V'²)^{3/2}` (central differences along the grid), is where more
//! smoothing starts to cost fidelity without buying much smoothness. All λ are solved on one
//! set of statistics, in parallel.

use serde::Serialize;

use super::{sweep_with, Lambda};
use crate::error::{Error, Result};
use crate::identify::statistics::StepStatistics;
use crate::tune::LogGrid;

/// The default L-curve grid: logspace(-6, 6, 49), a quarter decade apart over the validation
/// tuning grid's range.
pub const L_CURVE_GRID: LogGrid = LogGrid {
    start: -6.0,
    stop: 6.0,
    points: 49,
};

/// An L-curve over a λ grid and its corner.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LCurve {
    pub lambda: Vec<f64>,
    /// The data fidelity `1/(2N) Σ_k Σ_l ‖C(k)ᵀ v - x'‖²` of each fit.
    pub fidelity: Vec<f64>,
    /// `Σ_k ‖C(k) - C(k-1)‖_F²` of each fit.
    pub variation: Vec<f64>,
    /// The curvature at each interior grid point (0 at both ends).
    pub curvature: Vec<f64>,
    /// The index of the largest curvature (the first on ties).
    pub corner: usize,
}

impl LCurve {
    /// The λ at the corner.
    pub fn corner_lambda(&self) -> f64 {
        self.lambda[self.corner]
    }
}

/// The L-curve of `grid` on `stats` (at least 3 points).
pub fn l_curve(stats: &StepStatistics, grid: &LogGrid) -> Result<LCurve> {
    grid.validate("l-curve grid")?;
    if grid.points < 3 {
        return Err(Error::param(
            "l-curve grid.points",
            format!("the curvature needs at least 3 points, got {}", grid.points),
        ));
    }
    let lambda = grid.values();
    let lambdas: Vec<Lambda> = lambda.iter().map(|&l| Lambda::Scalar(l)).collect();
    let terms = sweep_with(stats, &lambdas, 1.0, |_, fit| {
        let cost = fit.diagnostics.cost;
        (cost.fidelity, 2.0 * cost.regularizer)
    });
    let mut fidelity = Vec::with_capacity(lambda.len());
    let mut variation = Vec::with_capacity(lambda.len());
    for (point, terms) in terms.into_iter().enumerate() {
        let (f, v) = terms.map_err(|e| {
            Error::param(
                "l-curve grid",
                format!("the fit at lambda = {:e} failed: {e}", lambda[point]),
            )
        })?;
        fidelity.push(f);
        variation.push(v);
    }
    let curvature = curvature(&fidelity, &variation);
    let corner = curvature.iter().enumerate().fold(
        0,
        |best, (i, &c)| if c > curvature[best] { i } else { best },
    );
    Ok(LCurve {
        lambda,
        fidelity,
        variation,
        curvature,
        corner,
    })
}

/// The curvature of `(log10 fidelity, log10 variation)` at each interior point, by central
/// differences along the grid; values below the smallest positive double count as it.
pub fn curvature(fidelity: &[f64], variation: &[f64]) -> Vec<f64> {
    let log = |v: &f64| v.max(f64::MIN_POSITIVE).log10();
    let (f, v): (Vec<f64>, Vec<f64>) = (
        fidelity.iter().map(log).collect(),
        variation.iter().map(log).collect(),
    );
    let mut kappa = vec![0.0; f.len()];
    for j in 1..f.len().saturating_sub(1) {
        let (df, dv) = ((f[j + 1] - f[j - 1]) / 2.0, (v[j + 1] - v[j - 1]) / 2.0);
        let (ddf, ddv) = (
            f[j + 1] - 2.0 * f[j] + f[j - 1],
            v[j + 1] - 2.0 * v[j] + v[j - 1],
        );
        let speed = (df * df + dv * dv).powf(1.5);
        if speed > 0.0 {
            kappa[j] = (df * ddv - dv * ddf).abs() / speed;
        }
    }
    kappa
}
