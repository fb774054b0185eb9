//! One plant variant probed the way the study probes it: COSMIC tuned on its training split,
//! the linearization and the time-invariant model, each scored on the test split and tracked
//! on the true plant under the requested control laws.

use serde::Serialize;

use crate::baseline::{baseline, BaselineKind};
use crate::config::Config;
use crate::experiment::{generate_on, Split};
use crate::plant::Plant;
use crate::study::ModelId;
use crate::tracking::track;
use ltvkit::control::TrackingLaw;
use ltvkit::error::Result;
use ltvkit::identify::{Cosmic, CosmicParams};
use ltvkit::metrics::prediction_loss;
use ltvkit::model::LtvModel;
use ltvkit::tune::{expand, tune};

/// One model on one plant variant; `None` where the fit failed or the rollout or loop diverged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Probe {
    pub model: ModelId,
    pub test_loss: Option<f64>,
    /// Mean tracking error under each law, in the order asked for.
    pub tracking_mean: Vec<(TrackingLaw, Option<f64>)>,
}

impl Probe {
    /// The mean tracking error under `law`, if it was run and did not diverge.
    pub fn tracking(&self, law: TrackingLaw) -> Option<f64> {
        self.tracking_mean
            .iter()
            .find(|(l, _)| *l == law)
            .and_then(|(_, mean)| *mean)
    }
}

/// The probe of `model` among `probes`.
pub fn find(probes: &[Probe], model: ModelId) -> Option<&Probe> {
    probes.iter().find(|p| p.model == model)
}

/// The mean tracking error of `model` under `law` among `probes`; `None` if it failed or
/// diverged.
pub fn tracking(probes: &[Probe], model: ModelId, law: TrackingLaw) -> Option<f64> {
    find(probes, model)?.tracking(law)
}

/// The time-invariant controller's mean error over COSMIC's under `law`: +inf when the
/// time-invariant loop diverged and COSMIC's did not, `None` when COSMIC's has no value.
pub fn collapse_ratio(probes: &[Probe], law: TrackingLaw) -> Option<f64> {
    let cosmic = tracking(probes, ModelId::Cosmic, law)?;
    Some(tracking(probes, ModelId::NominalLti, law).map_or(f64::INFINITY, |ti| ti / cosmic))
}

/// The paper's three controllers' models (COSMIC, the linearization, the time-invariant model)
/// on `plant`, built from `config.plant`, under `config` (its seed, splits and grids).
pub fn probe(config: &Config, plant: &Plant, laws: &[TrackingLaw]) -> Result<Vec<Probe>> {
    let split = |split| generate_on(plant, config, split, config.seed, None, None);
    let (train, validation, test) = (
        split(Split::Train)?,
        split(Split::Validation)?,
        split(Split::Test)?,
    );
    let grid = config.tuning.cosmic();
    let cosmic = expand::<Cosmic>(&CosmicParams::default(), &grid)
        .and_then(|points| tune::<Cosmic>(&points, &train.view(), &validation.view()))
        .map(|tuned| tuned.fit().model.clone());
    let models: [(ModelId, Result<LtvModel>); 3] = [
        (ModelId::Cosmic, cosmic),
        (
            ModelId::Linearization,
            baseline(plant, BaselineKind::Linearization),
        ),
        (
            ModelId::NominalLti,
            baseline(plant, BaselineKind::NominalLti),
        ),
    ];
    models
        .into_iter()
        .map(|(model, fitted)| {
            let Ok(fitted) = fitted else {
                return Ok(Probe {
                    model,
                    test_loss: None,
                    tracking_mean: laws.iter().map(|&law| (law, None)).collect(),
                });
            };
            let loss = prediction_loss(&fitted, &test.view())?.mean;
            let tracking_mean = laws
                .iter()
                .map(|&law| {
                    let mut control = config.control.clone();
                    control.law = law;
                    let mean = track(plant, &fitted, &control, config.seed)
                        .ok()
                        .map(|t| t.stats.mean)
                        .filter(|m| m.is_finite());
                    (law, mean)
                })
                .collect();
            Ok(Probe {
                model,
                test_loss: Some(loss).filter(|l| l.is_finite()),
                tracking_mean,
            })
        })
        .collect()
}
