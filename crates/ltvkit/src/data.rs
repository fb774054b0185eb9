//! Trajectory data: the input of every identification method.
//!
//! States are stored column-wise (`p x (N+1)`, column `k` is `x(k)`) and inputs likewise
//! (`q x N`), so that a time step is one contiguous column.

use nalgebra::{DMatrix, DVectorView};

use crate::error::{Error, Result};

/// One recorded run: `N + 1` state samples and the `N` inputs held between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// States, `p x (N+1)`.
    pub x: DMatrix<f64>,
    /// Inputs, `q x N`.
    pub u: DMatrix<f64>,
    /// A free-response run (u = 0 from a random initial state), as used by TVERA ensembles.
    pub free: bool,
}

impl Trajectory {
    /// A forced run; checks the shapes and finiteness.
    pub fn new(x: DMatrix<f64>, u: DMatrix<f64>) -> Result<Self> {
        let t = Trajectory { x, u, free: false };
        t.validate(0)?;
        Ok(t)
    }

    /// Marks this run as a free response (or not).
    pub fn with_free(mut self, free: bool) -> Self {
        self.free = free;
        self
    }

    /// Number of steps N (inputs); the states have N + 1 samples.
    pub fn len(&self) -> usize {
        self.u.ncols()
    }

    /// True when the trajectory has no steps.
    pub fn is_empty(&self) -> bool {
        self.u.ncols() == 0
    }

    pub fn n_states(&self) -> usize {
        self.x.nrows()
    }

    pub fn n_inputs(&self) -> usize {
        self.u.nrows()
    }

    /// State `x(k)`.
    pub fn state(&self, k: usize) -> DVectorView<'_, f64> {
        self.x.column(k)
    }

    /// Input `u(k)`.
    pub fn input(&self, k: usize) -> DVectorView<'_, f64> {
        self.u.column(k)
    }

    /// Checks shapes and finiteness; `index` names the trajectory in messages.
    fn validate(&self, index: usize) -> Result<()> {
        let n = self.u.ncols();
        if n == 0 {
            return Err(Error::InsufficientData(format!(
                "trajectory {index} has no steps (at least one input and two states needed)"
            )));
        }
        if self.x.ncols() != n + 1 {
            return Err(Error::shape(
                format!("trajectory {index} states"),
                format!("{} samples (inputs + 1)", n + 1),
                format!("{} samples", self.x.ncols()),
            ));
        }
        if self.x.nrows() == 0 {
            return Err(Error::shape(
                format!("trajectory {index} states"),
                "at least one state",
                "0",
            ));
        }
        check_finite(&self.x, index, "x")?;
        check_finite(&self.u, index, "u")
    }
}

fn check_finite(m: &DMatrix<f64>, index: usize, name: &str) -> Result<()> {
    for (k, col) in m.column_iter().enumerate() {
        if let Some(i) = col.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("trajectory {index}, step {k}, {name}{}", i + 1),
            });
        }
    }
    Ok(())
}

/// L trajectories with a shared sample time and start time. Lengths may differ; all start at
/// `t0`, so step `k` means time `t0 + k dt` in every trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub trajectories: Vec<Trajectory>,
    pub dt: f64,
    pub t0: f64,
}

impl Dataset {
    /// Validates: at least one trajectory, `dt > 0`, equal state and input dimensions, shapes,
    /// finiteness.
    pub fn new(trajectories: Vec<Trajectory>, dt: f64, t0: f64) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::param(
                "dt",
                format!("must be finite and > 0, got {dt}"),
            ));
        }
        if !t0.is_finite() {
            return Err(Error::param("t0", format!("must be finite, got {t0}")));
        }
        let first = trajectories
            .first()
            .ok_or_else(|| Error::InsufficientData("dataset has no trajectories".into()))?;
        let (p, q) = (first.n_states(), first.n_inputs());
        for (l, t) in trajectories.iter().enumerate() {
            if t.n_states() != p {
                return Err(Error::shape(
                    format!("trajectory {l} states"),
                    format!("{p} states (as trajectory 0)"),
                    t.n_states(),
                ));
            }
            if t.n_inputs() != q {
                return Err(Error::shape(
                    format!("trajectory {l} inputs"),
                    format!("{q} inputs (as trajectory 0)"),
                    t.n_inputs(),
                ));
            }
            t.validate(l)?;
        }
        Ok(Dataset {
            trajectories,
            dt,
            t0,
        })
    }

    pub fn len(&self) -> usize {
        self.trajectories.len()
    }

    pub fn is_empty(&self) -> bool {
        self.trajectories.is_empty()
    }

    /// State dimension p (0 for a dataset built by hand without trajectories).
    pub fn n_states(&self) -> usize {
        self.trajectories.first().map_or(0, Trajectory::n_states)
    }

    /// Input dimension q (0 for a dataset built by hand without trajectories).
    pub fn n_inputs(&self) -> usize {
        self.trajectories.first().map_or(0, Trajectory::n_inputs)
    }

    /// The longest trajectory's number of steps: the horizon a model fitted on this data covers.
    pub fn horizon(&self) -> usize {
        self.trajectories
            .iter()
            .map(Trajectory::len)
            .max()
            .unwrap_or(0)
    }

    /// True when every trajectory has the same number of steps.
    pub fn is_uniform(&self) -> bool {
        self.trajectories.iter().all(|t| t.len() == self.horizon())
    }

    /// The forced runs only (free responses removed), keeping dt and t0.
    pub fn forced(&self) -> Vec<&Trajectory> {
        self.trajectories.iter().filter(|t| !t.free).collect()
    }

    /// The free-response runs only.
    pub fn free(&self) -> Vec<&Trajectory> {
        self.trajectories.iter().filter(|t| t.free).collect()
    }

    /// A dataset of the first `count` trajectories (e.g. the single-trajectory methods).
    pub fn take(&self, count: usize) -> Result<Dataset> {
        Dataset::new(
            self.trajectories.iter().take(count).cloned().collect(),
            self.dt,
            self.t0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj(p: usize, q: usize, n: usize) -> Trajectory {
        Trajectory::new(DMatrix::zeros(p, n + 1), DMatrix::zeros(q, n)).unwrap()
    }

    #[test]
    fn rejects_wrong_state_count() {
        let err = Trajectory::new(DMatrix::zeros(2, 5), DMatrix::zeros(1, 5)).unwrap_err();
        assert!(err.to_string().contains("trajectory 0 states"), "{err}");
    }

    #[test]
    fn names_trajectory_step_and_field_of_a_nan() {
        let mut bad = traj(2, 1, 4);
        bad.x[(1, 3)] = f64::NAN;
        let err = Dataset::new(vec![traj(2, 1, 4), bad], 0.1, 0.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "non-finite value in trajectory 1, step 3, x2"
        );
    }

    #[test]
    fn rejects_mismatched_inputs_and_bad_dt() {
        let err = Dataset::new(vec![traj(2, 1, 4), traj(2, 2, 4)], 0.1, 0.0).unwrap_err();
        assert!(err.to_string().contains("trajectory 1 inputs"), "{err}");
        assert!(Dataset::new(vec![traj(2, 1, 4)], 0.0, 0.0).is_err());
        assert!(Dataset::new(vec![], 0.1, 0.0).is_err());
    }

    #[test]
    fn ragged_lengths_are_allowed() {
        let d = Dataset::new(vec![traj(2, 1, 4), traj(2, 1, 7)], 0.1, 0.0).unwrap();
        assert_eq!(d.horizon(), 7);
        assert!(!d.is_uniform());
    }
}
