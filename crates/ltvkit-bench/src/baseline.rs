//! The two model-based baselines of the paper, built from the plant rather than from data:
//! the linearization (L-LTV) and the nominal time-invariant model.

use std::fmt;
use std::str::FromStr;

use crate::plant::Plant;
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
