//! Hyperparameter search: fit every grid point (in parallel), score each fitted model by its
//! trajectory prediction loss on the validation set, keep the best (DESIGN.md section 5).
//!
//! The fitted model of the chosen point is returned as is (nothing is refitted), so it is the one
//! evaluated on the test set. Results are collected in grid order and the choice is a sequential
//! scan, so the outcome does not depend on the number of threads.

use rayon::prelude::*;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::metrics::{prediction_loss, PredictionLoss};
use crate::model::LtvModel;

/// One evaluated grid point.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPoint<P> {
    pub params: P,
    /// Mean validation prediction loss; +inf when the fit failed or the model diverged.
    pub loss: f64,
    /// The full validation loss, or the message of the error that stopped the fit or scoring.
    pub outcome: std::result::Result<PredictionLoss, String>,
}

impl<P> GridPoint<P> {
    /// True when the point was fitted and scored (its loss may still be +inf if it diverged).
    pub fn succeeded(&self) -> bool {
        self.outcome.is_ok()
    }
}

/// Every grid point's loss (in grid order, for plots) and the chosen point with its model.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneResult<P> {
    pub points: Vec<GridPoint<P>>,
    /// Index of the chosen point in `points`.
    pub best: usize,
    /// The chosen point's parameters.
    pub params: P,
    /// The model fitted at the chosen point.
    pub model: LtvModel,
}

impl<P> TuneResult<P> {
    /// The chosen point's mean validation loss.
    pub fn best_loss(&self) -> f64 {
        self.points[self.best].loss
    }
}

/// Fits `fit(point)` for every point of `grid` in parallel, scores it with
/// [`prediction_loss`] on `validation`, and chooses the smallest mean loss (ties: the first in
/// grid order). Fails if the grid is empty or no point gives a finite loss; the error then names
/// each point's failure.
pub fn tune<P, F>(grid: &[P], fit: F, validation: &Dataset) -> Result<TuneResult<P>>
where
    P: Clone + Send + Sync,
    F: Fn(&P) -> Result<LtvModel> + Sync,
{
    if grid.is_empty() {
        return Err(Error::param("tuning grid", "has no points"));
    }
    let evaluated: Vec<(GridPoint<P>, Option<LtvModel>)> = grid
        .par_iter()
        .map(|params| {
            let scored = fit(params).and_then(|model| {
                let loss = prediction_loss(&model, validation)?;
                Ok((model, loss))
            });
            match scored {
                Ok((model, loss)) => (
                    GridPoint {
                        params: params.clone(),
                        loss: loss.mean,
                        outcome: Ok(loss),
                    },
                    Some(model),
                ),
                Err(err) => (
                    GridPoint {
                        params: params.clone(),
                        loss: f64::INFINITY,
                        outcome: Err(err.to_string()),
                    },
                    None,
                ),
            }
        })
        .collect();

    let mut best: Option<usize> = None;
    for (i, (point, _)) in evaluated.iter().enumerate() {
        let better = match best {
            None => point.loss.is_finite(),
            Some(b) => point.loss < evaluated[b].0.loss,
        };
        if better {
            best = Some(i);
        }
    }
    let Some(best) = best else {
        let reasons: Vec<String> = evaluated
            .iter()
            .enumerate()
            .map(|(i, (point, _))| match &point.outcome {
                Ok(loss) => format!(
                    "point {i}: model diverged on {} of {} validation trajectories",
                    loss.diverged,
                    loss.per_trajectory.len()
                ),
                Err(msg) => format!("point {i}: {msg}"),
            })
            .collect();
        return Err(Error::Numerical(format!(
            "tuning: none of the {} grid points gave a finite validation loss ({})",
            grid.len(),
            reasons.join("; ")
        )));
    };
    let mut points = Vec::with_capacity(evaluated.len());
    let mut model = None;
    for (i, (point, fitted)) in evaluated.into_iter().enumerate() {
        if i == best {
            model = fitted;
        }
        points.push(point);
    }
    Ok(TuneResult {
        params: points[best].params.clone(),
        model: model.expect("the chosen point has a finite loss, hence a fitted model"),
        points,
        best,
    })
}
