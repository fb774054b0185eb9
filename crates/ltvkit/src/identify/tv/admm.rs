//! ADMM for the total-variation problem
//!
//! ```text
//! minimize  g(C) + λ Σ_r ‖Z_r‖_F   subject to  D C = Z,
//! g(C) = 1/(2N) Σ_k [tr(C(k)ᵀ S_k C(k)) - 2 tr(C(k)ᵀ Θ_k) + Σ_l ‖x_l(k+1)‖²]
//! ```
//!
//! in scaled form (Boyd et al. 2011, sections 3.1, 3.3 and 3.4): the C-step solves
//! `(S/N + ρ DᵀD) C = Θ/N + ρ Dᵀ(Z - U)`, a banded SPD system whose factorization is kept
//! until ρ changes; the Z-step is the group soft threshold of the over-relaxed `α DC +
//! (1-α) Z_old + U` at `λ/ρ`; then the dual update. It stops when the primal residual
//! `‖DC - Z‖` and the dual residual `ρ‖Dᵀ(Z - Z_old)‖` are below their absolute + relative
//! tolerances. Optionally ρ is rebalanced so that the two relative residuals stay within a
//! factor of each other (refactoring on every change).

use nalgebra::DMatrix;

use super::banded::BlockBanded;
use super::difference::DifferenceOrder;
use super::stats::StepStats;
use crate::linalg::block_tridiag::{BlockTridiag, BlockTridiagWorkspace};
use crate::error::{Error, Result};

/// The loop's settings (validated by `TvParams::check`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AdmmSettings {
    pub alpha: f64,
    pub eps_abs: f64,
    pub eps_rel: f64,
    pub max_iter: usize,
    pub rho: Option<f64>,
    pub adaptive_rho: bool,
    pub adapt_interval: usize,
}

