//! Polishing of the ADMM point, in two stages.
//!
//! 1. [`consistent_with`]: ADMM stops with `DC ≈ Z` but not equal; since the penalty is a sum
//!    of non-squared norms, the many tiny differences `(DC)_r` left where `Z_r = 0` add up
//!    linearly in the objective. The sequence whose differences are exactly `Z`,
//!    `C(k) = P_k(Z) + Σ_{j<m} (k/N)^j B_j` (a particular solution plus the null space of D),
//!    with the null-space coefficients `B_j` fitted by least squares, costs O(N d² p) and
//!    usually has a lower objective. Any difference order.
//! 2. [`newton_on_support`] (first differences): the exact minimizer for the support (set of
//!    nonzero differences) that ADMM found, corrected by an active-set loop and returned only
//!    with a certificate: the subgradient conditions of the full problem hold (to 1e-9).
//!
//! The caller uses a certified point as is; otherwise it keeps the candidate with the lowest
//! objective.

use std::hash::{Hash, Hasher};

use nalgebra::DMatrix;

use super::difference::DifferenceOrder;
use crate::identify::statistics::StepStatistics;
use crate::linalg::banded::BlockBanded;
use crate::linalg::small::gemm;

/// A solution certified optimal to rounding, per step, with its subgradients `Γ_r` (flat
/// blocks; `λ Γ` is the exact dual).
pub(crate) type Certified = (Vec<DMatrix<f64>>, Vec<f64>);

pub(crate) fn consistent_with(
    stats: &StepStatistics,
    z: &[f64],
    order: DifferenceOrder,
) -> Option<Vec<DMatrix<f64>>> {
    let n = stats.horizon();
    let (d, p) = (stats.regressors(), stats.n_states());
    let block = d * p;
    let m = order.order();
    if n <= m {
        return None;
    }
    // Particular solution with P_0 = .. = P_{m-1} = 0.
    let mut part = vec![DMatrix::<f64>::zeros(d, p); n];
    for (r, zr) in z.chunks_exact(block).enumerate() {
        let zr = DMatrix::from_column_slice(d, p, zr);
        part[r + m] = match order {
            DifferenceOrder::First => &part[r] + zr,
            DifferenceOrder::Second => zr + &part[r + 1] * 2.0 - &part[r],
        };
    }
    // Normal equations of the null-space coefficients.
    let mut gram = DMatrix::zeros(m * d, m * d);
    let mut rhs = DMatrix::zeros(m * d, p);
    let mut resid = DMatrix::zeros(d, p);
    for (k, p_k) in part.iter().enumerate() {
        let (s_k, t_k) = (stats.gram(k), stats.cross(k));
        let tau = k as f64 / n as f64;
        resid.copy_from(&t_k);
        resid.gemm(-1.0, &s_k, p_k, 1.0);
        for a in 0..m {
            let ta = tau.powi(a as i32);
            for b in 0..m {
                let tab = ta * tau.powi(b as i32);
                let mut view = gram.view_mut((a * d, b * d), (d, d));
                for (g, s) in view.iter_mut().zip(s_k.iter()) {
                    *g += tab * s;
                }
            }
            let mut view = rhs.view_mut((a * d, 0), (d, p));
            for (g, r) in view.iter_mut().zip(resid.iter()) {
                *g += ta * r;
            }
        }
    }
    let coef: DMatrix<f64> = gram.cholesky()?.solve(&rhs);
    if coef.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(
        part.into_iter()
            .enumerate()
            .map(|(k, pk)| {
                let tau = k as f64 / n as f64;
                let mut ck = pk;
                for a in 0..m {
                    ck += coef.rows(a * d, d) * tau.powi(a as i32);
                }
                ck
            })
            .collect(),
    )
}

/// The first step of each segment of constant C implied by the differences `z` (flat blocks
/// of `block` entries): 0 and every `r + 1` with `z_r ≠ 0`.
pub(crate) fn support(z: &[f64], block: usize) -> Vec<usize> {
    let mut starts = vec![0];
    for (r, zr) in z.chunks_exact(block).enumerate() {
        if zr.iter().any(|&v| v != 0.0) {
            starts.push(r + 1);
        }
    }
    starts
}

/// The Newton work the polish may spend in one fit, in segments times block³ per iteration
/// (a Newton iteration's cost): about half of what ADMM has spent so far, at an ADMM
/// iteration's cost of about `N · block²`. Where ADMM converges fast the polish adds at most
/// about half to its time; where it crawls (small λ, thousands of iterations) the polish ends
/// the solve long before. `MIN_WORK` is there from the start, for short horizons solved at a
/// loose tolerance; `MAX_WORK` caps the total, for long horizons whose supports are too
/// large to polish.
pub(crate) struct Budget {
    earned: usize,
    spent: usize,
    per_admm_iteration: usize,
    cap: usize,
}

