//! ADMM for the total-variation problem
//!
//! ```text
//! minimize  g(C) + λ Σ_r ‖Z_r‖_F   subject to  D C = Z,
//! g(C) = 1/(2N) Σ_k [tr(C(k)ᵀ S_k C(k)) - 2 tr(C(k)ᵀ Θ_k) + Σ_l ‖x_l(k+1)‖²]
//! ```
//!
//! in scaled form (Boyd et al. 2011, sections 3.1, 3.3, 3.4), written as a fixed-point
//! iteration on `W = Z + U`: `Z = prox_{(λ/ρ)‖·‖}(W)` (group soft threshold), `U = W - Z`; the
//! C-step solves `(S/N + ρ DᵀD) C = Θ/N + ρ Dᵀ(Z - U)`, a banded SPD system factored once per
//! ρ; then `T(W) = α DC + (1-α) Z + U` (over-relaxation α). Anderson acceleration
//! extrapolates `W` from the last few iterations, with a safeguard that falls back to the plain
//! step whenever the fixed-point residual `‖T(W) - W‖` grows.
//!
//! Stopping uses the certificates of the point `(C, Z⁺ = prox(T(W)), Y = ρ (T(W) - Z⁺))`, for
//! which `‖Y_r‖ <= λ` and `Y_r ∈ λ ∂‖Z⁺_r‖` hold exactly: the primal residual `‖DC - Z⁺‖` and the
//! stationarity (dual) residual `‖∇g(C) + DᵀY‖ = ρ ‖Dᵀ((α-1)(DC - Z) + (Z - Z⁺))‖`, which for
//! α = 1 is Boyd's `ρ ‖Dᵀ(Z⁺ - Z)‖`. Both must be below `eps_abs + eps_rel · scale` with scales
//! `max(‖DC‖, ‖Z⁺‖)` and `‖DᵀY‖`. The absolute part bounds the norms themselves (not per
//! entry, as in Boyd's `√n eps_abs`), so the test does not loosen as N grows.
//!
//! Residual balancing: every `adapt_interval` iterations, when the relative primal and dual
//! residuals differ by more than 5x, ρ is multiplied by the square root of their ratio (Z and
//! Y kept, the C-step refactored, the Anderson history reset).

use nalgebra::DMatrix;

use super::anderson::Anderson;
use super::difference::DifferenceOrder;
use crate::error::{Error, Result};
use crate::identify::statistics::StepStatistics;
use crate::linalg::banded::cholesky::NotPositiveBlock;
use crate::linalg::banded::BlockBanded;
use crate::linalg::dot::long::{dist_sq, norm};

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
    /// Anderson memory (0 = plain ADMM).
    pub anderson: usize,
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

/// Iterations between evaluations of the stopping test.
const CHECK_EVERY: usize = 4;

/// The factored C-step matrix `S/N + ρ DᵀD` with its solve scratch.
struct CStep {
    factor: BlockBanded,
    scratch: Vec<f64>,
}

/// The solver for one dataset's statistics; reusable across λ values.
pub(crate) struct Admm<'a> {
    stats: &'a StepStatistics,
    order: DifferenceOrder,
    n: usize,
    block: usize,
    n_diff: usize,
    /// `Θ_k / N`, flat.
    linear: Vec<f64>,
    factor: Option<(f64, CStep)>,
    factorizations: usize,
    anderson: Anderson,
    c: Vec<f64>,
    dc: Vec<f64>,
    /// Fixed-point variable `W = Z + U` (input of the current iteration).
    w: Vec<f64>,
    /// `T(W)`.
    w_out: Vec<f64>,
    /// The plain `T(W)` kept while an extrapolated point is being tried.
    w_plain: Vec<f64>,
    z_in: Vec<f64>,
    z_out: Vec<f64>,
    diff_buf: Vec<f64>,
    block_buf: Vec<f64>,
}

