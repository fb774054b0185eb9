//! The two model-based baselines of the paper, built from the plant rather than from data:
//! the linearization (L-LTV) and the nominal time-invariant model.

use std::fmt;
use std::str::FromStr;

use crate::plant::Plant;
use ltvkit::data::Dataset;
use ltvkit::error::{Error, Result};
use ltvkit::model::LtvModel;

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BaselineKind {
    /// Linear part with the parameters frozen at each `t_k`, zero-order hold ("Linearization").
    Linearization,
    /// Nominal constant parameters at every step ("Time-invariant").
    NominalLti,
}

impl BaselineKind {
    pub const ALL: [BaselineKind; 2] = [BaselineKind::Linearization, BaselineKind::NominalLti];

    pub fn name(self) -> &'static str {
        match self {
            BaselineKind::Linearization => "linearization",
            BaselineKind::NominalLti => "nominal-lti",
        }
    }

    /// The name used in the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            BaselineKind::Linearization => "Linearization",
            BaselineKind::NominalLti => "Time-invariant",
        }
    }
}

impl fmt::Display for BaselineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for BaselineKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        BaselineKind::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "baseline",
                    format!("unknown baseline `{s}` (expected linearization or nominal-lti)"),
                )
            })
    }
}

/// The baseline model of `plant` over its horizon.
pub fn baseline(plant: &Plant, kind: BaselineKind) -> Result<LtvModel> {
    match kind {
        BaselineKind::Linearization => plant.linearization(),
        BaselineKind::NominalLti => plant.nominal_lti(),
    }
}

/// A baseline over the steps of a dataset, so that it can be compared with the models fitted on
/// those data. It ignores the data's values and only checks that the data are of this plant
/// (2 states, 1 input, same dt, start on a sample instant inside the horizon).
#[derive(Debug, Clone)]
pub struct Baseline {
    plant: Plant,
    kind: BaselineKind,
}

impl Baseline {
    pub fn new(plant: Plant, kind: BaselineKind) -> Self {
        Baseline { plant, kind }
    }

    pub fn kind(&self) -> BaselineKind {
        self.kind
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }
}

impl Baseline {
    /// The baseline model over the data's steps `k0 .. k0 + horizon`, `k0 = t0 / dt`.
    pub fn fit(&self, data: &Dataset) -> Result<LtvModel> {
        if data.n_states() != 2 || data.n_inputs() != 1 {
            return Err(Error::shape(
                "baseline data (states, inputs)",
                "(2, 1) as the spring-mass-damper plant",
                format!("({}, {})", data.n_states(), data.n_inputs()),
            ));
        }
        let dt = self.plant.dt();
        if (data.dt() - dt).abs() > 1e-12 * dt {
            return Err(Error::param(
                "dt",
                format!(
                    "data sample time {} s differs from the plant's {dt} s",
                    data.dt()
                ),
            ));
        }
        let offset = data.t0() / dt;
        let k0 = offset.round();
        if !(k0 >= 0.0 && (offset - k0).abs() <= 1e-9 * k0.max(1.0)) {
            return Err(Error::param(
                "t0",
                format!(
                    "data start {} s is not a sample instant of the plant",
                    data.t0()
                ),
            ));
        }
        let k0 = k0 as usize;
        let end = k0 + data.horizon();
        if end > self.plant.steps() {
            return Err(Error::insufficient(
                format!(
                    "data cover steps {k0}..{end} but the plant horizon has {} steps",
                    self.plant.steps()
                ),
                end,
                self.plant.steps(),
            ));
        }
        let full = baseline(&self.plant, self.kind)?;
        full.steps(k0..end)?.with_dt(dt)
    }
}
