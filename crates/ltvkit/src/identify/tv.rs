//! LTVModels (Bagge Carlson et al. 2018): LTV identification with a total-variation penalty,
//!
//! ```text
//! f_TV(C) = 1/(2N) Σ_k Σ_l ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²  +  λ Σ_{k=1}^{N-1} ‖C(k) - C(k-1)‖_F
//! ```
//!
//! with `C(k) = [A(k)ᵀ; B(k)ᵀ]` and `v_l(k) = [x_l(k); u_l(k)]`. The non-squared norm (a group
//! lasso on the differences) makes most differences exactly zero: piecewise-constant dynamics,
//! which suits plants that reconfigure. One trajectory (as in the paper) or many, of any
//! lengths (N is the longest; a step's data term sums the trajectories that reach it).
//!
//! Solver (module `admm`): ADMM on the split `Z = DC`, whose C-step is the COSMIC-like banded
//! system `S/N + ρ DᵀD` factored once per ρ, with over-relaxation, residual balancing of ρ and
//! Anderson acceleration (safeguarded). The returned point is polished (module `polish`).
//! For first differences the polish is the exact minimizer on ADMM's support by Newton's
//! method with a small active-set correction, kept only when the subgradient conditions of the
//! full problem certify it (to 1e-9). It is tried first when ADMM reaches a loose tolerance
//! (1e-2) and, if the certificate fails, again after each tenfold tightening down to the
//! requested tolerance ("polish and check"): a certified result is optimal to machine
//! precision whatever the tolerance, which then only bounds the uncertified fallback. Without
//! a certificate (or for second differences) the fallback is the sequence whose differences
//! are exactly the final Z (removing the `λ Σ ‖(DC)_r‖` of the tiny differences ADMM leaves
//! where `Z_r = 0`), when it lowers the objective. A first-difference solve without a warm
//! start over long horizons tries the polish's active-set loop from the time-invariant model
//! before any ADMM: optima with few changes against the horizon are certified that way in a
//! few O(N) rounds, where ADMM needs thousands of iterations.
//!
//! Options: second differences (piecewise-linear dynamics) and a debiasing least-squares refit
//! between detected change points (module `refit`). [`sweep`] solves a λ grid with warm starts.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{check_positive, Error, Result};
use crate::identify::statistics::StepStatistics;
use crate::identify::{DataShape, Fit, GridEdge, GridValue, Method, Params};
use crate::model::LtvModel;
use crate::tune::LogGrid;

mod admm;
mod anderson;
mod difference;
mod polish;
mod refit;

pub use difference::DifferenceOrder;

use admm::{Admm, AdmmReport, AdmmSettings, AdmmState};

/// The loose ADMM tolerance at which the verified support polish is first tried.
const EARLY_POLISH_TOL: f64 = 1e-2;

/// A cold solve's active set from the time-invariant model may spend the Newton work of one
/// ADMM iteration per this many steps of horizon (`polish::Budget`): nothing below 1000 steps,
/// where ADMM takes milliseconds, 100 iterations' worth at N = 1e5, where ADMM can take
/// thousands. Where it does not certify, ADMM follows with its own budget.
const COLD_START_STEPS_PER_ITERATION: usize = 1000;

/// In a sweep, the active set from the previous λ's solution may spend the Newton work of
/// this many ADMM iterations before ADMM runs: neighbouring λ often share most of their
/// support, and a certified result needs no ADMM at all. Larger budgets are spent mostly
/// on supports that do not certify (the study's tuning sweep, `ltvkit-bench`'s
/// `benches/tuning.rs`).
const WARM_SUPPORT_ITERATIONS: usize = 60;

/// Settings of the debiasing refit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefitParams {
    /// A change point is a step where `‖(DC)(k)‖_F` exceeds this (in the units of C).
    /// Default 1e-3.
    pub threshold: f64,
    /// Each detected change is moved up to this many steps to the split with the least
    /// least-squares residual. Default 2.
    pub window: usize,
}

impl Default for RefitParams {
    fn default() -> Self {
        RefitParams {
            threshold: 1e-3,
            window: 2,
        }
    }
}

/// The default λ: tuning on the paper's plants (single trajectories) picks 3e-6 on three and
/// 1e-5 on two, and 3e-6 stays within 1.2x of the tuned validation loss on all five.
pub const DEFAULT_LAMBDA: f64 = 3e-6;

