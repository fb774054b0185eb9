//! Identification methods. Each has a `*Params` struct whose `check()` validates the
//! hyperparameters, and implements [`Identifier`]: `fit(&Dataset) -> Result<LtvModel>`.

use std::fmt;
use std::str::FromStr;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::model::LtvModel;

pub mod cosmic;
pub mod lti;
pub mod markov;
pub mod tv;
pub mod tvera;
pub mod tvokid;

/// A method that turns trajectory data into an LTV model.
pub trait Identifier: Sync {
    /// The method's command-line name (`cosmic`, `tv`, ...).
    fn name(&self) -> &'static str;
    /// The hyperparameters in a short human form for reports, e.g. `lambda=1e-2`.
    fn hyperparameters(&self) -> String;
    /// Fits a model covering the data's horizon.
    fn fit(&self, data: &Dataset) -> Result<LtvModel>;
}

/// The data-driven methods, as named on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    Cosmic,
    Tv,
    Tvera,
    Tvokid,
    Lti,
}

impl Method {
    pub const ALL: [Method; 5] = [
        Method::Cosmic,
        Method::Tv,
        Method::Tvera,
        Method::Tvokid,
        Method::Lti,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Cosmic => "cosmic",
            Method::Tv => "tv",
            Method::Tvera => "tvera",
            Method::Tvokid => "tvokid",
            Method::Lti => "lti",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "method",
                    format!("unknown method `{s}` (expected cosmic, tv, tvera, tvokid or lti)"),
                )
            })
    }
}
