//! TVERA, the time-varying eigensystem realization algorithm (Majji, Juang and Junkins, 2010).
//!
//! From the generalized Markov parameters `h_{k,i}` of an ensemble of forced runs from rest, each
//! step's generalized Hankel matrix `H_k = [h_{k+a, k-1-b}]` (`a = 0..=p`, `b = 0..q-1`) factors as
//! `O_k R_k` (observability times controllability); a truncated SVD to the order n gives both up
//! to a per-step change of frame, and `(A_k, B_k, C_k)` follow by shifting. The first q steps
//! lack q past inputs, so they come from the free responses (SVD of stacked outputs gives
//! observability matrices and state estimates) and are moved into the forced part's frame at
//! the junction `k = q`. With full-state outputs the realization is finally mapped to physical
//! coordinates by `C_k`, which removes every per-step frame. The last p steps have no future
//! outputs to build `O_{k+1}` from; they copy the nearest realized step, and the fit summary
//! says how many were copied.

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::{DatasetView, TrajectoryView};
use crate::error::{Error, Result};
use crate::identify::markov::{pinv, Ensemble, MarkovParameters, TruncatedSvd};
use crate::identify::{DataShape, Fit, GridEdge, GridValue, Method, Params};
use crate::model::LtvModel;

/// The default Hankel sizes: tuning on the paper's five plants picks p = q = 15 on every one.
pub const DEFAULT_HANKEL_SIZE: usize = 15;

/// TVERA hyperparameters (unchecked).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TveraParams {
    /// Block rows of the Hankel matrix beyond the first: the future outputs used per step
    /// (the paper's p). Default [`DEFAULT_HANKEL_SIZE`].
    #[serde(alias = "p")]
    pub future_steps: usize,
    /// Block columns of the Hankel matrix: the past inputs used per step (the paper's q).
    /// Default [`DEFAULT_HANKEL_SIZE`].
    #[serde(alias = "q")]
    pub past_steps: usize,
    /// Realization order n (the state dimension of the realized model); `None` (default) for
    /// the number of measured states, the only order whose realization maps exactly to
    /// physical coordinates.
    #[serde(alias = "n")]
    pub order: Option<usize>,
    /// Input lags of the direct Markov-parameter regression; `None` (default) for
    /// `future_steps + past_steps + 1`. It must be at least `future_steps + past_steps`, the
    /// largest lag a Hankel matrix uses.
    #[serde(alias = "w")]
    pub window: Option<usize>,
}

impl Default for TveraParams {
    fn default() -> Self {
        TveraParams {
            future_steps: DEFAULT_HANKEL_SIZE,
            past_steps: DEFAULT_HANKEL_SIZE,
            order: None,
            window: None,
        }
    }
}

impl Params for TveraParams {
    type Method = Tvera;

    /// Validates the parameters that do not depend on the data.
    fn check(&self) -> Result<Tvera> {
        let hankel = HankelShape {
            future: self.future_steps,
            past: self.past_steps,
            order: self.order.unwrap_or(1),
        };
        hankel.check()?;
        if let Some(window) = self.window {
            if window < hankel.max_lag() {
                return Err(Error::param(
                    "window",
                    format!(
                        "must be at least future_steps + past_steps = {} (the largest lag in a \
                         Hankel matrix), got {window}",
                        hankel.max_lag()
                    ),
                ));
            }
        }
        Ok(Tvera { params: *self })
    }
}

/// Sizes of the generalized Hankel matrices and the realization order, shared by TVERA and
/// TVOKID/TVERA: `H_k = [h_{k+a, k-1-b}]` with `a = 0..=future` and `b = 0..past-1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HankelShape {
    /// Block rows beyond the first (the paper's p).
    pub future: usize,
    /// Block columns (the paper's q).
    pub past: usize,
    /// Realization order n.
    pub order: usize,
}

impl HankelShape {
    /// The largest lag `k - i` of a Markov parameter the realization reads.
    pub fn max_lag(&self) -> usize {
        // Saturating: sizes come from users, and an absurd one must fail the checks, not
        // overflow on the way to them.
        self.future.saturating_add(self.past)
    }

