//! Hyperparameter search: fit every grid point, score each fitted model by its trajectory
//! prediction loss on the validation set, keep the best.
//!
//! The grid is fitted by the method itself ([`Method::fit_grid`]: COSMIC solves every λ on one
//! set of statistics, LTVModels warm-starts along λ), so the paper's study and the command line
//! tune alike. The fit of the chosen point is returned as is (nothing is refitted), so
//! it is the one evaluated on test data. Results are kept in grid order and the choice is a
//! sequential scan, so the outcome does not depend on the number of threads.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{Error, Result};
use crate::identify::{Fit, Method};
use crate::metrics::{prediction_loss, PredictionLoss};

/// A logarithmic grid `10^start ..= 10^stop` with `points` values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogGrid {
    pub start: f64,
    pub stop: f64,
    pub points: usize,
}

/// The most points a grid may have: every point is a fit, and far fewer resolve a validation
/// loss curve (the default λ grids have 25 and 17).
pub const MAX_GRID_POINTS: usize = 10_000;

impl LogGrid {
    /// Checks finite bounds and 1 to [`MAX_GRID_POINTS`] points; `name` names the grid in errors.
    pub fn validate(&self, name: &str) -> Result<()> {
        if !(self.start.is_finite() && self.stop.is_finite()) {
            return Err(Error::param(
                name,
                format!(
                    "the log10 bounds must be finite, got start = {} and stop = {}",
                    self.start, self.stop
                ),
            ));
        }
        if self.points == 0 || self.points > MAX_GRID_POINTS {
            return Err(Error::param(
                format!("{name}.points"),
                format!(
                    "must be between 1 and the limit of {MAX_GRID_POINTS}, got {}",
                    self.points
                ),
            ));
        }
        Ok(())
    }

    pub fn values(&self) -> Vec<f64> {
        match self.points {
            0 => vec![],
            1 => vec![10f64.powf(self.start)],
            n => (0..n)
                .map(|i| {
                    10f64.powf(self.start + (self.stop - self.start) * i as f64 / (n - 1) as f64)
                })
                .collect(),
        }
    }
}

/// A fit and its loss on the validation set.
#[derive(Debug, Clone, PartialEq)]
pub struct Scored<D> {
    pub fit: Fit<D>,
    pub validation: PredictionLoss,
}

/// One evaluated grid point.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPoint<P, D> {
    pub params: P,
    /// The fit and its validation loss, or the error that stopped the fit or the scoring.
    pub outcome: Result<Scored<D>>,
}

impl<P, D> GridPoint<P, D> {
    /// Mean validation loss; +inf when the fit failed or the model diverged.
    pub fn loss(&self) -> f64 {
        match &self.outcome {
            Ok(scored) => scored.validation.mean,
            Err(_) => f64::INFINITY,
        }
    }
}

/// Every grid point (in grid order, for plots) and which one was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuned<P, D> {
    pub points: Vec<GridPoint<P, D>>,
    /// Index of the chosen point in `points`: the smallest mean validation loss, the first
    /// in grid order on ties.
    pub best: usize,
}

impl<P, D> Tuned<P, D> {
    fn chosen(&self) -> &Scored<D> {
        match &self.points[self.best].outcome {
            Ok(scored) => scored,
            Err(_) => unreachable!("the chosen point has a finite loss, hence a fit"),
        }
    }

    /// The chosen point's parameters.
    pub fn params(&self) -> &P {
        &self.points[self.best].params
    }

    /// The fit at the chosen point.
    pub fn fit(&self) -> &Fit<D> {
        &self.chosen().fit
    }

    /// The chosen point's validation loss.
    pub fn validation(&self) -> &PredictionLoss {
        &self.chosen().validation
    }

    /// The fit at the chosen point, moved out.
    pub fn into_fit(mut self) -> Fit<D> {
        match self.points.swap_remove(self.best).outcome {
            Ok(scored) => scored.fit,
            Err(_) => unreachable!("the chosen point has a finite loss, hence a fit"),
        }
    }
}