/// Hyperparameters and solver settings (unchecked; see [`Params::check`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvParams {
    /// Penalty weight λ > 0. Default [`DEFAULT_LAMBDA`].
    pub lambda: f64,
    /// Penalize first (default) or second differences.
    pub order: DifferenceOrder,
    /// Over-relaxation α in (0, 2). Default 1.6 (Boyd et al. recommend 1.5–1.8; 1.6 was
    /// fastest on the paper's plants).
    pub alpha: f64,
    /// Absolute tolerance (per entry, scaled by the square root of the dimension). Default 1e-6.
    pub eps_abs: f64,
    /// Relative tolerance. Default 1e-6.
    pub eps_rel: f64,
    /// Iteration cap; reaching it is [`Error::NotConverged`]. Default 20000.
    pub max_iter: usize,
    /// Starting penalty ρ; `None` (default) picks `ρ = λ / (0.01 ‖C_LS‖_F)` with `C_LS` the
    /// time-invariant least-squares model (the group threshold λ/ρ starts at 1% of the model).
    pub rho: Option<f64>,
    /// Rebalance ρ when the relative primal and dual residuals differ by more than 5x
    /// (refactoring the C-step). Default true.
    pub adaptive_rho: bool,
    /// Iterations between rebalancing checks. Default 25.
    pub adapt_interval: usize,
    /// Anderson acceleration memory (0 turns it off). Default 5: extrapolating the ADMM
    /// fixed-point iteration from its last 5 steps, with a safeguard that falls back to the
    /// plain step whenever the fixed-point residual grows, cuts the iteration count several
    /// times on the slowly converging single-trajectory problems. At most
    /// [`MAX_ANDERSON_MEMORY`].
    pub anderson: usize,
    /// Debiasing refit between detected change points; `None` (default) returns the TV solution.
    pub refit: Option<RefitParams>,
}

impl Default for TvParams {
    fn default() -> Self {
        TvParams {
            lambda: DEFAULT_LAMBDA,
            order: DifferenceOrder::First,
            alpha: 1.6,
            eps_abs: 1e-6,
            eps_rel: 1e-6,
            max_iter: 20_000,
            rho: None,
            adaptive_rho: true,
            adapt_interval: 25,
            anderson: 5,
            refit: None,
        }
    }
}

/// Largest accepted Anderson memory: the solver keeps `2 m` copies of the iterate (and an
/// `m x m` Gram matrix), and memories beyond a few tens do not accelerate further.
pub const MAX_ANDERSON_MEMORY: usize = 100;

impl Params for TvParams {
    type Method = Tv;

    /// Validates every field.
    fn check(&self) -> Result<Tv> {
        check_positive("lambda", self.lambda)?;
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.alpha < 2.0) {
            return Err(Error::param(
                "alpha",
                format!("over-relaxation must be in (0, 2), got {}", self.alpha),
            ));
        }
        let valid = |v: f64| v.is_finite() && v >= 0.0;
        if !valid(self.eps_abs) || !valid(self.eps_rel) || self.eps_abs + self.eps_rel <= 0.0 {
            return Err(Error::param(
                "eps_abs/eps_rel",
                format!(
                    "tolerances must be finite, >= 0 and not both 0, got {} and {}",
                    self.eps_abs, self.eps_rel
                ),
            ));
        }
        if self.max_iter == 0 {
            return Err(Error::param("max_iter", "must be at least 1"));
        }
        if let Some(rho) = self.rho {
            check_positive("rho", rho)?;
        }
        if self.adapt_interval == 0 {
            return Err(Error::param("adapt_interval", "must be at least 1"));
        }
        if self.anderson > MAX_ANDERSON_MEMORY {
            return Err(Error::param(
                "anderson",
                format!(
                    "memory must be at most {MAX_ANDERSON_MEMORY}, got {}",
                    self.anderson
                ),
            ));
        }
        if let Some(r) = &self.refit {
            if !(r.threshold.is_finite() && r.threshold >= 0.0) {
                return Err(Error::param(
                    "refit.threshold",
                    format!("must be finite and >= 0, got {}", r.threshold),
                ));
            }
        }
        Ok(Tv { params: *self })
    }
}

impl TvParams {
    fn settings(&self) -> AdmmSettings {
        AdmmSettings {
            alpha: self.alpha,
            eps_abs: self.eps_abs,
            eps_rel: self.eps_rel,
            max_iter: self.max_iter,
            rho: self.rho,
            adaptive_rho: self.adaptive_rho,
            adapt_interval: self.adapt_interval,
            anderson: self.anderson,
        }
    }
}