    /// `future, past, order >= 1`.
    pub fn check(&self) -> Result<()> {
        for (name, value) in [
            ("future_steps", self.future),
            ("past_steps", self.past),
            ("order", self.order),
        ] {
            if value == 0 {
                return Err(Error::param(name, "must be at least 1"));
            }
        }
        Ok(())
    }

    /// The data-dependent conditions: `future·m >= n`, `past·r >= n`, `n <= m` (full-state
    /// outputs), a horizon of at least `future + past + 1` steps, and at least n free responses.
    pub fn check_data(&self, ensemble: &Ensemble<'_>) -> Result<()> {
        self.check_sizes(
            ensemble.outputs,
            ensemble.inputs,
            ensemble.horizon,
            ensemble.free.len(),
        )
    }

    /// [`HankelShape::check_data`] on bare sizes: m outputs, r inputs, N steps, free runs.
    fn check_sizes(&self, m: usize, r: usize, horizon: usize, free_runs: usize) -> Result<()> {
        self.check()?;
        let n = self.order;
        if self.future.saturating_mul(m) < n {
            return Err(Error::param(
                "future_steps",
                format!(
                    "future_steps·m = {}·{m} = {} is below the order n = {n}: the shifted \
                     observability matrix cannot have rank n",
                    self.future,
                    self.future.saturating_mul(m)
                ),
            ));
        }
        if self.past.saturating_mul(r) < n {
            return Err(Error::param(
                "past_steps",
                format!(
                    "past_steps·r = {}·{r} = {} is below the order n = {n}: the Hankel matrix \
                     cannot have rank n",
                    self.past,
                    self.past.saturating_mul(r)
                ),
            ));
        }
        if n > m {
            return Err(Error::param(
                "order",
                format!(
                    "order n = {n} exceeds the {m} measured states; with full-state outputs the \
                     realization cannot be mapped to physical coordinates"
                ),
            ));
        }
        let needed = self.max_lag().saturating_add(1);
        if horizon < needed {
            return Err(Error::insufficient(
                format!(
                    "the ensemble has {horizon} steps; the realization with future_steps = {}, \
                     past_steps = {} needs at least future_steps + past_steps + 1 = {needed}",
                    self.future, self.past,
                ),
                needed,
                horizon,
            ));
        }
        if free_runs < n {
            return Err(Error::insufficient(
                format!(
                    "the realization takes its first past_steps steps from the free responses \
                     and needs at least order n = {n} of them (trajectories with free = true, \
                     u = 0, from varied initial states), got {free_runs}"
                ),
                n,
                free_runs,
            ));
        }
        Ok(())
    }
}

/// Whether the free-response steps are moved into the forced part's frame at `k = q`.
/// Skipping it is only for showing that it matters: the realization is then inconsistent at the
/// junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Junction {
    Transform,
    Skip,
}

/// What a realization did, for reports and order selection: the diagnostics of a TVERA or
/// TVOKID/TVERA fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealizationSummary {
    /// Realization order n.
    pub order: usize,
    /// Steps `0..realized_steps` realized from data.
    pub realized_steps: usize,
    /// Steps at the end copied from the last realized step (`horizon - realized_steps`).
    pub copied_steps: usize,
    /// Singular values of the stacked free outputs `[y_k; …; y_{k+p-1}]`, `k = 0..=q`.
    pub free_singular_values: Vec<Vec<f64>>,
    /// Singular values of `H_k` for `k = hankel_first_step ..`; a gap after the n-th says n is
    /// the right order.
    pub hankel_singular_values: Vec<Vec<f64>>,
    /// The step of `hankel_singular_values[0]` (= q).
    pub hankel_first_step: usize,
    /// The junction transformation `T = pinv(O_q^forced) O_q^free` (n x n).
    #[serde(skip)]
    pub junction: DMatrix<f64>,
    /// What in the data makes the realization doubtful (e.g. forced runs that do not start
    /// from rest).
    pub warnings: Vec<String>,
}

