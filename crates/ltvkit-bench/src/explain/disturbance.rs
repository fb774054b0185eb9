//! How often the NLD trajectories meet the impulsive disturbance: the expected number of
//! velocity kicks per run (the sum of the per-step kick chances along the recorded states) and
//! the share of samples within one width of the disturbance centre.

use serde::Serialize;

use crate::config::Config;
use crate::experiment::{generate, Split};
use crate::plant::smd::kick_probability;
use crate::plant::Scenario;
use ltvkit::error::Result;

/// One NLD split's exposure to the disturbance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Exposure {
    pub split: Split,
    pub trajectories: usize,
    /// Runs whose expected number of kicks is at least one.
    pub kicked_runs: usize,
    /// Mean over runs of the expected number of kicks.
    pub mean_kicks: f64,
    /// Share of all samples with `|x1 - z_d| < w_d`.
    pub near_share: f64,
}

/// The exposure of the NLD training and test splits.
pub fn exposure(config: &Config) -> Result<Vec<Exposure>> {
    let p = &config.plant;
    [Split::Train, Split::Test]
        .into_iter()
        .map(|split| {
            let data = generate(config, Scenario::Nld, split)?;
            let (mut kicked, mut kicks, mut near, mut samples) = (0, 0.0, 0usize, 0usize);
            for t in data.trajectories() {
                let positions = t.x().row(0);
                let expected: f64 = positions
                    .iter()
                    .take(t.len())
                    .map(|&x1| kick_probability(x1, p))
                    .sum();
                kicked += usize::from(expected >= 1.0);
                kicks += expected;
                near += positions
                    .iter()
                    .filter(|&&x1| (x1 - p.disturbance_center).abs() < p.disturbance_width)
                    .count();
                samples += positions.len();
            }
            let runs = data.trajectories().len();
            Ok(Exposure {
                split,
                trajectories: runs,
                kicked_runs: kicked,
                mean_kicks: kicks / runs as f64,
                near_share: near as f64 / samples as f64,
            })
        })
        .collect()
}
