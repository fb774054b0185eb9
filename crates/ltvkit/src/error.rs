//! The one error type of the library. Every message names what is at fault (trajectory, step,
//! field, parameter) so that a user can find it in their own data.

use thiserror::Error;

/// Result alias used throughout the library.
pub type Result<T> = std::result::Result<T, Error>;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// An array or matrix has the wrong dimensions.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    /// A NaN or infinite value where finite numbers are required.
    #[error("non-finite value in {what}")]
    NonFinite { what: String },
    /// The regressors of a least-squares problem do not span the space they must.
    #[error("rank-deficient data{}: the regressors span rank {rank}, {needed} needed", at_step(*.step))]
    RankDeficient {
        rank: usize,
        needed: usize,
        step: Option<usize>,
    },
    /// A hyperparameter or setting outside its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter { name: String, reason: String },
    /// Not enough trajectories, runs or steps for the method.
    #[error("insufficient data: {0}")]
    InsufficientData(String),
    /// An iterative solver hit its iteration cap.
    #[error(
        "not converged after {iterations} iterations (primal residual {primal:.3e}, dual residual {dual:.3e})"
    )]
    NotConverged {
        iterations: usize,
        primal: f64,
        dual: f64,
    },
    /// A numerical factorization failed (matrix not positive definite or singular).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// An invalid configuration.
    #[error("invalid configuration: {0}")]
    Config(String),
}

fn at_step(step: Option<usize>) -> String {
    step.map(|k| format!(" at step {k}")).unwrap_or_default()
}

impl Error {
    pub(crate) fn shape(
        what: impl Into<String>,
        expected: impl ToString,
        got: impl ToString,
    ) -> Self {
        Error::Shape {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }

    pub(crate) fn param(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            reason: reason.into(),
        }
    }
}
