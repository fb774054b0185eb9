//! Every tunable number of the study in one serde tree, with the documented defaults.
//!
//! Each section uses `#[serde(default, deny_unknown_fields)]`: a partial TOML overrides only what
//! it names, and a misspelt key is an error rather than silently ignored. Parsing TOML is the
//! CLI's job; the library only sees the structs.

use serde::{Deserialize, Serialize};

use ltvkit::control::TrackingLaw;
use ltvkit::error::{Error, Result};
use ltvkit::identify::cosmic::CosmicGrid;
use ltvkit::identify::tv::TvGrid;
use ltvkit::identify::tvera::TveraGrid;
use ltvkit::identify::tvokid::TvokidGrid;
use ltvkit::tune::LogGrid;

/// The whole configuration of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Master seed of every random draw.
    pub seed: u64,
    pub plant: PlantConfig,
    pub excitation: ExcitationConfig,
    pub splits: SplitsConfig,
    pub control: ControlConfig,
    pub tuning: TuningConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 42,
            plant: PlantConfig::default(),
            excitation: ExcitationConfig::default(),
            splits: SplitsConfig::default(),
            control: ControlConfig::default(),
            tuning: TuningConfig::default(),
        }
    }
}

/// One reconfiguration frame's constant parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frame {
    pub mass: f64,
    pub spring: f64,
    pub damping: f64,
}

/// Spring-mass-damper plant parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    /// Sample time \[s\].
    pub dt: f64,
    /// Horizon T \[s\]; N = T / dt steps.
    pub horizon: f64,
    /// Nominal mass m.
    pub mass: f64,
    /// Nominal spring constant C_s.
    pub spring: f64,
    /// Nominal linear damping C_d.
    pub damping: f64,
    /// Cubic damping C_d3 (NL, NLD).
    pub cubic_damping: f64,
    /// Parameter variation frequency ω_p \[rad/s\].
    pub omega_p: f64,
    /// Input saturation U (NL, NLD).
    pub saturation: f64,
    /// NLD velocity kick standard deviation σ_d.
    pub disturbance_std: f64,
    /// NLD disturbance centre z_d: kicks come while the mass is near it.
    pub disturbance_center: f64,
    /// NLD disturbance width w_d: the kick chance falls as a Gaussian of `x1 - z_d` of this std.
    pub disturbance_width: f64,
    /// NLD kick chance ρ_d per sample period at `x1 = z_d`, in `[0, 1]`.
    pub disturbance_rate: f64,
    /// Velocity jump standard deviation σ_v at frame boundaries.
    pub velocity_jump_std: f64,
    /// Reconfiguration frame length \[s\]; must be a multiple of dt.
    pub frame_length: f64,
    /// Frame table (cycled if the horizon has more frames).
    pub frames: Vec<Frame>,
    /// RK4 substeps per sample period.
    pub substeps: usize,
}

impl Default for PlantConfig {
    fn default() -> Self {
        let frame = |mass, spring, damping| Frame {
            mass,
            spring,
            damping,
        };
        PlantConfig {
            dt: 0.01,
            horizon: 10.0,
            mass: 1.0,
            spring: 2.0,
            damping: 0.5,
            cubic_damping: 0.5,
            omega_p: 0.5,
            saturation: 10.0,
            disturbance_std: 4.0,
            disturbance_center: 2.0,
            disturbance_width: 0.7,
            disturbance_rate: 0.1,
            velocity_jump_std: 0.5,
            frame_length: 2.0,
            frames: vec![
                frame(1.0, 2.0, 0.5),
                frame(1.5, 3.0, 0.3),
                frame(0.7, 1.5, 0.8),
                frame(1.2, 4.0, 0.4),
                frame(0.9, 2.5, 0.6),
            ],
            substeps: 10,
        }
    }
}

/// The most RK4 nodes a plant may precompute, `N (2 substeps + 1)` of 32 bytes each: 2^25
/// nodes are 1 GiB. The defaults need 21 000; a horizon, sample time or substep count that
/// exceeds this is almost certainly a typo, and would otherwise abort on allocation.
pub const MAX_PLANT_NODES: usize = 1 << 25;

