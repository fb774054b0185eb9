//! How far the reconfiguration frames may depart from the nominal plant before the
//! time-invariant controller collapses. A severity `s` scales each frame's mass in log space,
//! `m_nom (m_frame / m_nom)^s` (0: the nominal mass on every frame, 1: the configured table),
//! springs and dampers as configured: a frame lighter than the design mass is what makes the
//! sampled time-invariant loop over-correct. The paper's three controllers are tracked on each.

use serde::Serialize;

use crate::config::{Config, Frame};
use crate::plant::{Plant, Scenario};
use crate::study::ModelId;
use crate::tracking::{reference, weights};
use ltvkit::control::{design, TrackingLaw};
use ltvkit::error::Result;

use super::on_reconfiguring_plants;
use super::probe::{self, probe, Probe};

/// The severities swept.
pub const SEVERITIES: [f64; 9] = [0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 9.0, 10.0, 12.0];

/// The laws compared at every severity: the paper's, then the tracking LQR's optimal one.
pub const LAWS: [TrackingLaw; 2] = [TrackingLaw::ErrorFeedback, TrackingLaw::Optimal];

/// One reconfiguring plant at one severity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeverityPoint {
    pub scenario: Scenario,
    pub severity: f64,
    /// The lightest frame's mass relative to the nominal mass.
    pub lightest_mass_ratio: f64,
    /// The largest closed-loop spectral radius, over the frames, of the time-invariant gain on
    /// the plant's linearization at the frame's first step: above 1 the controller designed on
    /// the nominal model is unstable on that frame.
    pub time_invariant_radius: f64,
    /// Empty when the plant could not be simulated at this severity (see `failure`).
    pub probes: Vec<Probe>,
    /// Why there are no probes: a frame so light that the simulation diverges.
    pub failure: Option<String>,
}

impl SeverityPoint {
    /// The mean tracking error of `model` under `law` ([`probe::tracking`]).
    pub fn tracking(&self, model: ModelId, law: TrackingLaw) -> Option<f64> {
        probe::tracking(&self.probes, model, law)
    }

    /// The time-invariant / COSMIC ratio under `law` ([`probe::collapse_ratio`]).
    pub fn collapse_ratio(&self, law: TrackingLaw) -> Option<f64> {
        probe::collapse_ratio(&self.probes, law)
    }
}

/// The first point of `scenario` at which the time-invariant controller's mean error is at
/// least `factor` times COSMIC's under `law` (or diverged).
pub fn first_collapse(
    points: &[SeverityPoint],
    scenario: Scenario,
    law: TrackingLaw,
    factor: f64,
) -> Option<&SeverityPoint> {
    points
        .iter()
        .filter(|p| p.scenario == scenario)
        .find(|p| p.collapse_ratio(law).is_some_and(|r| r >= factor))
}

/// `p_nom (p / p_nom)^s` when both are positive, else `p_nom + s (p - p_nom)`.
fn scaled(nominal: f64, value: f64, severity: f64) -> f64 {
    if nominal > 0.0 && value > 0.0 {
        nominal * (value / nominal).powf(severity)
    } else {
        nominal + severity * (value - nominal)
    }
}

/// `config` with its frame masses at `severity`.
pub fn severe(config: &Config, severity: f64) -> Config {
    let mut c = config.clone();
    let p = &config.plant;
    c.plant.frames = p
        .frames
        .iter()
        .map(|f| Frame {
            mass: scaled(p.mass, f.mass, severity),
            spring: f.spring,
            damping: f.damping,
        })
        .collect();
    c
}

/// Spectral radius of a 2 x 2 matrix `[a b; c d]`.
fn spectral_radius(a: f64, b: f64, c: f64, d: f64) -> f64 {
    let (half_trace, det) = (0.5 * (a + d), a * d - b * c);
    let disc = half_trace * half_trace - det;
    if disc >= 0.0 {
        (half_trace.abs() + disc.sqrt()).max((half_trace.abs() - disc.sqrt()).abs())
    } else {
        det.sqrt()
    }
}

/// The worst frame's closed-loop spectral radius of the time-invariant LQR gain.
fn time_invariant_radius(config: &Config, plant: &Plant) -> Result<f64> {
    let nominal = plant.nominal_lti()?;
    let truth = plant.linearization()?;
    let w = weights(&config.control, 1)?;
    let lqr = design(
        &nominal,
        &w,
        &reference(&config.control, plant.dt(), plant.steps()),
    )?;
    let frame_steps = plant.schedule().frame_steps();
    Ok((0..plant.steps())
        .step_by(frame_steps)
        .map(|k| {
            let (a, b, gain) = (truth.a(k), truth.b(k), &lqr.k[k]);
            let closed = a - b * gain;
            spectral_radius(
                closed[(0, 0)],
                closed[(0, 1)],
                closed[(1, 0)],
                closed[(1, 1)],
            )
        })
        .fold(0.0, f64::max))
}

/// The sweep over `severities` on both reconfiguring plants, its points in parallel.
pub fn sweep(config: &Config, severities: &[f64]) -> Result<Vec<SeverityPoint>> {
    on_reconfiguring_plants(severities, |scenario, severity| {
        point(config, scenario, severity)
    })
}

/// One plant at one severity.
fn point(config: &Config, scenario: Scenario, severity: f64) -> Result<SeverityPoint> {
    let c = severe(config, severity);
    let plant = Plant::new(scenario, &c.plant)?;
    let lightest = c
        .plant
        .frames
        .iter()
        .map(|f| f.mass)
        .fold(f64::INFINITY, f64::min);
    let (probes, failure) = match probe(&c, &plant, &LAWS) {
        Ok(probes) => (probes, None),
        Err(e) => (Vec::new(), Some(e.to_string())),
    };
    Ok(SeverityPoint {
        scenario,
        severity,
        lightest_mass_ratio: lightest / c.plant.mass,
        time_invariant_radius: time_invariant_radius(&c, &plant)?,
        probes,
        failure,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2;

    #[test]
    fn spectral_radius_equals_the_eigenvalues_modulus() {
        for m in [
            [0.5, 1.0, -2.0, 0.3],
            [1.2, 0.1, 0.4, -1.5],
            [0.0, 1.0, -1.0, 0.0],
            [-1.4, 0.0, 0.0, 0.2],
        ] {
            let eig = Matrix2::new(m[0], m[1], m[2], m[3]).complex_eigenvalues();
            let expected = eig.iter().map(|z| z.norm()).fold(0.0, f64::max);
            let got = spectral_radius(m[0], m[1], m[2], m[3]);
            assert!((got - expected).abs() < 1e-12, "{m:?}: {got} vs {expected}");
        }
    }

    #[test]
    fn severity_zero_is_the_nominal_mass_one_the_table_two_its_square() {
        let config = Config::default();
        let severities = [0.0, 1.0, 2.0].map(|s| severe(&config, s));
        for (i, f) in config.plant.frames.iter().enumerate() {
            let [zero, one, two] = severities.each_ref().map(|c| c.plant.frames[i]);
            assert_eq!(zero.mass, config.plant.mass);
            assert!((one.mass - f.mass).abs() < 1e-15);
            assert!((two.mass - f.mass * f.mass / config.plant.mass).abs() < 1e-15);
            for s in [zero, one, two] {
                assert_eq!((s.spring, s.damping), (f.spring, f.damping));
            }
        }
        assert_eq!(scaled(1.0, -0.5, 2.0), 1.0 + 2.0 * (-1.5));
    }
}