impl Budget {
    const MIN_WORK: usize = 500_000;
    /// Some 460 Newton iterations over every step of an N = 1000, p = 2, q = 1 problem.
    const MAX_WORK: usize = 100_000_000;

    pub(crate) fn new(stats: &StepStatistics) -> Self {
        let block = stats.regressors() * stats.n_states();
        Budget {
            earned: Self::MIN_WORK,
            spent: 0,
            per_admm_iteration: stats.horizon() * block * block / 2,
            cap: Self::MAX_WORK,
        }
    }

    /// A budget of exactly `iterations` ADMM iterations' worth (no `MIN_WORK`).
    pub(crate) fn of_admm_iterations(stats: &StepStatistics, iterations: usize) -> Self {
        let mut budget = Budget {
            earned: 0,
            cap: usize::MAX,
            ..Budget::new(stats)
        };
        budget.earn(iterations);
        budget
    }

    /// Adds the share of `iterations` more ADMM iterations.
    pub(crate) fn earn(&mut self, iterations: usize) {
        self.earned = self
            .earned
            .saturating_add(iterations.saturating_mul(self.per_admm_iteration));
    }

    fn available(&self) -> usize {
        self.earned.min(self.cap).saturating_sub(self.spent)
    }

    fn affords(&self, work: usize) -> bool {
        work <= self.available()
    }

    /// Spends `work` if it is affordable.
    fn spend(&mut self, work: usize) -> bool {
        let ok = self.affords(work);
        if ok {
            self.spent += work;
        }
        ok
    }
}

/// Exact solution on the support found by ADMM (first differences), refined by a small
/// active-set loop. With the set of nonzero differences fixed, the problem reduces to one
/// model per segment, `Σ_j ½ tr(C_jᵀ S̄_j C_j) - tr(C_jᵀ Θ̄_j) + λ Σ_j ‖C_{j+1} - C_j‖_F`
/// (S̄, Θ̄ the segment sums over N, O(1) each from prefix sums), smooth while no difference
/// vanishes: damped Newton solves it to machine precision. A difference that a Newton step
/// drives through zero is removed from the support, and Newton resumes from where it stopped.
/// After convergence the subgradients `Γ_r = Σ_{k<=r} ∇g_k / λ` of the full problem are
/// recovered from the per-step gradients and all optimality conditions are checked:
/// `Γ_{N-1} = 0`, `Γ_r = ΔC_r/‖ΔC_r‖` on the nonzero differences, `‖Γ_r‖ <= 1` on the zero
/// ones, each to `KKT_TOL` plus the rounding of the partial sum `Γ_r` itself
/// (`ROUNDING · Σ_{k<=r} |terms|`: at small λ the terms are large and cancel, and their
/// rounding alone exceeds `KKT_TOL`). The largest violation of the last kind in each run of
/// consecutive violators (a missing change) is added to the support, opened by the minimizing
/// step along its `Γ_r`. The result is returned only once it passes every check, i.e. is
/// verifiably optimal for the full problem to rounding, with its subgradients `Γ_r` (flat
/// blocks; `λ Γ` is the exact dual); None after `MAX_OPENING_ROUNDS` rounds of openings, when
/// the support cycles, or when the Newton iterations have spent the `budget`.
///
/// ADMM's supports at loose tolerances carry hundreds of spurious tiny differences and miss as
/// many changes: Newton merges every difference its step drives through zero at once, and the
/// missing changes are opened a run at a time. If a support comes back, the loop starts over
/// from ADMM's support merging only the first difference per step.
pub(crate) fn newton_on_support(
    stats: &StepStatistics,
    c: &[DMatrix<f64>],
    z: &[f64],
    lambda: f64,
    budget: &mut Budget,
) -> Option<Certified> {
    let n = stats.horizon();
    let block = stats.regressors() * stats.n_states();
    let starts = support(z, block);
    if !affords_attempt(budget, starts.len(), block) {
        return None;
    }
    // Newton's starting point: the segment means of the ADMM solution.
    let mut start: Vec<f64> = Vec::with_capacity(starts.len() * block);
    for (j, &a) in starts.iter().enumerate() {
        let b = starts.get(j + 1).copied().unwrap_or(n);
        let from = start.len();
        start.resize(from + block, 0.0);
        for c_k in &c[a..b] {
            for (x, v) in start[from..].iter_mut().zip(c_k.iter()) {
                *x += v;
            }
        }
        let inv = 1.0 / (b - a) as f64;
        start[from..].iter_mut().for_each(|x| *x *= inv);
    }
    active_set(stats, starts, start, lambda, budget)
}

