//! Output-COSMIC's starting point when the state is not recoverable from y = H x: a constant
//! (A₀, B₀) realized from the input-output frequency response and expressed in the basis
//! where y = H x holds. Each step makes the sid toolbox's choice (the same estimator, grid,
//! horizon and basis), so that the alternating fit that follows compares one to one.

use nalgebra::{Complex, DMatrix};

use crate::data::DatasetView;
use crate::error::{Error, Result};

type C64 = Complex<f64>;

/// Frequencies of the response estimate: `ω_k = k π / FREQUENCIES`, `k = 1 ..= FREQUENCIES`.
const FREQUENCIES: usize = 128;
/// The largest lag window of the Blackman–Tukey estimate.
const MAX_WINDOW: usize = 30;
/// The deepest block Hankel matrix of the realization.
const MAX_HANKEL_DEPTH: usize = 50;
/// Eigenvalues of A₀ are kept within this radius.
const MAX_RADIUS: f64 = 0.999;

/// The constant dynamics `(A₀, B₀)` of `n = H.ncols()` states with outputs `y = H x`, from the
/// outputs and inputs of `data` (whose "states" are the outputs y).
pub(super) fn lti_initialization(data: &DatasetView, h: &DMatrix<f64>) -> Result<LtiStart> {
    let n = h.ncols();
    let (ny, q) = (data.n_states(), data.n_inputs());
    if q == 0 {
        return Err(Error::insufficient(
            "Output-COSMIC with a partial H needs inputs to realize the initial model from",
            1,
            0,
        ));
    }
    let runs = common_runs(data);
    let response = frequency_response(&runs, ny, q)?;
    let markov = markov_parameters(&response, ny, q);
    let (a_r, b_r, c_r) = ho_kalman(&markov, ny, q, n)?;
    let (a0, b0, in_h_basis) = match h_basis(&c_r, h) {
        Some((t, t_inv)) => (&t * &a_r * &t_inv, &t * &b_r, true),
        None => (a_r, b_r, false),
    };
    Ok(LtiStart {
        a: stabilized(a0)?,
        b: b0,
        in_h_basis,
    })
}

/// The initial constant model and whether it is in the basis of H (else the raw realization,
/// when the basis change is singular).
#[derive(Debug, Clone)]
pub(super) struct LtiStart {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub in_h_basis: bool,
}

/// The runs long enough for the spectral estimate (at least 2/3 of the longest), each cut to
/// the shortest of them: `(y, u)` column-major, `N` samples each.
struct CommonRuns<'a> {
    runs: Vec<(&'a [f64], &'a [f64])>,
    samples: usize,
}

fn common_runs<'a>(data: &DatasetView<'a>) -> CommonRuns<'a> {
    let longest = data.horizon();
    let threshold = (2 * longest).div_ceil(3);
    let kept: Vec<_> = data
        .trajectories()
        .iter()
        .filter(|t| t.len() >= threshold)
        .collect();
    let samples = kept.iter().map(|t| t.len()).min().unwrap_or(0);
    let (ny, q) = (data.n_states(), data.n_inputs());
    CommonRuns {
        runs: kept
            .iter()
            .map(|t| (&t.states()[..samples * ny], &t.inputs()[..samples * q]))
            .collect(),
        samples,
    }
}

