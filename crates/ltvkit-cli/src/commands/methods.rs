//! Per-method wiring of `ltvkit identify`: which hyperparameters each method takes from the
//! command line, and how its tuning grid is evaluated. The fitting and scoring are the
//! library's; this file only maps names to parameter structs.

use std::time::Instant;

use serde_json::{Map, Value};

use ltvkit::identify::cosmic::{CosmicParams, CosmicStats, Lambda};
use ltvkit::identify::lti::LtiParams;
use ltvkit::identify::tv::{self, TvParams};
use ltvkit::identify::tvera::{Tvera, TveraParams};
use ltvkit::identify::tvokid::TvokidParams;
use ltvkit::tune::{tune, TuneResult};
use ltvkit::{Dataset, Identifier, LtvModel, Method};
use ltvkit_cli::bail;
use ltvkit_cli::error::{CliError, CliResult, Context};
use ltvkit_paper::config::{LogGrid, MAX_GRID_POINTS};
use ltvkit_paper::Config;

use super::json_number;
use super::settings::Settings;

/// A validated identifier with fixed hyperparameters and their JSON form.
pub struct Fixed {
    pub identifier: Box<dyn Identifier>,
    pub hyperparameters: Map<String, Value>,
}

/// The tuning record: every grid point's validation loss and the chosen one.
pub struct Tuning {
    pub validation: String,
    pub key: &'static str,
    pub values: Vec<Value>,
    pub labels: Vec<String>,
    pub losses: Vec<f64>,
    pub errors: Vec<Option<String>>,
    pub best: usize,
}

/// A tuned model with what produced it.
pub struct Tuned {
    pub model: LtvModel,
    pub hyperparameters: Map<String, Value>,
    pub description: String,
    pub seconds: f64,
    pub tuning: Tuning,
}

/// λ from `--lambda` or `--set lambda` (not both), for the methods that have one.
pub fn lambda_of(
    method: Method,
    lambda: Option<f64>,
    settings: &mut Settings,
    context: &str,
) -> CliResult<Option<f64>> {
    if matches!(method, Method::Cosmic | Method::Tv) {
        match (lambda, settings.take::<f64>("lambda", "a number > 0")?) {
            (Some(_), Some(_)) => bail!("{context}: give λ once, as --lambda or --set lambda"),
            (a, b) => Ok(a.or(b)),
        }
    } else if lambda.is_some() {
        bail!("{context}: --lambda does not apply to {method}")
    } else {
        Ok(None)
    }
}

/// TV settings from `--set`: every key goes through `TvParams`' serde form, so the accepted keys
/// (and the message for an unknown one) are exactly the struct's fields. `refit=true` enables
/// the debiasing refit with its defaults; `refit.threshold=X` / `refit.window=W` tune it.
fn tv_params(lambda: Option<f64>, settings: &mut Settings, context: &str) -> CliResult<TvParams> {
    let mut object = Map::new();
    let mut refit = Map::new();
    let mut refit_on = None;
    for (key, text) in settings.drain() {
        // JSON has no NaN or infinity: such a value would arrive as `null`, which an optional
        // field (`rho`) would silently read as "automatic".
        if text.parse::<f64>().is_ok_and(|v| !v.is_finite()) {
            bail!("{context}: --set {key}={text}: expected a finite number");
        }
        let value = scalar(&text);
        if key == "refit" {
            match value {
                Value::Bool(b) => refit_on = Some(b),
                _ => bail!("{context}: --set refit={text}: expected true or false"),
            }
        } else if let Some(sub) = key.strip_prefix("refit.") {
            refit.insert(sub.to_string(), value);
        } else {
            object.insert(key, value);
        }
    }
    if !refit.is_empty() || refit_on == Some(true) {
        if refit_on == Some(false) {
            bail!("{context}: --set refit=false contradicts the refit.* keys");
        }
        object.insert("refit".into(), Value::Object(refit));
    }
    let mut params = serde_json::from_value::<TvParams>(Value::Object(object))
        .map_err(|e| CliError::new(format!("{context}: --set: {e}")))?;
    // Set after parsing (not through JSON) so that a NaN λ reaches `check` and its message.
    if let Some(l) = lambda {
        params.lambda = l;
    }
    Ok(params)
}

