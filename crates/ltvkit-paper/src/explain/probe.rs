//! One plant variant probed the way the study probes it: COSMIC tuned on its training split,
//! the linearization and the time-invariant model, each scored on the test split and tracked
//! on the true plant under the requested control laws.

use serde::Serialize;

use crate::baseline::{baseline, BaselineKind};
use crate::config::Config;
use crate::experiment::{generate, Split};
use crate::plant::{Plant, Scenario};
use crate::study::ModelId;
use crate::tracking::track;
use ltvkit::control::TrackingLaw;
use ltvkit::error::Result;
use ltvkit::identify::{Cosmic, CosmicParams};
use ltvkit::metrics::prediction_loss;
use ltvkit::model::LtvModel;
use ltvkit::tune::{expand, tune};

/// The models every probe compares: the paper's three controllers.
pub const PROBED: [ModelId; 3] = [ModelId::Cosmic, ModelId::Linearization, ModelId::NominalLti];

/// One model on one plant variant; `None` where the fit failed or the rollout or loop diverged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Probe {
    pub model: ModelId,
    pub test_loss: Option<f64>,
    /// Mean tracking error under each law, in the order asked for.
    pub tracking_mean: Vec<(TrackingLaw, Option<f64>)>,
}

/// The [`PROBED`] models on `scenario` under `config` (its seed, splits and grids).
pub fn probe(config: &Config, scenario: Scenario, laws: &[TrackingLaw]) -> Result<Vec<Probe>> {
    let plant = Plant::new(scenario, &config.plant)?;
    let train = generate(config, scenario, Split::Train)?;
    let validation = generate(config, scenario, Split::Validation)?;
    let test = generate(config, scenario, Split::Test)?;
    let grid = config.tuning.cosmic();
    let cosmic = expand::<Cosmic>(&CosmicParams::default(), &grid)
        .and_then(|points| tune::<Cosmic>(&points, &train, &validation))
        .map(|tuned| tuned.fit().model.clone());
    PROBED
        .iter()
        .map(|&model| {
            let fitted: Result<LtvModel> = match model {
                ModelId::Cosmic => cosmic.clone(),
                ModelId::Linearization => baseline(&plant, BaselineKind::Linearization),
                _ => baseline(&plant, BaselineKind::NominalLti),
            };
            let Ok(fitted) = fitted else {
                return Ok(Probe {
                    model,
                    test_loss: None,
                    tracking_mean: laws.iter().map(|&law| (law, None)).collect(),
                });
            };
            let loss = prediction_loss(&fitted, &test)?.mean;
            let tracking_mean = laws
                .iter()
                .map(|&law| {
                    let mut control = config.control.clone();
                    control.law = law;
                    let mean = track(&plant, &fitted, &control, config.seed)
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