/// Whole number of sample periods in `length` seconds, or an error naming `field`.
pub fn steps_in(length: f64, dt: f64, field: &str) -> Result<usize> {
    let ratio = length / dt;
    // Beyond 2^53 an f64 cannot tell whole multiples apart (and the count would not fit a plant).
    if ratio.is_finite() && ratio >= (1u64 << 53) as f64 {
        return Err(Error::Config(format!(
            "plant.{field} = {length} s is {ratio:e} sample periods of plant.dt = {dt} s, \
             too many to simulate"
        )));
    }
    let steps = ratio.round();
    if !(ratio.is_finite() && steps >= 1.0 && (ratio - steps).abs() <= 1e-9 * steps.max(1.0)) {
        return Err(Error::Config(format!(
            "plant.{field} = {length} s is not a positive multiple of plant.dt = {dt} s"
        )));
    }
    Ok(steps as usize)
}

impl PlantConfig {
    /// Number of sample steps N in the horizon.
    pub fn steps(&self) -> Result<usize> {
        steps_in(self.horizon, self.dt, "horizon")
    }

    /// Number of sample steps in one reconfiguration frame.
    pub fn frame_steps(&self) -> Result<usize> {
        steps_in(self.frame_length, self.dt, "frame_length")
    }

    /// Checks ranges and that horizon and frame length are whole numbers of samples.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("dt", self.dt),
            ("mass", self.mass),
            ("saturation", self.saturation),
            ("disturbance_width", self.disturbance_width),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Config(format!(
                    "plant.{name} must be finite and > 0, got {v}"
                )));
            }
        }
        let finite = [
            ("spring", self.spring),
            ("damping", self.damping),
            ("cubic_damping", self.cubic_damping),
            ("omega_p", self.omega_p),
            ("disturbance_center", self.disturbance_center),
        ];
        for (name, v) in finite {
            if !v.is_finite() {
                return Err(Error::Config(format!(
                    "plant.{name} must be finite, got {v}"
                )));
            }
        }
        if !(0.0..=1.0).contains(&self.disturbance_rate) {
            return Err(Error::Config(format!(
                "plant.disturbance_rate is a chance per sample and must be in [0, 1], got {}",
                self.disturbance_rate
            )));
        }
        for (name, v) in [
            ("disturbance_std", self.disturbance_std),
            ("velocity_jump_std", self.velocity_jump_std),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "plant.{name} must be finite and >= 0, got {v}"
                )));
            }
        }
        if self.substeps == 0 {
            return Err(Error::Config("plant.substeps must be >= 1".into()));
        }
        if self.frames.is_empty() {
            return Err(Error::Config(
                "plant.frames must hold at least one frame".into(),
            ));
        }
        for (i, f) in self.frames.iter().enumerate() {
            if !(f.mass.is_finite()
                && f.mass > 0.0
                && f.spring.is_finite()
                && f.damping.is_finite())
            {
                return Err(Error::Config(format!(
                    "plant.frames[{i}] needs a finite mass > 0 and finite spring and damping"
                )));
            }
        }
        let steps = self.steps()?;
        self.frame_steps()?;
        let nodes = self
            .substeps
            .checked_mul(2)
            .and_then(|s| s.checked_add(1))
            .and_then(|per_step| per_step.checked_mul(steps));
        if nodes.is_none_or(|n| n > MAX_PLANT_NODES) {
            return Err(Error::Config(format!(
                "plant.horizon / plant.dt = {steps} steps of plant.substeps = {} RK4 substeps \
                 need {} integration nodes, more than the limit of {MAX_PLANT_NODES} \
                 (check plant.horizon, plant.dt and plant.substeps)",
                self.substeps,
                nodes.map_or_else(|| "too many".to_string(), |n| n.to_string()),
            )));
        }
        Ok(())
    }
}

/// The chirp excitation `u(t) = A sin((ω1 - ω0)/T t² + ω0 t + φ) + d_c(t)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExcitationConfig {
    /// Chirp amplitude A.
    pub amplitude: f64,
    /// Standard deviation σ_c of the additive input noise d_c, drawn per sample.
    pub noise_std: f64,
}

impl Default for ExcitationConfig {
    fn default() -> Self {
        ExcitationConfig {
            amplitude: 4.0,
            noise_std: 0.5,
        }
    }
}

/// One dataset split: forced chirp runs and free responses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitConfig {
    /// Number of forced (chirp-excited) runs.
    pub forced: usize,
    /// Number of free-response runs (u = 0).
    pub free: usize,
    /// Chirp start frequency ω0 \[rad/s\].
    pub omega0: f64,
    /// Chirp end frequency ω1 \[rad/s\].
    pub omega1: f64,
    /// Forced runs start from x0 ~ N(0, std²) per state (0 gives x0 = 0).
    pub forced_x0_std: f64,
    /// Free runs start from x0 ~ U(-range, range) per state.
    pub free_x0_range: f64,
    /// Measurement noise N(0, σ_m²) added to every state sample.
    pub measurement_noise_std: f64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitsConfig::default().train
    }
}

