//! TVOKID/TVERA: time-varying observer/Kalman filter identification (Majji, Juang and Junkins,
//! 2010) to get the generalized Markov parameters, then the TVERA realization.
//!
//! With an observer `G_k`, the system reads `x(k+1) = Ā_k x(k) + (B_k + G_k D_k) u(k) - G_k y(k)`,
//! `Ā_k = A_k + G_k C_k`. For a deadbeat observer of order o the products of o consecutive `Ā`
//! vanish, so `y(k)` depends on the last o inputs and outputs only:
//! `y(k) = D_k u(k) + Σ_{j=1}^{o} h̄¹_{k,k-j} u(k-j) - h̄²_{k,k-j} y(k-j)`. Per step this is one
//! least-squares problem across the forced runs with a short regressor, whatever the length of
//! the past (for `k < o` fewer lags exist, which is exact because the runs start from rest). The
//! system Markov parameters follow by the recursion
//! `h_{k,i} = h̄¹_{k,i} - h̄²_{k,i} D_i - Σ_{l=i+1}^{k-1} h̄²_{k,l} h_{l,i}`.
//!
//! When the observer has more lags than the state needs (`o·m > n`), the observer parameters are
//! not unique and the regressors are rank-deficient; any exact fit gives the same system Markov
//! parameters, and the minimum-norm one is taken.

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::DatasetView;
use crate::error::{Error, Result};
use crate::identify::markov::{Ensemble, ForcedColumns, MarkovParameters, StepRegression};
use crate::identify::tvera::{
    describe_hankel, realize, HankelShape, Junction, Realization, RealizationSummary,
};
use crate::identify::{DataShape, Fit, GridEdge, GridValue, Method, Params};
use crate::linalg::size::{with_size, Size};
use crate::linalg::small::gemm;
use crate::tune::MAX_GRID_POINTS;

/// TVOKID/TVERA hyperparameters (unchecked). The defaults are what tuning picks on four of
/// the paper's five plants: observer order 2 with Hankel sizes p = q = 20.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvokidParams {
    /// Hankel block rows beyond the first (the paper's p, as TVERA). Default 20.
    #[serde(alias = "p")]
    pub future_steps: usize,
    /// Hankel block columns (the paper's q, as TVERA). Default 20.
    #[serde(alias = "q")]
    pub past_steps: usize,
    /// Realization order n; `None` (default) for the number of measured states.
    #[serde(alias = "n")]
    pub order: Option<usize>,
    /// Observer order o: the input/output lags of the per-step regression. A deadbeat observer
    /// exists from `o >= ceil(n / m)`. Default 2.
    #[serde(alias = "o")]
    pub observer_order: usize,
}

impl Default for TvokidParams {
    fn default() -> Self {
        TvokidParams {
            future_steps: 20,
            past_steps: 20,
            order: None,
            observer_order: 2,
        }
    }
}

impl Params for TvokidParams {
    type Method = Tvokid;

    /// Validates the parameters that do not depend on the data.
    fn check(&self) -> Result<Tvokid> {
        HankelShape {
            future: self.future_steps,
            past: self.past_steps,
            order: self.order.unwrap_or(1),
        }
        .check()?;
        if self.observer_order == 0 {
            return Err(Error::param("observer_order", "must be at least 1"));
        }
        Ok(Tvokid { params: *self })
    }
}

/// Observer Markov parameters per output step `k = 0..=N`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverMarkov {
    order: usize,
    /// `D_k` for `k < N`.
    feedthrough: Vec<DMatrix<f64>>,
    /// `[h̄¹_{k,k-1}, …, h̄¹_{k,k-o}]` (`m x o·r`), zero where `k - j < 0`.
    input_terms: Vec<DMatrix<f64>>,
    /// `[h̄²_{k,k-1}, …, h̄²_{k,k-o}]` (`m x o·m`), zero where `k - j < 0`.
    output_terms: Vec<DMatrix<f64>>,
}