/// The active-set loop of [`newton_on_support`] from a single segment at `constant` (`d x p`,
/// column-major: the time-invariant least-squares model), with no ADMM point at all: where
/// the solution has few changes against the horizon, the changes are opened a run at a time
/// in a few O(N) rounds, long before ADMM would have found them.
pub(crate) fn from_constant(
    stats: &StepStatistics,
    constant: &[f64],
    lambda: f64,
    budget: &mut Budget,
) -> Option<Certified> {
    let block = stats.regressors() * stats.n_states();
    if constant.len() != block || !affords_attempt(budget, 1, block) {
        return None;
    }
    active_set(stats, vec![0], constant.to_vec(), lambda, budget)
}

/// An attempt is made only when `budget` affords this many Newton iterations on its first
/// support: fewer seldom certify, and the attempt would be spent for nothing.
fn affords_attempt(budget: &Budget, segments: usize, block: usize) -> bool {
    const MIN_NEWTON_ITERATIONS: usize = 16;
    budget.affords(segments * block.pow(3) * MIN_NEWTON_ITERATIONS)
}

/// The active-set loop from the segments starting at `starts` with values `start` (flat
/// blocks, one per segment), then from the last converged point, split or merged as the
/// support changes; see [`newton_on_support`].
fn active_set(
    stats: &StepStatistics,
    mut starts: Vec<usize>,
    mut start: Vec<f64>,
    lambda: f64,
    budget: &mut Budget,
) -> Option<Certified> {
    const MAX_OPENING_ROUNDS: usize = 50;
    /// Tolerance of the optimality certificate on the (unit-ball) subgradients.
    const KKT_TOL: f64 = 1e-9;
    /// The certificate's allowance for the rounding of `Γ_r`, per unit of `Σ |terms|`.
    const ROUNDING: f64 = 4.0 * f64::EPSILON;
    let n = stats.horizon();
    let (d, p) = (stats.regressors(), stats.n_states());
    let block = d * p;
    let inv_n = 1.0 / n as f64;
    let sums = SegmentSums::new(stats);
    // The supports visited, by hash (a collision only gives up early).
    let mut seen: Vec<u64> = Vec::new();
    let initial = (starts.clone(), start.clone());
    let mut rounds = 0;
    let mut merge_all = true;
    loop {
        // A support seen again means the loop cycles: the first time, start over from the
        // first support merging one difference at a time (slower, but it has not cycled on the
        // study's plants); a support seen twice in that mode gives up (the starting points
        // differ between visits, so a second visit can still succeed).
        let key = {
            let mut h = std::hash::DefaultHasher::new();
            starts.hash(&mut h);
            h.finish()
        };
        let visits = seen.iter().filter(|&&v| v == key).count();
        if visits >= 2 {
            return None;
        }
        if visits == 1 && merge_all {
            merge_all = false;
            seen.clear();
            (starts, start) = initial.clone();
            continue;
        }
        seen.push(key);
        let out = match newton(&sums, &start, &starts, lambda, merge_all, budget)? {
            Newton::Collapsed { vanished, at } => {
                // Resume from where Newton stopped, with segments j and j+1 merged
                // (length-weighted mean) for every vanished difference j, from the last so that
                // the indices stay valid.
                start = at;
                for &j in vanished.iter().rev() {
                    let len =
                        |i: usize| (starts.get(i + 1).copied().unwrap_or(n) - starts[i]) as f64;
                    let (l0, l1) = (len(j), len(j + 1));
                    let (head, tail) = start.split_at_mut((j + 1) * block);
                    for (a, b) in head[j * block..].iter_mut().zip(&tail[..block]) {
                        *a = (*a * l0 + b * l1) / (l0 + l1);
                    }
                    start.drain((j + 1) * block..(j + 2) * block);
                    starts.remove(j + 1);
                }
                continue;
            }
            Newton::Converged(out) => out,
        };
        // Γ's running sum carries its rounding error: over long horizons a plain sum alone
        // loses more than the tolerance.
        let (mut running, mut running_err) = (vec![0.0; block], vec![0.0; block]);
        let mut gamma = vec![0.0; block];
        let mut subgradients = Vec::with_capacity((n - 1) * block);
        let mut seg = 0;
        // The largest violation of each run of consecutive violating zero differences.
        let mut violations: Vec<(f64, usize, Vec<f64>)> = Vec::new();
        let mut run_end = usize::MAX;
        let mut misfit: f64 = 0.0;
        let w = inv_n / lambda;
        let mut mag = 0.0;
        for k in 0..n {
            // Γ += (S_k C_k - Θ_k) / (N λ), on the raw column-major slices.
            let ck = &out[seg * block..(seg + 1) * block];
            let (sk, tk) = (stats.gram_slice(k), stats.cross_slice(k));
            for col in 0..p {
                let cc = &ck[col * d..(col + 1) * d];
                for a in 0..d {
                    let mut v = -tk[a + col * d];
                    let mut magnitude = v.abs();
                    for (b, &cb) in cc.iter().enumerate() {
                        let term = sk[a + b * d] * cb;
                        v += term;
                        magnitude += term.abs();
                    }
                    let at = a + col * d;
                    let (sum, err) = two_sum(running[at], w * v);
                    running[at] = sum;
                    running_err[at] += err;
                    mag += w * magnitude;
                }
            }
            for ((g, &sum), &err) in gamma.iter_mut().zip(&running).zip(&running_err) {
                *g = sum + err;
            }
            let norm = gamma.iter().map(|g| g * g).sum::<f64>().sqrt();
            let tol = KKT_TOL + ROUNDING * mag;
            if k + 1 < n {
                subgradients.extend_from_slice(&gamma);
            }
            if k + 1 == n {
                misfit = misfit.max(norm - tol);
            } else if seg + 1 < starts.len() && starts[seg + 1] == k + 1 {
                let next = &out[(seg + 1) * block..(seg + 2) * block];
                let size = next
                    .iter()
                    .zip(ck)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                let dev = gamma
                    .iter()
                    .zip(next.iter().zip(ck))
                    .map(|(g, (a, b))| (g - (a - b) / size).powi(2))
                    .sum::<f64>()
                    .sqrt();
                misfit = misfit.max(dev - tol);
                seg += 1;
            } else if norm > 1.0 + tol {
                let candidate = (norm, k + 1, gamma.iter().map(|g| g / norm).collect());
                match violations.last_mut() {
                    Some(last) if run_end == k => {
                        if norm > last.0 {
                            *last = candidate;
                        }
                    }
                    _ => violations.push(candidate),
                }
                run_end = k + 1;
            }
        }
        if misfit.is_nan() {
            return None;
        }
        if misfit > 0.0 {
            // Newton stopped short on this support: resume from where it stopped (a third
            // visit of the support gives up).
            start = out;
            continue;
        }
        if violations.is_empty() {
            return Some((sums.expand(&out, &starts), subgradients));
        }
        rounds += 1;
        if rounds > MAX_OPENING_ROUNDS {
            return None;
        }
        // Open each new difference along its Γ (the descent direction when ‖Γ‖ > 1) by
        // shifting everything after it, which leaves the other differences unchanged; from the
        // last, so that the earlier positions stay valid. The directional derivative of f is
        // λ (1 - ‖Γ‖) and its curvature h = Σ_{i>=k} tr(vᵀ S_i v) / N: the step
        // λ (‖Γ‖ - 1) / h minimizes the model.
        let size = out
            .chunks_exact(block)
            .map(|b| b.iter().map(|v| v * v).sum::<f64>().sqrt())
            .fold(1.0, f64::max);
        start = out;
        for (norm, k, direction) in violations.into_iter().rev() {
            let h = sums.curvature_after(k, &direction);
            let step = if h > 0.0 && h.is_finite() {
                (lambda * (norm - 1.0) / h).max(1e-6 * size)
            } else {
                1e-6 * size
            };
            let at = starts.partition_point(|&s| s < k);
            let copy: Vec<f64> = start[(at - 1) * block..at * block].to_vec();
            start.splice(at * block..at * block, copy);
            for blk in start[at * block..].chunks_exact_mut(block) {
                for (x, v) in blk.iter_mut().zip(&direction) {
                    *x += step * v;
                }
            }
            starts.insert(at, k);
        }
    }
}

