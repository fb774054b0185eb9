//! Output-COSMIC's state step: for fixed A(k), B(k), the states of one trajectory that minimize
//! `Σ_k ‖y(k) - H x(k)‖²_{R⁻¹} + Σ_k ‖x(k+1) - A(k) x(k) - B(k) u(k)‖²`, the RTS smoother with
//! unit process noise, solved as the block tridiagonal normal equations (a forward
//! elimination and a back substitution).

use crate::error::{Error, Result};
use crate::linalg::dot::dot;
use crate::linalg::small::{cholesky_in_place, cholesky_solve_in_place, gemm};
use crate::model::LtvModel;

/// The weights of the observation term: `Hᵀ R⁻¹ H` (`n x n`) and `Hᵀ R⁻¹` (`n x ny`).
pub(super) struct Observation {
    pub gram: Vec<f64>,
    pub weight: Vec<f64>,
    pub n: usize,
    pub ny: usize,
}

/// The pivot factors and right-hand sides of one trajectory's elimination, and scratch,
/// reused across trajectories and iterations.
#[derive(Default)]
pub(super) struct SmootherWorkspace {
    pivots: Vec<f64>,
    rhs: Vec<f64>,
    coupling: Vec<f64>,
    scratch: Vec<f64>,
}

/// Writes the smoothed states of one trajectory (`y`: `N+1` outputs, `u`: `N` inputs, both
/// sample after sample) into `states` (`N+1` samples of `n`). `index` names the trajectory in
/// errors.
pub(super) fn smooth(
    model: &LtvModel,
    obs: &Observation,
    (y, u): (&[f64], &[f64]),
    index: usize,
    states: &mut [f64],
    ws: &mut SmootherWorkspace,
) -> Result<()> {
    let (n, ny, q) = (obs.n, obs.ny, model.n_inputs());
    let steps = y.len() / ny - 1;
    let nn = n * n;
    ws.pivots.resize((steps + 1) * nn, 0.0);
    ws.rhs.resize((steps + 1) * n, 0.0);
    ws.coupling.resize(nn, 0.0);
    ws.scratch.resize(2 * n, 0.0);
    // b(k) = B(k) u(k) into `out`.
    let drive = |k: usize, out: &mut [f64]| {
        out.fill(0.0);
        let b = model.b_slice(k);
        for (j, &uj) in u[k * q..(k + 1) * q].iter().enumerate() {
            for (o, &bij) in out.iter_mut().zip(&b[j * n..(j + 1) * n]) {
                *o += bij * uj;
            }
        }
    };
    for k in 0..=steps {
        // S_k = HᵀR⁻¹H + [k > 0] I + [k < N] A(k)ᵀA(k) and
        // Θ_k = HᵀR⁻¹ y(k) + [k > 0] b(k-1) - [k < N] A(k)ᵀ b(k).
        let (done, rest) = ws.pivots.split_at_mut(k * nn);
        let pivot = &mut rest[..nn];
        let (solved, rest) = ws.rhs.split_at_mut(k * n);
        let rhs = &mut rest[..n];
        pivot.copy_from_slice(&obs.gram);
        let yk = &y[k * ny..(k + 1) * ny];
        for (i, r) in rhs.iter_mut().enumerate() {
            *r = (0..ny).map(|j| obs.weight[i + j * n] * yk[j]).sum();
        }
        let (before, after) = ws.scratch.split_at_mut(n);
        if k > 0 {
            for i in 0..n {
                pivot[i + i * n] += 1.0;
            }
            drive(k - 1, before);
            rhs.iter_mut().zip(before.iter()).for_each(|(r, b)| *r += b);
        }
        if k < steps {
            let a = model.a_slice(k);
            drive(k, after);
            for j in 0..n {
                let aj = &a[j * n..(j + 1) * n];
                for i in 0..n {
                    let ai = &a[i * n..(i + 1) * n];
                    pivot[i + j * n] += dot(ai, aj);
                }
                rhs[j] -= dot(aj, after);
            }
        }
        if k > 0 {
            // Λ_k = S_k - A(k-1) Λ_{k-1}⁻¹ A(k-1)ᵀ and z_k = Θ_k + A(k-1) Λ_{k-1}⁻¹ z_{k-1}.
            let previous = &done[(k - 1) * nn..];
            let a = model.a_slice(k - 1);
            for j in 0..n {
                for i in 0..n {
                    ws.coupling[i + j * n] = a[j + i * n];
                }
            }
            cholesky_solve_in_place(previous, n, &mut ws.coupling, n);
            gemm(pivot, -1.0, a, &ws.coupling, (n, n, n), 1.0);
            before.copy_from_slice(&solved[(k - 1) * n..]);
            cholesky_solve_in_place(previous, n, before, 1);
            gemm(rhs, 1.0, a, before, (n, n, 1), 1.0);
        }
        cholesky_in_place(pivot, n).map_err(|_| Error::NotPositiveDefinite {
            what: format!(
                "Output-COSMIC state step, trajectory {index}, step {k} (the outputs and the \
                 model do not determine the states there)"
            ),
            block: k,
        })?;
    }
    // x_N = Λ_N⁻¹ z_N and x_k = Λ_k⁻¹ (z_k + A(k)ᵀ x_{k+1}).
    for k in (0..=steps).rev() {
        let (current, next) = states[k * n..].split_at_mut(n);
        current.copy_from_slice(&ws.rhs[k * n..(k + 1) * n]);
        if k < steps {
            let a = model.a_slice(k);
            for (j, xj) in current.iter_mut().enumerate() {
                *xj += dot(&a[j * n..(j + 1) * n], &next[..n]);
            }
        }
        cholesky_solve_in_place(&ws.pivots[k * nn..(k + 1) * nn], n, current, 1);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::ops::AddAssign;

    use nalgebra::{DMatrix, DVector};
    use proptest::prelude::*;

    use super::*;

    /// Pseudo-random values in [-1, 1), one stream per `(i, seed)`.
    fn value(i: usize, seed: u64) -> f64 {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed * 1_000_003 + i as u64);
        rng.random_range(-1.0..1.0)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// The smoothed states are the minimizer of the state step's objective: they solve its
        /// dense normal equations to a residual of 1e-12 relative (on trajectories long enough
        /// for the outputs to determine the states: (N + 1) ny >= n).
        #[test]
        fn states_solve_the_dense_normal_equations(
            n in 1usize..5,
            ny in 1usize..4,
            q in 0usize..3,
            extra in 0usize..8,
            seed in 0u64..10_000,
        ) {
            let steps = n + extra;
            let a: Vec<DMatrix<f64>> = (0..steps)
                .map(|k| DMatrix::from_fn(n, n, |i, j| 0.6 * value(k * 97 + i * 13 + j, seed)))
                .collect();
            let b: Vec<DMatrix<f64>> = (0..steps)
                .map(|k| DMatrix::from_fn(n, q, |i, j| value(k * 89 + i * 7 + j + 5000, seed)))
                .collect();
            let model = LtvModel::new(a.clone(), b.clone(), 1.0).unwrap();
            let h = DMatrix::from_fn(ny, n, |i, j| value(i * 31 + j + 9000, seed));
            let root = DMatrix::from_fn(ny, ny, |i, j| value(i * 17 + j + 7000, seed));
            let precision = &root * root.transpose() + DMatrix::identity(ny, ny);
            let y = DMatrix::from_fn(ny, steps + 1, |i, k| value(i * 3 + k * 11 + 3000, seed));
            let u = DMatrix::from_fn(q, steps, |i, k| value(i * 5 + k * 19 + 4000, seed));
            let obs = Observation {
                gram: (h.transpose() * &precision * &h).as_slice().to_vec(),
                weight: (h.transpose() * &precision).as_slice().to_vec(),
                n,
                ny,
            };
            let mut states = vec![0.0; (steps + 1) * n];
            smooth(&model, &obs, (y.as_slice(), u.as_slice()), 0, &mut states, &mut SmootherWorkspace::default()).unwrap();
            // J(x) = Σ (y - Hx)ᵀ R⁻¹ (y - Hx) + Σ ‖x' - A x - b‖²: its Hessian and gradient at 0.
            let size = (steps + 1) * n;
            let mut hessian = DMatrix::zeros(size, size);
            let mut rhs = DVector::zeros(size);
            for k in 0..=steps {
                let block = h.transpose() * &precision * &h;
                hessian.view_mut((k * n, k * n), (n, n)).add_assign(&block);
                let g = h.transpose() * &precision * y.column(k);
                rhs.rows_mut(k * n, n).add_assign(&g);
            }
            for k in 0..steps {
                // Residual x(k+1) - A x(k) - b(k) = E z - b with E = [-A  I] on (x_k, x_{k+1}).
                let mut e = DMatrix::zeros(n, size);
                e.view_mut((0, k * n), (n, n)).copy_from(&(-&a[k]));
                e.view_mut((0, (k + 1) * n), (n, n)).add_assign(&DMatrix::<f64>::identity(n, n));
                let drive = &b[k] * u.column(k);
                hessian += e.transpose() * &e;
                rhs += e.transpose() * drive;
            }
            // Short horizons with one output can be ill-conditioned (the states barely
            // determined), so the check is the normal equations' residual, not the distance
            // to a dense solution that carries the same conditioning error.
            let got = DVector::from_column_slice(&states);
            let residual = (&hessian * &got - &rhs).amax();
            let scale = hessian.amax() * got.amax() + rhs.amax();
            prop_assert!(residual <= 1e-12 * scale, "residual {residual} against {scale}");
        }
    }
}