/// The four splits: train, validation, test and the ensemble of the realization methods.
///
/// Each split has its own defaults, so a file naming one key of `[splits.test]` keeps the other
/// test defaults (not the train ones): deserialization goes through `PartialSplits`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "PartialSplits")]
pub struct SplitsConfig {
    pub train: SplitConfig,
    pub validation: SplitConfig,
    pub test: SplitConfig,
    pub ensemble: SplitConfig,
}

impl Default for SplitsConfig {
    fn default() -> Self {
        let split = |forced, free, omega0, omega1, forced_x0_std, noise| SplitConfig {
            forced,
            free,
            omega0,
            omega1,
            forced_x0_std,
            free_x0_range: 2.0,
            measurement_noise_std: noise,
        };
        SplitsConfig {
            train: split(40, 0, 0.1, 3.0, 0.5, 1e-3),
            validation: split(8, 4, 0.2, 2.5, 0.5, 0.0),
            test: split(8, 4, 0.3, 3.5, 0.5, 0.0),
            ensemble: split(40, 40, 0.1, 3.0, 0.0, 1e-3),
        }
    }
}

/// The keys a file gives for one split; the rest come from that split's defaults.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PartialSplit {
    forced: Option<usize>,
    free: Option<usize>,
    omega0: Option<f64>,
    omega1: Option<f64>,
    forced_x0_std: Option<f64>,
    free_x0_range: Option<f64>,
    measurement_noise_std: Option<f64>,
}

impl PartialSplit {
    fn over(self, base: SplitConfig) -> SplitConfig {
        SplitConfig {
            forced: self.forced.unwrap_or(base.forced),
            free: self.free.unwrap_or(base.free),
            omega0: self.omega0.unwrap_or(base.omega0),
            omega1: self.omega1.unwrap_or(base.omega1),
            forced_x0_std: self.forced_x0_std.unwrap_or(base.forced_x0_std),
            free_x0_range: self.free_x0_range.unwrap_or(base.free_x0_range),
            measurement_noise_std: self
                .measurement_noise_std
                .unwrap_or(base.measurement_noise_std),
        }
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PartialSplits {
    train: PartialSplit,
    validation: PartialSplit,
    test: PartialSplit,
    ensemble: PartialSplit,
}

impl From<PartialSplits> for SplitsConfig {
    fn from(p: PartialSplits) -> Self {
        let d = SplitsConfig::default();
        SplitsConfig {
            train: p.train.over(d.train),
            validation: p.validation.over(d.validation),
            test: p.test.over(d.test),
            ensemble: p.ensemble.over(d.ensemble),
        }
    }
}

/// LQR weights, reference and closed-loop initial conditions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Position weight q_x.
    pub q_x: f64,
    /// Velocity weight relative to position, q_v / q_x.
    pub q_v_ratio: f64,
    /// Input weight relative to position, r / q_x.
    pub r_ratio: f64,
    /// Reference position as a sum of sines: `r1(t) = Σ amplitude sin(frequency t)`.
    pub reference: Vec<Sine>,
    /// Closed-loop initial states.
    pub initial_conditions: Vec<[f64; 2]>,
    /// The control law: `error-feedback` `u = -K (x - r)` as the paper's Algorithm 1 (the
    /// default), or `optimal` `u = -K x + f` with the tracking LQR's feedforward.
    pub law: TrackingLaw,
}

/// One term `amplitude · sin(frequency · t)` of the reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    pub amplitude: f64,
    /// \[rad/s\]
    pub frequency: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            q_x: 1.0,
            q_v_ratio: 0.1,
            r_ratio: 1e-3,
            reference: vec![
                Sine {
                    amplitude: 2.0,
                    frequency: 0.6,
                },
                Sine {
                    amplitude: 0.5,
                    frequency: 1.7,
                },
            ],
            initial_conditions: vec![[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
            law: TrackingLaw::ErrorFeedback,
        }
    }
}