/// Prefix sums of `S_k / N` and `Θ_k / N` (entry k holds the sum over steps `< k`), so that
/// each segment's statistics cost O(d²) whatever its length.
struct SegmentSums {
    n: usize,
    d: usize,
    p: usize,
    gram: PrefixSums,
    cross: PrefixSums,
}

impl SegmentSums {
    fn new(stats: &StepStatistics) -> Self {
        let n = stats.horizon();
        let (d, p) = (stats.regressors(), stats.n_states());
        let inv_n = 1.0 / n as f64;
        SegmentSums {
            n,
            d,
            p,
            gram: PrefixSums::new(n, d * d, |k| stats.gram_slice(k), inv_n),
            cross: PrefixSums::new(n, d * p, |k| stats.cross_slice(k), inv_n),
        }
    }

    /// `Σ_{a<=k<b} S_k / N` into `gram` and `Σ_{a<=k<b} Θ_k / N` into `cross`.
    fn segment_into(&self, a: usize, b: usize, gram: &mut [f64], cross: &mut [f64]) {
        for (i, g) in gram.iter_mut().enumerate() {
            *g = self.gram.between(a, b, i);
        }
        for (i, t) in cross.iter_mut().enumerate() {
            *t = self.cross.between(a, b, i);
        }
    }