/// `G(ω_k) = Φ_yu Φ_u⁻¹` (Blackman–Tukey: biased covariances averaged over the runs, a Hann
/// lag window of `min(N/10, 30)` lags), `ny x q` column-major per frequency.
fn frequency_response(runs: &CommonRuns, ny: usize, q: usize) -> Result<Vec<Vec<C64>>> {
    let n = runs.samples;
    let window = (n / 10).min(MAX_WINDOW);
    if window < 2 {
        return Err(Error::insufficient(
            format!(
                "Output-COSMIC's initial model needs trajectories of at least 20 steps \
                 (the spectral estimate's window), got {n}"
            ),
            20,
            n,
        ));
    }
    let yu = covariances(runs, (ny, q), window, |y, u| (y, u));
    let uy = covariances(runs, (q, ny), window, |y, u| (u, y));
    let uu = covariances(runs, (q, q), window, |_, u| (u, u));
    let weight =
        |lag: usize| 0.5 * (1.0 + (std::f64::consts::PI * lag as f64 / window as f64).cos());
    let spectrum =
        |positive: &[Vec<f64>], negative: &[Vec<f64>], rows: usize, cols: usize, w: f64| {
            // R(-τ) = R_zx(τ)ᵀ: `negative` holds R_zx, `cols x rows`.
            let mut phi = vec![C64::new(0.0, 0.0); rows * cols];
            for (lag, (pos, neg)) in positive.iter().zip(negative).enumerate() {
                let wl = weight(lag);
                let ahead = C64::from_polar(wl, -w * lag as f64);
                let behind = C64::from_polar(wl, w * lag as f64);
                for j in 0..cols {
                    for i in 0..rows {
                        phi[i + j * rows] += ahead * pos[i + j * rows];
                        if lag > 0 {
                            phi[i + j * rows] += behind * neg[j + i * cols];
                        }
                    }
                }
            }
            phi
        };
    let spectra: Vec<_> = (1..=FREQUENCIES)
        .map(|k| {
            let w = k as f64 * std::f64::consts::PI / FREQUENCIES as f64;
            (spectrum(&yu, &uy, ny, q, w), spectrum(&uu, &uu, q, q, w))
        })
        .collect();
    let largest_input = spectra
        .iter()
        .map(|(_, phi_u)| DMatrix::from_column_slice(q, q, phi_u).norm())
        .fold(0.0, f64::max);
    spectra
        .into_iter()
        .enumerate()
        .map(|(k, (phi_yu, phi_u))| {
            let phi_u = DMatrix::from_column_slice(q, q, &phi_u);
            let phi_yu = DMatrix::from_column_slice(ny, q, &phi_yu);
            let singular = || {
                Error::Numerical(format!(
                    "Output-COSMIC's initial model: the inputs do not excite frequency {} of \
                     {FREQUENCIES} (their spectrum is singular there)",
                    k + 1
                ))
            };
            let svd = phi_u.clone().svd(false, false);
            let (high, low) = (svd.singular_values.max(), svd.singular_values.min());
            if low < 1e-10 * high || high < 1e-10 * largest_input {
                return Err(singular());
            }
            // G Φ_u = Φ_yu, solved as Φ_uᵀ Gᵀ = Φ_yuᵀ.
            let gt = phi_u
                .transpose()
                .lu()
                .solve(&phi_yu.transpose())
                .ok_or_else(singular)?;
            Ok(gt.transpose().as_slice().to_vec())
        })
        .collect()
}

/// `R_ab(τ) = 1/N Σ_t a(t) b(t-τ)ᵀ` for τ = 0 ..= `lags`, averaged over the runs; `pick`
/// chooses `(a, b)` from a run's `(y, u)`; `rows x cols` column-major per lag.
fn covariances<'a>(
    runs: &CommonRuns<'a>,
    (rows, cols): (usize, usize),
    lags: usize,
    pick: impl Fn(&'a [f64], &'a [f64]) -> (&'a [f64], &'a [f64]),
) -> Vec<Vec<f64>> {
    let n = runs.samples;
    let scale = 1.0 / (n as f64 * runs.runs.len() as f64);
    (0..=lags)
        .map(|lag| {
            let mut r = vec![0.0; rows * cols];
            for &(y, u) in &runs.runs {
                let (a, b) = pick(y, u);
                for t in lag..n {
                    let (at, bt) = (
                        &a[t * rows..(t + 1) * rows],
                        &b[(t - lag) * cols..(t - lag + 1) * cols],
                    );
                    for (j, &bj) in bt.iter().enumerate() {
                        for (i, &ai) in at.iter().enumerate() {
                            r[i + j * rows] += ai * bj;
                        }
                    }
                }
            }
            r.iter_mut().for_each(|v| *v *= scale);
            r
        })
        .collect()
}