/// Hyperparameter grids searched on the validation split. The defaults are the methods' own
/// default grids, so `ltvkit identify --tune` searches the same points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuningConfig {
    /// COSMIC λ grid (log10 bounds).
    pub cosmic_lambda: LogGrid,
    /// LTVModels λ grid (log10 bounds).
    pub tv_lambda: LogGrid,
    /// TVERA Hankel sizes, p = q.
    pub tvera_pq: Vec<usize>,
    /// TVOKID observer orders.
    pub tvokid_order: Vec<usize>,
    /// TVOKID Hankel sizes p = q, searched jointly with the observer order: the realization
    /// step needs its own size as much as TVERA does.
    pub tvokid_pq: Vec<usize>,
}

impl Default for TuningConfig {
    fn default() -> Self {
        let tvokid = TvokidGrid::default();
        TuningConfig {
            cosmic_lambda: CosmicGrid::default().lambda,
            tv_lambda: TvGrid::default().lambda,
            tvera_pq: TveraGrid::default().sizes,
            tvokid_order: tvokid.observer_order,
            tvokid_pq: tvokid.sizes,
        }
    }
}

impl TuningConfig {
    pub fn cosmic(&self) -> CosmicGrid {
        CosmicGrid {
            lambda: self.cosmic_lambda,
        }
    }

    pub fn tv(&self) -> TvGrid {
        TvGrid {
            lambda: self.tv_lambda,
        }
    }

    pub fn tvera(&self) -> TveraGrid {
        TveraGrid {
            sizes: self.tvera_pq.clone(),
        }
    }

    pub fn tvokid(&self) -> TvokidGrid {
        TvokidGrid {
            observer_order: self.tvokid_order.clone(),
            sizes: self.tvokid_pq.clone(),
        }
    }
}

impl ControlConfig {
    /// Weights must make a well-posed LQR (R > 0), and there must be something to track from.
    pub fn validate(&self) -> Result<()> {
        let checks = [
            ("q_x", self.q_x, self.q_x > 0.0),
            ("q_v_ratio", self.q_v_ratio, self.q_v_ratio >= 0.0),
            ("r_ratio", self.r_ratio, self.r_ratio > 0.0),
        ];
        for (name, v, ok) in checks {
            if !(v.is_finite() && ok) {
                let bound = if name == "q_v_ratio" { ">= 0" } else { "> 0" };
                return Err(Error::Config(format!(
                    "control.{name} must be finite and {bound}, got {v}"
                )));
            }
        }
        for (i, s) in self.reference.iter().enumerate() {
            if !(s.amplitude.is_finite() && s.frequency.is_finite()) {
                return Err(Error::Config(format!(
                    "control.reference[{i}] needs a finite amplitude and frequency"
                )));
            }
        }
        if self.initial_conditions.is_empty() {
            return Err(Error::Config(
                "control.initial_conditions must hold at least one initial state".into(),
            ));
        }
        if let Some(i) = self
            .initial_conditions
            .iter()
            .position(|x0| x0.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::Config(format!(
                "control.initial_conditions[{i}] must be finite"
            )));
        }
        Ok(())
    }
}

impl Config {
    /// Checks every section that has constraints.
    pub fn validate(&self) -> Result<()> {
        self.plant.validate()?;
        self.control.validate()?;
        self.tuning.cosmic_lambda.validate("tuning.cosmic_lambda")?;
        self.tuning.tv_lambda.validate("tuning.tv_lambda")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_has_1000_steps() {
        let c = Config::default();
        c.validate().unwrap();
        assert_eq!(c.plant.steps().unwrap(), 1000);
        assert_eq!(c.plant.frame_steps().unwrap(), 200);
    }

    #[test]
    fn control_settings_that_make_no_lqr_are_rejected() {
        type Spoil = fn(&mut ControlConfig);
        let cases: [(Spoil, &str); 4] = [
            (|c| c.q_x = 0.0, "control.q_x"),
            (|c| c.r_ratio = f64::NAN, "control.r_ratio"),
            (
                |c| c.initial_conditions.clear(),
                "control.initial_conditions",
            ),
            (
                |c| c.reference[1].frequency = f64::INFINITY,
                "control.reference[1]",
            ),
        ];
        for (spoil, field) in cases {
            let mut c = Config::default();
            spoil(&mut c.control);
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
    }

    #[test]
    fn frame_not_multiple_of_dt_is_rejected() {
        let mut c = Config::default();
        c.plant.frame_length = 2.005;
        c.plant.dt = 0.01;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("frame_length"), "{err}");
    }

    #[test]
    fn log_grid_endpoints() {
        let g = TuningConfig::default().cosmic_lambda.values();
        assert_eq!(g.len(), 25);
        assert!((g[0] - 1e-6).abs() < 1e-20 && (g[24] - 1e6).abs() < 1e-6);
    }
}
