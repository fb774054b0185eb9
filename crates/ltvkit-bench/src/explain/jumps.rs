//! The reconfiguring plants with the frame-boundary velocity jumps off, as configured, and
//! doubled: how much of Table 1's loss on those plants is the jumps, which no model can
//! predict.

use serde::Serialize;

use crate::config::Config;
use crate::plant::{Plant, Scenario};

use super::on_reconfiguring_plants;
use super::probe::{probe, Probe};
use ltvkit::error::Result;

/// Multiples of the configured jump standard deviation.
pub const JUMP_SCALES: [f64; 3] = [0.0, 1.0, 2.0];

/// One reconfiguring plant at one jump size.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JumpPoint {
    pub scenario: Scenario,
    pub jump_std: f64,
    pub probes: Vec<Probe>,
}

/// Both reconfiguring plants at every jump scale, under the configured control law, the
/// points in parallel.
pub fn ablation(config: &Config) -> Result<Vec<JumpPoint>> {
    on_reconfiguring_plants(&JUMP_SCALES, |scenario, scale| {
        let mut c = config.clone();
        c.plant.velocity_jump_std = scale * config.plant.velocity_jump_std;
        let plant = Plant::new(scenario, &c.plant)?;
        Ok(JumpPoint {
            scenario,
            jump_std: c.plant.velocity_jump_std,
            probes: probe(&c, &plant, &[c.control.law])?,
        })
    })
}