/// The Markov parameters `g(1) .. g(FREQUENCIES - 1)` (`ny x q` each) of the response: the
/// inverse DFT of its conjugate-symmetric extension to `2 FREQUENCIES` bins, with the DC bin
/// extrapolated linearly from the first two frequencies and lag 0 (feedthrough) dropped.
fn markov_parameters(response: &[Vec<C64>], ny: usize, q: usize) -> Vec<Vec<f64>> {
    let nf = FREQUENCIES;
    let bins = 2 * nf;
    (1..nf)
        .map(|lag| {
            (0..ny * q)
                .map(|e| {
                    let g = |k: usize| response[k - 1][e];
                    let bin = |k: usize| -> C64 {
                        match k {
                            0 => C64::new((2.0 * g(1) - g(2)).re, 0.0),
                            k if k < nf => g(k),
                            k if k == nf => C64::new(g(nf).re, 0.0),
                            k => g(bins - k).conj(),
                        }
                    };
                    let sum: C64 = (0..bins)
                        .map(|k| {
                            let phase = 2.0 * std::f64::consts::PI * ((k * lag) % bins) as f64
                                / bins as f64;
                            bin(k) * C64::from_polar(1.0, phase)
                        })
                        .sum();
                    sum.re / bins as f64
                })
                .collect()
        })
        .collect()
}

/// The order-`n` Ho–Kalman realization `(A_r, B_r, C_r)` from the block Hankel matrix of the
/// Markov parameters and its shift. Singular vectors are signed so that each left one's
/// largest entry is negative (the sign LAPACK's SVD gives on the sid toolbox's reference
/// case): the realization's basis, and so the fit it starts, depends on this choice.
fn ho_kalman(
    markov: &[Vec<f64>],
    ny: usize,
    q: usize,
    n: usize,
) -> Result<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let count = markov.len();
    let mut depth = (count / 3).min(MAX_HANKEL_DEPTH);
    if 2 * depth > count {
        depth = count / 2;
    }
    if depth * ny < n || depth * q < n {
        return Err(Error::insufficient(
            format!(
                "Output-COSMIC's initial model: a Hankel matrix of depth {depth} with {ny} outputs \
                 and {q} inputs realizes at most {} states, {n} asked",
                depth * ny.min(q)
            ),
            n,
            depth * ny.min(q),
        ));
    }
    let lag = |l: usize| markov.get(l - 1);
    let hankel = |shift: usize| {
        DMatrix::from_fn(depth * ny, depth * q, |row, col| {
            let (bi, bj) = (row / ny, col / q);
            lag(bi + bj + 1 + shift).map_or(0.0, |g| g[row % ny + (col % q) * ny])
        })
    };
    let (h0, h1) = (hankel(0), hankel(1));
    let svd = h0.svd(true, true);
    let (u, v_t, sigma) = (
        svd.u.expect("asked for U"),
        svd.v_t.expect("asked for V"),
        svd.singular_values,
    );
    if sigma[n - 1] <= f64::EPSILON * sigma[0] {
        return Err(Error::RankDeficient {
            rank: sigma
                .iter()
                .filter(|&&s| s > f64::EPSILON * sigma[0])
                .count(),
            needed: n,
            step: None,
        });
    }
    let mut u_n = u.columns(0, n).into_owned();
    let mut v_n = v_t.rows(0, n).transpose();
    for i in 0..n {
        let column = u_n.column(i);
        let largest = column.iamax();
        if column[largest] > 0.0 {
            u_n.column_mut(i).neg_mut();
            v_n.column_mut(i).neg_mut();
        }
    }
    let root = DMatrix::from_diagonal(&sigma.rows(0, n).map(f64::sqrt));
    let inv_root = DMatrix::from_diagonal(&sigma.rows(0, n).map(|s| 1.0 / s.sqrt()));
    let a_r = &inv_root * u_n.transpose() * &h1 * &v_n * &inv_root;
    let c_r = u_n.rows(0, ny) * &root;
    let b_r = &root * v_n.rows(0, q).transpose();
    Ok((a_r, b_r, c_r))
}

/// `(T, T⁻¹)` with `C_r T⁻¹ = H`: `T⁻¹ = C_r⁺ H + (I - C_r⁺ C_r)`; `None` when `T⁻¹` is
/// near-singular (reciprocal condition below 1e3 ε).
fn h_basis(c_r: &DMatrix<f64>, h: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let n = h.ncols();
    let largest = c_r.clone().svd(false, false).singular_values.max();
    let pinv = c_r
        .clone()
        .pseudo_inverse(1e-15 * largest * n.max(c_r.nrows()) as f64)
        .ok()?;
    let t_inv = &pinv * h + DMatrix::identity(n, n) - &pinv * c_r;
    let sigma = t_inv.clone().svd(false, false).singular_values;
    if sigma.min() < 1e3 * f64::EPSILON * sigma.max() {
        return None;
    }
    let t = t_inv.clone().lu().try_inverse()?;
    Some((t, t_inv))
}

