//! The study's results as plain data: everything the report writer needs for the tables, the
//! figures and the findings, and nothing it has to recompute.

use serde::Serialize;

use crate::config::Config;
use crate::plant::Scenario;
use ltvkit::metrics::{PredictionLoss, TrackingStats};

/// The whole study: one entry per scenario, in the order run.
#[derive(Debug, Clone, Serialize)]
pub struct StudyResults {
    /// The configuration the study ran with (written to the report).
    pub config: Config,
    /// `--quick` mode: small grids, fewer trajectories.
    pub quick: bool,
    pub scenarios: Vec<ScenarioResults>,
    /// Wall-clock seconds per stage, in order (not deterministic; never in table files).
    pub timings: Vec<StageTiming>,
}

#[derive(Debug, Clone, Serialize)]
pub struct StageTiming {
    pub stage: String,
    pub seconds: f64,
}

/// Everything measured on one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioResults {
    pub scenario: Scenario,
    /// One row per model, in table order (identified methods first, then the baselines).
    pub models: Vec<ModelResults>,
    /// Parameter schedules sampled at every step: t, m(t), C_s(t), C_d(t).
    pub schedule: Schedule,
    /// Frame-boundary instants (dashed lines in the response figures); empty without reconfiguration.
    pub reconfiguration_times: Vec<f64>,
    /// `‖C(k) - C(k-1)‖_F`, k = 1..N-1, of the linearization and of the tuned COSMIC model.
    pub variation_linearization: Vec<f64>,
    pub variation_cosmic: Vec<f64>,
    /// COSMIC's λ sweep: cost terms, validation loss and (when run) tracking RMSE per λ.
    pub cosmic_sweep: Vec<LambdaPoint>,
    /// Sample times of the closed-loop responses and the reference position r1.
    pub time: Vec<f64>,
    pub reference: Vec<f64>,
}

/// Parameter schedules of a scenario, one value per step k = 0..N-1.
#[derive(Debug, Clone, Serialize)]
pub struct Schedule {
    pub time: Vec<f64>,
    pub mass: Vec<f64>,
    pub spring: Vec<f64>,
    pub damping: Vec<f64>,
}

/// Which family a model belongs to: data-driven, or derived from the plant's equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    Identified,
    Baseline,
}

/// The models of the study, in table order; written as their keys (`cosmic`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelId {
    Cosmic,
    CosmicSingle,
    Tv,
    Tvera,
    Tvokid,
    Lti,
    Linearization,
    NominalLti,
}

impl ModelId {
    pub const ALL: [ModelId; 8] = [
        ModelId::Cosmic,
        ModelId::CosmicSingle,
        ModelId::Tv,
        ModelId::Tvera,
        ModelId::Tvokid,
        ModelId::Lti,
        ModelId::Linearization,
        ModelId::NominalLti,
    ];

    /// The short machine name: the method's command-line name, `cosmic-single` for COSMIC on
    /// one trajectory, `linearization` and `nominal-lti` for the baselines.
    pub fn key(self) -> &'static str {
        match self {
            ModelId::Cosmic => "cosmic",
            ModelId::CosmicSingle => "cosmic-single",
            ModelId::Tv => "tv",
            ModelId::Tvera => "tvera",
            ModelId::Tvokid => "tvokid",
            ModelId::Lti => "lti",
            ModelId::Linearization => "linearization",
            ModelId::NominalLti => "nominal-lti",
        }
    }

    /// The name in the tables (the paper's where it has one).
    pub fn name(self) -> &'static str {
        match self {
            ModelId::Cosmic => "COSMIC",
            ModelId::CosmicSingle => "COSMIC single trajectory",
            ModelId::Tv => "LTVModels",
            ModelId::Tvera => "TVERA",
            ModelId::Tvokid => "TVERA/TVOKID",
            ModelId::Lti => "LTI least squares",
            ModelId::Linearization => "Linearization",
            ModelId::NominalLti => "Time-invariant",
        }
    }

    pub fn kind(self) -> ModelKind {
        match self {
            ModelId::Linearization | ModelId::NominalLti => ModelKind::Baseline,
            _ => ModelKind::Identified,
        }
    }
}

/// One model on one scenario: how it was chosen, how it predicts, how its LQR tracks.
#[derive(Debug, Clone, Serialize)]
pub struct ModelResults {
    pub model: ModelId,
    /// The chosen hyperparameters in short form (`lambda=1e-2`), empty for baselines.
    pub hyperparameters: String,
    /// Which chosen value lies on an edge of its tuning grid (so the grid may be too narrow).
    pub grid_edge: Option<String>,
    /// Every tuning grid point: its hyperparameters and validation loss (+inf when the fit failed).
    pub tuning: Vec<GridPoint>,
    /// Test-split trajectory prediction loss; `None` when no model could be fitted.
    pub test_loss: Option<PredictionLoss>,
    /// Why the method has no model, when it has none.
    pub failure: Option<String>,
    /// Sorted relative absolute position residuals on the test split (the ECDF sample).
    pub residuals: Vec<f64>,
    /// Closed-loop tracking of the LQR designed on this model, on the true plant.
    pub tracking: Option<TrackingStats>,
    /// Closed-loop positions x1(k), k = 0..N, one vector per initial condition.
    pub responses: Vec<Vec<f64>>,
    /// Seconds spent tuning and fitting (not deterministic; report.md and run.json only).
    pub fit_seconds: f64,
}

/// One hyperparameter setting and its validation score.
#[derive(Debug, Clone, Serialize)]
pub struct GridPoint {
    pub hyperparameters: String,
    /// Mean validation prediction loss, +inf if the fit failed or diverged.
    pub validation_loss: f64,
    pub error: Option<String>,
}

/// COSMIC at one λ: the two cost terms and their sum, and how the model scores.
#[derive(Debug, Clone, Serialize)]
pub struct LambdaPoint {
    pub lambda: f64,
    /// `1/(2N) Σ_k Σ_l ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²`
    pub data_fidelity: f64,
    /// `1/2 Σ_k ‖C(k) - C(k-1)‖_F²` (without λ)
    pub regularizer: f64,
    /// `data_fidelity + λ · regularizer`
    pub total: f64,
    pub validation_loss: f64,
    /// Tracking RMSE of the LQR designed on this λ's model; `None` when not run.
    pub tracking_rmse: Option<f64>,
}
