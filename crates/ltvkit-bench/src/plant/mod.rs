//! The ground-truth plants: five perturbed or reconfiguring spring-mass-damper systems
//! (the paper's section "spring-mass-damper"), their true simulation and their
//! linearized / time-invariant discrete models.
//!
//! Modelling decisions where the paper is silent:
//! - The true plant's parameters vary continuously inside a sample period (RK4 evaluates the
//!   schedule at every substep node); only the linearization freezes them at `t_k`, which is
//!   the modelling error of the "Linearization" baseline.
//! - Frame switches happen at the sample instants `k · frame_steps`; the frame of a sample
//!   period is `k / frame_steps`, never `floor(t / 2)` of a rounded time.
//! - The velocity jump `x2 += d_v` is applied to the state at the start of the first period of
//!   a new frame (`k > 0`), so the recorded `x(k)` is the pre-jump state and the jump shows in
//!   `x(k+1)`, as an impulsive disturbance the models cannot anticipate.
//! - The NLD disturbance is impulsive: at the start of a period the velocity jumps by
//!   `σ_d ξ_k` with probability `ρ_d exp(-(x1(t_k) - z_d)² / (2 w_d²))`, so kicks come at
//!   random while the mass is near `z_d`. A kick leaves the open-loop trajectory offset for
//!   good (hard to predict) while feedback recovers from it within a few samples. The chance
//!   and `ξ_k` are drawn every step wherever the mass is, so the random stream does not depend
//!   on the trajectory.
//! - The saturation acts on the force seen by the plant; datasets record the command.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::PlantConfig;
use ltvkit::discretize::zoh;
use ltvkit::error::{Error, Result};
use ltvkit::model::LtvModel;

pub mod integrate;
pub mod schedule;
pub mod smd;

use integrate::Lanes;
pub use schedule::{Parameters, Schedule};
use smd::Coefficients;

/// The most runs [`Plant::step_lanes`] advances side by side.
pub const LANES: usize = 4;

/// The five plants of the study; written as their command-line names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// Linear, continuously varying spring and damping.
    Ltv,
    /// As LTV plus cubic damping and input saturation.
    Nl,
    /// As NL plus a position-dependent impulsive stochastic disturbance.
    Nld,
    /// Constant parameters inside each frame, instantaneous switches and velocity jumps.
    InstReconfig,
    /// Frame table values times the LTV variations, switches and velocity jumps.
    Reconfig,
}

impl Scenario {
    pub const ALL: [Scenario; 5] = [
        Scenario::Ltv,
        Scenario::Nl,
        Scenario::Nld,
        Scenario::InstReconfig,
        Scenario::Reconfig,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Ltv => "ltv",
            Scenario::Nl => "nl",
            Scenario::Nld => "nld",
            Scenario::InstReconfig => "inst-reconfig",
            Scenario::Reconfig => "reconfig",
        }
    }

    /// The name used in the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            Scenario::Ltv => "LTV",
            Scenario::Nl => "NL",
            Scenario::Nld => "NLD",
            Scenario::InstReconfig => "LTV inst reconfig",
            Scenario::Reconfig => "LTV reconfig",
        }
    }

    /// True for the scenarios with frame switches and velocity jumps.
    pub fn is_reconfiguring(self) -> bool {
        matches!(self, Scenario::InstReconfig | Scenario::Reconfig)
    }

    /// True for the scenarios with cubic damping and input saturation.
    pub fn is_nonlinear(self) -> bool {
        matches!(self, Scenario::Nl | Scenario::Nld)
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for Scenario {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Scenario::ALL
            .into_iter()
            .find(|sc| sc.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Scenario::ALL.iter().map(|sc| sc.name()).collect();
                Error::param(
                    "scenario",
                    format!(
                        "unknown scenario `{s}` (expected one of {})",
                        names.join(", ")
                    ),
                )
            })
    }
}

/// One scenario's true plant, ready to simulate.
///
/// The derivative coefficients at every RK4 node of the horizon (start, middle and end of each
/// substep of each sample period) are evaluated once here and shared by all trajectories, so a
/// simulation step is trigonometry-free multiply-add.
#[derive(Clone)]
pub struct Plant {
    scenario: Scenario,
    config: PlantConfig,
    steps: usize,
    schedule: Schedule,
    /// `steps x (2 substeps + 1)` node coefficients, row-major by step.
    nodes: Arc<[Coefficients]>,
}

impl fmt::Debug for Plant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Plant")
            .field("scenario", &self.scenario)
            .field("config", &self.config)
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