impl ObserverMarkov {
    /// Least squares at each step across the forced runs of `y(k)` on
    /// `[u(k); u(k-1); y(k-1); …; u(k-o); y(k-o)]` (the lags that exist).
    pub fn estimate(ensemble: &Ensemble<'_>, observer_order: usize) -> Result<Self> {
        let (m, r, n) = (ensemble.outputs, ensemble.inputs, ensemble.horizon);
        let o = observer_order;
        let forced = &ensemble.forced;
        let runs = forced.len();
        let columns = &ForcedColumns::new(forced);
        let per_step: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> = (0..=n)
            .into_par_iter()
            .map_init(
                || StepRegression::new(runs, r + o * (r + m), m),
                |ws, k| {
                    let current = usize::from(k < n) * r;
                    let lags = o.min(k);
                    // The regressor order of the doc: u(k), then u(k-j), y(k-j) for each lag j.
                    let lagged = (1..=lags).flat_map(|j| {
                        let inputs = (0..r).map(move |c| columns.input((k - j) * r + c));
                        inputs.chain((0..m).map(move |s| columns.state((k - j) * m + s)))
                    });
                    let now = (0..current).map(|c| columns.input(k * r + c));
                    let outputs = (0..m).map(|s| columns.state(k * m + s));
                    ws.fill(now.chain(lagged), outputs);
                    let theta = ws.solve(k)?;
                    let feed = theta.rows(0, current).transpose();
                    let mut inputs = DMatrix::zeros(m, o * r);
                    let mut outputs = DMatrix::zeros(m, o * m);
                    for j in 1..=lags {
                        let base = current + (j - 1) * (r + m);
                        inputs
                            .columns_mut((j - 1) * r, r)
                            .tr_copy_from(&theta.rows(base, r));
                        // The regression coefficient of y(k-j) is -h̄²_{k,k-j}.
                        outputs
                            .columns_mut((j - 1) * m, m)
                            .tr_copy_from(&theta.rows(base + r, m));
                        outputs.columns_mut((j - 1) * m, m).neg_mut();
                    }
                    Ok((feed, inputs, outputs))
                },
            )
            .collect::<Result<_>>()?;
        let mut out = ObserverMarkov {
            order: o,
            feedthrough: Vec::with_capacity(n),
            input_terms: Vec::with_capacity(n + 1),
            output_terms: Vec::with_capacity(n + 1),
        };
        for (k, (feed, inputs, outputs)) in per_step.into_iter().enumerate() {
            if k < n {
                out.feedthrough.push(feed);
            }
            out.input_terms.push(inputs);
            out.output_terms.push(outputs);
        }
        Ok(out)
    }

    /// Observer order o.
    pub fn order(&self) -> usize {
        self.order
    }

    /// `D_k` for `k < N`.
    pub fn feedthrough(&self, k: usize) -> &DMatrix<f64> {
        &self.feedthrough[k]
    }

    /// `[h̄¹_{k,k-1}, …, h̄¹_{k,k-o}]`.
    pub fn input_terms(&self, k: usize) -> &DMatrix<f64> {
        &self.input_terms[k]
    }

    /// `[h̄²_{k,k-1}, …, h̄²_{k,k-o}]`.
    pub fn output_terms(&self, k: usize) -> &DMatrix<f64> {
        &self.output_terms[k]
    }

    /// The system Markov parameters with lags `1..=max_lag`, by
    /// `h_{k,i} = h̄¹_{k,i} - h̄²_{k,i} D_i - Σ_{l=i+1}^{k-1} h̄²_{k,l} h_{l,i}` (h̄ = 0 beyond lag o).
    pub fn system_markov(&self, max_lag: usize) -> Result<MarkovParameters> {
        let (m, r) = match self.feedthrough.first() {
            Some(d) => d.shape(),
            None => {
                return Err(Error::insufficient(
                    "observer Markov parameters cover no steps",
                    1,
                    0,
                ))
            }
        };
        let rows = with_size!(m, |mn| self.markov_rows(mn, r, max_lag));
        MarkovParameters::new(m, r, max_lag, rows, self.feedthrough.clone())
    }