    /// `Σ_{i>=k} tr(vᵀ S_i v) / N` for a d x p direction `v` (column-major).
    fn curvature_after(&self, k: usize, v: &[f64]) -> f64 {
        let (d, n) = (self.d, self.n);
        let mut h = 0.0;
        for col in v.chunks_exact(d) {
            for a in 0..d {
                for b in 0..d {
                    h += col[a] * self.gram.between(k, n, a + b * d) * col[b];
                }
            }
        }
        h
    }

    /// The per-step sequence of segment values `x` (segment j starts at `starts[j]`).
    fn expand(&self, x: &[f64], starts: &[usize]) -> Vec<DMatrix<f64>> {
        let (d, p) = (self.d, self.p);
        let block = d * p;
        let mut out = Vec::with_capacity(self.n);
        for (j, &a) in starts.iter().enumerate() {
            let b = starts.get(j + 1).copied().unwrap_or(self.n);
            let cj = DMatrix::from_column_slice(d, p, &x[j * block..(j + 1) * block]);
            out.extend(std::iter::repeat_n(cj, b - a));
        }
        out
    }
}

/// Running sums of `width` entries per step, each carried with its rounding error (`lo`), so
/// that a segment's sum is accurate to its own size: a plain prefix sum over 1e5 steps loses
/// `ε` times the whole horizon's sum in every segment, more than the certificate allows.
struct PrefixSums {
    width: usize,
    hi: Vec<f64>,
    lo: Vec<f64>,
}

impl PrefixSums {
    fn new<'a>(n: usize, width: usize, term: impl Fn(usize) -> &'a [f64], scale: f64) -> Self {
        let mut hi = vec![0.0; (n + 1) * width];
        let mut lo = vec![0.0; (n + 1) * width];
        for k in 0..n {
            for (i, &v) in term(k).iter().enumerate() {
                let (at, next) = (k * width + i, (k + 1) * width + i);
                let (sum, err) = two_sum(hi[at], scale * v);
                hi[next] = sum;
                lo[next] = lo[at] + err;
            }
        }
        PrefixSums { width, hi, lo }
    }

    /// Entry `i` summed over steps `a..b`.
    fn between(&self, a: usize, b: usize, i: usize) -> f64 {
        let (from, to) = (a * self.width + i, b * self.width + i);
        (self.hi[to] - self.hi[from]) + (self.lo[to] - self.lo[from])
    }
}

/// `a + b` and its rounding error, exactly (Knuth's TwoSum).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let sum = a + b;
    let b_virtual = sum - a;
    let err = (a - (sum - b_virtual)) + (b - b_virtual);
    (sum, err)
}

enum Newton {
    /// The segment values (s blocks of d x p).
    Converged(Vec<f64>),
    /// The differences `vanished` (j between segments j and j+1, increasing) went to zero at
    /// the segment values `at`.
    Collapsed { vanished: Vec<usize>, at: Vec<f64> },
}

/// The reduced problem of the segments: their statistics (flat, column-major) and λ.
struct Segments {
    s: usize,
    d: usize,
    p: usize,
    gram: Vec<f64>,
    cross: Vec<f64>,
    lambda: f64,
}

impl Segments {
    /// The segment sums of the segments starting at `starts`.
    fn new(sums: &SegmentSums, starts: &[usize], lambda: f64) -> Self {
        let (s, d, p) = (starts.len(), sums.d, sums.p);
        let (dd, block) = (d * d, d * p);
        let mut gram = vec![0.0; s * dd];
        let mut cross = vec![0.0; s * block];
        for (j, &a) in starts.iter().enumerate() {
            let b = starts.get(j + 1).copied().unwrap_or(sums.n);
            sums.segment_into(
                a,
                b,
                &mut gram[j * dd..(j + 1) * dd],
                &mut cross[j * block..(j + 1) * block],
            );
        }
        Segments {
            s,
            d,
            p,
            gram,
            cross,
            lambda,
        }
    }

    fn block(&self) -> usize {
        self.d * self.p
    }

    /// `‖x_{j+1} - x_j‖` for every j.
    fn gaps(&self, x: &[f64], gaps: &mut [f64]) {
        let block = self.block();
        for (j, g) in gaps.iter_mut().enumerate() {
            let (a, b) = (
                &x[j * block..(j + 1) * block],
                &x[(j + 1) * block..(j + 2) * block],
            );
            *g = b
                .iter()
                .zip(a)
                .map(|(u, v)| (u - v) * (u - v))
                .sum::<f64>()
                .sqrt();
        }
    }