/// The validated LTVModels identifier.
///
/// ```
/// # use ltvkit::nalgebra::DMatrix;
/// # use ltvkit::prelude::*;
/// # fn oscillator(n: usize) -> ltvkit::Result<LtvModel> {
/// #     let a = |k: usize| {
/// #         let c = 0.5 + 0.3 * (0.01 * k as f64).sin();
/// #         DMatrix::from_row_slice(2, 2, &[0.99, 0.1, -0.1 * c, 0.98])
/// #     };
/// #     LtvModel::new((0..n).map(a).collect(), vec![DMatrix::from_row_slice(2, 1, &[0.0, 0.1]); n], 0.1)
/// # }
/// # fn run(model: &LtvModel, l: usize, x0: [f64; 2], forced: bool) -> ltvkit::Result<Trajectory> {
/// #     let n = model.horizon();
/// #     let u = DMatrix::from_fn(1, n, |_, k| if forced { ((k * (l + 3)) as f64 * 0.7).sin() } else { 0.0 });
/// #     let x = model.rollout(DMatrix::from_column_slice(2, 1, &x0).column(0), &u)?;
/// #     Ok(Trajectory::new(x, u)?.with_free(!forced))
/// # }
/// # fn main() -> ltvkit::Result<()> {
/// use ltvkit::identify::tv::{Tv, TvParams, TvStatus};
/// let truth = oscillator(200)?;
/// let data = Dataset::new(vec![run(&truth, 0, [0.5, 0.0], true)?], 0.1, 0.0)?;
/// let fit = TvParams { lambda: 1e-4, ..TvParams::default() }.check()?.fit(&data.view())?;
/// assert_eq!(fit.model.horizon(), 200);
/// let d = &fit.diagnostics;
/// println!("{:?} after {} iterations, objective {:e}", d.status, d.iterations, d.objective);
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Tv {
    params: TvParams,
}

/// How the LTVModels solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TvStatus {
    /// The support polish's optimality certificate holds (the subgradient conditions of the
    /// full problem verified to 1e-9): the solution is exact to rounding whatever the tolerance.
    Certified,
    /// ADMM met the requested tolerances; the solution is optimal to them.
    Converged,
}

/// What an LTVModels fit reports besides the model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TvDiagnostics {
    pub status: TvStatus,
    /// `f_TV` of the penalized solution.
    pub objective: f64,
    /// Change points (first step of each new segment) of the refit; empty without a refit.
    pub change_points: Vec<usize>,
    pub iterations: usize,
    /// Final primal residual `‖DC - Z‖`.
    pub primal: f64,
    /// Final dual residual `ρ ‖Dᵀ(Z - Z_old)‖`.
    pub dual: f64,
    /// Final ρ (after balancing).
    pub rho: f64,
    /// Number of C-step factorizations (1 + ρ changes).
    pub factorizations: usize,
    /// The penalized (ADMM) solution, when a refit replaced it as the model.
    #[serde(skip)]
    pub penalized: Option<LtvModel>,
}

/// The λ values a tuning run sweeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvGrid {
    /// Default logspace(-6, 2, 17).
    pub lambda: LogGrid,
}

impl Default for TvGrid {
    fn default() -> Self {
        TvGrid {
            lambda: LogGrid {
                start: -6.0,
                stop: 2.0,
                points: 17,
            },
        }
    }
}

impl Tv {
    pub fn new(params: TvParams) -> Result<Self> {
        params.check()
    }
}

impl Fit<TvDiagnostics> {
    /// The penalized (ADMM) solution: the model itself unless a refit replaced it.
    pub fn penalized(&self) -> &LtvModel {
        self.diagnostics.penalized.as_ref().unwrap_or(&self.model)
    }
}

impl Method for Tv {
    type Params = TvParams;
    type Diagnostics = TvDiagnostics;
    type Grid = TvGrid;
    const NAME: &'static str = "tv";
    const SUMMARY: &'static str =
        "LTVModels: total-variation regularized fit, piecewise-constant [A B] (ADMM, certified polish)";

    fn params(&self) -> &TvParams {
        &self.params
    }

    fn fit(&self, data: &DatasetView) -> Result<Fit<TvDiagnostics>> {
        let stats = prepare(data)?;
        let (fit, _) = fit_one(data, &stats, &mut None, &self.params, None)?;
        Ok(fit)
    }