/// `"true"` / numbers / anything else as JSON, for serde-backed parameter structs.
fn scalar(text: &str) -> Value {
    match text {
        "true" => Value::Bool(true),
        "false" => Value::Bool(false),
        _ => {
            if let Ok(i) = text.parse::<u64>() {
                Value::from(i)
            } else if let Ok(f) = text.parse::<f64>() {
                json_number(f)
            } else {
                Value::String(text.to_string())
            }
        }
    }
}

/// TVERA sizes from `--set` (`p`, `q`, `order` or `n`, `window` or `w`).
fn tvera_params(settings: &mut Settings, context: &str) -> CliResult<TveraParams> {
    let d = TveraParams::default();
    Ok(TveraParams {
        p: settings.take("p", "an integer >= 1")?.unwrap_or(d.p),
        q: settings.take("q", "an integer >= 1")?.unwrap_or(d.q),
        order: either(settings, "order", "n", context)?.unwrap_or(d.order),
        window: either(settings, "window", "w", context)?.or(d.window),
    })
}

/// TVOKID sizes from `--set` (`p`, `q`, `order` or `n`, `observer_order` or `o`).
fn tvokid_params(settings: &mut Settings, context: &str) -> CliResult<TvokidParams> {
    let d = TvokidParams::default();
    Ok(TvokidParams {
        p: settings.take("p", "an integer >= 1")?.unwrap_or(d.p),
        q: settings.take("q", "an integer >= 1")?.unwrap_or(d.q),
        order: either(settings, "order", "n", context)?.unwrap_or(d.order),
        observer_order: either(settings, "observer_order", "o", context)?
            .unwrap_or(d.observer_order),
    })
}

/// A key with a short alias (the paper's letter); giving both is an error.
fn either(
    settings: &mut Settings,
    long: &'static str,
    short: &'static str,
    context: &str,
) -> CliResult<Option<usize>> {
    let a = settings.take::<usize>(long, "a non-negative integer")?;
    let b = settings.take::<usize>(short, "a non-negative integer")?;
    match (a, b) {
        (Some(_), Some(_)) => bail!("{context}: give `{long}` or `{short}`, not both"),
        (a, b) => Ok(a.or(b)),
    }
}

fn to_map(value: Value) -> Map<String, Value> {
    match value {
        Value::Object(m) => m,
        _ => Map::new(),
    }
}

/// The checked TVERA's settings (its window resolves the default).
fn tvera_json(t: &Tvera) -> Map<String, Value> {
    let shape = t.hankel();
    let mut m = Map::new();
    m.insert("p".into(), shape.p.into());
    m.insert("q".into(), shape.q.into());
    m.insert("order".into(), shape.order.into());
    m.insert("window".into(), t.window().into());
    m
}

fn tvokid_json(p: &TvokidParams) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("p".into(), p.p.into());
    m.insert("q".into(), p.q.into());
    m.insert("order".into(), p.order.into());
    m.insert("observer_order".into(), p.observer_order.into());
    m
}