/// `z = prox_{κ‖·‖}(w)` blockwise (group soft threshold), `u = w - z`.
fn group_threshold(w: &[f64], block: usize, kappa: f64, z: &mut [f64], u: &mut [f64]) {
    for ((wb, zb), ub) in w
        .chunks_exact(block)
        .zip(z.chunks_exact_mut(block))
        .zip(u.chunks_exact_mut(block))
    {
        let nrm = wb.iter().map(|v| v * v).sum::<f64>().sqrt();
        let shrink = if nrm > kappa { 1.0 - kappa / nrm } else { 0.0 };
        for ((&wi, zi), ui) in wb.iter().zip(zb.iter_mut()).zip(ub.iter_mut()) {
            *zi = shrink * wi;
            *ui = wi - *zi;
        }
    }
}

impl<'a> Admm<'a> {
    pub fn new(stats: &'a StepStatistics, order: DifferenceOrder, memory: usize) -> Self {
        let n = stats.horizon();
        let (d, p) = (stats.regressors(), stats.n_states());
        let block = d * p;
        let n_diff = order.rows(n);
        let inv_n = 1.0 / n as f64;
        let mut linear = Vec::with_capacity(n * block);
        for k in 0..n {
            linear.extend(stats.cross_slice(k).iter().map(|v| v * inv_n));
        }
        let nz = n_diff * block;
        Admm {
            stats,
            order,
            n,
            block,
            n_diff,
            linear,
            factor: None,
            factorizations: 0,
            anderson: Anderson::new(memory, nz),
            c: vec![0.0; n * block],
            dc: vec![0.0; nz],
            w: vec![0.0; nz],
            w_out: vec![0.0; nz],
            w_plain: vec![0.0; nz],
            z_in: vec![0.0; nz],
            z_out: vec![0.0; nz],
            diff_buf: vec![0.0; nz],
            block_buf: vec![0.0; block],
        }
    }

    /// The starting ρ for a cold solve ([`default_rho`]).
    pub fn default_rho(&self, lambda: f64) -> f64 {
        default_rho(self.stats, lambda)
    }

    fn max_rho(&self) -> f64 {
        max_rho(self.stats)
    }

    fn factor(&mut self, rho: f64) -> Result<()> {
        if matches!(&self.factor, Some((r, _)) if *r == rho) {
            return Ok(());
        }
        let inv_n = 1.0 / self.n as f64;
        let d = self.stats.regressors();
        let band = self.order.gram_band(self.n);
        let mut factor = BlockBanded::zeros(self.n, d, band.len() - 1);
        for (k, &degree) in band[0].iter().enumerate() {
            let diag = factor.block_mut(k, 0);
            for (to, &g) in diag.iter_mut().zip(self.stats.gram_slice(k)) {
                *to = g * inv_n;
            }
            for i in 0..d {
                diag[i + i * d] += rho * degree;
            }
            for (j, coupling) in band.iter().enumerate().take(k + 1).skip(1) {
                let off = factor.block_mut(k, j);
                for i in 0..d {
                    off[i + i * d] = coupling[k] * rho;
                }
            }
        }
        factor.factor_in_place().map_err(|e| c_step_error(e, rho))?;
        self.factor = Some((
            rho,
            CStep {
                factor,
                scratch: vec![0.0; d],
            },
        ));
        self.factorizations += 1;
        Ok(())
    }

    /// `‖scale · Dᵀ x‖` without forming `Dᵀ x`.
    fn transpose_norm(&mut self, x: &[f64], scale: f64) -> f64 {
        let w = self.order.stencil();
        let block = self.block;
        let mut sum = 0.0;
        for k in 0..self.n {
            self.block_buf.fill(0.0);
            for (i, &wi) in w.iter().enumerate() {
                if k >= i && k - i < self.n_diff {
                    let r = k - i;
                    for (b, v) in self
                        .block_buf
                        .iter_mut()
                        .zip(&x[r * block..(r + 1) * block])
                    {
                        *b += wi * v;
                    }
                }
            }
            sum += self.block_buf.iter().map(|v| v * v).sum::<f64>();
        }
        scale * sum.sqrt()
    }