impl Plant {
    /// Validates the configuration (ranges, horizon and frame length whole multiples of dt).
    pub fn new(scenario: Scenario, config: &PlantConfig) -> Result<Plant> {
        config.validate()?;
        let steps = config.steps()?;
        let frame_steps = config.frame_steps()?;
        let schedule = Schedule::new(scenario, config, frame_steps);
        let mut plant = Plant {
            scenario,
            config: config.clone(),
            steps,
            schedule,
            nodes: Arc::from(Vec::new()),
        };
        let per_step = plant.nodes_per_step();
        let half = plant.substep() / 2.0;
        let mut nodes = Vec::with_capacity(steps * per_step);
        for k in 0..steps {
            let t_k = k as f64 * plant.config.dt;
            nodes.extend((0..per_step).map(|j| plant.coefficients(k, t_k + j as f64 * half)));
        }
        plant.nodes = nodes.into();
        Ok(plant)
    }

    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    pub fn dt(&self) -> f64 {
        self.config.dt
    }

    /// Number of sample steps N of the horizon.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The schedule at time `t` inside sample period `k` (the frame index is `k / frame_steps`).
    pub fn parameters(&self, k: usize, t: f64) -> Parameters {
        self.schedule.parameters(k, t)
    }

    /// The parameters frozen at the sample instant `t_k = k dt`.
    pub fn parameters_at_step(&self, k: usize) -> Parameters {
        self.parameters(k, k as f64 * self.config.dt)
    }

    /// True when a reconfiguration (switch and velocity jump) happens at the start of step `k`.
    pub fn is_frame_boundary(&self, k: usize) -> bool {
        self.scenario.is_reconfiguring() && k > 0 && k.is_multiple_of(self.schedule.frame_steps())
    }

    /// One sample period of the TRUE plant from step `k`, state `x`, command `u`:
    /// the velocity jump first at a frame boundary (reconfiguring scenarios, `k > 0`), then the
    /// NLD kick (its chance and size are drawn every step), the input saturation (NL, NLD), and
    /// RK4 with `substeps` substeps under the held input. Random draws happen only in the
    /// scenarios that need them, always in this order.
    pub fn step<R: Rng + ?Sized>(&self, k: usize, x: [f64; 2], u: f64, rng: &mut R) -> [f64; 2] {
        let mut x = [x];
        self.step_lanes(k, &mut x, &[u], &mut [rng]);
        x[0]
    }

    /// [`Plant::step`] of up to [`LANES`] runs side by side: run `i` advances `x[i]` under the
    /// command `u[i]` with draws from `rngs[i]`, bitwise as it would alone. The runs share the
    /// RK4 passes, so that their independent arithmetic overlaps.
    ///
    /// Panics unless `x`, `u` and `rngs` have one entry per run, at most [`LANES`] (the callers
    /// check their inputs).
    #[inline]
    pub fn step_lanes<R: Rng + ?Sized>(
        &self,
        k: usize,
        x: &mut [[f64; 2]],
        u: &[f64],
        rngs: &mut [&mut R],
    ) {
        assert!(
            x.len() <= LANES && u.len() == x.len() && rngs.len() == x.len(),
            "step_lanes: one state, command and generator per run, at most {LANES}"
        );
        let mut lanes = Lanes::<LANES>::ZERO;
        let mut force = [0.0; LANES];
        for (i, ((x, &u), rng)) in x.iter().zip(u).zip(rngs.iter_mut()).enumerate() {
            let (xi, fi) = self.perturb(k, *x, u, &mut **rng);
            lanes.set(i, xi);
            force[i] = fi;
        }
        let lanes = self.integrate(k, lanes, &force);
        for (i, x) in x.iter_mut().enumerate() {
            *x = lanes.get(i);
        }
    }

    /// The true states `x(0..=n)` under the commands `u(0..n)`, from `t = 0`.
    pub fn simulate<R: Rng + ?Sized>(&self, x0: [f64; 2], u: &[f64], rng: &mut R) -> Vec<[f64; 2]> {
        let mut states = self.simulate_checked(&[x0], &[u], &mut [rng]);
        states.swap_remove(0)
    }

    /// [`Plant::simulate`] of up to [`LANES`] runs at once, run `i` from `x0[i]` under `u[i]`
    /// with draws from `rngs[i]`; every run is bitwise what it would be alone.
    ///
    /// The runs share the RK4 passes, so that their independent arithmetic overlaps. All
    /// command sequences have the length of the first.
    pub fn simulate_lanes<R: Rng + ?Sized>(
        &self,
        x0: &[[f64; 2]],
        u: &[&[f64]],
        rngs: &mut [&mut R],
    ) -> Result<Vec<Vec<[f64; 2]>>> {
        let runs = x0.len();
        if runs > LANES || u.len() != runs || rngs.len() != runs {
            return Err(Error::shape(
                "simulated runs (initial states, commands, generators)",
                format!("as many of each, at most {LANES}"),
                format!("({runs}, {}, {})", u.len(), rngs.len()),
            ));
        }
        let steps = u.first().map_or(0, |u| u.len());
        if let Some(i) = u.iter().position(|u| u.len() != steps) {
            return Err(Error::shape(
                format!("commands of simulated run {i}"),
                format!("{steps} steps as run 0"),
                format!("{} steps", u[i].len()),
            ));
        }
        Ok(self.simulate_checked(x0, u, rngs))
    }