/// The points of `grid` around `base` ([`Method::grid`]) once [`Method::check_grid`] accepts it.
pub fn expand<M: Method>(base: &M::Params, grid: &M::Grid) -> Result<Vec<M::Params>> {
    M::check_grid(grid)?;
    Ok(M::grid(base, grid))
}

/// Fits `grid` on `train` with the method's own [`Method::fit_grid`], scores every model with
/// [`prediction_loss`] on `validation` (in parallel), and chooses the smallest mean loss.
/// Fails if the grid is empty or no point gives a finite loss; the error then names each
/// point's failure.
pub fn tune<M: Method>(
    grid: &[M::Params],
    train: &DatasetView,
    validation: &DatasetView,
) -> Result<Tuned<M::Params, M::Diagnostics>> {
    check_grid_size(grid.len())?;
    tune_fits(grid, M::fit_grid(grid, train), validation)
}

fn check_grid_size(points: usize) -> Result<()> {
    if points == 0 || points > MAX_GRID_POINTS {
        return Err(Error::param(
            "tuning grid",
            format!("has {points} points, needs between 1 and the limit of {MAX_GRID_POINTS}"),
        ));
    }
    Ok(())
}

/// [`tune`] on fits already made, one per grid point (e.g. every λ solved on one set of
/// statistics that were reduced from shards): scored on `validation`, the smallest mean loss
/// chosen (of losses tied to rounding, the first in grid order).
pub fn tune_fits<P: Clone + Send + Sync, D: Send>(
    grid: &[P],
    fits: Vec<Result<Fit<D>>>,
    validation: &DatasetView,
) -> Result<Tuned<P, D>> {
    check_grid_size(grid.len())?;
    if fits.len() != grid.len() {
        return Err(Error::shape("tuning fits", grid.len(), fits.len()));
    }
    let points: Vec<GridPoint<P, D>> = grid
        .par_iter()
        .zip(fits)
        .map(|(params, fit)| GridPoint {
            params: params.clone(),
            outcome: fit.and_then(|fit| {
                let validation = prediction_loss(&fit.model, validation)?;
                Ok(Scored { fit, validation })
            }),
        })
        .collect();
    match best_index(points.iter().map(GridPoint::loss)) {
        Some(best) => Ok(Tuned { points, best }),
        None => Err(Error::TuningFailed {
            reasons: points
                .iter()
                .map(|point| match &point.outcome {
                    Ok(scored) => format!(
                        "model diverged on {} of {} validation trajectories",
                        scored.validation.diverged,
                        scored.validation.per_trajectory.len()
                    ),
                    Err(e) => e.to_string(),
                })
                .collect(),
        }),
    }
}

/// Losses closer than this (relative) are a tie: rounding, as between the λ values beyond
/// which a method's fit no longer changes.
const TIE: f64 = 1e-12;

/// The index of the smallest finite loss; of tied losses, the first.
fn best_index(losses: impl Iterator<Item = f64>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, loss) in losses.enumerate() {
        let better = match best {
            None => loss.is_finite(),
            Some((_, b)) => loss < b - TIE * b.abs(),
        };
        if better {
            best = Some((i, loss));
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_loss_is_the_first_of_its_ties() {
        let near = 1.0 + 1e-15;
        assert_eq!(
            best_index([f64::NAN, 2.0, near, 1.0, 1.5].into_iter()),
            Some(2)
        );
        assert_eq!(
            best_index([2.0, near, 1.0, near - 2e-15].into_iter()),
            Some(1)
        );
        assert_eq!(best_index([2.0, 1.0, 1.0 - 1e-9].into_iter()), Some(2));
        assert_eq!(best_index([f64::INFINITY, f64::NAN].into_iter()), None);
        assert_eq!(best_index(std::iter::empty()), None);
    }
}