    /// One ADMM iteration from `w`: `Z = prox(W)` into `z_in`, the C-step into `c`, `DC` into
    /// `dc` and `T(W) = α DC + (1-α) Z + U = α DC + W - α Z` into `w_out`; returns
    /// `‖T(W) - W‖`. Each stage is one pass over the iterates.
    fn iterate(&mut self, rho: f64, kappa: f64, alpha: f64) -> f64 {
        let block = self.block;
        let stencil = self.order.stencil();
        // Z = prox(W) and t = ρ (Z - U) = ρ (2Z - W), blockwise.
        for ((wb, zb), tb) in self
            .w
            .chunks_exact(block)
            .zip(self.z_in.chunks_exact_mut(block))
            .zip(self.diff_buf.chunks_exact_mut(block))
        {
            let nrm = wb.iter().map(|v| v * v).sum::<f64>().sqrt();
            let shrink = if nrm > kappa { 1.0 - kappa / nrm } else { 0.0 };
            for ((&wi, zi), ti) in wb.iter().zip(zb.iter_mut()).zip(tb.iter_mut()) {
                *zi = shrink * wi;
                *ti = rho * (2.0 * *zi - wi);
            }
        }
        // C-step right-hand side Θ/N + Dᵀ t (each entry written once: writing a block and
        // re-reading it at once stalls on store forwarding), then the banded solve.
        for (k, (cb, lb)) in self
            .c
            .chunks_exact_mut(block)
            .zip(self.linear.chunks_exact(block))
            .enumerate()
        {
            let term = |i: usize| {
                (k >= i && k - i < self.n_diff).then(|| {
                    (
                        stencil[i],
                        &self.diff_buf[(k - i) * block..(k - i + 1) * block],
                    )
                })
            };
            match (term(0), term(1), stencil.get(2).and_then(|_| term(2))) {
                (Some((w0, t0)), Some((w1, t1)), None) => {
                    for (((c, &l), &a), &b) in cb.iter_mut().zip(lb).zip(t0).zip(t1) {
                        *c = l + w0 * a + w1 * b;
                    }
                }
                (Some((w0, t0)), Some((w1, t1)), Some((w2, t2))) => {
                    for ((((c, &l), &a), &b), &e) in cb.iter_mut().zip(lb).zip(t0).zip(t1).zip(t2) {
                        *c = l + w0 * a + w1 * b + w2 * e;
                    }
                }
                (a, b, e) => {
                    cb.copy_from_slice(lb);
                    for (w, t) in [a, b, e].into_iter().flatten() {
                        for (c, &v) in cb.iter_mut().zip(t) {
                            *c += w * v;
                        }
                    }
                }
            }
        }
        let cols = self.stats.n_states();
        let (_, step) = self.factor.as_mut().expect("factored before iterating");
        step.factor
            .solve_in_place(&mut self.c, cols, &mut step.scratch);
        // DC, T(W) and the fixed-point residual.
        let mut res_sq = 0.0;
        for (r, ((db, ob), (wb, zb))) in self
            .dc
            .chunks_exact_mut(block)
            .zip(self.w_out.chunks_exact_mut(block))
            .zip(
                self.w
                    .chunks_exact(block)
                    .zip(self.z_in.chunks_exact(block)),
            )
            .enumerate()
        {
            let c0 = &self.c[r * block..(r + 1) * block];
            let c1 = &self.c[(r + 1) * block..(r + 2) * block];
            if let Some(&w2) = stencil.get(2) {
                let c2 = &self.c[(r + 2) * block..(r + 3) * block];
                for (((dv, &a), &b), &e) in db.iter_mut().zip(c0).zip(c1).zip(c2) {
                    *dv = stencil[0] * a + stencil[1] * b + w2 * e;
                }
            } else {
                for ((dv, &a), &b) in db.iter_mut().zip(c0).zip(c1) {
                    *dv = stencil[0] * a + stencil[1] * b;
                }
            }
            for (((o, &dv), &wv), &zv) in ob.iter_mut().zip(db.iter()).zip(wb).zip(zb) {
                *o = alpha * (dv - zv) + wv;
                res_sq += (*o - wv) * (*o - wv);
            }
        }
        res_sq.sqrt()
    }