    /// ADMM's primal, split and dual copies of every step's `[A B]`, their differences, the
    /// banded factor and the refit: some thirty `(p + q)²` blocks per step; and the polish's
    /// Newton system, up to one segment per step with two `(p (p + q))²` blocks each.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        let p = shape.n_states as u64;
        shape.blocks(42 + 2 * p * p)
    }

    fn describe(params: &TvParams) -> String {
        let mut s = format!("lambda={:.0e}", params.lambda);
        if params.order == DifferenceOrder::Second {
            s.push_str(" order=2");
        }
        if let Some(r) = &params.refit {
            s.push_str(&format!(" refit={:.0e}", r.threshold));
        }
        s
    }

    fn grid_edges(params: &TvParams, grid: &TvGrid) -> Vec<GridEdge> {
        GridEdge::of(
            "lambda",
            params.lambda,
            &grid.lambda.values(),
            GridValue::Weight,
        )
        .into_iter()
        .collect()
    }

    fn check_grid(grid: &TvGrid) -> Result<()> {
        grid.lambda.validate("lambda")
    }

    fn grid(base: &TvParams, grid: &TvGrid) -> Vec<TvParams> {
        grid.lambda
            .values()
            .into_iter()
            .map(|lambda| TvParams { lambda, ..*base })
            .collect()
    }

    /// A warm-started sweep along λ ([`sweep`]) when the points differ only in λ, independent
    /// fits otherwise.
    fn fit_grid(grid: &[TvParams], data: &DatasetView) -> Vec<Result<Fit<TvDiagnostics>>> {
        let Some(first) = grid.first() else {
            return Vec::new();
        };
        let same = |p: &TvParams| TvParams { lambda: 0.0, ..*p };
        if grid.iter().all(|p| same(p) == same(first)) {
            let lambdas: Vec<f64> = grid.iter().map(|p| p.lambda).collect();
            sweep(data, &lambdas, first)
        } else {
            use rayon::prelude::*;
            grid.par_iter().map(|p| p.check()?.fit(data)).collect()
        }
    }
}

/// The data's statistics, with the span check of every least-squares method.
fn prepare(data: &DatasetView) -> Result<StepStatistics> {
    let stats = StepStatistics::from_view(data)?;
    stats.check_span()?;
    Ok(stats)
}

/// The active set ([`polish::from_constant`]) from the time-invariant least-squares model,
/// within its budget ([`COLD_START_STEPS_PER_ITERATION`]).
fn from_time_invariant(stats: &StepStatistics, lambda: f64) -> Option<polish::Certified> {
    let iterations = stats.horizon() / COLD_START_STEPS_PER_ITERATION;
    if iterations == 0 {
        return None;
    }
    let mut budget = polish::Budget::of_admm_iterations(stats, iterations);
    let constant = stats.pooled_gram().cholesky()?.solve(&stats.pooled_cross());
    polish::from_constant(stats, constant.as_slice(), lambda, &mut budget)
}

/// ADMM with the support polish tried along the way; the certified point, if any, with the
/// last ADMM state and the report summed over the stages.
fn admm_polished(
    stats: &StepStatistics,
    admm: &mut Admm<'_>,
    params: &TvParams,
    warm: Option<&AdmmState>,
) -> Result<(AdmmState, AdmmReport, Option<polish::Certified>)> {
    // Polish and check: for first differences, ADMM runs to a loose tolerance first and the
    // support polish is tried; only when its optimality certificate fails does ADMM resume
    // (same ρ, factorization and iterates) with a tolerance ten times tighter, down to the
    // requested one. A certified point is optimal to rounding whatever the tolerance.
    // The polish's Newton work is budgeted against ADMM's ([`polish::Budget`]).
    let settings = params.settings();
    let target = settings.eps_abs.max(settings.eps_rel);
    let first = params.order == DifferenceOrder::First;
    let mut tier = EARLY_POLISH_TOL;
    let mut resume: Option<AdmmState> = None;
    let (mut iterations, mut factorizations) = (0, 0);
    let mut certified = None;
    let mut failed_support: Option<Vec<usize>> = None;
    let block = stats.regressors() * stats.n_states();
    let mut budget = polish::Budget::new(stats);
    let (state, report) = loop {
        let last = !first || tier <= target;
        let mut stage = settings;
        if !last {
            stage.eps_abs = stage.eps_abs.max(tier);
            stage.eps_rel = stage.eps_rel.max(tier);
        }
        stage.max_iter = settings.max_iter - iterations;
        let (state, report) = admm
            .solve(params.lambda, &stage, resume.as_ref().or(warm))
            .map_err(|e| match e {
                Error::NotConverged { primal, dual, .. } => Error::NotConverged {
                    iterations: settings.max_iter,
                    primal,
                    dual,
                },
                other => other,
            })?;
        iterations += report.iterations;
        factorizations += report.factorizations;
        budget.earn(report.iterations);
        if first {
            // A support the polish already failed on is not retried until the last stage.
            let support = polish::support(&state.z, block);
            if last || failed_support.as_ref() != Some(&support) {
                certified = polish::newton_on_support(
                    stats,
                    &state.c,
                    &state.z,
                    params.lambda,
                    &mut budget,
                );
                failed_support = Some(support);
            }
        }
        if certified.is_some() || last {
            break (state, report);
        }
        if iterations >= settings.max_iter {
            return Err(Error::NotConverged {
                iterations,
                primal: report.primal,
                dual: report.dual,
            });
        }
        resume = Some(state);
        tier *= 0.1;
    };
    let report = AdmmReport {
        iterations,
        factorizations,
        ..report
    };
    Ok((state, report, certified))
}

