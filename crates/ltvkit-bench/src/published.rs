//! The paper's published numbers (its Table 1 and Table 2) and its claims, checked against
//! studies of ours: what the report sets beside its own results.

use serde::Serialize;

use crate::plant::Scenario;
use crate::study::{ModelId, ModelKind, ModelResults, ScenarioResults, StudyResults};

/// Table 1 of the paper: test prediction loss (mean, std) per scenario and identified model;
/// the paper has no LTI least-squares or baseline columns.
pub fn prediction(scenario: Scenario, model: ModelId) -> Option<(f64, f64)> {
    use ModelId::*;
    use Scenario::*;
    let row = match scenario {
        Ltv => [
            (0.71, 0.52),
            (0.52, 0.37),
            (0.37, 0.21),
            (0.36, 0.18),
            (0.01, 0.01),
        ],
        Nl => [
            (1.15, 0.91),
            (1.07, 0.55),
            (0.32, 0.21),
            (0.32, 0.21),
            (0.35, 0.23),
        ],
        Nld => [
            (5.95, 2.21),
            (2.61, 0.90),
            (2.41, 1.04),
            (2.41, 1.16),
            (2.20, 0.94),
        ],
        InstReconfig => [
            (0.61, 0.41),
            (0.47, 0.33),
            (2.14, 1.13),
            (2.50, 1.51),
            (0.02, 0.01),
        ],
        Reconfig => [
            (0.65, 0.52),
            (0.31, 0.23),
            (1.41, 0.71),
            (1.36, 0.76),
            (0.01, 0.00),
        ],
    };
    let column = match model {
        Tvera => 0,
        Tvokid => 1,
        Tv => 2,
        CosmicSingle => 3,
        Cosmic => 4,
        Lti | Linearization | NominalLti => return None,
    };
    Some(row[column])
}

/// Table 2 of the paper: tracking error (mean, std, RMSE) per scenario for the COSMIC,
/// linearization and time-invariant controllers.
pub fn tracking(scenario: Scenario, model: ModelId) -> Option<(f64, f64, f64)> {
    use ModelId::*;
    use Scenario::*;
    let rows = match scenario {
        Ltv => [
            (0.1733, 0.0538, 0.0057),
            (0.1740, 0.0540, 0.0057),
            (0.1794, 0.0546, 0.0058),
        ],
        Nl => [
            (0.2569, 0.0674, 0.0074),
            (0.2593, 0.0673, 0.0074),
            (0.2625, 0.0674, 0.0074),
        ],
        Nld => [
            (0.3229, 0.0668, 0.0076),
            (0.3248, 0.0669, 0.0076),
            (0.3267, 0.0669, 0.0076),
        ],
        InstReconfig => [
            (0.1905, 0.0538, 0.0057),
            (0.1903, 0.0539, 0.0057),
            (13.9992, 3.4370, 0.3683),
        ],
        Reconfig => [
            (0.2442, 0.0528, 0.0058),
            (0.2423, 0.0529, 0.0058),
            (7.7488, 1.8094, 0.1957),
        ],
    };
    match model {
        Cosmic => Some(rows[0]),
        Linearization => Some(rows[1]),
        NominalLti => Some(rows[2]),
        _ => None,
    }
}

/// How close "close to the linearization" is: the COSMIC controller's mean tracking error
/// within this fraction of the linearization's (the paper's differ by at most 1.1 %).
pub const CLOSE: f64 = 0.05;

/// How much worse "far worse" is: the time-invariant controller's mean tracking error at
/// least this many times COSMIC's (the paper's: 73x and 32x).
pub const FAR_WORSE: f64 = 10.0;

/// One of the paper's claims and the studies in which it holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    pub claim: String,
    pub holds: usize,
    pub of: usize,
}

fn row(s: &ScenarioResults, model: ModelId) -> Option<&ModelResults> {
    s.models.iter().find(|m| m.model == model)
}

/// The mean test loss, if finite.
fn test_loss(s: &ScenarioResults, model: ModelId) -> Option<f64> {
    row(s, model)
        .and_then(|m| m.test_loss.as_ref().map(|l| l.mean))
        .filter(|v| v.is_finite())
}

/// The mean tracking error, +inf for a diverged loop; `None` without a controller.
fn tracking_mean(s: &ScenarioResults, model: ModelId) -> Option<f64> {
    row(s, model).and_then(|m| m.tracking.map(|t| t.mean))
}

/// The paper's four claims, each checked in every run (one run per seed).
pub fn claims(runs: &[StudyResults]) -> Vec<Claim> {
    let count = |holds: &dyn Fn(&StudyResults) -> bool| runs.iter().filter(|r| holds(r)).count();
    let smoothed = [ModelId::Cosmic, ModelId::CosmicSingle, ModelId::Tv];
    let classical = [ModelId::Tvera, ModelId::Tvokid];
    let min = |s: &ScenarioResults, models: &[ModelId]| {
        models
            .iter()
            .filter_map(|&m| test_loss(s, m))
            .fold(f64::INFINITY, f64::min)
    };
    let cosmic_best = |r: &StudyResults| {
        r.scenarios.iter().all(|s| {
            let identified: Vec<ModelId> = s
                .models
                .iter()
                .map(|m| m.model)
                .filter(|m| m.kind() == ModelKind::Identified)
                .collect();
            test_loss(s, ModelId::Cosmic).is_some_and(|c| c <= min(s, &identified))
        })
    };
    let classical_never_better = |r: &StudyResults| {
        r.scenarios
            .iter()
            .all(|s| min(s, &classical) >= min(s, &smoothed))
    };
    let cosmic_tracks_well = |r: &StudyResults| {
        r.scenarios.iter().all(|s| {
            match (
                tracking_mean(s, ModelId::Cosmic),
                tracking_mean(s, ModelId::Linearization),
                tracking_mean(s, ModelId::NominalLti),
            ) {
                (Some(c), Some(l), Some(t)) if c.is_finite() && l.is_finite() => {
                    (c - l).abs() <= CLOSE * l && c < t
                }
                _ => false,
            }
        })
    };
    let time_invariant_collapses = |r: &StudyResults| {
        r.scenarios
            .iter()
            .filter(|s| s.scenario.is_reconfiguring())
            .all(|s| {
                match (
                    tracking_mean(s, ModelId::Cosmic),
                    tracking_mean(s, ModelId::NominalLti),
                ) {
                    // A diverged time-invariant loop (+inf) is far worse.
                    (Some(c), Some(t)) if c.is_finite() => t >= FAR_WORSE * c,
                    _ => false,
                }
            })
    };
    let of = runs.len();
    let claim = |text: String, holds: usize| Claim {
        claim: text,
        holds,
        of,
    };
    vec![
        claim(
            "COSMIC has the lowest test loss of the identified models on every plant".into(),
            count(&cosmic_best),
        ),
        claim(
            "TVERA and TVERA/TVOKID have no lower test loss than the best of COSMIC, COSMIC \
             single trajectory and LTVModels on any plant"
                .into(),
            count(&classical_never_better),
        ),
        claim(
            format!(
                "COSMIC's LQR has a mean tracking error within {:.0} % of the linearization's and \
                 below the time-invariant model's on every plant",
                CLOSE * 100.0
            ),
            count(&cosmic_tracks_well),
        ),
        claim(
            format!(
                "The time-invariant LQR's mean tracking error is at least {FAR_WORSE}x COSMIC's on \
                 both reconfiguring plants"
            ),
            count(&time_invariant_collapses),
        ),
    ]
}