/// Primal and dual iterates, kept between solves for warm starts along a λ grid.
#[derive(Debug, Clone)]
pub(crate) struct AdmmState {
    /// C(k), d x p, k = 0..N-1.
    pub c: Vec<DMatrix<f64>>,
    /// Z_r (flat blocks), r = 0..N-m-1.
    pub z: Vec<f64>,
    /// Unscaled dual `Y = ρ U`; at the optimum `‖Y_r‖ <= λ`, with equality where `Z_r ≠ 0`.
    pub y: Vec<f64>,
    pub rho: f64,
    pub lambda: f64,
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AdmmReport {
    pub iterations: usize,
    pub primal: f64,
    pub dual: f64,
    pub rho: f64,
    pub factorizations: usize,
}

/// The factored C-step matrix `S/N + ρ DᵀD`.
enum CStep {
    /// First differences: the shared block-tridiagonal solver (`S/N` plus a path Laplacian).
    Tridiag(BlockTridiag, BlockTridiagWorkspace),
    /// Second differences: a block-pentadiagonal band.
    Banded(BlockBanded),
}

impl CStep {
    fn solve_flat_in_place(&mut self, rhs: &mut [f64], cols: usize) {
        match self {
            CStep::Tridiag(f, ws) => f.solve_flat_in_place(rhs, cols, ws),
            CStep::Banded(f) => f.solve_flat_in_place(rhs, cols),
        }
    }
}

/// The solver for one dataset's statistics; reusable across λ values.
pub(crate) struct Admm<'a> {
    stats: &'a StepStats,
    order: DifferenceOrder,
    n: usize,
    block: usize,
    n_diff: usize,
    /// `Θ_k / N`, flat.
    linear: Vec<f64>,
    factor: Option<(f64, CStep)>,
    factorizations: usize,
    c: Vec<f64>,
    dc: Vec<f64>,
    z: Vec<f64>,
    u: Vec<f64>,
    z_old: Vec<f64>,
    diff_buf: Vec<f64>,
    n_buf: Vec<f64>,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl<'a> Admm<'a> {
    pub fn new(stats: &'a StepStats, order: DifferenceOrder) -> Self {
        let n = stats.horizon();
        let (d, p) = (stats.dim(), stats.n_states);
        let block = d * p;
        let n_diff = order.rows(n);
        let inv_n = 1.0 / n as f64;
        let mut linear = Vec::with_capacity(n * block);
        for t in &stats.cross {
            linear.extend(t.iter().map(|v| v * inv_n));
        }
        Admm {
            stats,
            order,
            n,
            block,
            n_diff,
            linear,
            factor: None,
            factorizations: 0,
            c: vec![0.0; n * block],
            dc: vec![0.0; n_diff * block],
            z: vec![0.0; n_diff * block],
            u: vec![0.0; n_diff * block],
            z_old: vec![0.0; n_diff * block],
            diff_buf: vec![0.0; n_diff * block],
            n_buf: vec![0.0; n * block],
        }
    }

    /// A data-scaled starting ρ: the mean eigenvalue of the Gram blocks `S_k / N`, so that
    /// the two terms of the C-step matrix start out comparable.
    pub fn default_rho(&self) -> f64 {
        let d = self.stats.dim() as f64;
        let trace: f64 = self.stats.gram.iter().map(|s| s.trace()).sum();
        let n = self.n as f64;
        let rho = trace / (n * n * d);
        if rho.is_finite() && rho > 0.0 {
            rho
        } else {
            1.0
        }
    }

    fn factor(&mut self, rho: f64) -> Result<()> {
        if matches!(&self.factor, Some((r, _)) if *r == rho) {
            return Ok(());
        }
        let inv_n = 1.0 / self.n as f64;
        let (d, p) = (self.stats.dim(), self.stats.n_states);
        let step = match self.order {
            DifferenceOrder::First => {
                let weights = vec![rho; self.n - 1];
                let f = BlockTridiag::laplacian_flat(
                    d,
                    self.n,
                    |k| self.stats.gram[k].as_slice(),
                    inv_n,
                    &weights,
                )
                .map_err(|e| c_step_error(e, rho))?;
                let ws = f.workspace(p);
                CStep::Tridiag(f, ws)
            }
            DifferenceOrder::Second => {
                let band = self.order.gram_band(self.n);
                let diag: Vec<DMatrix<f64>> = self
                    .stats
                    .gram
                    .iter()
                    .zip(&band[0])
                    .map(|(s, &deg)| s * inv_n + DMatrix::identity(d, d) * (rho * deg))
                    .collect();
                let off: Vec<Vec<f64>> = band[1..]
                    .iter()
                    .map(|b| b.iter().map(|&a| a * rho).collect())
                    .collect();
                CStep::Banded(BlockBanded::new(&diag, &off).map_err(|e| c_step_error(e, rho))?)
            }
        };
        self.factor = Some((rho, step));
        self.factorizations += 1;
        Ok(())
    }

    /// Solves for one λ, starting from `warm` (its dual rescaled by the λ ratio) or from zero.
    pub fn solve(
        &mut self,
        lambda: f64,
        settings: &AdmmSettings,
        warm: Option<&AdmmState>,
    ) -> Result<(AdmmState, AdmmReport)> {
        let block = self.block;
        let (d, p) = (self.stats.dim(), self.stats.n_states);
        let rho0 = match warm {
            Some(w) => w.rho,
            None => settings.rho.unwrap_or_else(|| self.default_rho()),
        };
        let mut rho = rho0;
        match warm {
            Some(w) => {
                self.z.copy_from_slice(&w.z);
                let scale = lambda / w.lambda / rho;
                for (u, y) in self.u.iter_mut().zip(&w.y) {
                    *u = y * scale;
                }
            }
            None => {
                self.z.fill(0.0);
                self.u.fill(0.0);
            }
        }
        self.factorizations = 0;
        self.factor(rho)?;
        let alpha = settings.alpha;
        let sqrt_nz = ((self.n_diff * block) as f64).sqrt();
        let sqrt_nc = ((self.n * block) as f64).sqrt();
        let (mut primal, mut dual) = (f64::INFINITY, f64::INFINITY);
        for iter in 1..=settings.max_iter {
            // C-step.
            self.c.copy_from_slice(&self.linear);
            for ((t, z), u) in self.diff_buf.iter_mut().zip(&self.z).zip(&self.u) {
                *t = z - u;
            }
            self.order
                .apply_transpose_add(&self.diff_buf, block, rho, &mut self.c);
            let (_, step) = self.factor.as_mut().expect("factored above");
            step.solve_flat_in_place(&mut self.c, p);
            self.order.apply(&self.c, block, &mut self.dc);

            // Z-step (group soft threshold of the over-relaxed point) and dual update.
            self.z_old.copy_from_slice(&self.z);
            let kappa = lambda / rho;
            for r in 0..self.n_diff {
                let span = r * block..(r + 1) * block;
                let (dc, z, u) = (
                    &self.dc[span.clone()],
                    &mut self.z[span.clone()],
                    &mut self.u[span],
                );
                let mut w_sq = 0.0;
                for i in 0..block {
                    let w = alpha * dc[i] + (1.0 - alpha) * z[i] + u[i];
                    u[i] = w;
                    w_sq += w * w;
                }
                let w_norm = w_sq.sqrt();
                let shrink = if w_norm > kappa {
                    1.0 - kappa / w_norm
                } else {
                    0.0
                };
                for i in 0..block {
                    z[i] = shrink * u[i];
                    u[i] -= z[i];
                }
            }

            // Residuals and tolerances.
            let mut r_sq = 0.0;
            for (a, b) in self.dc.iter().zip(&self.z) {
                r_sq += (a - b) * (a - b);
            }
            primal = r_sq.sqrt();
            for ((t, z), zo) in self.diff_buf.iter_mut().zip(&self.z).zip(&self.z_old) {
                *t = z - zo;
            }
            self.n_buf.fill(0.0);
            self.order
                .apply_transpose_add(&self.diff_buf, block, rho, &mut self.n_buf);
            dual = norm(&self.n_buf);
            self.n_buf.fill(0.0);
            self.order
                .apply_transpose_add(&self.u, block, rho, &mut self.n_buf);
            let dual_scale = norm(&self.n_buf);
            let primal_scale = norm(&self.dc).max(norm(&self.z));
            let eps_pri = sqrt_nz * settings.eps_abs + settings.eps_rel * primal_scale;
            let eps_dual = sqrt_nc * settings.eps_abs + settings.eps_rel * dual_scale;
            if primal <= eps_pri && dual <= eps_dual {
                let y: Vec<f64> = self.u.iter().map(|u| u * rho).collect();
                let c = self
                    .c
                    .chunks_exact(block)
                    .map(|b| DMatrix::from_column_slice(d, p, b))
                    .collect();
                let state = AdmmState {
                    c,
                    z: self.z.clone(),
                    y,
                    rho,
                    lambda,
                };
                let report = AdmmReport {
                    iterations: iter,
                    primal,
                    dual,
                    rho,
                    factorizations: self.factorizations,
                };
                return Ok((state, report));
            }

            // Residual balancing on the relative residuals.
            if settings.adaptive_rho && iter % settings.adapt_interval == 0 {
                let rel_p = primal / primal_scale.max(f64::MIN_POSITIVE);
                let rel_d = dual / dual_scale.max(f64::MIN_POSITIVE);
                let ratio = (rel_p / rel_d.max(f64::MIN_POSITIVE)).sqrt();
                if ratio.is_finite() && !(0.2..=5.0).contains(&ratio) {
                    let new_rho = (rho * ratio).clamp(rho0 * 1e-8, rho0 * 1e8);
                    if new_rho != rho {
                        let s = rho / new_rho;
                        self.u.iter_mut().for_each(|u| *u *= s);
                        rho = new_rho;
                        self.factor(rho)?;
                    }
                }
            }
        }
        Err(Error::NotConverged {
            iterations: settings.max_iter,
            primal,
            dual,
        })
    }
}

fn c_step_error(e: Error, rho: f64) -> Error {
    match e {
        Error::Numerical(msg) => Error::Numerical(format!(
            "TV C-step matrix (S/N + ρ DᵀD, ρ = {rho:.3e}) could not be factored: {msg}"
        )),
        other => other,
    }
}