    /// [`Plant::simulate_lanes`] of runs already checked: at most [`LANES`], as many commands
    /// and generators as initial states, every command sequence as long as the first.
    fn simulate_checked<R: Rng + ?Sized>(
        &self,
        x0: &[[f64; 2]],
        u: &[&[f64]],
        rngs: &mut [&mut R],
    ) -> Vec<Vec<[f64; 2]>> {
        let steps = u.first().map_or(0, |u| u.len());
        let mut states: Vec<Vec<[f64; 2]>> = x0
            .iter()
            .map(|&x| {
                let mut s = Vec::with_capacity(steps + 1);
                s.push(x);
                s
            })
            .collect();
        let mut x = x0.to_vec();
        let mut command = vec![0.0; x0.len()];
        for k in 0..steps {
            for (c, u) in command.iter_mut().zip(u) {
                *c = u[k];
            }
            self.step_lanes(k, &mut x, &command, rngs);
            for (s, &x) in states.iter_mut().zip(&x) {
                s.push(x);
            }
        }
        states
    }

    /// The random perturbations of step `k` (jump, kick) applied to `x`, and the force the input
    /// `u` exerts.
    fn perturb<R: Rng + ?Sized>(
        &self,
        k: usize,
        x: [f64; 2],
        u: f64,
        rng: &mut R,
    ) -> ([f64; 2], f64) {
        let c = &self.config;
        let mut x = x;
        if self.is_frame_boundary(k) {
            let xi: f64 = StandardNormal.sample(rng);
            x[1] += c.velocity_jump_std * xi;
        }
        if self.scenario == Scenario::Nld {
            let chance: f64 = rng.random();
            let xi: f64 = StandardNormal.sample(rng);
            if chance < smd::kick_probability(x[0], c) {
                x[1] += c.disturbance_std * xi;
            }
        }
        let force = if self.scenario.is_nonlinear() {
            smd::saturate(u, c.saturation)
        } else {
            u
        };
        (x, force)
    }

    /// RK4 over sample period `k` under the held forces, every lane.
    #[inline]
    fn integrate(&self, k: usize, x: Lanes<LANES>, force: &[f64; LANES]) -> Lanes<LANES> {
        let c = &self.config;
        let h = self.substep();
        let per_step = self.nodes_per_step();
        if k < self.steps {
            let nodes = &self.nodes[k * per_step..(k + 1) * per_step];
            integrate::rk4(
                |j, x| smd::derivative(&nodes[j], x, force),
                x,
                h,
                c.substeps,
            )
        } else {
            // Beyond the horizon: same schedule, evaluated on the fly.
            let t_k = k as f64 * c.dt;
            integrate::rk4(
                |j, x| {
                    let co = self.coefficients(k, t_k + j as f64 * (h / 2.0));
                    smd::derivative(&co, x, force)
                },
                x,
                h,
                c.substeps,
            )
        }
    }

    /// The L-LTV model: at each step the linear part with the parameters frozen at `t_k`
    /// (cubic damping, saturation and disturbances ignored), discretized by zero-order hold.
    pub fn linearization(&self) -> Result<LtvModel> {
        let (a, b) = (0..self.steps)
            .map(|k| Self::discretize(self.parameters_at_step(k), self.config.dt))
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .unzip();
        LtvModel::new(a, b, self.config.dt)
    }

    /// The time-invariant baseline: the nominal constant parameters (frame 0 for the
    /// reconfiguring scenarios) discretized by zero-order hold, used at every step.
    pub fn nominal_lti(&self) -> Result<LtvModel> {
        let (a, b) = Self::discretize(self.schedule.nominal(), self.config.dt)?;
        LtvModel::time_invariant(a, b, self.steps, self.config.dt)
    }

    /// The frame-boundary instants inside `(0, T)`; empty for the non-reconfiguring scenarios.
    pub fn reconfiguration_times(&self) -> Vec<f64> {
        (1..self.steps)
            .filter(|&k| self.is_frame_boundary(k))
            .map(|k| k as f64 * self.config.dt)
            .collect()
    }

    /// Continuous `(A_c, B_c)` of the linear part for the given parameters.
    pub fn continuous(p: Parameters) -> (DMatrix<f64>, DMatrix<f64>) {
        let a_c =
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -p.spring / p.mass, -p.damping / p.mass]);
        let b_c = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / p.mass]);
        (a_c, b_c)
    }

    fn discretize(p: Parameters, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        let (a_c, b_c) = Self::continuous(p);
        zoh(&a_c, &b_c, dt)
    }

    fn substep(&self) -> f64 {
        self.config.dt / self.config.substeps as f64
    }

    fn nodes_per_step(&self) -> usize {
        2 * self.config.substeps + 1
    }

    fn coefficients(&self, k: usize, t: f64) -> Coefficients {
        let p = self.parameters(k, t);
        let gain = 1.0 / p.mass;
        Coefficients {
            stiffness: p.spring / p.mass,
            damping: p.damping / p.mass,
            cubic_damping: if self.scenario.is_nonlinear() {
                self.config.cubic_damping / p.mass
            } else {
                0.0
            },
            gain,
        }
    }
}