/// The identifier of `method` with the hyperparameters of the command line.
pub fn fixed(
    method: Method,
    lambda: Option<f64>,
    settings: &mut Settings,
    context: &str,
) -> CliResult<Fixed> {
    let (identifier, hyperparameters): (Box<dyn Identifier>, Map<String, Value>) = match method {
        Method::Cosmic => {
            let Some(lambda) = lambda else {
                bail!(
                    "{context}: needs --lambda X (the smoothness weight λ > 0) or --tune VALFILE"
                );
            };
            let mut m = Map::new();
            m.insert("lambda".into(), json_number(lambda));
            (
                Box::new(CosmicParams { lambda }.check().context(context)?),
                m,
            )
        }
        Method::Lti => {
            let ridge = settings
                .take::<f64>("ridge", "a number >= 0")?
                .unwrap_or(LtiParams::default().ridge);
            let mut m = Map::new();
            m.insert("ridge".into(), json_number(ridge));
            (Box::new(LtiParams { ridge }.check().context(context)?), m)
        }
        Method::Tv => {
            let Some(lambda) = lambda else {
                bail!("{context}: needs --lambda X (the total-variation weight λ > 0) or --tune VALFILE");
            };
            let params = tv_params(Some(lambda), settings, context)?;
            let json = to_map(serde_json::to_value(params).unwrap_or_default());
            (Box::new(params.check().context(context)?), json)
        }
        Method::Tvera => {
            let tvera = tvera_params(settings, context)?.check().context(context)?;
            (Box::new(tvera), tvera_json(&tvera))
        }
        Method::Tvokid => {
            let params = tvokid_params(settings, context)?;
            (
                Box::new(params.check().context(context)?),
                tvokid_json(&params),
            )
        }
    };
    settings.finish()?;
    Ok(Fixed {
        identifier,
        hyperparameters,
    })
}

/// Parses `a:b:n` into a log grid.
fn parse_log_grid(text: &str) -> CliResult<Vec<f64>> {
    let bad = || {
        CliError::new(format!(
            "--grid `{text}`: expected a:b:n (log10 bounds and the number of points), e.g. -6:6:25"
        ))
    };
    let parts: Vec<&str> = text.split(':').collect();
    let [a, b, n] = parts[..] else {
        return Err(bad());
    };
    let grid = LogGrid {
        start: a.trim().parse().map_err(|_| bad())?,
        stop: b.trim().parse().map_err(|_| bad())?,
        points: n.trim().parse().map_err(|_| bad())?,
    };
    if !grid.start.is_finite() || !grid.stop.is_finite() {
        bail!("--grid `{text}`: the log10 bounds a and b must be finite numbers");
    }
    if grid.points == 0 || grid.points > MAX_GRID_POINTS {
        bail!("--grid `{text}`: the number of points n must be between 1 and {MAX_GRID_POINTS}");
    }
    Ok(grid.values())
}

/// Parses `4,6,8` into a list of integers.
fn parse_int_list(text: &str, what: &str) -> CliResult<Vec<usize>> {
    let values: Option<Vec<usize>> = text.split(',').map(|v| v.trim().parse().ok()).collect();
    match values {
        Some(v) if !v.is_empty() => Ok(v),
        _ => bail!("--grid `{text}`: expected a comma-separated list of {what}, e.g. 4,6,8"),
    }
}

fn record<P>(
    validation: &str,
    key: &'static str,
    result: &TuneResult<P>,
    to_json: impl Fn(&P) -> Value,
    label: impl Fn(&P) -> String,
) -> Tuning {
    Tuning {
        validation: validation.to_string(),
        key,
        values: result.points.iter().map(|p| to_json(&p.params)).collect(),
        labels: result.points.iter().map(|p| label(&p.params)).collect(),
        losses: result.points.iter().map(|p| p.loss).collect(),
        errors: result
            .points
            .iter()
            .map(|p| p.outcome.as_ref().err().cloned())
            .collect(),
        best: result.best,
    }
}