    /// Solves for one λ, starting from `warm` (its dual rescaled by the λ ratio) or from zero.
    pub fn solve(
        &mut self,
        lambda: f64,
        settings: &AdmmSettings,
        warm: Option<&AdmmState>,
    ) -> Result<(AdmmState, AdmmReport)> {
        let block = self.block;
        let (d, p) = (self.stats.regressors(), self.stats.n_states());
        // Warm starts keep the previous ρ scaled like λ (so κ = λ/ρ and U = Y/ρ carry over).
        let rho0 = match warm {
            Some(w) => (w.rho * lambda / w.lambda).min(self.max_rho().max(w.rho)),
            None => settings.rho.unwrap_or_else(|| self.default_rho(lambda)),
        };
        let mut rho = rho0;
        match warm {
            Some(w) => {
                let scale = lambda / w.lambda / rho;
                for ((wi, z), y) in self.w.iter_mut().zip(&w.z).zip(&w.y) {
                    *wi = z + y * scale;
                }
            }
            None => self.w.fill(0.0),
        }
        self.factorizations = 0;
        self.factor(rho)?;
        self.anderson.reset();
        let alpha = settings.alpha;
        let (mut primal, mut dual) = (f64::INFINITY, f64::INFINITY);
        let mut trying_extrapolation = false;
        let mut last_residual = f64::INFINITY;
        for iter in 1..=settings.max_iter {
            let kappa = lambda / rho;
            let residual = self.iterate(rho, kappa, alpha);
            if trying_extrapolation && (residual > last_residual || residual.is_nan()) {
                // Safeguard: the extrapolated point made things worse; resume from the plain
                // iterate it replaced and forget the history.
                std::mem::swap(&mut self.w, &mut self.w_plain);
                self.anderson.reset();
                trying_extrapolation = false;
                continue;
            }
            last_residual = residual;

            // Certificates at (C, Z_out = prox(T(W)), U_out = T(W) - Z_out): the primal
            // residual DC - Z_out and the exact stationarity residual
            // ∇g(C) + ρ DᵀU_out = ρ Dᵀ((α-1)(DC - Z) + (Z - Z_out)). Evaluated every
            // CHECK_EVERY iterations (they cost about a third of an iteration).
            let adapt = settings.adaptive_rho && iter % settings.adapt_interval == 0;
            if iter % CHECK_EVERY == 0 || adapt || iter == settings.max_iter {
                group_threshold(
                    &self.w_out,
                    block,
                    kappa,
                    &mut self.z_out,
                    &mut self.diff_buf,
                );
                primal = dist_sq(&self.dc, &self.z_out).sqrt();
                let primal_scale = norm(&self.dc).max(norm(&self.z_out));
                let eps_pri = settings.eps_abs + settings.eps_rel * primal_scale;
                if primal <= eps_pri || adapt || iter == settings.max_iter {
                    let u_out = std::mem::take(&mut self.diff_buf);
                    let dual_scale = self.transpose_norm(&u_out, rho);
                    self.diff_buf = u_out;
                    let mut s_vec = std::mem::take(&mut self.diff_buf);
                    // Reuse the buffer: s = (α-1)(DC - Z) + (Z - Z_out); U_out is recomputed below.
                    for (((s, dc), z), zo) in s_vec
                        .iter_mut()
                        .zip(&self.dc)
                        .zip(&self.z_in)
                        .zip(&self.z_out)
                    {
                        *s = (alpha - 1.0) * (dc - z) + (z - zo);
                    }
                    dual = self.transpose_norm(&s_vec, rho);
                    self.diff_buf = s_vec;
                    let eps_dual = settings.eps_abs + settings.eps_rel * dual_scale;
                    if primal <= eps_pri && dual <= eps_dual {
                        let c = self
                            .c
                            .chunks_exact(block)
                            .map(|b| DMatrix::from_column_slice(d, p, b))
                            .collect();
                        let y = self
                            .w_out
                            .iter()
                            .zip(&self.z_out)
                            .map(|(w, z)| rho * (w - z))
                            .collect();
                        let state = AdmmState {
                            c,
                            z: self.z_out.clone(),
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
                    if adapt {
                        // Residual balancing on the relative residuals.
                        let rel_p = primal / primal_scale.max(f64::MIN_POSITIVE);
                        let rel_d = dual / dual_scale.max(f64::MIN_POSITIVE);
                        let ratio = (rel_p / rel_d.max(f64::MIN_POSITIVE)).sqrt();
                        if ratio.is_finite() && !(0.2..=5.0).contains(&ratio) {
                            let new_rho =
                                (rho * ratio).clamp(rho0 * 1e-8, self.max_rho().max(rho0));
                            if new_rho != rho {
                                // Keep Z and the unscaled dual ρU: W = Z + U (ρ_old / ρ_new).
                                let s = rho / new_rho;
                                for (w, z) in self.w_out.iter_mut().zip(&self.z_out) {
                                    *w = z + (*w - z) * s;
                                }
                                rho = new_rho;
                                self.factor(rho)?;
                                self.anderson.reset();
                                last_residual = f64::INFINITY;
                            }
                        }
                    }
                }
            }

            // Next input: the Anderson extrapolation when available, else T(W).
            if self.anderson.step(&self.w, &self.w_out, &mut self.w_plain) {
                // w_plain now holds the extrapolated point; keep T(W) for the safeguard.
                std::mem::swap(&mut self.w, &mut self.w_plain);
                self.w_plain.copy_from_slice(&self.w_out);
                trying_extrapolation = true;
            } else {
                std::mem::swap(&mut self.w, &mut self.w_out);
                trying_extrapolation = false;
            }
        }
        Err(Error::NotConverged {
            iterations: settings.max_iter,
            primal,
            dual,
        })
    }
}

fn c_step_error(e: NotPositiveBlock, rho: f64) -> Error {
    Error::NotPositiveDefinite {
        what: format!(
            "TV C-step matrix (S/N + ρ DᵀD, ρ = {rho:.3e}) at block {}, column {}",
            e.block, e.pivot.column
        ),
        block: e.block,
    }
}

/// The starting ρ for a cold solve. `κ = λ/ρ` is the group threshold, in the units of C,
/// so ρ = λ / κ with κ one hundredth of the size of the time-invariant least-squares
/// model: differences below about 1% of the model count as noise at first. Residual
/// balancing corrects it from there.
pub(crate) fn default_rho(stats: &StepStatistics, lambda: f64) -> f64 {
    let scale = stats
        .pooled_gram()
        .cholesky()
        .map(|ch| ch.solve(&stats.pooled_cross()).norm())
        .unwrap_or(1.0);
    let rho = lambda / (1e-2 * scale);
    if rho.is_finite() && rho > 0.0 {
        rho.min(max_rho(stats))
    } else {
        lambda.min(max_rho(stats))
    }
}

/// The largest ρ used: 1e6 times the mean eigenvalue of the Gram blocks `S_k / N`. The
/// C-step factorization loses about `log10(ρ / ‖S_k/N‖)` digits, and a larger ρ only
/// matters for λ so large that the solution is time-invariant anyway (`Z = 0`).
fn max_rho(stats: &StepStatistics) -> f64 {
    let d = stats.regressors() as f64;
    let n = stats.horizon();
    let trace: f64 = (0..n).map(|k| stats.gram(k).trace()).sum();
    let n = n as f64;
    let mean = trace / (n * n * d);
    if mean.is_finite() && mean > 0.0 {
        1e6 * mean
    } else {
        f64::INFINITY
    }
}