/// One solve; `admm` is the solver's workspace, built on first use (a solve certified from
/// the time-invariant model needs none).
fn fit_one<'a>(
    data: &DatasetView,
    stats: &'a StepStatistics,
    admm: &mut Option<Admm<'a>>,
    params: &TvParams,
    warm: Option<&AdmmState>,
) -> Result<(Fit<TvDiagnostics>, AdmmState)> {
    // A first-difference solve first tries the active set from the time-invariant model (cold)
    // or from the previous λ's support (warm); a certified result needs no ADMM at all.
    let direct = match (params.order, warm) {
        (DifferenceOrder::First, None) => from_time_invariant(stats, params.lambda),
        (DifferenceOrder::First, Some(w)) => {
            let mut budget = polish::Budget::of_admm_iterations(stats, WARM_SUPPORT_ITERATIONS);
            polish::newton_on_support(stats, &w.c, &w.z, params.lambda, &mut budget)
        }
        _ => None,
    };
    let (state, report, certified) = match direct {
        Some(exact) => {
            let rho = admm::default_rho(stats, params.lambda);
            let state = AdmmState {
                c: Vec::new(),
                z: Vec::new(),
                y: Vec::new(),
                rho,
                lambda: params.lambda,
            };
            let report = AdmmReport {
                iterations: 0,
                primal: 0.0,
                dual: 0.0,
                rho,
                factorizations: 0,
            };
            (state, report, Some(exact))
        }
        None => {
            let admm = admm.get_or_insert_with(|| Admm::new(stats, params.order, params.anderson));
            admm_polished(stats, admm, params, warm)?
        }
    };
    let p = data.n_states();
    let is_certified = certified.is_some();
    let (c, objective, state) = match certified {
        Some((exact, gamma)) => {
            let f = objective(data, &exact, params.lambda, params.order)?;
            // The exact primal-dual pair is the best warm start for a neighbouring λ.
            let flat: Vec<f64> = exact.iter().flat_map(|m| m.iter().copied()).collect();
            let block = flat.len() / exact.len().max(1);
            let mut z = vec![0.0; gamma.len()];
            params.order.apply(&flat, block, &mut z);
            let exact_state = AdmmState {
                c: exact.clone(),
                z,
                y: gamma.iter().map(|g| g * params.lambda).collect(),
                ..state
            };
            (exact, f, exact_state)
        }
        None => {
            let mut c = state.c.clone();
            let mut objective = objective(data, &c, params.lambda, params.order)?;
            if let Some(polished) = polish::consistent_with(stats, &state.z, params.order) {
                let f = self::objective(data, &polished, params.lambda, params.order)?;
                if f < objective {
                    c = polished;
                    objective = f;
                }
            }
            (c, objective, state)
        }
    };
    let penalized = LtvModel::from_stacked(&c, p, data.dt())?;
    let (model, penalized, change_points) = match &params.refit {
        Some(r) => {
            let (c, points) = refit::refit(stats, &c, params.order, r.threshold, r.window)?;
            (
                LtvModel::from_stacked(&c, p, data.dt())?,
                Some(penalized),
                points,
            )
        }
        None => (penalized, None, Vec::new()),
    };
    let fit = Fit {
        model,
        diagnostics: TvDiagnostics {
            status: if is_certified {
                TvStatus::Certified
            } else {
                TvStatus::Converged
            },
            objective,
            change_points,
            iterations: report.iterations,
            primal: report.primal,
            dual: report.dual,
            rho: report.rho,
            factorizations: report.factorizations,
            penalized,
        },
    };
    Ok((fit, state))
}

