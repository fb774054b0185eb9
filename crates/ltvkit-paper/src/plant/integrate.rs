//! Fixed-step fourth-order Runge–Kutta on the two-state plant, allocation-free.

/// Sum `x + s v` of two states.
#[inline(always)]
fn axpy(x: [f64; 2], s: f64, v: [f64; 2]) -> [f64; 2] {
    [x[0] + s * v[0], x[1] + s * v[1]]
}

/// Integrates `ẋ = f(j, x)` over `substeps` RK4 steps of width `h`.
///
/// The right-hand side is addressed by half-substep index `j = 0..=2 * substeps` (time
/// `t_start + j h / 2`) rather than by time, so that time-varying coefficients can be evaluated
/// once per node and looked up: RK4 needs them at the start, middle and end of each substep.
#[inline]
pub fn rk4<F>(mut f: F, x: [f64; 2], h: f64, substeps: usize) -> [f64; 2]
where
    F: FnMut(usize, [f64; 2]) -> [f64; 2],
{
    let mut x = x;
    for s in 0..substeps {
        let j = 2 * s;
        let k1 = f(j, x);
        let k2 = f(j + 1, axpy(x, 0.5 * h, k1));
        let k3 = f(j + 1, axpy(x, 0.5 * h, k2));
        let k4 = f(j + 2, axpy(x, h, k3));
        x = [
            x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        ];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_oscillator_is_fourth_order_accurate() {
        // ẋ1 = x2, ẋ2 = -x1 from (1, 0): x(t) = (cos t, -sin t).
        let f = |_: usize, x: [f64; 2]| [x[1], -x[0]];
        let err = |substeps: usize| {
            let x = rk4(f, [1.0, 0.0], 1.0 / substeps as f64, substeps);
            ((x[0] - 1f64.cos()).powi(2) + (x[1] + 1f64.sin()).powi(2)).sqrt()
        };
        let (coarse, fine) = (err(10), err(20));
        assert!(fine < 1e-7, "{fine}");
        // Halving h divides a fourth-order global error by about 16.
        assert!(
            (coarse / fine) > 14.0 && (coarse / fine) < 18.0,
            "{}",
            coarse / fine
        );
    }

    #[test]
    fn time_dependent_right_hand_side_uses_the_right_nodes() {
        // ẋ1 = t on [0, 1] with t = j h / 2: exact for RK4 (Simpson's rule on a polynomial).
        let h = 0.25;
        let x = rk4(|j, _| [j as f64 * h / 2.0, 0.0], [0.0, 0.0], h, 4);
        assert!((x[0] - 0.5).abs() < 1e-15);
    }
}
