//! Per-step sufficient statistics of the least-squares data term, accumulated over trajectories.
//!
//! `S_k = Σ_l v_l(k) v_l(k)ᵀ`, `Θ_k = Σ_l v_l(k) x_l(k+1)ᵀ` and `Σ_l ‖x_l(k+1)‖²`, with
//! `v_l(k) = [x_l(k); u_l(k)]`. Trajectories shorter than the horizon contribute only to their
//! own steps.

use nalgebra::DMatrix;

use crate::data::Dataset;

/// The statistics of every step `k = 0..N-1` of a dataset's horizon.
#[derive(Debug, Clone)]
pub(crate) struct StepStats {
    /// `S_k`, d x d.
    pub gram: Vec<DMatrix<f64>>,
    /// `Θ_k`, d x p.
    pub cross: Vec<DMatrix<f64>>,
    /// `Σ_l ‖x_l(k+1)‖²`.
    pub target_sq: Vec<f64>,
    pub n_states: usize,
    pub n_inputs: usize,
}

impl StepStats {
    pub fn from_dataset(data: &Dataset) -> Self {
        let (p, q) = (data.n_states(), data.n_inputs());
        let d = p + q;
        let n = data.horizon();
        let mut gram = vec![DMatrix::zeros(d, d); n];
        let mut cross = vec![DMatrix::zeros(d, p); n];
        let mut target_sq = vec![0.0; n];
        let mut v = vec![0.0; d];
        for t in data.trajectories() {
            for k in 0..t.len() {
                v[..p].copy_from_slice(t.x().column(k).as_slice());
                v[p..].copy_from_slice(t.u().column(k).as_slice());
                let next = t.x().column(k + 1);
                let s = gram[k].as_mut_slice();
                for j in 0..d {
                    for i in 0..d {
                        s[i + j * d] += v[i] * v[j];
                    }
                }
                let c = cross[k].as_mut_slice();
                for j in 0..p {
                    for i in 0..d {
                        c[i + j * d] += v[i] * next[j];
                    }
                }
                target_sq[k] += next.norm_squared();
            }
        }
        StepStats {
            gram,
            cross,
            target_sq,
            n_states: p,
            n_inputs: q,
        }
    }

    pub fn horizon(&self) -> usize {
        self.gram.len()
    }

    pub fn dim(&self) -> usize {
        self.n_states + self.n_inputs
    }

    /// Rank of `Σ_k S_k` (eigenvalues above a relative threshold): the data determine a unique
    /// time-invariant part only when it equals d.
    pub fn total_rank(&self) -> usize {
        let d = self.dim();
        let mut total = DMatrix::zeros(d, d);
        for s in &self.gram {
            total += s;
        }
        let eig = total.symmetric_eigen();
        let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
        let tol = max * (d as f64) * 1e3 * f64::EPSILON;
        eig.eigenvalues.iter().filter(|&&e| e > tol).count()
    }
}
