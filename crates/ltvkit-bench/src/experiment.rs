//! Dataset generation: the training, validation, test and ensemble splits of the study,
//! simulated on the true plants.
//!
//! Every random draw comes from [`rng_for`]: a ChaCha8 generator keyed by (seed, scenario,
//! split, trajectory index) with one stream per purpose, so a trajectory's data does not depend
//! on how many other trajectories there are, in which order they run, or on how many threads.

use std::fmt;
use std::str::FromStr;

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, StandardUniform};
use rayon::prelude::*;

use crate::config::{Config, ExcitationConfig, SplitConfig, SplitsConfig};
use crate::excite;
use crate::plant::{Plant, Scenario, LANES};
use ltvkit::data::Dataset;
use ltvkit::error::{Error, Result};

/// The random streams of one trajectory (the `stream` argument of [`rng_for`]).
pub mod stream {
    /// Initial state draw.
    pub const INITIAL_STATE: u64 = 0;
    /// Chirp phase and input noise `d_c`.
    pub const EXCITATION: u64 = 1;
    /// Plant disturbances: NLD `ξ_k`, velocity jumps `d_v`.
    pub const PLANT: u64 = 2;
    /// Measurement noise on the recorded states.
    pub const MEASUREMENT: u64 = 3;
    /// Plant disturbances of closed-loop runs on the true plant (control study).
    pub const CLOSED_LOOP: u64 = 4;
    // Streams from 16 on are free for other purposes.
}

/// A dataset split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Validation,
    Test,
    /// Training data of the ensemble methods (TVERA, TVOKID): forced runs from rest plus free
    /// responses.
    Ensemble,
}

impl Split {
    pub const ALL: [Split; 4] = [
        Split::Train,
        Split::Validation,
        Split::Test,
        Split::Ensemble,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::Ensemble => "ensemble",
        }
    }

    /// This split's section of the configuration.
    pub fn config(self, splits: &SplitsConfig) -> &SplitConfig {
        match self {
            Split::Train => &splits.train,
            Split::Validation => &splits.validation,
            Split::Test => &splits.test,
            Split::Ensemble => &splits.ensemble,
        }
    }

    fn index(self) -> u64 {
        match self {
            Split::Train => 0,
            Split::Validation => 1,
            Split::Test => 2,
            Split::Ensemble => 3,
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for Split {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Split::ALL
            .into_iter()
            .find(|sp| sp.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "split",
                    format!(
                        "unknown split `{s}` (expected one of train, validation, test, ensemble)"
                    ),
                )
            })
    }
}

/// SplitMix64 finalizer: a fixed, documented bijection (unlike `std`'s hashers, which may
/// change between Rust releases).
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn scenario_index(scenario: Scenario) -> u64 {
    Scenario::ALL
        .iter()
        .position(|&s| s == scenario)
        .expect("ALL lists every scenario") as u64
}

/// The generator of one purpose (`stream`, see [`stream`]) of one trajectory.
///
/// The 256-bit key is four SplitMix64 outputs of a chain over (seed, scenario, split,
/// trajectory); the purpose selects a ChaCha stream, so the streams of one key never overlap.
pub fn rng_for(
    seed: u64,
    scenario: Scenario,
    split: Split,
    trajectory: usize,
    stream: u64,
) -> ChaCha8Rng {
    let mut h = splitmix64(seed);
    for v in [scenario_index(scenario), split.index(), trajectory as u64] {
        h = splitmix64(h ^ splitmix64(v.wrapping_add(0xA076_1D64_78BD_642F)));
    }
    let mut key = [0u8; 32];
    for (i, chunk) in key.chunks_exact_mut(8).enumerate() {
        h = splitmix64(h.wrapping_add(i as u64));
        chunk.copy_from_slice(&h.to_le_bytes());
    }
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(stream);
    rng
}

/// The most values (states and inputs) one generated dataset may hold: 2^28 values are 2 GiB.
/// The default splits hold at most 80 runs of 3002 values.
pub const MAX_DATASET_VALUES: usize = 1 << 28;

/// Bytes of a generated dataset of `forced + free` trajectories of `steps` steps (2 states,
/// 1 input: `3 N + 2` values each), or an error naming `trajectories` when it would hold more
/// than [`MAX_DATASET_VALUES`] values.
pub fn dataset_bytes(forced: usize, free: usize, steps: usize) -> Result<u64> {
    let values = forced
        .checked_add(free)
        .and_then(|runs| runs.checked_mul(3 * steps + 2));
    match values {
        Some(v) if v <= MAX_DATASET_VALUES => Ok(8 * v as u64),
        _ => Err(Error::param(
            "trajectories",
            format!(
                "forced = {forced} and free = {free} runs of {steps} steps exceed the limit of \
                 {MAX_DATASET_VALUES} values in one dataset"
            ),
        )),
    }
}

/// The split of `config` for `scenario`, with the master seed `config.seed`.
pub fn generate(config: &Config, scenario: Scenario, split: Split) -> Result<Dataset> {
    generate_with(config, scenario, split, config.seed, None, None)
}

/// As [`generate`] with an explicit seed and optional overrides of the forced / free counts.
pub fn generate_with(
    config: &Config,
    scenario: Scenario,
    split: Split,
    seed: u64,
    forced: Option<usize>,
    free: Option<usize>,
) -> Result<Dataset> {
    let plant = Plant::new(scenario, &config.plant)?;
    generate_on(&plant, config, split, seed, forced, free)
}