/// Tunes the method's main hyperparameter on `validation` (the library's `tune`: parallel,
/// smallest mean loss, nothing refitted).
#[allow(clippy::too_many_arguments)]
pub fn tuned(
    method: Method,
    grid: Option<&str>,
    settings: &mut Settings,
    config: &Config,
    data: &Dataset,
    validation: &Dataset,
    valfile: &str,
    context: &str,
) -> CliResult<Tuned> {
    let start = Instant::now();
    let lambda_label = |l: &f64| format!("{l:.3e}");
    let lambda_json = |l: &f64| json_number(*l);
    match method {
        Method::Cosmic => {
            let grid = match grid {
                Some(text) => parse_log_grid(text)?,
                None => config.tuning.cosmic_lambda.values(),
            };
            settings.finish()?;
            // The statistics are accumulated once; every λ is a solve on them.
            let stats = CosmicStats::from_dataset(data).context(context)?;
            let result = tune(
                &grid,
                |&lambda| stats.solve(&Lambda::Scalar(lambda), data.dt()),
                validation,
            )
            .context(context)?;
            let mut hyper = Map::new();
            hyper.insert("lambda".into(), json_number(result.params));
            Ok(Tuned {
                description: format!("lambda={:e}", result.params),
                tuning: record(valfile, "lambda", &result, lambda_json, lambda_label),
                model: result.model,
                hyperparameters: hyper,
                seconds: start.elapsed().as_secs_f64(),
            })
        }
        Method::Tv => {
            let lambdas = match grid {
                Some(text) => parse_log_grid(text)?,
                None => config.tuning.tv_lambda.values(),
            };
            let base = tv_params(None, settings, context)?;
            base.check().context(context)?;
            // One warm-started sweep along the grid; tuning then scores its models.
            let models = tv::sweep(data, &lambdas, &base);
            let indices: Vec<usize> = (0..lambdas.len()).collect();
            let result = tune(&indices, |&i| models[i].clone(), validation).context(context)?;
            let lambda = lambdas[result.params];
            let params = TvParams { lambda, ..base };
            let hyper = to_map(serde_json::to_value(params).unwrap_or_default());
            let description = params.check().context(context)?.hyperparameters();
            Ok(Tuned {
                description,
                tuning: record(
                    valfile,
                    "lambda",
                    &result,
                    |&i| json_number(lambdas[i]),
                    |&i| format!("{:.3e}", lambdas[i]),
                ),
                model: result.model,
                hyperparameters: hyper,
                seconds: start.elapsed().as_secs_f64(),
            })
        }
        Method::Tvera => {
            let sizes = match grid {
                Some(text) => parse_int_list(text, "Hankel sizes p = q")?,
                None => config.tuning.tvera_pq.clone(),
            };
            let base = tvera_params(settings, context)?;
            settings.finish()?;
            let with = |pq: usize| TveraParams {
                p: pq,
                q: pq,
                ..base
            };
            let result =
                tune(&sizes, |&pq| with(pq).check()?.fit(data), validation).context(context)?;
            let chosen = with(result.params).check().context(context)?;
            Ok(Tuned {
                description: chosen.hyperparameters(),
                tuning: record(valfile, "p", &result, |&v| v.into(), |v| format!("p=q={v}")),
                model: result.model,
                hyperparameters: tvera_json(&chosen),
                seconds: start.elapsed().as_secs_f64(),
            })
        }
        Method::Tvokid => {
            let orders = match grid {
                Some(text) => parse_int_list(text, "observer orders")?,
                None => config.tuning.tvokid_order.clone(),
            };
            let base = tvokid_params(settings, context)?;
            settings.finish()?;
            let with = |o: usize| TvokidParams {
                observer_order: o,
                ..base
            };
            let result =
                tune(&orders, |&o| with(o).check()?.fit(data), validation).context(context)?;
            let params = with(result.params);
            Ok(Tuned {
                description: params.check().context(context)?.hyperparameters(),
                tuning: record(
                    valfile,
                    "observer_order",
                    &result,
                    |&v| v.into(),
                    |v| format!("o={v}"),
                ),
                model: result.model,
                hyperparameters: tvokid_json(&params),
                seconds: start.elapsed().as_secs_f64(),
            })
        }
        Method::Lti => bail!("{context}: lti has no hyperparameter to tune"),
    }
}
