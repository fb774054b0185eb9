//! Spring-mass-damper dynamics `m z̈ = -C_s z - c_d(ż) + ext(u)` in first-order form.

use super::integrate::Lanes;
use crate::config::PlantConfig;

/// The coefficients of the state derivative at one instant, divided through by the mass once
/// so that the RK4 inner loop is pure multiply-add.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// `C_s / m`.
    pub stiffness: f64,
    /// `C_d / m`.
    pub damping: f64,
    /// `C_d3 / m` (zero for the linear scenarios).
    pub cubic_damping: f64,
    /// `1 / m`.
    pub gain: f64,
}

/// `ẋ = [x2, -C_s/m x1 - C_d/m x2 - C_d3/m x2³ + u/m]` for every lane, with `u` already passed
/// through the input nonlinearity.
#[inline(always)]
pub fn derivative<const L: usize>(c: &Coefficients, x: &Lanes<L>, u: &[f64; L]) -> Lanes<L> {
    Lanes {
        position: x.velocity,
        velocity: std::array::from_fn(|i| {
            let v = x.velocity[i];
            -c.stiffness * x.position[i] - c.damping * v - c.cubic_damping * v * v * v
                + c.gain * u[i]
        }),
    }
}

/// The symmetric saturation `sat_U(u) = clamp(u, -U, U)`.
#[inline]
pub fn saturate(u: f64, limit: f64) -> f64 {
    u.clamp(-limit, limit)
}

/// The chance of an NLD velocity kick in a sample period that starts at position `x1`:
/// `ρ_d exp(-(x1 - z_d)² / (2 w_d²))`.
#[inline]
pub fn kick_probability(x1: f64, c: &PlantConfig) -> f64 {
    let r = (x1 - c.disturbance_center) / c.disturbance_width;
    c.disturbance_rate * (-0.5 * r * r).exp()
}