/// As [`generate_with`] on an already built plant (its configuration replaces `config.plant`).
///
/// Forced runs come first, then free runs; trajectories are simulated [`LANES`] side by side,
/// the groups in parallel, and collected in index order.
pub fn generate_on(
    plant: &Plant,
    config: &Config,
    split: Split,
    seed: u64,
    forced: Option<usize>,
    free: Option<usize>,
) -> Result<Dataset> {
    let split_config = split.config(&config.splits);
    check_split(split, split_config)?;
    check_excitation(&config.excitation)?;
    let forced = forced.unwrap_or(split_config.forced);
    let free = free.unwrap_or(split_config.free);
    if forced == 0 && free == 0 {
        return Err(Error::insufficient(
            format!("split {split} has no trajectories (forced = 0, free = 0)"),
            1,
            0,
        ));
    }
    dataset_bytes(forced, free, plant.steps())?;
    let job = Job {
        plant,
        excitation: &config.excitation,
        split_config,
        split,
        seed,
    };
    let total = forced + free;
    let runs: Vec<_> = (0..total.div_ceil(LANES))
        .into_par_iter()
        .map(|c| job.trajectories(c * LANES, LANES.min(total - c * LANES), forced))
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .flatten()
        .collect();
    // Validated here, so that a diverging simulation is reported with its trajectory index.
    Dataset::from_parts(runs, plant.dt(), 0.0).map_err(|e| match e {
        Error::NonFinite { what } => Error::NonFinite {
            what: format!(
                "the {} {split} split (seed {seed}; the simulation diverged, check the \
                 plant's dt and substeps): {what}",
                plant.scenario()
            ),
        },
        other => other,
    })
}

/// The `(x, u, free)` parts of one generated trajectory.
type TrajectoryParts = (DMatrix<f64>, DMatrix<f64>, bool);

/// What every trajectory of one split shares.
struct Job<'a> {
    plant: &'a Plant,
    excitation: &'a ExcitationConfig,
    split_config: &'a SplitConfig,
    split: Split,
    seed: u64,
}

impl Job<'_> {
    fn rng(&self, trajectory: usize, stream: u64) -> ChaCha8Rng {
        rng_for(
            self.seed,
            self.plant.scenario(),
            self.split,
            trajectory,
            stream,
        )
    }

    /// The initial state and the commands of trajectory `l`.
    fn inputs(&self, l: usize, free: bool) -> ([f64; 2], Vec<f64>) {
        let n = self.plant.steps();
        let sc = self.split_config;
        let mut rng = self.rng(l, stream::INITIAL_STATE);
        let x0 = if free {
            let mut draw = || {
                let v: f64 = StandardUniform.sample(&mut rng);
                sc.free_x0_range * (2.0 * v - 1.0)
            };
            [draw(), draw()]
        } else {
            let mut draw = || {
                let v: f64 = StandardNormal.sample(&mut rng);
                sc.forced_x0_std * v
            };
            [draw(), draw()]
        };
        let u = if free {
            vec![0.0; n]
        } else {
            let mut rng = self.rng(l, stream::EXCITATION);
            excite::chirp(
                self.excitation,
                sc.omega0,
                sc.omega1,
                self.plant.dt(),
                n,
                &mut rng,
            )
        };
        (x0, u)
    }

    /// The `(x, u, free)` parts of trajectories `first..first + count` (at most [`LANES`]),
    /// simulated side by side.
    fn trajectories(
        &self,
        first: usize,
        count: usize,
        forced: usize,
    ) -> Result<Vec<TrajectoryParts>> {
        let runs: Vec<usize> = (first..first + count).collect();
        let (x0, u): (Vec<[f64; 2]>, Vec<Vec<f64>>) =
            runs.iter().map(|&l| self.inputs(l, l >= forced)).unzip();
        let mut rngs: Vec<ChaCha8Rng> = runs.iter().map(|&l| self.rng(l, stream::PLANT)).collect();
        let states = self.plant.simulate_lanes(
            &x0,
            &u.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            &mut rngs.iter_mut().collect::<Vec<_>>(),
        )?;
        let noise_std = self.split_config.measurement_noise_std;
        Ok(runs
            .iter()
            .zip(states)
            .zip(u)
            .map(|((&l, states), u)| {
                let mut x = DMatrix::zeros(2, states.len());
                let mut noise = self.rng(l, stream::MEASUREMENT);
                for (k, s) in states.iter().enumerate() {
                    for i in 0..2 {
                        let e: f64 = StandardNormal.sample(&mut noise);
                        x[(i, k)] = s[i] + noise_std * e;
                    }
                }
                (x, DMatrix::from_row_slice(1, u.len(), &u), l >= forced)
            })
            .collect())
    }
}

fn check_split(split: Split, c: &SplitConfig) -> Result<()> {
    let finite = [("omega0", c.omega0), ("omega1", c.omega1)];
    for (name, v) in finite {
        if !v.is_finite() {
            return Err(Error::Config(format!(
                "splits.{split}.{name} must be finite, got {v}"
            )));
        }
    }
    let non_negative = [
        ("forced_x0_std", c.forced_x0_std),
        ("free_x0_range", c.free_x0_range),
        ("measurement_noise_std", c.measurement_noise_std),
    ];
    for (name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Config(format!(
                "splits.{split}.{name} must be finite and >= 0, got {v}"
            )));
        }
    }
    Ok(())
}

fn check_excitation(c: &ExcitationConfig) -> Result<()> {
    if !c.amplitude.is_finite() {
        return Err(Error::Config(format!(
            "excitation.amplitude must be finite, got {}",
            c.amplitude
        )));
    }
    if !(c.noise_std.is_finite() && c.noise_std >= 0.0) {
        return Err(Error::Config(format!(
            "excitation.noise_std must be finite and >= 0, got {}",
            c.noise_std
        )));
    }
    Ok(())
}