    /// The rows `[h_{k,k-1}, …, h_{k,k-max_lag}]` of [`ObserverMarkov::system_markov`] for
    /// `k = 0..=N`; the blocks are `m x m` times `m x r`.
    fn markov_rows(&self, mn: impl Size, r: usize, max_lag: usize) -> Vec<DMatrix<f64>> {
        let (n, m) = (self.feedthrough.len(), mn.get());
        let o = self.order;
        // Every block is column-major with m rows, so lag `s`'s block of a row (and of `h̄¹`)
        // is the contiguous block `s - 1` of `m·r` entries, and `h̄²_{k,k-t}` is block `t - 1`
        // of `m·m` entries of `h̄²`.
        let (h_len, bar2_len) = (m * r, m * m);
        let mut rows: Vec<DMatrix<f64>> = Vec::with_capacity(n + 1);
        for k in 0..=n {
            let bar1 = self.input_terms[k].as_slice();
            let bar2 = self.output_terms[k].as_slice();
            let mut row = DMatrix::zeros(m, max_lag * r);
            let blocks = row.as_mut_slice().chunks_exact_mut(h_len);
            for (h, s) in blocks.zip(1..=max_lag.min(k)) {
                if s <= o {
                    h.copy_from_slice(&bar1[(s - 1) * h_len..s * h_len]);
                    let bar2_s = &bar2[(s - 1) * bar2_len..s * bar2_len];
                    let d = self.feedthrough[k - s].as_slice();
                    gemm(h, -1.0, bar2_s, d, (mn, mn, r), 1.0);
                }
                // l = k - t for t = 1..min(o, s-1); h_{l,i} has lag s - t.
                let earlier = rows.iter().rev().zip(bar2.chunks_exact(bar2_len));
                for ((previous, bar2_t), t) in earlier.zip(1..=o.min(s - 1)) {
                    let previous = &previous.as_slice()[(s - t - 1) * h_len..(s - t) * h_len];
                    gemm(h, -1.0, bar2_t, previous, (mn, mn, r), 1.0);
                }
            }
            rows.push(row);
        }
        rows
    }
}

/// TVOKID/TVERA (validated parameters; build it with [`Params::check`]).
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
/// let truth = oscillator(100)?;
/// // Forced runs from rest, and free responses (u = 0) from varied initial states.
/// let forced = (0..40).map(|l| run(&truth, l, [0.0, 0.0], true));
/// let free = (0..10).map(|l| run(&truth, l, [(l as f64).sin(), (l as f64).cos()], false));
/// let ensemble = Dataset::new(forced.chain(free).collect::<ltvkit::Result<_>>()?, 0.1, 0.0)?;
/// use ltvkit::identify::TvokidParams;
/// let params = TvokidParams { future_steps: 4, past_steps: 4, ..TvokidParams::default() };
/// let fit = params.check()?.fit(&ensemble.view())?;
/// assert!((fit.model.a(50) - truth.a(50)).amax() < 1e-6);
/// assert_eq!(fit.diagnostics.order, 2, "the order follows from the two measured states");
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tvokid {
    params: TvokidParams,
}

