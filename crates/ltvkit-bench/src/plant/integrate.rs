//! Fixed-step fourth-order Runge–Kutta on the two-state plant, allocation-free, for `L` runs
//! side by side.

/// The states of `L` runs, positions and velocities apart. One RK4 pass over the lanes gives
/// every run exactly the operations it would get alone, with the runs' arithmetic independent
/// of each other, which keeps the floating-point units busy where a single run waits on its
/// own chain of dependencies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lanes<const L: usize> {
    pub position: [f64; L],
    pub velocity: [f64; L],
}

impl<const L: usize> Lanes<L> {
    /// Every lane at rest.
    pub const ZERO: Lanes<L> = Lanes {
        position: [0.0; L],
        velocity: [0.0; L],
    };

    /// Lane `i` as `[position, velocity]`.
    #[inline(always)]
    pub fn get(&self, i: usize) -> [f64; 2] {
        [self.position[i], self.velocity[i]]
    }

    #[inline(always)]
    pub fn set(&mut self, i: usize, x: [f64; 2]) {
        self.position[i] = x[0];
        self.velocity[i] = x[1];
    }

    /// `self + s v`, lane by lane.
    #[inline(always)]
    fn axpy(&self, s: f64, v: &Lanes<L>) -> Lanes<L> {
        Lanes {
            position: std::array::from_fn(|i| self.position[i] + s * v.position[i]),
            velocity: std::array::from_fn(|i| self.velocity[i] + s * v.velocity[i]),
        }
    }
}

/// `x + h/6 (k1 + 2 k2 + 2 k3 + k4)` for one lane's component.
#[inline(always)]
fn combine(x: f64, h: f64, k1: f64, k2: f64, k3: f64, k4: f64) -> f64 {
    x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// Integrates `ẋ = f(j, x)` over `substeps` RK4 steps of width `h`.
///
/// The right-hand side is addressed by half-substep index `j = 0..=2 * substeps` (time
/// `t_start + j h / 2`) rather than by time, so that time-varying coefficients can be evaluated
/// once per node and looked up: RK4 needs them at the start, middle and end of each substep.
#[inline]
pub fn rk4<const L: usize, F>(mut f: F, x: Lanes<L>, h: f64, substeps: usize) -> Lanes<L>
where
    F: FnMut(usize, &Lanes<L>) -> Lanes<L>,
{
    let mut x = x;
    for s in 0..substeps {
        let j = 2 * s;
        let k1 = f(j, &x);
        let k2 = f(j + 1, &x.axpy(0.5 * h, &k1));
        let k3 = f(j + 1, &x.axpy(0.5 * h, &k2));
        let k4 = f(j + 2, &x.axpy(h, &k3));
        x = Lanes {
            position: std::array::from_fn(|i| {
                combine(
                    x.position[i],
                    h,
                    k1.position[i],
                    k2.position[i],
                    k3.position[i],
                    k4.position[i],
                )
            }),
            velocity: std::array::from_fn(|i| {
                combine(
                    x.velocity[i],
                    h,
                    k1.velocity[i],
                    k2.velocity[i],
                    k3.velocity[i],
                    k4.velocity[i],
                )
            }),
        };
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(x: [f64; 2]) -> Lanes<1> {
        let mut lanes = Lanes::ZERO;
        lanes.set(0, x);
        lanes
    }

    /// `ẋ1 = x2, ẋ2 = -x1`.
    fn oscillator<const L: usize>(_: usize, x: &Lanes<L>) -> Lanes<L> {
        Lanes {
            position: x.velocity,
            velocity: x.position.map(|p| -p),
        }
    }

    #[test]
    fn harmonic_oscillator_is_fourth_order_accurate() {
        // From (1, 0): x(t) = (cos t, -sin t).
        let err = |substeps: usize| {
            let x = rk4(oscillator, one([1.0, 0.0]), 1.0 / substeps as f64, substeps).get(0);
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
        let ramp = |j: usize, _: &Lanes<1>| Lanes {
            position: [j as f64 * h / 2.0],
            velocity: [0.0],
        };
        let x = rk4(ramp, Lanes::ZERO, h, 4);
        assert!((x.position[0] - 0.5).abs() < 1e-15);
    }

    /// A nonlinear, time-dependent right-hand side, so that lanes would differ if mixed.
    fn nonlinear<const L: usize>(j: usize, x: &Lanes<L>) -> Lanes<L> {
        Lanes {
            position: x.velocity,
            velocity: std::array::from_fn(|i| {
                -x.position[i] - 0.3 * x.velocity[i].powi(3) + j as f64 * 1e-3
            }),
        }
    }

    #[test]
    fn each_lane_is_bitwise_its_run_alone() {
        let start = [[0.4, -1.2], [1e-3, 2.5], [-3.0, 0.7]];
        let mut lanes = Lanes::<3>::ZERO;
        for (i, x) in start.iter().enumerate() {
            lanes.set(i, *x);
        }
        let together = rk4(nonlinear, lanes, 0.05, 7);
        for (i, x) in start.iter().enumerate() {
            let alone = rk4(nonlinear, one(*x), 0.05, 7).get(0);
            assert_eq!(together.get(i).map(f64::to_bits), alone.map(f64::to_bits));
        }
    }
}
