//! COSMIC's identified `A(k)`, `B(k)` on the LTV plant with their ±2σ posterior bands, over the
//! true entries of the plant's linearization: how many of the true entries the bands hold.

use serde::Serialize;

use super::median;
use crate::baseline::{baseline, BaselineKind};
use crate::config::Config;
use crate::experiment::{generate, Split};
use crate::plant::{Plant, Scenario};
use ltvkit::error::Result;
use ltvkit::identify::{Cosmic, CosmicParams, Lambda, Method, Noise, Params};
use ltvkit::tune::{expand, tune};

/// One entry of `A(k)` or `B(k)` along the horizon.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EntryBand {
    /// `A11`, `A12`, ..., `B21`.
    pub name: String,
    pub estimate: Vec<f64>,
    /// The posterior standard deviation of the estimate.
    pub std: Vec<f64>,
    /// The linearization's entry.
    pub truth: Vec<f64>,
    /// Share of steps with `|estimate - truth| <= 2 std`.
    pub inside: f64,
    pub median_std: f64,
    /// The median of `|estimate - truth|`.
    pub median_error: f64,
}

/// The bands of every entry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bands {
    /// COSMIC's validation-tuned λ, as in the study.
    pub lambda: f64,
    /// The estimated noise variance `tr(Σ)/p`.
    pub noise_variance: f64,
    pub entries: Vec<EntryBand>,
    /// Share of all entries and steps inside their bands.
    pub inside: f64,
}

/// COSMIC tuned on the LTV plant's validation split as the study tunes it, refitted with its
/// uncertainty (noise covariance estimated, diagonal), against the linearization.
pub fn bands(config: &Config) -> Result<Bands> {
    let plant = Plant::new(Scenario::Ltv, &config.plant)?;
    let train = generate(config, Scenario::Ltv, Split::Train)?;
    let validation = generate(config, Scenario::Ltv, Split::Validation)?;
    let points = expand::<Cosmic>(&CosmicParams::default(), &config.tuning.cosmic())?;
    let tuned = tune::<Cosmic>(&points, &train.view(), &validation.view())?;
    let params = tuned.points[tuned.best].params.clone();
    let lambda = match params.lambda {
        Lambda::Scalar(l) => l,
        Lambda::PerStep(_) => f64::NAN,
    };
    let (fit, uncertainty) = params
        .check()?
        .fit_with_uncertainty(&train.view(), &Noise::default())?;
    let truth = baseline(&plant, BaselineKind::Linearization)?;
    let (n, p, q) = (
        fit.model.horizon().min(truth.horizon()),
        fit.model.n_states(),
        fit.model.n_inputs(),
    );
    let (model, u) = (&fit.model, &uncertainty);
    let mut entries = Vec::with_capacity(p * (p + q));
    for b in 0..p {
        for a in 0..p + q {
            // Column `a` of [A B]: A's for a < p, else B's column a - p.
            let entry = |k: usize| {
                if a < p {
                    (model.a(k)[(b, a)], u.a_std(k)[(b, a)], truth.a(k)[(b, a)])
                } else {
                    let j = a - p;
                    (model.b(k)[(b, j)], u.b_std(k)[(b, j)], truth.b(k)[(b, j)])
                }
            };
            let name = if a < p {
                format!("A{}{}", b + 1, a + 1)
            } else {
                format!("B{}{}", b + 1, a - p + 1)
            };
            let values: Vec<(f64, f64, f64)> = (0..n).map(entry).collect();
            let held = values
                .iter()
                .filter(|(e, s, t)| (e - t).abs() <= 2.0 * s)
                .count();
            let std: Vec<f64> = values.iter().map(|v| v.1).collect();
            let errors: Vec<f64> = values.iter().map(|(e, _, t)| (e - t).abs()).collect();
            entries.push(EntryBand {
                name,
                estimate: values.iter().map(|v| v.0).collect(),
                median_std: median(&std),
                std,
                truth: values.iter().map(|v| v.2).collect(),
                inside: held as f64 / n as f64,
                median_error: median(&errors),
            });
        }
    }
    let inside = entries.iter().map(|e| e.inside).sum::<f64>() / entries.len() as f64;
    Ok(Bands {
        lambda,
        noise_variance: uncertainty.noise_variance(),
        entries,
        inside,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the default LTV plant the bands hold at least 99 % of every true entry and 99.5 %
    /// overall (the docs quote 0.990-1.000 and 0.997), at the study's tuned λ.
    #[test]
    fn the_bands_hold_the_linearization_on_the_ltv_plant() {
        let config = Config::default();
        let bands = bands(&config).unwrap();
        assert_eq!(bands.entries.len(), 6);
        assert!(bands.lambda > 0.0 && bands.noise_variance > 0.0);
        for entry in &bands.entries {
            assert_eq!(entry.estimate.len(), 1000);
            assert!(entry.inside >= 0.99, "{}: {}", entry.name, entry.inside);
            assert!(entry.std.iter().all(|s| s.is_finite() && *s > 0.0));
        }
        assert!(bands.inside >= 0.995, "{}", bands.inside);
    }
}
