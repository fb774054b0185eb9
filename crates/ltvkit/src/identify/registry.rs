//! The methods by name, behind one object-safe face for front ends (the command line, the
//! Python package): hyperparameters and grids go in as JSON objects (the serde form of the
//! method's `Params` and `Grid`: missing keys take the defaults, unknown keys are errors), fits
//! and tuning records come out with their diagnostics as JSON. A front end names no method: what
//! a method does not do comes back as [`Error::Unsupported`].

use std::marker::PhantomData;

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::data::DatasetView;
use crate::error::{Error, Result};
use crate::identify::{
    cosmic, cosmic_io, lti, tv, tvera, tvokid, CosmicUncertainty, DataShape, Fit, GridEdge, LCurve,
    Method, Noise, Params, Training,
};
use crate::model::LtvModel;
use crate::tune::{expand, tune, tune_fits, Tuned};

/// A fit as a front end reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSummary {
    pub model: LtvModel,
    /// The hyperparameters, every field (defaults filled in).
    pub params: Value,
    /// The short form of the tuned hyperparameters, e.g. `lambda=3e-2`.
    pub description: String,
    /// The method's diagnostics.
    pub diagnostics: Value,
}

/// One grid point of a tuning run.
#[derive(Debug, Clone, PartialEq)]
pub struct TunedPoint {
    pub params: Value,
    pub description: String,
    /// Mean validation loss; +inf when the fit failed or the model diverged.
    pub loss: f64,
    pub error: Option<Error>,
}

/// A tuning run: every grid point in grid order, the chosen one, and its fit.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneSummary {
    pub points: Vec<TunedPoint>,
    pub best: usize,
    pub fit: FitSummary,
    /// The chosen values that lie on an edge of the grid ([`Method::grid_edges`]).
    pub edges: Vec<GridEdge>,
}

/// The fit at the corner of an L-curve (its hyperparameters in `fit.params`), and the curve.
#[derive(Debug, Clone, PartialEq)]
pub struct LCurveSummary {
    pub fit: FitSummary,
    pub curve: LCurve,
}

/// A method seen through JSON, so that a front end needs no code per method.
pub trait AnyMethod: Send + Sync {
    /// The name on the command line and in files.
    fn name(&self) -> &'static str;
    /// What the method fits, in one line ([`Method::SUMMARY`]).
    fn summary(&self) -> &'static str;
    /// Whether the method fits from per-step statistics ([`Method::FROM_STATISTICS`]).
    fn fits_statistics(&self) -> bool;
    /// The default hyperparameters, every field.
    fn default_params(&self) -> Value;
    /// The default tuning grid, every field.
    fn default_grid(&self) -> Value;
    /// Fits with the hyperparameters `params` (a JSON object).
    fn fit(&self, params: &Value, training: Training) -> Result<FitSummary>;
    /// Tunes over `grid` (a JSON object of the method's grid), the hyperparameters not swept
    /// taken from `params`, with the same [`tune`] every caller uses.
    fn tune(
        &self,
        params: &Value,
        grid: &Value,
        training: Training,
        validation: &DatasetView,
    ) -> Result<TuneSummary>;
    /// The fit at the corner of the L-curve over `grid` (the method's own when `None`).
    fn fit_l_curve(
        &self,
        params: &Value,
        grid: Option<&Value>,
        training: Training,
    ) -> Result<LCurveSummary>;
    /// The fit and its posterior uncertainty ([`Method::fit_with_uncertainty`]).
    fn fit_with_uncertainty(
        &self,
        params: &Value,
        data: &DatasetView,
        noise: &Noise,
    ) -> Result<(FitSummary, CosmicUncertainty)>;
    /// An upper estimate of the bytes a fit with `params` allocates on data of `shape`
    /// ([`Method::working_bytes`]); with a `grid`, of the whole tuning run: as many fits at once
    /// as there are worker threads, and every point's model kept.
    fn working_bytes(&self, params: &Value, grid: Option<&Value>, shape: DataShape) -> Result<u64>;
}

/// A [`Method`] as an [`AnyMethod`].
struct Registered<M>(PhantomData<fn() -> M>);

/// `value` as a `T`; an error names the first key of the object that does not fit (serde's own
/// messages name the key only for unknown fields), else `what`.
fn from_json<T: DeserializeOwned>(value: &Value, what: &str) -> Result<T> {
    serde_json::from_value(value.clone()).map_err(|e| {
        let culprit = value.as_object().and_then(|object| {
            let mut prefix = serde_json::Map::new();
            object.iter().find_map(|(key, v)| {
                prefix.insert(key.clone(), v.clone());
                serde_json::from_value::<T>(Value::Object(prefix.clone()))
                    .is_err()
                    .then(|| key.clone())
            })
        });
        Error::param(culprit.as_deref().unwrap_or(what), e.to_string())
    })
}

fn to_json(value: &impl serde::Serialize) -> Value {
    serde_json::to_value(value).unwrap_or(Value::Null)
}

impl TuneSummary {
    /// The summary of a tuning run of `M` over `grid`.
    pub fn of<M: Method>(tuned: Tuned<M::Params, M::Diagnostics>, grid: &M::Grid) -> Self {
        let points = tuned
            .points
            .iter()
            .map(|point| TunedPoint {
                params: to_json(&point.params),
                description: M::describe(&point.params),
                loss: point.loss(),
                error: point.outcome.as_ref().err().cloned(),
            })
            .collect();
        let (best, params) = (tuned.best, tuned.params().clone());
        TuneSummary {
            points,
            best,
            edges: M::grid_edges(&params, grid),
            fit: FitSummary::of::<M>(&params, tuned.into_fit()),
        }
    }
}