    /// The differences that the step from `x` along `step` drives (nearly) through zero, the
    /// first one first, with the fraction of the step where the first one's norm is least:
    /// `‖a + t b‖` with `a = Δx_j`, `b = Δstep_j` is least at `t = -a·b / b·b`, and the
    /// difference blocks when that is inside the step and the norm there is below a hundredth
    /// of `‖a‖`.
    fn blocking(&self, x: &[f64], step: &[f64]) -> Option<(f64, Vec<usize>)> {
        let block = self.block();
        let mut first = (f64::INFINITY, 0);
        let mut blockers = Vec::new();
        for j in 0..self.s - 1 {
            let (mut aa, mut ab, mut bb) = (0.0, 0.0, 0.0);
            for i in j * block..(j + 1) * block {
                let a = x[i + block] - x[i];
                let b = step[i + block] - step[i];
                aa += a * a;
                ab += a * b;
                bb += b * b;
            }
            if bb == 0.0 {
                continue;
            }
            let t = -ab / bb;
            let least = aa - ab * ab / bb;
            if t > 0.0 && t < 1.0 && least <= 1e-4 * aa {
                if t < first.0 {
                    first = (t, blockers.len());
                }
                blockers.push(j);
            }
        }
        if blockers.is_empty() {
            return None;
        }
        blockers.swap(0, first.1);
        Some((first.0, blockers))
    }

    /// `Σ_j ½ tr(C_jᵀ S̄_j C_j) - tr(C_jᵀ Θ̄_j) + λ Σ_j ‖C_{j+1} - C_j‖`, with the gaps of `x`.
    fn value(&self, x: &[f64], gaps: &[f64]) -> f64 {
        let (d, block) = (self.d, self.block());
        let mut f = 0.0;
        for j in 0..self.s {
            let g = &self.gram[j * d * d..(j + 1) * d * d];
            let t = &self.cross[j * block..(j + 1) * block];
            for (v, tc) in x[j * block..(j + 1) * block]
                .chunks_exact(d)
                .zip(t.chunks_exact(d))
            {
                for a in 0..d {
                    let sv: f64 = (0..d).map(|b| g[a + b * d] * v[b]).sum();
                    f += 0.5 * v[a] * sv - v[a] * tc[a];
                }
            }
        }
        f + self.lambda * gaps.iter().sum::<f64>()
    }
}

