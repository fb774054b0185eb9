//! The paper's control study on its plants: the LQR weights and the reference of the
//! configuration, designed on a model and run on the true spring-mass-damper plant with its
//! saturation and disturbances. The error is the position error `e_k = |x1(k) - r1(k)|`.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rayon::prelude::*;

use crate::config::ControlConfig;
use crate::experiment::{rng_for, stream, Split};
use crate::plant::{Plant, LANES};
#[cfg(doc)]
use ltvkit::control::simulate;
use ltvkit::control::{design, ClosedLoopRun, Lqr, LqrWeights};
use ltvkit::error::{check_positive, Error, Result};
use ltvkit::metrics::TrackingStats;
use ltvkit::model::LtvModel;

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

/// The paper's diagonal weights for the (position, velocity) state:
/// `Q = diag(q_x, q_x·q_v_ratio)`, `R = q_x·r_ratio·I_q`, `H = Q`.
pub fn weights(config: &ControlConfig, n_inputs: usize) -> Result<LqrWeights> {
    check_positive("control.q_x", config.q_x)?;
    check_positive("control.r_ratio", config.r_ratio)?;
    if !(config.q_v_ratio.is_finite() && config.q_v_ratio >= 0.0) {
        return Err(Error::param(
            "control.q_v_ratio",
            format!("must be finite and >= 0, got {}", config.q_v_ratio),
        ));
    }
    if n_inputs == 0 {
        return Err(Error::param("control weights", "the model has no inputs"));
    }
    let q = DMatrix::from_diagonal(&DVector::from_column_slice(&[
        config.q_x,
        config.q_x * config.q_v_ratio,
    ]));
    let r = DMatrix::identity(n_inputs, n_inputs) * (config.q_x * config.r_ratio);
    LqrWeights::new(q.clone(), r, q)
}

/// One run on the plant and its position error `e_k = |x1(k) - r1(k)|`, `k = 0..=N` (+inf
/// where the state is not finite; the statistics use `k >= 1`).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantRun {
    pub run: ClosedLoopRun,
    pub error: Vec<f64>,
}

impl PlantRun {
    /// Tracking statistics of this run over `k = 1..N`.
    pub fn stats(&self) -> TrackingStats {
        TrackingStats::from_errors(&self.error[1..])
    }
}

/// Runs `lqr` on the true plant from `x0` for the controller's horizon, tracking `reference`
/// (`2 x (N+1)`), with plant disturbances drawn from `rng`.
pub fn run<R: Rng + Send>(
    plant: &Plant,
    lqr: &Lqr,
    reference: &DMatrix<f64>,
    x0: [f64; 2],
    rng: &mut R,
) -> Result<PlantRun> {
    let mut runs = run_lanes(plant, lqr, reference, &[x0], std::slice::from_mut(rng))?;
    Ok(runs.remove(0))
}