/// `a` with each eigenvalue outside the unit circle reflected inside (`λ ← 1/λ̄`) and every
/// magnitude above [`MAX_RADIUS`] brought down to it, eigenvectors kept.
fn stabilized(a: DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let eigenvalues = a.complex_eigenvalues();
    if eigenvalues.iter().all(|l| l.norm() <= MAX_RADIUS) {
        return Ok(a);
    }
    let ac = a.map(|v| C64::new(v, 0.0));
    let mut vectors = DMatrix::<C64>::zeros(n, n);
    for (i, &lambda) in eigenvalues.iter().enumerate() {
        let shifted = &ac - DMatrix::<C64>::identity(n, n) * lambda;
        let svd = shifted.svd(false, true);
        let v_t = svd.v_t.expect("asked for V");
        let smallest = svd.singular_values.imin();
        let vector = v_t.row(smallest).adjoint();
        vectors.set_column(i, &vector);
    }
    let inverse = vectors.clone().lu().try_inverse().ok_or_else(|| {
        Error::Numerical(
            "Output-COSMIC's initial model is unstable and its eigenvectors are not independent: \
             it cannot be stabilized"
                .to_string(),
        )
    })?;
    let moved = eigenvalues.map(|l| {
        let l = if l.norm() > 1.0 {
            C64::new(1.0, 0.0) / l.conj()
        } else {
            l
        };
        if l.norm() > MAX_RADIUS {
            l * (MAX_RADIUS / l.norm())
        } else {
            l
        }
    });
    let result = &vectors * DMatrix::from_diagonal(&moved) * inverse;
    Ok(result.map(|v| v.re))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The realization of Markov parameters of a known system reproduces them.
    #[test]
    fn ho_kalman_realizes_known_markov_parameters() {
        let a = DMatrix::from_row_slice(2, 2, &[0.6, 0.3, -0.2, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.4]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let mut power = DMatrix::identity(2, 2);
        let markov: Vec<Vec<f64>> = (0..60)
            .map(|_| {
                let g = (&c * &power * &b)[(0, 0)];
                power = &power * &a;
                vec![g]
            })
            .collect();
        let (a_r, b_r, c_r) = ho_kalman(&markov, 1, 1, 2).unwrap();
        let mut power = DMatrix::identity(2, 2);
        for (k, g) in markov.iter().enumerate().take(20) {
            let got = (&c_r * &power * &b_r)[(0, 0)];
            assert!(
                (got - g[0]).abs() < 1e-10,
                "lag {}: {got} vs {}",
                k + 1,
                g[0]
            );
            power = &power * &a_r;
        }
        let (t, t_inv) = h_basis(&c_r, &c).unwrap();
        assert!((&c_r * &t_inv - &c).norm() < 1e-12);
        assert!((&t * &t_inv - DMatrix::identity(2, 2)).norm() < 1e-12);
    }

    /// A matrix with eigenvalues 2.5, 0.5 and -0.9995 comes out with 0.4 (reflected), 0.5
    /// (kept) and -0.999 (clamped), the eigenvectors kept; a stable one is left as it is.
    #[test]
    fn stabilization_moves_only_the_eigenvalues_outside() {
        let v = DMatrix::from_row_slice(3, 3, &[1.0, 0.3, -0.2, 0.1, 1.0, 0.4, 0.5, -0.3, 1.0]);
        let v_inv = v.clone().try_inverse().unwrap();
        let with = |d: [f64; 3]| {
            &v * DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&d)) * &v_inv
        };
        let after = stabilized(with([2.5, 0.5, -0.9995])).unwrap();
        assert!((&after - with([0.4, 0.5, -0.999])).amax() < 1e-12);
        let stable = DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, 0.3]);
        assert_eq!(stabilized(stable.clone()).unwrap(), stable);
    }
}
