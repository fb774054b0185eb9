//! Named configurations beside the defaults: readings of the paper's unpublished setup.

use std::fmt;
use std::str::FromStr;

use crate::config::{Config, Frame};
use ltvkit::error::{Error, Result};

/// A named configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The paper's collapse of the time-invariant LQR on the reconfiguring plants: a sample
    /// time of 0.1 s, no velocity jumps, and a third frame of mass 0.28. The controller
    /// designed for the nominal mass over-corrects on that frame (its sampled loop is unstable
    /// there) and recovers on the others. The plant keeps the default's RK4 substep of 1 ms.
    PaperSevere,
}

impl Preset {
    pub const ALL: [Preset; 1] = [Preset::PaperSevere];

    pub fn name(self) -> &'static str {
        match self {
            Preset::PaperSevere => "paper-severe",
        }
    }

    /// The configuration: the defaults with the preset's changes.
    pub fn config(self) -> Config {
        let mut c = Config::default();
        match self {
            Preset::PaperSevere => {
                c.plant.dt = 0.1;
                c.plant.substeps = 100;
                c.plant.velocity_jump_std = 0.0;
                c.plant.frames[2] = Frame {
                    mass: 0.28,
                    ..c.plant.frames[2]
                };
            }
        }
        c
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for Preset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
                Error::param(
                    "preset",
                    format!(
                        "unknown preset `{s}` (expected one of {})",
                        names.join(", ")
                    ),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_valid_and_named_by_its_name() {
        for preset in Preset::ALL {
            preset.config().validate().unwrap();
            assert_eq!(preset.name().parse::<Preset>().unwrap(), preset);
        }
        let err = "severe".parse::<Preset>().unwrap_err().to_string();
        assert!(err.contains("paper-severe"), "{err}");
    }
}
