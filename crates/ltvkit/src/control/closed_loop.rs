//! Closed-loop reference tracking on the true plant (DESIGN.md section 5): the LQR designed on a
//! model is applied to the real (simulated) plant, with its saturation and disturbances.
//!
//! At each step the true state is measured, `u_k = -K_k x_k + f_k` is computed and held over the
//! sample period of the true plant. The tracking error is `e_k = |x1(k) - r1(k)|`.

use nalgebra::DMatrix;
use rand::Rng;
use rayon::prelude::*;

use crate::config::ControlConfig;
use crate::control::lqr::{design, Lqr, LqrWeights};
use crate::error::{Error, Result};
use crate::experiment::{rng_for, stream, Split};
use crate::metrics::TrackingStats;
use crate::model::LtvModel;
use crate::plant::Plant;

/// The reference over `steps` sample periods from `t = 0`, `2 x (steps + 1)`: position
/// `r1(t) = Σ a sin(ω t)` and velocity `r2(t) = ṙ1(t) = Σ a ω cos(ω t)` at `t = k dt`.
pub fn reference(config: &ControlConfig, dt: f64, steps: usize) -> DMatrix<f64> {
    DMatrix::from_fn(2, steps + 1, |i, k| {
        let t = k as f64 * dt;
        config
            .reference
            .iter()
            .map(|s| {
                if i == 0 {
                    s.amplitude * (s.frequency * t).sin()
                } else {
                    s.amplitude * s.frequency * (s.frequency * t).cos()
                }
            })
            .sum()
    })
}

/// One closed-loop run from one initial state.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    /// True states `x(0..=N)`, `2 x (N+1)`; non-finite from the step the loop diverged.
    pub x: DMatrix<f64>,
    /// Commanded inputs `u(0..N)`, `1 x N` (before the plant's saturation, if any).
    pub u: DMatrix<f64>,
    /// `e_k = |x1(k) - r1(k)|` for `k = 0..=N` (+inf where the state is not finite); the
    /// statistics use `k >= 1`.
    pub error: Vec<f64>,
}

impl ClosedLoopRun {
    /// Tracking statistics of this run over `k = 1..N`.
    pub fn stats(&self) -> TrackingStats {
        TrackingStats::from_errors(&self.error[1..])
    }
}

/// Runs `lqr` on the true plant from `x0` for the controller's horizon, tracking `reference`
/// (`2 x (N+1)`), with plant disturbances drawn from `rng`.
pub fn run<R: Rng + ?Sized>(
    plant: &Plant,
    lqr: &Lqr,
    reference: &DMatrix<f64>,
    x0: [f64; 2],
    rng: &mut R,
) -> Result<ClosedLoopRun> {
    let n = lqr.horizon();
    if lqr.n_states() != 2 || lqr.n_inputs() != 1 {
        return Err(Error::shape(
            "closed-loop controller (states, inputs)",
            "(2, 1) as the spring-mass-damper plant",
            format!("({}, {})", lqr.n_states(), lqr.n_inputs()),
        ));
    }
    if reference.shape() != (2, n + 1) {
        return Err(Error::shape(
            "closed-loop reference",
            format!("2 x {} (controller horizon + 1)", n + 1),
            format!("{} x {}", reference.nrows(), reference.ncols()),
        ));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("closed-loop initial state {x0:?}"),
        });
    }
    let mut x = DMatrix::zeros(2, n + 1);
    let mut u = DMatrix::zeros(1, n);
    let mut error = vec![0.0; n + 1];
    let mut state = x0;
    for k in 0..=n {
        x[(0, k)] = state[0];
        x[(1, k)] = state[1];
        let e = (state[0] - reference[(0, k)]).abs();
        error[k] = if e.is_finite() { e } else { f64::INFINITY };
        if k == n {
            break;
        }
        let gain = &lqr.k[k];
        let uk = lqr.f[k][0] - gain[(0, 0)] * state[0] - gain[(0, 1)] * state[1];
        u[(0, k)] = uk;
        state = plant.step(k, state, uk, rng);
    }
    Ok(ClosedLoopRun { x, u, error })
}

/// The closed-loop study of one model on one plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracking {
    /// One run per initial condition, in the configuration's order.
    pub runs: Vec<ClosedLoopRun>,
    /// Statistics over all runs and `k = 1..N`.
    pub stats: TrackingStats,
    /// Per-run statistics, in the same order.
    pub per_run: Vec<TrackingStats>,
    /// The reference that was tracked, `2 x (N+1)`.
    pub reference: DMatrix<f64>,
}

/// Designs the LQR of `config` on `model` (horizon and sample time of the model) and runs it on
/// `plant` from every initial condition of `config`, in parallel. Initial condition `i` draws
/// its disturbances from [`rng_for`]`(seed, scenario, Test, i, CLOSED_LOOP)`, a stream no
/// dataset uses, so the result is the same for any number of threads.
pub fn track(
    plant: &Plant,
    model: &LtvModel,
    config: &ControlConfig,
    seed: u64,
) -> Result<Tracking> {
    if (model.dt() - plant.dt()).abs() > 1e-9 * plant.dt() {
        return Err(Error::param(
            "model dt",
            format!(
                "the model was built for dt = {} s but the plant samples at dt = {} s",
                model.dt(),
                plant.dt()
            ),
        ));
    }
    check_control_config(config)?;
    let weights = LqrWeights::from_config(config, model.n_states(), model.n_inputs())?;
    let reference = reference(config, plant.dt(), model.horizon());
    let lqr = design(model, &weights, &reference)?;
    let runs = config
        .initial_conditions
        .par_iter()
        .enumerate()
        .map(|(i, &x0)| {
            let mut rng = rng_for(seed, plant.scenario(), Split::Test, i, stream::CLOSED_LOOP);
            run(plant, &lqr, &reference, x0, &mut rng)
        })
        .collect::<Result<Vec<_>>>()?;
    let all: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.error[1..].iter().copied())
        .collect();
    Ok(Tracking {
        stats: TrackingStats::from_errors(&all),
        per_run: runs.iter().map(ClosedLoopRun::stats).collect(),
        runs,
        reference,
    })
}

fn check_control_config(config: &ControlConfig) -> Result<()> {
    if config.initial_conditions.is_empty() {
        return Err(Error::Config(
            "control.initial_conditions must hold at least one initial state".into(),
        ));
    }
    for (i, x0) in config.initial_conditions.iter().enumerate() {
        if x0.iter().any(|v| !v.is_finite()) {
            return Err(Error::Config(format!(
                "control.initial_conditions[{i}] = {x0:?} is not finite"
            )));
        }
    }
    for (i, s) in config.reference.iter().enumerate() {
        if !(s.amplitude.is_finite() && s.frequency.is_finite()) {
            return Err(Error::Config(format!(
                "control.reference[{i}] needs a finite amplitude and frequency"
            )));
        }
    }
    Ok(())
}