/// A raw realization `(Â_k, B̂_k, Ĉ_k)` in its own per-step frames: `x̂(k+1) = Â_k x̂(k) + B̂_k
/// u(k)`, `y(k) = Ĉ_k x̂(k)`. `a` and `b` hold the realized steps, `c` one step more.
#[derive(Debug, Clone, PartialEq)]
pub struct Realization {
    pub a: Vec<DMatrix<f64>>,
    pub b: Vec<DMatrix<f64>>,
    pub c: Vec<DMatrix<f64>>,
    pub summary: RealizationSummary,
}

impl Realization {
    /// The model in physical coordinates, `A_k ← Ĉ_{k+1} Â_k Ĉ_k⁺`, `B_k ← Ĉ_{k+1} B̂_k`
    /// (exact when the order equals the state dimension), over `horizon` steps: the steps
    /// beyond the realized ones copy the last realized step.
    pub fn physical(&self, horizon: usize, dt: f64) -> Result<LtvModel> {
        let realized = self.a.len().min(horizon);
        if realized == 0 || self.b.len() < realized || self.c.len() < realized + 1 {
            return Err(Error::insufficient(
                format!(
                    "a realization with {} A, {} B and {} C steps cannot cover {horizon} steps \
                     (at least one realized step and one more C needed)",
                    self.a.len(),
                    self.b.len(),
                    self.c.len()
                ),
                1,
                realized,
            ));
        }
        let steps: Vec<Result<(DMatrix<f64>, DMatrix<f64>)>> = (0..realized)
            .into_par_iter()
            .map(|k| {
                let c_inv = pinv(&self.c[k], k)?;
                let c_next = &self.c[k + 1];
                Ok((c_next * &self.a[k] * c_inv, c_next * &self.b[k]))
            })
            .collect();
        let mut a = Vec::with_capacity(horizon);
        let mut b = Vec::with_capacity(horizon);
        // In step order, so that the error is the first step's whatever the threads.
        for step in steps {
            let (a_k, b_k) = step?;
            a.push(a_k);
            b.push(b_k);
        }
        for _ in realized..horizon {
            a.push(a[realized - 1].clone());
            b.push(b[realized - 1].clone());
        }
        LtvModel::new(a, b, dt)
    }

    /// The fit of TVERA or TVOKID/TVERA: [`Realization::physical`] and the summary.
    pub fn into_fit(self, horizon: usize, dt: f64) -> Result<Fit<RealizationSummary>> {
        Ok(Fit {
            model: self.physical(horizon, dt)?,
            diagnostics: self.summary,
        })
    }
}