impl Tvokid {
    pub fn new(params: TvokidParams) -> Result<Self> {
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

    pub fn observer_order(&self) -> usize {
        self.params.observer_order
    }

    /// The data-dependent checks: those of [`HankelShape::check_data`], an observer order no
    /// longer than the data, and at least `(o + 1)·r + n` forced runs (the rank of the
    /// observer regressors: o + 1 inputs and the state o steps back).
    pub fn check_data(&self, ensemble: &Ensemble<'_>) -> Result<()> {
        let shape = self.hankel(ensemble.outputs);
        shape.check_data(ensemble)?;
        let o = self.params.observer_order;
        if o > ensemble.horizon {
            return Err(Error::param(
                "observer_order",
                format!(
                    "observer order o = {o} is longer than the data ({} steps)",
                    ensemble.horizon
                ),
            ));
        }
        let needed = (o + 1) * ensemble.inputs + shape.order;
        if ensemble.forced.len() < needed {
            return Err(Error::insufficient(
                format!(
                    "TVOKID with observer order o = {o}, {} input(s) and order n = {} needs at \
                     least (o + 1)·r + n = {needed} forced runs from rest (one regression per \
                     step across the runs, on o + 1 inputs and the state o steps back), got {}",
                    ensemble.inputs,
                    shape.order,
                    ensemble.forced.len()
                ),
                needed,
                ensemble.forced.len(),
            ));
        }
        Ok(())
    }

    /// The observer Markov parameters of the forced runs.
    pub fn observer_markov(&self, data: &DatasetView) -> Result<ObserverMarkov> {
        let ensemble = Ensemble::new(data)?;
        self.check_data(&ensemble)?;
        ObserverMarkov::estimate(&ensemble, self.params.observer_order)
    }

    /// The system Markov parameters (lags up to future_steps + past_steps) recovered from the
    /// observer ones.
    pub fn markov_parameters(&self, data: &DatasetView) -> Result<MarkovParameters> {
        self.observer_markov(data)?
            .system_markov(self.hankel(data.n_states()).max_lag())
    }

    /// The raw realization (per-step frames), with or without the junction transformation.
    pub fn realize(&self, data: &DatasetView, junction: Junction) -> Result<Realization> {
        let ensemble = Ensemble::new(data)?;
        self.check_data(&ensemble)?;
        let observer = ObserverMarkov::estimate(&ensemble, self.params.observer_order)?;
        let markov = observer.system_markov(self.hankel(ensemble.outputs).max_lag())?;
        self.realize_from(&ensemble, &markov, junction)
    }

    /// The realization from system Markov parameters already recovered (with this observer
    /// order, on `ensemble`, which [`Tvokid::check_data`] accepted, to at least this Hankel
    /// size's lags: a lag's parameters do not depend on how many more are recovered).
    fn realize_from(
        &self,
        ensemble: &Ensemble<'_>,
        markov: &MarkovParameters,
        junction: Junction,
    ) -> Result<Realization> {
        let shape = self.hankel(ensemble.outputs);
        let mut realization = realize(markov, &ensemble.free, shape, junction)?;
        realization.summary.warnings = ensemble.warnings();
        Ok(realization)
    }
}

/// The grid a TVOKID tuning run sweeps: every observer order for every Hankel size.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvokidGrid {
    /// Observer orders o. Default 2, 4, 6, 8, 10, 15.
    pub observer_order: Vec<usize>,
    /// Values of future_steps = past_steps. Default 10, 20.
    pub sizes: Vec<usize>,
}

impl Default for TvokidGrid {
    fn default() -> Self {
        TvokidGrid {
            observer_order: vec![2, 4, 6, 8, 10, 15],
            sizes: vec![10, 20],
        }
    }
}

impl Method for Tvokid {
    type Params = TvokidParams;
    type Diagnostics = RealizationSummary;
    type Grid = TvokidGrid;
    const NAME: &'static str = "tvokid";
    const SUMMARY: &'static str =
        "TVOKID/TVERA: Markov parameters from a deadbeat observer, realized by TVERA";

    fn params(&self) -> &TvokidParams {
        &self.params
    }

    /// The model in physical coordinates over the data horizon, and what the realization did.
    fn fit(&self, data: &DatasetView) -> Result<Fit<RealizationSummary>> {
        self.realize(data, Junction::Transform)?
            .into_fit(data.horizon(), data.dt())
    }

    /// As TVERA's, with the observer's Markov parameters (`p x o (p + q)` per step) as well.
    fn working_bytes(&self, shape: DataShape) -> u64 {
        let hankel = self.hankel(shape.n_states);
        let (m, r) = (shape.n_states as u64, shape.n_inputs as u64);
        let observer = (self.params.observer_order as u64).saturating_mul(m * (m + r));
        crate::identify::tvera::realization_bytes(shape, hankel, hankel.max_lag(), observer)
    }