impl FitSummary {
    /// The summary of a fit of `M` with `params`.
    pub fn of<M: Method>(params: &M::Params, fit: Fit<M::Diagnostics>) -> Self {
        FitSummary {
            model: fit.model,
            params: to_json(params),
            description: M::describe(params),
            diagnostics: to_json(&fit.diagnostics),
        }
    }
}

impl<M: Method + 'static> AnyMethod for Registered<M> {
    fn name(&self) -> &'static str {
        M::NAME
    }

    fn summary(&self) -> &'static str {
        M::SUMMARY
    }

    fn fits_statistics(&self) -> bool {
        M::FROM_STATISTICS
    }

    fn default_params(&self) -> Value {
        to_json(&M::Params::default())
    }

    fn default_grid(&self) -> Value {
        to_json(&M::Grid::default())
    }

    fn fit(&self, params: &Value, training: Training) -> Result<FitSummary> {
        let params: M::Params = from_json(params, "hyperparameters")?;
        let method = params.check()?;
        let fit = match training {
            Training::Data(data) => method.fit(data)?,
            Training::Statistics { stats, dt } => method.fit_statistics(stats, dt)?,
        };
        Ok(FitSummary::of::<M>(&params, fit))
    }

    fn tune(
        &self,
        params: &Value,
        grid: &Value,
        training: Training,
        validation: &DatasetView,
    ) -> Result<TuneSummary> {
        let base: M::Params = from_json(params, "hyperparameters")?;
        base.check()?;
        let grid: M::Grid = from_json(grid, "tuning grid")?;
        let points = expand::<M>(&base, &grid)?;
        let tuned = match training {
            Training::Data(data) => tune::<M>(&points, data, validation)?,
            Training::Statistics { stats, dt } => {
                let fits = M::fit_grid_statistics(&points, stats, dt);
                tune_fits(&points, fits, validation)?
            }
        };
        Ok(TuneSummary::of::<M>(tuned, &grid))
    }

    fn fit_l_curve(
        &self,
        params: &Value,
        grid: Option<&Value>,
        training: Training,
    ) -> Result<LCurveSummary> {
        let base: M::Params = from_json(params, "hyperparameters")?;
        base.check()?;
        let grid: Option<M::Grid> = grid.map(|g| from_json(g, "L-curve grid")).transpose()?;
        let (chosen, fit, curve) = M::fit_l_curve(&base, grid.as_ref(), training)?;
        Ok(LCurveSummary {
            fit: FitSummary::of::<M>(&chosen, fit),
            curve,
        })
    }

    fn fit_with_uncertainty(
        &self,
        params: &Value,
        data: &DatasetView,
        noise: &Noise,
    ) -> Result<(FitSummary, CosmicUncertainty)> {
        let params: M::Params = from_json(params, "hyperparameters")?;
        let (fit, uncertainty) = params.check()?.fit_with_uncertainty(data, noise)?;
        Ok((FitSummary::of::<M>(&params, fit), uncertainty))
    }

    fn working_bytes(&self, params: &Value, grid: Option<&Value>, shape: DataShape) -> Result<u64> {
        let base: M::Params = from_json(params, "hyperparameters")?;
        let Some(grid) = grid else {
            return Ok(base.check()?.working_bytes(shape));
        };
        let grid: M::Grid = from_json(grid, "tuning grid")?;
        let points = expand::<M>(&base, &grid)?;
        let mut largest = 0;
        for point in &points {
            largest = largest.max(point.check()?.working_bytes(shape));
        }
        let at_once = points.len().min(rayon::current_num_threads()) as u64;
        let s = (shape.n_states + shape.n_inputs) as u64;
        let model = (shape.horizon as u64)
            .saturating_mul(shape.n_states as u64)
            .saturating_mul(s)
            .saturating_mul(8);
        Ok(largest
            .saturating_mul(at_once)
            .saturating_add(model.saturating_mul(points.len() as u64)))
    }
}

/// The methods by name.
pub struct Registry {
    methods: Vec<Box<dyn AnyMethod>>,
}

impl Registry {
    /// No methods.
    pub fn empty() -> Self {
        Registry {
            methods: Vec::new(),
        }
    }

    /// The methods of ltvkit, one entry each.
    pub fn builtin() -> Self {
        let mut registry = Registry::empty();
        registry
            .register::<cosmic::Cosmic>()
            .register::<tv::Tv>()
            .register::<tvera::Tvera>()
            .register::<tvokid::Tvokid>()
            .register::<lti::Lti>()
            .register::<cosmic_io::CosmicIo>();
        #[cfg(feature = "test-method")]
        registry.register::<super::windowed::Windowed>();
        registry
    }

    /// Adds `M` (replacing a method of the same name).
    pub fn register<M: Method + 'static>(&mut self) -> &mut Self {
        self.methods.retain(|m| m.name() != M::NAME);
        self.methods.push(Box::new(Registered::<M>(PhantomData)));
        self
    }

    /// The method called `name`, or an error listing the known names.
    pub fn get(&self, name: &str) -> Result<&dyn AnyMethod> {
        self.methods
            .iter()
            .find(|m| m.name() == name)
            .map(|m| m.as_ref())
            .ok_or_else(|| {
                Error::param(
                    "method",
                    format!(
                        "unknown method `{name}` (expected one of {})",
                        self.names().join(", ")
                    ),
                )
            })
    }

    /// The names, in registration order.
    pub fn names(&self) -> Vec<&'static str> {
        self.methods.iter().map(|m| m.name()).collect()
    }

    /// The methods, in registration order.
    pub fn methods(&self) -> impl Iterator<Item = &dyn AnyMethod> {
        self.methods.iter().map(|m| m.as_ref())
    }
}