/// Runs TVERA on Markov parameters (lags up to `p + q` at least) and the free responses.
pub fn realize(
    markov: &MarkovParameters,
    free: &[TrajectoryView],
    shape: HankelShape,
    junction: Junction,
) -> Result<Realization> {
    let HankelShape {
        future: p,
        past: q,
        order: n,
    } = shape;
    let (m, horizon) = (markov.outputs(), markov.horizon());
    shape.check_sizes(m, markov.inputs(), horizon, free.len())?;
    if markov.max_lag() < shape.max_lag() {
        return Err(Error::param(
            "Markov parameters",
            format!(
                "lags up to future_steps + past_steps = {} needed, {} stored",
                shape.max_lag(),
                markov.max_lag()
            ),
        ));
    }
    for (l, run) in free.iter().enumerate() {
        if run.n_states() != m || run.len() < p + q {
            return Err(Error::shape(
                format!("free response {l}"),
                format!(
                    "{m} states over at least future_steps + past_steps = {} steps",
                    p + q
                ),
                format!("{} states over {} steps", run.n_states(), run.len()),
            ));
        }
    }
    let last_hankel = horizon - p;
    // The free part (a few SVDs, one after another) runs beside the forced part's steps.
    let (forced, free_part) = rayon::join(
        || forced_factors(markov, shape),
        || free_factors(free, markov, shape),
    );
    let (forced, free_part) = (forced?, free_part?);

    let realized = last_hankel; // steps 0..N-p: each needs O_{k+1}, so k + 1 <= N - p
    let mut a = Vec::with_capacity(realized);
    let mut b = Vec::with_capacity(realized);
    let mut c = Vec::with_capacity(realized + 1);
    a.extend(free_part.a);
    b.extend(free_part.b);
    c.extend(free_part.c);

    let upper_inverse = forced.upper_inverse;
    let o_q_inverse = upper_inverse[0].as_ref().map_err(Clone::clone)?;
    let junction_t = o_q_inverse * &free_part.observability_q;
    if junction == Junction::Transform {
        a[q - 1] = &junction_t * &a[q - 1];
        b[q - 1] = &junction_t * &b[q - 1];
    }

    // `Â_k` = (first p block rows of `O_{k+1}`)⁺ · (`O_k` below its first block row) for
    // k = q..N-p, in parallel; the error is the first failed step's.
    let products: Vec<Result<DMatrix<f64>>> = upper_inverse
        .into_par_iter()
        .skip(1)
        .zip(forced.observability.par_iter())
        .map(|(upper, o_k)| Ok(upper? * o_k.rows(m, p * m)))
        .collect();
    let later_inputs = forced.first_input_column.into_iter().skip(1);
    for (product, input) in products.into_iter().zip(later_inputs) {
        a.push(product?);
        b.push(input);
    }
    for o_k in &forced.observability {
        c.push(o_k.rows(0, m).into_owned());
    }
    debug_assert_eq!((a.len(), c.len()), (realized, realized + 1));

    Ok(Realization {
        a,
        b,
        c,
        summary: RealizationSummary {
            order: n,
            realized_steps: realized,
            copied_steps: horizon - realized,
            free_singular_values: free_part.singular_values,
            hankel_singular_values: forced.singular_values,
            hankel_first_step: q,
            junction: junction_t,
            warnings: Vec::new(),
        },
    })
}

/// `O_k` and the first block column of `R_k` for `k = q..=N-p`, from the truncated SVD of `H_k`.
struct ForcedFactors {
    observability: Vec<DMatrix<f64>>,
    /// The pseudo-inverse of the first `p` block rows of `O_k`, or why it failed.
    upper_inverse: Vec<Result<DMatrix<f64>>>,
    first_input_column: Vec<DMatrix<f64>>,
    singular_values: Vec<Vec<f64>>,
}

/// One step's `O_k`, pseudo-inverse of its first `p` block rows, first block column of `R_k`
/// and Hankel singular values.
type StepFactors = (DMatrix<f64>, Result<DMatrix<f64>>, DMatrix<f64>, Vec<f64>);

fn forced_factors(markov: &MarkovParameters, shape: HankelShape) -> Result<ForcedFactors> {
    let HankelShape {
        future: p,
        past: q,
        order: n,
    } = shape;
    let (m, r) = (markov.outputs(), markov.inputs());
    let steps: Vec<usize> = (q..=markov.horizon() - p).collect();
    // Two steps at a time, their decompositions side by side.
    let factors: Vec<Vec<StepFactors>> = steps
        .par_chunks(2)
        .map_init(
            || [(); 2].map(|()| DMatrix::zeros((p + 1) * m, q * r)),
            |hankels, pair| {
                for (hankel, &k) in hankels.iter_mut().zip(pair) {
                    fill_hankel(hankel, markov, k, p, q);
                }
                let svds = match *pair {
                    [a, b] => Vec::from(TruncatedSvd::pair([&hankels[0], &hankels[1]], n, [a, b])),
                    _ => vec![TruncatedSvd::new(&hankels[0], n, pair[0])],
                };
                svds.into_iter()
                    .zip(pair)
                    .map(|(svd, &k)| {
                        let svd = svd?;
                        let (o, r_k) = svd.balanced_factors();
                        let upper = pinv(&o.rows(0, p * m).into_owned(), k);
                        let r0 = r_k.columns(0, r).into_owned();
                        Ok((o, upper, r0, svd.singular_values))
                    })
                    .collect()
            },
        )
        .collect::<Result<_>>()?;
    let factors = factors.into_iter().flatten();
    let mut out = ForcedFactors {
        observability: Vec::with_capacity(steps.len()),
        upper_inverse: Vec::with_capacity(steps.len()),
        first_input_column: Vec::with_capacity(steps.len()),
        singular_values: Vec::with_capacity(steps.len()),
    };
    for (o, upper, r0, s) in factors {
        out.observability.push(o);
        out.upper_inverse.push(upper);
        out.first_input_column.push(r0);
        out.singular_values.push(s);
    }
    Ok(out)
}

