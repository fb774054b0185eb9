//! Parameter schedules `m(t), C_s(t), C_d(t)` of the five scenarios.

use std::f64::consts::FRAC_PI_4;

use crate::config::{Frame, PlantConfig};

use super::Scenario;

/// The physical parameters of the linear part at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameters {
    pub mass: f64,
    pub spring: f64,
    pub damping: f64,
}

impl From<Frame> for Parameters {
    fn from(f: Frame) -> Self {
        Parameters {
            mass: f.mass,
            spring: f.spring,
            damping: f.damping,
        }
    }
}

/// Where the parameters of a scenario come from at time `t`.
///
/// The reconfiguration frame is taken from the sample index, not from `t`, so that a switch
/// happens exactly at a sample instant and never inside a sample period because of rounding
/// in `t / frame_length`.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    scenario: Scenario,
    nominal: Parameters,
    omega_p: f64,
    frames: Vec<Frame>,
    frame_steps: usize,
}

impl Schedule {
    /// From a validated configuration and its frame length in samples (>= 1).
    pub(crate) fn new(scenario: Scenario, config: &PlantConfig, frame_steps: usize) -> Self {
        Schedule {
            scenario,
            nominal: Parameters {
                mass: config.mass,
                spring: config.spring,
                damping: config.damping,
            },
            omega_p: config.omega_p,
            frames: config.frames.clone(),
            frame_steps,
        }
    }

    /// Samples per reconfiguration frame.
    pub fn frame_steps(&self) -> usize {
        self.frame_steps
    }

    /// Index `i` of the reconfiguration frame that sample period `k` belongs to.
    pub fn frame_index(&self, k: usize) -> usize {
        k / self.frame_steps
    }

    /// The frame table entry of frame `i` (the table is cycled).
    pub fn frame(&self, i: usize) -> Parameters {
        self.frames[i % self.frames.len()].into()
    }

    /// `cos²(1.5 ω_p t + π/4)` and `1.5 + cos(ω_p t)`: the multiplicative LTV variations of the
    /// spring and damping constants (paper eq. LTV-parameters).
    pub fn variation(&self, t: f64) -> (f64, f64) {
        let c = (1.5 * self.omega_p * t + FRAC_PI_4).cos();
        (c * c, 1.5 + (self.omega_p * t).cos())
    }

    /// The parameters at time `t` inside sample period `k`.
    pub fn parameters(&self, k: usize, t: f64) -> Parameters {
        match self.scenario {
            Scenario::Ltv | Scenario::Nl | Scenario::Nld => self.varied(self.nominal, t),
            Scenario::InstReconfig => self.frame(self.frame_index(k)),
            Scenario::Reconfig => self.varied(self.frame(self.frame_index(k)), t),
        }
    }

    /// The constant parameters of the time-invariant baseline: the nominal values, or the
    /// frame-0 entry for the reconfiguring scenarios.
    pub fn nominal(&self) -> Parameters {
        if self.scenario.is_reconfiguring() {
            self.frame(0)
        } else {
            self.nominal
        }
    }

    fn varied(&self, base: Parameters, t: f64) -> Parameters {
        let (spring, damping) = self.variation(t);
        Parameters {
            mass: base.mass,
            spring: base.spring * spring,
            damping: base.damping * damping,
        }
    }
}