/// Fits every λ of `lambdas` (other settings from `params`), results in the order given.
/// The grid is walked from the smallest λ up, each solve warm-started from the previous
/// solution: the active set from its support first ([`WARM_SUPPORT_ITERATIONS`]), then ADMM
/// from its iterates (dual and ρ scaled by the λ ratio); a certified solution passes on its
/// exact primal-dual pair (`benches/tv.rs` compares it with independent solves).
pub fn sweep(
    data: &DatasetView,
    lambdas: &[f64],
    params: &TvParams,
) -> Vec<Result<Fit<TvDiagnostics>>> {
    // The settings other than λ are checked before the solver allocates its workspace.
    let settings = TvParams {
        lambda: 1.0,
        ..*params
    };
    let stats = match settings.check().and_then(|_| prepare(data)) {
        Ok(s) => s,
        Err(e) => return lambdas.iter().map(|_| Err(e.clone())).collect(),
    };
    let mut admm = None;
    let mut order: Vec<usize> = (0..lambdas.len()).collect();
    order.sort_by(|&a, &b| lambdas[a].total_cmp(&lambdas[b]));
    let mut results: Vec<Option<Result<Fit<TvDiagnostics>>>> =
        (0..lambdas.len()).map(|_| None).collect();
    let mut warm: Option<AdmmState> = None;
    for i in order {
        let p = TvParams {
            lambda: lambdas[i],
            ..*params
        };
        let r = p
            .check()
            .and_then(|_| fit_one(data, &stats, &mut admm, &p, warm.as_ref()));
        results[i] = Some(match r {
            Ok((fit, state)) => {
                warm = Some(state);
                Ok(fit)
            }
            Err(e) => Err(e),
        });
    }
    results
        .into_iter()
        .map(|r| r.expect("every index visited"))
        .collect()
}

/// `f_TV(C)` evaluated directly from the data (not from the sufficient statistics), for
/// reports and tests: the data term `1/(2N) Σ ‖C(k)ᵀ v_l(k) - x_l(k+1)‖²` with N the horizon,
/// plus `λ Σ ‖(DC)(k)‖_F` for the chosen difference order.
pub fn objective(
    data: &DatasetView,
    c: &[DMatrix<f64>],
    lambda: f64,
    order: DifferenceOrder,
) -> Result<f64> {
    let n = data.horizon();
    let (p, q) = (data.n_states(), data.n_inputs());
    let d = p + q;
    if c.len() != n {
        return Err(Error::shape("TV objective C blocks", n, c.len()));
    }
    for (k, ck) in c.iter().enumerate() {
        if ck.shape() != (d, p) {
            return Err(Error::shape(
                format!("TV objective C({k})"),
                format!("{d} x {p}"),
                format!("{} x {}", ck.nrows(), ck.ncols()),
            ));
        }
    }
    let mut data_term = 0.0;
    for t in data.trajectories() {
        for (k, ck) in c.iter().enumerate().take(t.len()) {
            let (x, u, next) = (t.state(k), t.input(k), t.state(k + 1));
            for j in 0..p {
                let mut pred = 0.0;
                for i in 0..p {
                    pred += ck[(i, j)] * x[i];
                }
                for i in 0..q {
                    pred += ck[(p + i, j)] * u[i];
                }
                let e = pred - next[j];
                data_term += e * e;
            }
        }
    }
    let w = order.stencil();
    let mut penalty = 0.0;
    for r in 0..order.rows(n) {
        let mut diff = DMatrix::zeros(d, p);
        for (i, &wi) in w.iter().enumerate() {
            diff += &c[r + i] * wi;
        }
        penalty += diff.norm();
    }
    Ok(data_term / (2.0 * n as f64) + lambda * penalty)
}

/// The change points of a model sequence: the first step of each new segment, where
/// `‖(DC)‖_F` exceeds `threshold` (runs of consecutive large differences count once, at the
/// largest).
pub fn change_points(c: &[DMatrix<f64>], order: DifferenceOrder, threshold: f64) -> Vec<usize> {
    let w = order.stencil();
    let jumps: Vec<f64> = (0..order.rows(c.len()))
        .map(|r| {
            let mut diff = DMatrix::zeros(c[r].nrows(), c[r].ncols());
            for (i, &wi) in w.iter().enumerate() {
                diff += &c[r + i] * wi;
            }
            diff.norm()
        })
        .collect();
    refit::detect(&jumps, threshold)
}