/// `H_k`, `(p + 1) m x q r`: block `(a, b)` is `h_{k+a, k-1-b}`, the row of step `k + a` at lag
/// `a + 1 + b`. Block row `a` therefore holds the lags `a + 1 ..= a + q` of step `k + a`, which
/// are consecutive columns of that step's stored row.
fn fill_hankel(hankel: &mut DMatrix<f64>, markov: &MarkovParameters, k: usize, p: usize, q: usize) {
    let (m, r) = (markov.outputs(), markov.inputs());
    let ld = hankel.nrows();
    let out = hankel.as_mut_slice();
    for a in 0..=p {
        let row = markov.row(k + a).as_slice();
        let lags = &row[a * r * m..(a + q) * r * m];
        for (j, column) in lags.chunks_exact(m).enumerate() {
            out[j * ld + a * m..j * ld + (a + 1) * m].copy_from_slice(column);
        }
    }
}

/// Steps `0..q` from the free responses, in the free part's frames.
struct FreeFactors {
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    c: Vec<DMatrix<f64>>,
    /// `O_q^free` (`p·m x n`), for the junction.
    observability_q: DMatrix<f64>,
    singular_values: Vec<Vec<f64>>,
}

fn free_factors(
    free: &[TrajectoryView],
    markov: &MarkovParameters,
    shape: HankelShape,
) -> Result<FreeFactors> {
    let HankelShape {
        future: p,
        past: q,
        order: n,
    } = shape;
    let (m, r, runs) = (markov.outputs(), markov.inputs(), free.len());
    let mut stacked = DMatrix::zeros(p * m, runs);
    let mut observability = Vec::with_capacity(q + 1);
    let mut states = Vec::with_capacity(q + 1);
    let mut singular_values = Vec::with_capacity(q + 1);
    for k in 0..=q {
        for (l, run) in free.iter().enumerate() {
            let column = &mut stacked.as_mut_slice()[l * p * m..(l + 1) * p * m];
            for (a, block) in column.chunks_exact_mut(m).enumerate() {
                block.copy_from_slice(run.state(k + a));
            }
        }
        let svd = TruncatedSvd::new(&stacked, n, k)?;
        let (o, x) = svd.balanced_factors();
        observability.push(o);
        states.push(x);
        singular_values.push(svd.singular_values);
    }
    let mut a = Vec::with_capacity(q);
    let mut b = Vec::with_capacity(q);
    let mut c = Vec::with_capacity(q);
    let mut responses = DMatrix::zeros(p * m, r);
    for k in 0..q {
        a.push(&states[k + 1] * pinv(&states[k], k)?);
        for a_row in 0..p {
            responses
                .view_mut((a_row * m, 0), (m, r))
                .copy_from(&markov.get(k + 1 + a_row, k));
        }
        b.push(pinv(&observability[k + 1], k)? * &responses);
        c.push(observability[k].rows(0, m).into_owned());
    }
    Ok(FreeFactors {
        a,
        b,
        c,
        observability_q: observability.swap_remove(q),
        singular_values,
    })
}

/// TVERA with the Markov parameters estimated directly from the forced runs (validated
/// parameters; build it with [`Params::check`]).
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
/// let truth = oscillator(30)?;
/// // Forced runs from rest, and free responses (u = 0) from varied initial states.
/// let forced = (0..40).map(|l| run(&truth, l, [0.0, 0.0], true));
/// let free = (0..10).map(|l| run(&truth, l, [(l as f64).sin(), (l as f64).cos()], false));
/// let ensemble = Dataset::new(forced.chain(free).collect::<ltvkit::Result<_>>()?, 0.1, 0.0)?;
/// use ltvkit::identify::TveraParams;
/// // A regression window over the whole horizon makes the direct Markov parameters exact.
/// let params = TveraParams { future_steps: 4, past_steps: 4, window: Some(30), ..TveraParams::default() };
/// let fit = params.check()?.fit(&ensemble.view())?;
/// assert!((fit.model.a(10) - truth.a(10)).amax() < 1e-6);
/// // The Hankel singular values: a gap after the second says the order is 2.
/// let s = &fit.diagnostics.hankel_singular_values[0];
/// assert!(s[2] < 1e-8 * s[1]);
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tvera {
    params: TveraParams,
}

