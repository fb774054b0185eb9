//! Closed-loop simulation: a controller designed on a model, run on the true system.
//!
//! The true system is anything that maps `(k, x(k), u(k))` to `x(k+1)` ([`System`]): an
//! [`LtvModel`] (the model itself, or a better one standing in for the plant), or a step function
//! wrapping a simulator ([`StepFn`]). At each step the true state is measured, the controller's
//! input `u_k = -K_k x_k + f_k` is computed and held over the sample period.

use nalgebra::DMatrix;

use crate::control::lqr::Lqr;
use crate::error::{Error, Result};
use crate::metrics::divergence_bound;
use crate::model::LtvModel;

/// A true system: one sample period from step `k`.
pub trait System {
    fn n_states(&self) -> usize;
    fn n_inputs(&self) -> usize;
    /// The steps `k = 0..horizon` the system can take, if it has a limit.
    fn horizon(&self) -> Option<usize> {
        None
    }
    /// Writes `x(k+1)` into `next` (length p) from `x = x(k)` (length p) under the input `u`
    /// (length q) held over the period. Non-finite values are allowed: a diverging loop is
    /// reported by the run, not by the system.
    fn step(&mut self, k: usize, x: &[f64], u: &[f64], next: &mut [f64]);
}

impl System for &LtvModel {
    fn n_states(&self) -> usize {
        LtvModel::n_states(self)
    }

    fn n_inputs(&self) -> usize {
        LtvModel::n_inputs(self)
    }

    fn horizon(&self) -> Option<usize> {
        Some(LtvModel::horizon(self))
    }

    fn step(&mut self, k: usize, x: &[f64], u: &[f64], next: &mut [f64]) {
        let (a, b) = (self.a_slice(k), self.b_slice(k));
        let p = x.len();
        next.fill(0.0);
        for (j, &xj) in x.iter().enumerate() {
            for (n, &aij) in next.iter_mut().zip(&a[j * p..(j + 1) * p]) {
                *n += aij * xj;
            }
        }
        for (j, &uj) in u.iter().enumerate() {
            for (n, &bij) in next.iter_mut().zip(&b[j * p..(j + 1) * p]) {
                *n += bij * uj;
            }
        }
    }
}

/// A true system given by its step function `f(k, x, u, next)`, e.g. a nonlinear simulator.
pub struct StepFn<F> {
    n_states: usize,
    n_inputs: usize,
    step: F,
}

impl<F: FnMut(usize, &[f64], &[f64], &mut [f64])> StepFn<F> {
    pub fn new(n_states: usize, n_inputs: usize, step: F) -> Self {
        StepFn {
            n_states,
            n_inputs,
            step,
        }
    }
}

impl<F: FnMut(usize, &[f64], &[f64], &mut [f64])> System for StepFn<F> {
    fn n_states(&self) -> usize {
        self.n_states
    }

    fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    fn step(&mut self, k: usize, x: &[f64], u: &[f64], next: &mut [f64]) {
        (self.step)(k, x, u, next)
    }
}

/// One closed-loop run from one initial state.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    /// True states `x(0..=N)`, `p x (N+1)`; non-finite from the step the loop diverged.
    pub x: DMatrix<f64>,
    /// Inputs `u(0..N)` the controller commanded, `q x N`.
    pub u: DMatrix<f64>,
}

impl ClosedLoopRun {
    /// `|x_i(k) - r_i(k)|` for `k = 0..=N` (`reference` is `p x (N+1)`), +inf where the loop
    /// has diverged: a state not finite, or beyond [`crate::metrics::DIVERGENCE_FACTOR`] times
    /// the reference's scale.
    pub fn abs_error(&self, reference: &DMatrix<f64>, state: usize) -> Result<Vec<f64>> {
        if reference.shape() != self.x.shape() {
            return Err(Error::shape(
                "closed-loop reference",
                format!(
                    "{} x {} (states x steps + 1)",
                    self.x.nrows(),
                    self.x.ncols()
                ),
                format!("{} x {}", reference.nrows(), reference.ncols()),
            ));
        }
        if state >= self.x.nrows() {
            return Err(Error::shape(
                "closed-loop error state index",
                format!("< {}", self.x.nrows()),
                state,
            ));
        }
        let bound = divergence_bound(reference.as_slice());
        Ok((0..self.x.ncols())
            .map(|k| {
                let diverged = self
                    .x
                    .column(k)
                    .iter()
                    .any(|v| v.is_nan() || v.abs() > bound);
                if diverged {
                    f64::INFINITY
                } else {
                    (self.x[(state, k)] - reference[(state, k)]).abs()
                }
            })
            .collect())
    }
}

/// Runs `lqr` on `system` from `x0` for the controller's horizon: `u_k = -K_k x_k + f_k`, held
/// over step `k` of the true system.
pub fn simulate(lqr: &Lqr, mut system: impl System, x0: &[f64]) -> Result<ClosedLoopRun> {
    let (p, q, n) = (lqr.n_states(), lqr.n_inputs(), lqr.horizon());
    if (system.n_states(), system.n_inputs()) != (p, q) {
        return Err(Error::shape(
            "closed-loop system (states, inputs)",
            format!("({p}, {q}) as the controller"),
            format!("({}, {})", system.n_states(), system.n_inputs()),
        ));
    }
    if let Some(steps) = system.horizon().filter(|&steps| steps < n) {
        return Err(Error::shape(
            "closed-loop system horizon",
            format!("at least {n} steps (the controller's)"),
            steps,
        ));
    }
    if x0.len() != p {
        return Err(Error::shape("closed-loop initial state", p, x0.len()));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("closed-loop initial state {x0:?}"),
        });
    }
    let mut x = DMatrix::zeros(p, n + 1);
    let mut u = DMatrix::zeros(q, n);
    x.column_mut(0).copy_from_slice(x0);
    let mut state = x0.to_vec();
    let mut input = vec![0.0; q];
    let mut next = vec![0.0; p];
    for k in 0..n {
        lqr.control_into(k, &state, &mut input);
        u.column_mut(k).copy_from_slice(&input);
        system.step(k, &state, &input, &mut next);
        x.column_mut(k + 1).copy_from_slice(&next);
        std::mem::swap(&mut state, &mut next);
    }
    Ok(ClosedLoopRun { x, u })
}
