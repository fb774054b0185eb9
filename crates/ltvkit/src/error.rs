//! The one error type of the library. Every message names what is at fault (trajectory, step,
//! field, parameter) so that a user can find it in their own data.

use rayon::prelude::*;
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
    /// Not enough trajectories, runs or steps: `needed` of what `what` describes, `got` given.
    #[error("insufficient data: {what}")]
    InsufficientData {
        what: String,
        needed: usize,
        got: usize,
    },
    /// An iterative solver hit its iteration cap.
    #[error(
        "not converged after {iterations} iterations (primal residual {primal:.3e}, dual residual {dual:.3e})"
    )]
    NotConverged {
        iterations: usize,
        primal: f64,
        dual: f64,
    },
    /// A matrix that must be positive definite is not: `what` names it, `block` is the step or
    /// block whose factorization failed.
    #[error("not positive definite: {what}")]
    NotPositiveDefinite { what: String, block: usize },
    /// A numerical computation failed in another way (e.g. an iteration that did not settle).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// An invalid configuration.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A method asked for what it does not do (e.g. a fit from per-step statistics of a
    /// method that needs the trajectories): `what` says what, and why where it helps.
    #[error("{method} {what}")]
    Unsupported { method: String, what: String },
    /// No point of a tuning grid gave a finite validation loss; one reason per point.
    #[error("tuning: none of the {} grid points gave a finite validation loss ({})", reasons.len(), numbered(reasons))]
    TuningFailed { reasons: Vec<String> },
}

fn numbered(reasons: &[String]) -> String {
    let parts: Vec<String> = reasons
        .iter()
        .enumerate()
        .map(|(i, r)| format!("point {i}: {r}"))
        .collect();
    parts.join("; ")
}

fn at_step(step: Option<usize>) -> String {
    step.map(|k| format!(" at step {k}")).unwrap_or_default()
}

impl Error {
    pub fn shape(what: impl Into<String>, expected: impl ToString, got: impl ToString) -> Self {
        Error::Shape {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }

    /// `InsufficientData`: `needed` of something, `got` given; `what` says what and why.
    pub fn insufficient(what: impl Into<String>, needed: usize, got: usize) -> Self {
        Error::InsufficientData {
            what: what.into(),
            needed,
            got,
        }
    }

    pub fn param(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            reason: reason.into(),
        }
    }
}

/// `InvalidParameter` naming `name` unless `value` is finite and > 0 (sample times, weights,
/// penalties, step sizes).
pub fn check_positive(name: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::param(
            name,
            format!("must be finite and > 0, got {value}"),
        ))
    }
}

/// Index of the first non-finite value. Scans in branch-free chunks (which vectorize: this runs
/// over whole datasets and models), large inputs in parallel blocks (the first failing block
/// wins, so the answer does not depend on the thread count), and looks for the index only in
/// the failing chunk.
pub(crate) fn first_non_finite(values: &[f64]) -> Option<usize> {
    const PARALLEL_BLOCK: usize = 1 << 15;
    if values.len() < 2 * PARALLEL_BLOCK {
        return first_non_finite_serial(values);
    }
    let block = values
        .par_chunks(PARALLEL_BLOCK)
        .position_first(|b| first_non_finite_serial(b).is_some())?;
    let start = block * PARALLEL_BLOCK;
    first_non_finite_serial(&values[start..]).map(|i| start + i)
}

fn first_non_finite_serial(values: &[f64]) -> Option<usize> {
    const CHUNK: usize = 64;
    values
        .chunks(CHUNK)
        .position(|c| !c.iter().fold(true, |ok, v| ok & v.is_finite()))
        .map(|chunk| {
            let start = chunk * CHUNK;
            start
                + values[start..]
                    .iter()
                    .position(|v| !v.is_finite())
                    .unwrap_or(0)
        })
}

#[cfg(test)]
mod tests {
    use super::first_non_finite;

    #[test]
    fn first_non_finite_finds_the_first_bad_value_in_any_chunk() {
        assert_eq!(first_non_finite(&[]), None);
        for len in [1, 63, 64, 65, 200, 65_536, 200_000] {
            let mut v = vec![1.0; len];
            assert_eq!(first_non_finite(&v), None);
            for bad in [0, len / 2, len - 1] {
                for value in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    v[bad] = value;
                    assert_eq!(first_non_finite(&v), Some(bad), "len {len}, at {bad}");
                    if bad + 1 < len {
                        v[len - 1] = f64::NAN;
                        assert_eq!(first_non_finite(&v), Some(bad));
                        v[len - 1] = 1.0;
                    }
                    v[bad] = 1.0;
                }
            }
        }
    }
}
