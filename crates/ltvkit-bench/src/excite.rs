//! Open-loop excitation signals (paper eq. chirp).

use std::f64::consts::TAU;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};

use crate::config::ExcitationConfig;

/// The disturbed chirp `u(t_k) = A sin((ω1 - ω0)/T t_k² + ω0 t_k + φ) + d_c(t_k)` at the
/// `steps` sample instants `t_k = k dt`, with `T = steps dt`, the phase `φ ~ U(0, 2π)` drawn
/// first and then `d_c ~ N(0, σ_c²)` drawn per sample, in order.
///
/// The instantaneous frequency `2 (ω1 - ω0)/T t + ω0` sweeps from ω0 at `t = 0`; the quadratic
/// coefficient is the paper's, which ends the sweep at `2 ω1 - ω0`.
pub fn chirp<R: Rng + ?Sized>(
    excitation: &ExcitationConfig,
    omega0: f64,
    omega1: f64,
    dt: f64,
    steps: usize,
    rng: &mut R,
) -> Vec<f64> {
    let horizon = steps as f64 * dt;
    let sweep = if horizon > 0.0 {
        (omega1 - omega0) / horizon
    } else {
        0.0
    };
    let phase: f64 = Uniform::new(0.0, TAU)
        .expect("0 < 2π is a valid range")
        .sample(rng);
    (0..steps)
        .map(|k| {
            let t = k as f64 * dt;
            let noise: f64 = StandardNormal.sample(rng);
            excitation.amplitude * (sweep * t * t + omega0 * t + phase).sin()
                + excitation.noise_std * noise
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn noise_free_chirp_matches_formula_with_its_phase() {
        let ex = ExcitationConfig {
            amplitude: 3.0,
            noise_std: 0.0,
        };
        let u = chirp(&ex, 0.1, 3.0, 0.01, 1000, &mut ChaCha8Rng::seed_from_u64(7));
        // The first draw of the same generator is the phase.
        let phase: f64 = Uniform::new(0.0, TAU)
            .unwrap()
            .sample(&mut ChaCha8Rng::seed_from_u64(7));
        for (k, &uk) in u.iter().enumerate() {
            let t = k as f64 * 0.01;
            let expected = 3.0 * ((2.9 / 10.0) * t * t + 0.1 * t + phase).sin();
            assert!((uk - expected).abs() < 1e-12, "step {k}");
        }
    }

    #[test]
    fn noise_has_the_configured_spread() {
        let ex = ExcitationConfig {
            amplitude: 0.0,
            noise_std: 0.5,
        };
        let u = chirp(
            &ex,
            0.1,
            3.0,
            0.01,
            20_000,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        let mean = u.iter().sum::<f64>() / u.len() as f64;
        let var = u.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / u.len() as f64;
        assert!(mean.abs() < 0.02, "{mean}");
        assert!((var.sqrt() - 0.5).abs() < 0.02, "{}", var.sqrt());
    }
}