    fn describe(params: &TvokidParams) -> String {
        format!(
            "o={} {}",
            params.observer_order,
            describe_hankel(params.future_steps, params.past_steps)
        )
    }

    fn grid_edges(params: &TvokidParams, grid: &TvokidGrid) -> Vec<GridEdge> {
        [
            GridEdge::of(
                "o",
                params.observer_order,
                &grid.observer_order,
                GridValue::Count,
            ),
            GridEdge::of("p = q", params.future_steps, &grid.sizes, GridValue::Count),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    fn check_grid(grid: &TvokidGrid) -> Result<()> {
        let points = grid.sizes.len().saturating_mul(grid.observer_order.len());
        if points > MAX_GRID_POINTS {
            return Err(Error::param(
                "tuning grid",
                format!(
                    "{} sizes x {} observer orders = {points} points, more than the limit of \
                     {MAX_GRID_POINTS}",
                    grid.sizes.len(),
                    grid.observer_order.len()
                ),
            ));
        }
        Ok(())
    }

    /// Points that differ only in their Hankel sizes share one observer estimate (the
    /// regression depends on the observer order alone) and one recovery of the system Markov
    /// parameters, to the largest size's lags; the groups run in parallel.
    fn fit_grid(grid: &[TvokidParams], data: &DatasetView) -> Vec<Result<Fit<RealizationSummary>>> {
        let sizeless = |p: &TvokidParams| TvokidParams {
            future_steps: 0,
            past_steps: 0,
            ..*p
        };
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (i, p) in grid.iter().enumerate() {
            match groups
                .iter_mut()
                .find(|g| sizeless(&grid[g[0]]) == sizeless(p))
            {
                Some(group) => group.push(i),
                None => groups.push(vec![i]),
            }
        }
        let ensemble = Ensemble::new(data);
        let fitted: Vec<Vec<(usize, Result<Fit<RealizationSummary>>)>> = groups
            .par_iter()
            .map(|group| {
                let methods: Vec<Result<Tvokid>> = group
                    .iter()
                    .map(|&i| {
                        let method = grid[i].check()?;
                        method.check_data(ensemble.as_ref().map_err(Clone::clone)?)?;
                        Ok(method)
                    })
                    .collect();
                // Only the points that pass their checks reach the recovery.
                let max_lag = methods
                    .iter()
                    .flatten()
                    .map(|m| m.hankel(data.n_states()).max_lag())
                    .max()
                    .unwrap_or(0);
                let mut markov: Option<Result<MarkovParameters>> = None;
                group
                    .iter()
                    .zip(&methods)
                    .map(|(&i, method)| {
                        let fit = (|| {
                            let method = method.as_ref().map_err(Clone::clone)?;
                            let ensemble = ensemble.as_ref().map_err(Clone::clone)?;
                            let markov = markov.get_or_insert_with(|| {
                                ObserverMarkov::estimate(ensemble, method.observer_order())
                                    .and_then(|observer| observer.system_markov(max_lag))
                            });
                            let markov = markov.as_ref().map_err(Clone::clone)?;
                            method
                                .realize_from(ensemble, markov, Junction::Transform)?
                                .into_fit(data.horizon(), data.dt())
                        })();
                        (i, fit)
                    })
                    .collect()
            })
            .collect();
        let mut fitted: Vec<_> = fitted.into_iter().flatten().collect();
        fitted.sort_by_key(|(i, _)| *i);
        fitted.into_iter().map(|(_, fit)| fit).collect()
    }

    fn grid(base: &TvokidParams, grid: &TvokidGrid) -> Vec<TvokidParams> {
        grid.sizes
            .iter()
            .flat_map(|&size| {
                grid.observer_order
                    .iter()
                    .map(move |&observer_order| TvokidParams {
                        future_steps: size,
                        past_steps: size,
                        observer_order,
                        ..*base
                    })
            })
            .collect()
    }
}