/// Damped Newton on the reduced problem of the segments starting at `starts`, from the
/// segment values `start`. It stops at a gradient below `1e-12 λ` and `1e-13` of its scale
/// (the certificate divides the gradient by λ) or, below the resolution of f, when full steps
/// stop reducing it. A step that drives differences (nearly) through zero ends at the first
/// one's least norm with them collapsed (all of them when `merge_all`, else the first): the
/// kink there defeats backtracking. Each iteration's work is spent from `budget`; None once
/// it runs out.
fn newton(
    sums: &SegmentSums,
    start: &[f64],
    starts: &[usize],
    lambda: f64,
    merge_all: bool,
    budget: &mut Budget,
) -> Option<Newton> {
    let (d, p) = (sums.d, sums.p);
    let (dd, block) = (d * d, d * p);
    let s = starts.len();
    let dim = s * block;
    let problem = Segments::new(sums, starts, lambda);
    let mut x = start[..dim].to_vec();
    let mut gaps = vec![0.0; s - 1];
    let mut trial = vec![0.0; dim];
    let mut trial_gaps = vec![0.0; s - 1];
    let mut grad = vec![0.0; dim];
    let mut step = vec![0.0; dim];
    let mut hessian = BlockBanded::zeros(s, block, 1);
    let mut scratch = vec![0.0; block];
    let mut unit = vec![0.0; block];
    let smallest = |gaps: &[f64]| -> Option<(usize, f64)> {
        gaps.iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let size = x.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
    // The differences that vanished at `x`: those given and all at rounding level, else the
    // smallest.
    let collapsed = |x: Vec<f64>, gaps: &[f64], mut vanished: Vec<usize>| -> Option<Newton> {
        vanished.extend((0..gaps.len()).filter(|&j| gaps[j] <= 1e-9 * size));
        vanished.sort_unstable();
        vanished.dedup();
        if vanished.is_empty() {
            vanished.push(smallest(gaps)?.0);
        }
        Some(Newton::Collapsed { vanished, at: x })
    };
    let gram_norms: f64 = problem
        .gram
        .chunks_exact(dd)
        .map(|g| g.iter().map(|v| v * v).sum::<f64>().sqrt())
        .sum();
    let scale = size * (gram_norms + lambda);
    problem.gaps(&x, &mut gaps);
    let mut f = problem.value(&x, &gaps);
    // The gradient norm before the last full (unsearched) step, while taking them.
    let mut full_step_from: Option<f64> = None;
    let cost = s * block.pow(3);
    for iteration in 0..60 {
        if !budget.spend(cost) {
            return None;
        }
        if let Some((_, g)) = smallest(&gaps) {
            if iteration > 0 && g <= 1e-9 * size {
                return collapsed(x, &gaps, Vec::new());
            }
        }
        // Gradient and the block-tridiagonal Hessian.
        for j in 0..s {
            let g = &problem.gram[j * dd..(j + 1) * dd];
            let gj = &mut grad[j * block..(j + 1) * block];
            gj.copy_from_slice(&problem.cross[j * block..(j + 1) * block]);
            gj.iter_mut().for_each(|v| *v = -*v);
            gemm(gj, 1.0, g, &x[j * block..(j + 1) * block], (d, d, p), 1.0);
            let dj = hessian.block_mut(j, 0);
            dj.fill(0.0);
            for col in 0..p {
                let o = col * d;
                for b in 0..d {
                    for a in 0..d {
                        dj[(o + a) + (o + b) * block] += g[a + b * d];
                    }
                }
            }
        }
        for j in 0..s - 1 {
            // The norm's curvature M = (λ/‖Δ‖)(I - u uᵀ) on both diagonal blocks, -M between.
            let nd = gaps[j];
            let w = lambda / nd;
            let (xj, xn) = (
                &x[j * block..(j + 1) * block],
                &x[(j + 1) * block..(j + 2) * block],
            );
            for ((u, &next), &this) in unit.iter_mut().zip(xn).zip(xj) {
                *u = (next - this) / nd;
            }
            for (b, &ub) in unit.iter().enumerate() {
                grad[j * block + b] -= lambda * ub;
                grad[(j + 1) * block + b] += lambda * ub;
            }
            let curvature = |a: usize, b: usize| {
                let identity = if a == b { 1.0 } else { 0.0 };
                (identity - unit[a] * unit[b]) * w
            };
            for k in [j, j + 1] {
                let diag = hessian.block_mut(k, 0);
                for b in 0..block {
                    for a in 0..block {
                        diag[a + b * block] += curvature(a, b);
                    }
                }
            }
            let coupling = hessian.block_mut(j + 1, 1);
            for b in 0..block {
                for a in 0..block {
                    coupling[a + b * block] = -curvature(a, b);
                }
            }
        }
        let grad_norm = grad.iter().map(|v| v * v).sum::<f64>().sqrt();
        if grad_norm <= (1e-13 * scale).min(1e-12 * lambda) {
            return Some(Newton::Converged(x));
        }
        if let Some(before) = full_step_from {
            if grad_norm > 0.5 * before {
                // Full steps stopped reducing the gradient: it is at rounding level.
                if grad_norm > before {
                    std::mem::swap(&mut x, &mut trial);
                }
                return Some(Newton::Converged(x));
            }
        }
        if hessian.factor_in_place().is_err() {
            return None;
        }
        step.iter_mut().zip(&grad).for_each(|(s, g)| *s = -g);
        hessian.solve_in_place(&mut step, 1, &mut scratch);
        let slope: f64 = grad.iter().zip(&step).map(|(g, s)| g * s).sum();
        if slope.is_nan() {
            return None;
        }
        if -slope <= 1e-13 * f.abs() {
            // The Newton decrement is at rounding level of f, where the line search cannot
            // tell better from worse: full steps, while they halve the gradient (the caller's
            // certificate at small λ needs it far below what f resolves).
            trial.copy_from_slice(&x);
            x.iter_mut().zip(&step).for_each(|(x, s)| *x += s);
            problem.gaps(&x, &mut gaps);
            f = problem.value(&x, &gaps);
            full_step_from = Some(grad_norm);
            continue;
        }
        full_step_from = None;
        // Backtracking (Armijo); a stalled search means a difference is collapsing.
        let mut t = 1.0;
        loop {
            for ((tr, &xv), &sv) in trial.iter_mut().zip(&x).zip(&step) {
                *tr = xv + sv * t;
            }
            problem.gaps(&trial, &mut trial_gaps);
            let ft = problem.value(&trial, &trial_gaps);
            if ft <= f + 1e-4 * t * slope {
                std::mem::swap(&mut x, &mut trial);
                std::mem::swap(&mut gaps, &mut trial_gaps);
                f = ft;
                break;
            }
            if t == 1.0 {
                if let Some((tb, mut blockers)) = problem.blocking(&x, &step) {
                    for ((tr, &xv), &sv) in trial.iter_mut().zip(&x).zip(&step) {
                        *tr = xv + sv * tb;
                    }
                    problem.gaps(&trial, &mut trial_gaps);
                    if problem.value(&trial, &trial_gaps) < f {
                        if !merge_all {
                            blockers.truncate(1);
                        }
                        return collapsed(trial, &trial_gaps, blockers);
                    }
                }
            }
            t *= 0.5;
            if t < 1e-12 {
                return collapsed(x, &gaps, Vec::new());
            }
        }
    }
    collapsed(x, &gaps, Vec::new())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Dataset, Trajectory};

    /// The polished sequence has differences exactly Z, and among such sequences the least
    /// data residual: perturbing its null-space part (a constant, or a line in k) increases it.
    #[test]
    fn differences_equal_z_and_null_space_part_is_optimal() {
        let n = 25;
        let x = DMatrix::from_fn(2, n + 1, |i, k| ((k * (i + 3)) as f64 * 0.37).sin());
        let u = DMatrix::from_fn(1, n, |_, k| ((k * 5) as f64 * 0.21).cos());
        let data = Dataset::new(vec![Trajectory::new(x, u).unwrap()], 0.1, 0.0).unwrap();
        let stats = StepStatistics::from_view(&data.view()).unwrap();
        for order in [DifferenceOrder::First, DifferenceOrder::Second] {
            let block = 6;
            let rows = order.rows(n);
            let z: Vec<f64> = (0..rows * block)
                .map(|i| {
                    if (i / block) % 7 == 3 {
                        0.1 * (i % 5) as f64
                    } else {
                        0.0
                    }
                })
                .collect();
            let c = consistent_with(&stats, &z, order).unwrap();
            let flat: Vec<f64> = c.iter().flat_map(|m| m.iter().copied()).collect();
            let mut dc = vec![0.0; rows * block];
            order.apply(&flat, block, &mut dc);
            let err = dc
                .iter()
                .zip(&z)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-12, "{order:?}: {err}");
            let data_term = |c: &[DMatrix<f64>]| {
                super::super::objective(&data.view(), c, 1.0, order).unwrap()
                    - c.windows(order.order() + 1)
                        .map(|w| match order {
                            DifferenceOrder::First => (&w[1] - &w[0]).norm(),
                            DifferenceOrder::Second => (&w[2] - &w[1] * 2.0 + &w[0]).norm(),
                        })
                        .sum::<f64>()
            };
            let base = data_term(&c);
            for (i, j) in [(0, 0), (2, 1), (1, 0)] {
                for slope in [0.0, 1.0] {
                    let shifted: Vec<DMatrix<f64>> = c
                        .iter()
                        .enumerate()
                        .map(|(k, ck)| {
                            let mut s = ck.clone();
                            let t = if order == DifferenceOrder::Second {
                                slope * k as f64 / n as f64
                            } else {
                                0.0
                            };
                            s[(i, j)] += 1e-3 * (1.0 + t);
                            s
                        })
                        .collect();
                    assert!(data_term(&shifted) > base, "{order:?}");
                }
            }
        }
    }

    /// Segment sums after a huge first term are as accurate as the segments themselves: the
    /// terms are multiples of 2⁻¹⁰ whose exact sums are known, and a plain prefix sum (kept
    /// beside for contrast) loses them behind the first term's rounding.
    #[test]
    fn segment_sums_after_a_huge_term_are_exact_to_their_own_size() {
        let n = 100_000;
        let term = |k: usize| {
            if k == 0 {
                1e15
            } else {
                (k % 7 + 1) as f64 / 1024.0
            }
        };
        let values: Vec<[f64; 1]> = (0..n).map(|k| [term(k)]).collect();
        let sums = PrefixSums::new(n, 1, |k| &values[k], 1.0);
        let mut plain = vec![0.0; n + 1];
        for k in 0..n {
            plain[k + 1] = plain[k] + term(k);
        }
        let mut plain_worst: f64 = 0.0;
        for (a, b) in [
            (1, 2),
            (1, n),
            (50_000, 50_010),
            (99_990, n),
            (12_345, 67_890),
        ] {
            let exact = (a..b).map(|k| (k % 7 + 1) as f64).sum::<f64>() / 1024.0;
            let got = sums.between(a, b, 0);
            assert!(
                (got - exact).abs() <= 4.0 * f64::EPSILON * exact,
                "steps {a}..{b}: {got} against {exact}"
            );
            plain_worst = plain_worst.max(((plain[b] - plain[a]) - exact).abs() / exact);
        }
        assert!(
            plain_worst > 1e-6,
            "the plain sums were accurate: {plain_worst:e}"
        );
    }
}