impl Tvera {
    pub fn new(params: TveraParams) -> Result<Self> {
        params.check()
    }

    /// The Hankel sizes and the order for data with `n_states` measured states.
    pub fn hankel(&self, n_states: usize) -> HankelShape {
        HankelShape {
            future: self.params.future_steps,
            past: self.params.past_steps,
            order: self.params.order.unwrap_or(n_states),
        }
    }

    /// The regression window w (default `future_steps + past_steps + 1`).
    pub fn window(&self) -> usize {
        let lag = self.hankel(1).max_lag();
        self.params.window.unwrap_or(lag.saturating_add(1))
    }

    /// The data-dependent checks: those of [`HankelShape::check_data`], a window no longer than
    /// the data, and at least `(w + 1)·r` forced runs.
    pub fn check_data(&self, ensemble: &Ensemble<'_>) -> Result<()> {
        self.hankel(ensemble.outputs).check_data(ensemble)?;
        let window = self.window();
        if window > ensemble.horizon {
            return Err(Error::param(
                "window",
                format!(
                    "window w = {window} is longer than the data ({} steps)",
                    ensemble.horizon
                ),
            ));
        }
        let needed = (window + 1) * ensemble.inputs;
        if ensemble.forced.len() < needed {
            return Err(Error::insufficient(
                format!(
                    "TVERA's direct Markov-parameter regression with window w = {window} and {} \
                     input(s) needs at least (w + 1)·r = {needed} forced runs from rest (one \
                     regression per step across the runs, w + 1 input lags each), got {}",
                    ensemble.inputs,
                    ensemble.forced.len()
                ),
                needed,
                ensemble.forced.len(),
            ));
        }
        Ok(())
    }

    /// The directly estimated Markov parameters (lags up to future_steps + past_steps).
    pub fn markov_parameters(&self, data: &DatasetView) -> Result<MarkovParameters> {
        let ensemble = Ensemble::new(data)?;
        self.check_data(&ensemble)?;
        let lag = self.hankel(ensemble.outputs).max_lag();
        MarkovParameters::direct(&ensemble, self.window(), lag)
    }

    /// The raw realization (per-step frames), with or without the junction transformation.
    pub fn realize(&self, data: &DatasetView, junction: Junction) -> Result<Realization> {
        let ensemble = Ensemble::new(data)?;
        self.check_data(&ensemble)?;
        let shape = self.hankel(ensemble.outputs);
        let markov = MarkovParameters::direct(&ensemble, self.window(), shape.max_lag())?;
        let mut realization = realize(&markov, &ensemble.free, shape, junction)?;
        realization.summary.warnings = ensemble.warnings();
        Ok(realization)
    }
}

/// Bytes of a realization from Markov parameters: per step the parameters over `lags` lags,
/// the realized factors and `extra` more values, three times over (copies and small
/// allocations); the largest Hankel matrix with its SVD, three times over; and the runs
/// regrouped once for the regressions.
pub fn realization_bytes(shape: DataShape, hankel: HankelShape, lags: usize, extra: u64) -> u64 {
    let (m, r) = (shape.n_states as u64, shape.n_inputs as u64);
    // No fit uses more lags than the data has steps; larger settings are the method's error.
    let steps = shape.horizon as u64 + 1;
    let future = steps.min(hankel.future as u64);
    let past = steps.min(hankel.past as u64);
    let lags = steps.min(lags as u64);
    let n = (hankel.order as u64).min(m.saturating_mul(steps));
    let per_step = [
        m.saturating_mul(lags + 1).saturating_mul(r),
        (future + 1).saturating_mul(m).saturating_mul(n),
        n.saturating_mul(past).saturating_mul(r),
        n.saturating_mul(n + r + m),
        16,
        extra,
    ]
    .iter()
    .fold(0u64, |sum, v| sum.saturating_add(*v));
    let side = (future + 1) * m + past * r;
    let regrouped = (shape.trajectories as u64)
        .saturating_mul(steps)
        .saturating_mul(m + r);
    steps
        .saturating_mul(per_step)
        .saturating_add(side.saturating_mul(side))
        .saturating_mul(3)
        .saturating_add(regrouped)
        .saturating_mul(8)
}