/// [`run`] from each initial state of `x0`, run `i` drawing from `rngs[i]`: up to [`LANES`]
/// runs advance side by side on the plant (each bitwise as it would alone), and groups of
/// them run in parallel.
pub fn run_lanes<R: Rng + Send>(
    plant: &Plant,
    lqr: &Lqr,
    reference: &DMatrix<f64>,
    x0: &[[f64; 2]],
    rngs: &mut [R],
) -> Result<Vec<PlantRun>> {
    if lqr.n_states() != 2 || lqr.n_inputs() != 1 {
        return Err(Error::shape(
            "closed-loop controller (states, inputs)",
            "(2, 1) as the spring-mass-damper plant",
            format!("({}, {})", lqr.n_states(), lqr.n_inputs()),
        ));
    }
    if rngs.len() != x0.len() {
        return Err(Error::shape(
            "closed-loop random generators",
            format!("one per initial state ({})", x0.len()),
            rngs.len(),
        ));
    }
    if let Some(x) = x0.iter().find(|x| x.iter().any(|v| !v.is_finite())) {
        return Err(Error::NonFinite {
            what: format!("closed-loop initial state {x:?}"),
        });
    }
    let groups = x0
        .par_chunks(LANES)
        .zip(rngs.par_chunks_mut(LANES))
        .map(|(x0, rngs)| {
            side_by_side(plant, lqr, x0, &mut rngs.iter_mut().collect::<Vec<_>>())
                .into_iter()
                .map(|run| {
                    let error = run.abs_error(reference, 0)?;
                    Ok(PlantRun { run, error })
                })
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(groups.into_iter().flatten().collect())
}

/// The closed loops of up to [`LANES`] runs in lockstep: at each step every run's command
/// `u_k = -K_k x_k + f_k`, then one plant step of all of them, as [`simulate`] runs one.
fn side_by_side<R: Rng>(
    plant: &Plant,
    lqr: &Lqr,
    x0: &[[f64; 2]],
    rngs: &mut [&mut R],
) -> Vec<ClosedLoopRun> {
    let n = lqr.horizon();
    let mut runs: Vec<ClosedLoopRun> = x0
        .iter()
        .map(|x| {
            let mut run = ClosedLoopRun {
                x: DMatrix::zeros(2, n + 1),
                u: DMatrix::zeros(1, n),
            };
            run.x.column_mut(0).copy_from_slice(x);
            run
        })
        .collect();
    let mut state = x0.to_vec();
    let mut command = vec![0.0; x0.len()];
    for k in 0..n {
        for ((x, u), run) in state.iter().zip(command.iter_mut()).zip(runs.iter_mut()) {
            lqr.control_into(k, x, std::slice::from_mut(u));
            run.u[(0, k)] = *u;
        }
        plant.step_lanes(k, &mut state, &command, rngs);
        for (x, run) in state.iter().zip(runs.iter_mut()) {
            run.x.column_mut(k + 1).copy_from_slice(x);
        }
    }
    runs
}

/// The closed-loop study of one model on one plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracking {
    /// One run per initial condition, in the configuration's order.
    pub runs: Vec<PlantRun>,
    /// Statistics over all runs and `k = 1..N`.
    pub stats: TrackingStats,
    /// Per-run statistics, in the same order.
    pub per_run: Vec<TrackingStats>,
    /// The reference that was tracked, `2 x (N+1)`.
    pub reference: DMatrix<f64>,
}

/// Designs the LQR of `config` on `model` (horizon and sample time of the model) and runs it on
/// `plant` from every initial condition of `config` ([`run_lanes`]). Initial condition `i` draws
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
    config.validate()?;
    if model.horizon() != plant.steps() {
        return Err(Error::shape(
            "model horizon",
            format!(
                "the plant's {} steps ({} s at dt = {} s)",
                plant.steps(),
                plant.steps() as f64 * plant.dt(),
                plant.dt()
            ),
            format!("the model covers {} steps", model.horizon()),
        ));
    }
    if model.n_states() != 2 {
        return Err(Error::shape(
            "model states",
            "2 (position, velocity) as the spring-mass-damper plant",
            model.n_states(),
        ));
    }
    let weights = weights(config, model.n_inputs())?;
    let reference = reference(config, plant.dt(), model.horizon());
    let lqr = design(model, &weights, &reference)?.with_law(config.law, &reference)?;
    let mut rngs: Vec<_> = (0..config.initial_conditions.len())
        .map(|i| rng_for(seed, plant.scenario(), Split::Test, i, stream::CLOSED_LOOP))
        .collect();
    let runs = run_lanes(
        plant,
        &lqr,
        &reference,
        &config.initial_conditions,
        &mut rngs,
    )?;
    let all: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.error[1..].iter().copied())
        .collect();
    Ok(Tracking {
        stats: TrackingStats::from_errors(&all),
        per_run: runs.iter().map(PlantRun::stats).collect(),
        runs,
        reference,
    })
}