/// The Hankel sizes a TVERA tuning run sweeps.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TveraGrid {
    /// Values of future_steps = past_steps. Default 4, 6, 8, 10, 15, 20.
    pub sizes: Vec<usize>,
}

impl Default for TveraGrid {
    fn default() -> Self {
        TveraGrid {
            sizes: vec![4, 6, 8, 10, 15, 20],
        }
    }
}

/// `p=q=15`, or `p=15 q=10` for unequal sizes (the paper's letters).
pub(crate) fn describe_hankel(future: usize, past: usize) -> String {
    if future == past {
        format!("p=q={future}")
    } else {
        format!("p={future} q={past}")
    }
}

impl Method for Tvera {
    type Params = TveraParams;
    type Diagnostics = RealizationSummary;
    type Grid = TveraGrid;
    const NAME: &'static str = "tvera";
    const SUMMARY: &'static str =
        "TVERA: time-varying eigensystem realization from directly estimated Markov parameters";

    fn params(&self) -> &TveraParams {
        &self.params
    }

    /// The model in physical coordinates over the data horizon, and what the realization did.
    fn fit(&self, data: &DatasetView) -> Result<Fit<RealizationSummary>> {
        self.realize(data, Junction::Transform)?
            .into_fit(data.horizon(), data.dt())
    }

    /// The Markov parameters over the regression window and the realization's per-step
    /// factors ([`realization_bytes`]).
    fn working_bytes(&self, shape: DataShape) -> u64 {
        let hankel = self.hankel(shape.n_states);
        realization_bytes(shape, hankel, self.window(), 0)
    }

    fn describe(params: &TveraParams) -> String {
        describe_hankel(params.future_steps, params.past_steps)
    }

    fn grid_edges(params: &TveraParams, grid: &TveraGrid) -> Vec<GridEdge> {
        GridEdge::of("p = q", params.future_steps, &grid.sizes, GridValue::Count)
            .into_iter()
            .collect()
    }

    fn grid(base: &TveraParams, grid: &TveraGrid) -> Vec<TveraParams> {
        grid.sizes
            .iter()
            .map(|&size| TveraParams {
                future_steps: size,
                past_steps: size,
                ..*base
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The block copy against the definition, block by block, on distinct values.
    #[test]
    fn hankel_blocks_are_the_markov_parameters_of_their_lags() {
        for (m, r, p, q) in [(2, 1, 3, 4), (1, 1, 1, 1), (3, 2, 2, 5), (2, 3, 4, 2)] {
            let max_lag = p + q + 1;
            let horizon = p + q + 6;
            let rows = (0..=horizon)
                .map(|k| DMatrix::from_fn(m, max_lag * r, |i, j| (1000 * k + 10 * j + i) as f64))
                .collect();
            let markov =
                MarkovParameters::new(m, r, max_lag, rows, vec![DMatrix::zeros(m, r); horizon])
                    .unwrap();
            let mut hankel = DMatrix::zeros((p + 1) * m, q * r);
            for k in q..=horizon - p {
                fill_hankel(&mut hankel, &markov, k, p, q);
                for a in 0..=p {
                    for b in 0..q {
                        assert_eq!(
                            hankel.view((a * m, b * r), (m, r)),
                            markov.get(k + a, k - 1 - b),
                            "m = {m}, r = {r}, p = {p}, q = {q}, k = {k}, block ({a}, {b})"
                        );
                    }
                }
            }
        }
    }
}
