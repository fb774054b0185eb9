//! `ltvkit identify`: fit one model from a dataset file, with fixed hyperparameters or tuned on
//! a validation file. Every method goes through the library's registry: its hyperparameters are
//! the JSON of `--set` and `--lambda`, its grid the JSON of `--grid`, and tuning is the same code
//! the paper's study runs.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::{json, Map, Value};

use crate::error::{CliResult, Context};
use ltvkit::data::DatasetView;
use ltvkit::identify::cosmic::{LCurve, L_CURVE_GRID};
use ltvkit::identify::{
    params_from_json, AnyMethod, Cosmic, CosmicGrid, CosmicParams, CosmicUncertainty,
    CovarianceMode, DataShape, FitSummary, Lambda, Noise, Params, Registry, TuneSummary,
    TunedPoint,
};
use ltvkit::Dataset;
use ltvkit_io as io;
use ltvkit_io::limits;

mod streamed;

use super::settings;
use super::{describe_dataset, describe_model, describe_runs, json_number, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The method: cosmic, tv, tvera, tvokid or lti.
    #[arg(long, value_parser = known_method)]
    method: String,
    /// Training dataset (.npz, .csv or .parquet); for tvera / tvokid an ensemble with its `free` flags.
    /// Several files, a directory (its .npz, .csv and .parquet files) or a quoted glob (`'shards/*.npz'`)
    /// are streamed, one file at a time, into COSMIC's statistics (cosmic and lti): memory
    /// holds one file and the statistics, whatever the total.
    #[arg(long, value_name = "FILE", num_args = 1.., required = true)]
    data: Vec<PathBuf>,
    /// Regularization weight λ (cosmic, tv) [default: the method's], or `auto` (cosmic): the
    /// corner of the L-curve over `--grid` [default -6:6:49], no validation data needed.
    #[arg(long, value_name = "X", allow_negative_numbers = true, value_parser = lambda_arg)]
    lambda: Option<LambdaArg>,
    /// Tune on this validation dataset (smallest mean prediction loss over the method's grid:
    /// λ for cosmic and tv, p = q for tvera, the observer order and p = q for tvokid).
    #[arg(long, value_name = "VALFILE")]
    tune: Option<PathBuf>,
    /// Tuning grid: `a:b:n` (n values of λ log-spaced from 10^a to 10^b) for cosmic and tv, a
    /// list `4,6,8` for tvera and tvokid, or `key=spec;key=spec` for a grid of several keys
    /// (tvokid: `observer_order=2,4;sizes=10,20`) [default: the method's grid].
    #[arg(long, value_name = "GRID", allow_hyphen_values = true)]
    grid: Option<String>,
    /// Method hyperparameters, `key=value` (repeatable or comma-separated), e.g.
    /// `--set p=10,q=10` (tvera, tvokid), `--set o=4` (tvokid), `--set order=second,refit=true`
    /// (tv), `--set ridge=1e-9` (lti).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Use only the first L trajectories of the data (e.g. 1 for a single-trajectory fit).
    #[arg(long, value_name = "L")]
    trajectories: Option<usize>,
    /// COSMIC only: also the posterior standard deviation of every entry of A(k) and B(k),
    /// written beside the model as `a_std`, `b_std` (and the noise covariance as `noise_cov`),
    /// with the noise covariance estimated from the one-step residuals.
    #[arg(long)]
    uncertainty: bool,
    /// Structure of the estimated noise covariance: diagonal, full or isotropic.
    #[arg(long, value_name = "MODE", requires = "uncertainty", value_parser = covariance_mode)]
    covariance_mode: Option<CovarianceMode>,
    /// Output model (.npz).
    #[arg(long, value_name = "MODEL.npz")]
    out: PathBuf,
    /// Print the fit summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// `name` if the registry has a method of that name.
fn known_method(name: &str) -> Result<String, String> {
    match Registry::builtin().get(name) {
        Ok(_) => Ok(name.to_string()),
        Err(e) => Err(e.to_string()),
    }
}

/// `--lambda`: a number, or `auto` for the L-curve corner.
#[derive(Debug, Clone, Copy, PartialEq)]
enum LambdaArg {
    Value(f64),
    Auto,
}

fn lambda_arg(text: &str) -> Result<LambdaArg, String> {
    if text == "auto" {
        return Ok(LambdaArg::Auto);
    }
    text.parse()
        .map(LambdaArg::Value)
        .map_err(|_| format!("expected a number or `auto`, got `{text}`"))
}

fn covariance_mode(text: &str) -> Result<CovarianceMode, String> {
    text.parse().map_err(|e: ltvkit::Error| e.to_string())
}

/// A tuning run as the summary reports it.
struct Tuning {
    validation: String,
    points: Vec<TunedPoint>,
    /// Which chosen value lies on an edge of the grid.
    edge: Option<String>,
    best: usize,
}

fn select(data: Dataset, count: Option<usize>, file: &str) -> CliResult<Dataset> {
    match count {
        None => Ok(data),
        Some(0) => bail!("--trajectories must be >= 1"),
        Some(l) if l > data.len() => {
            bail!(
                "--trajectories {l}: {file} holds only {} trajectories",
                data.len()
            )
        }
        Some(l) => data.take(l).context(file),
    }
}

/// The validation data must describe the same system as the training data.
/// `train` is the training data's shape and `dt` its sample time.
fn check_validation(
    train: DataShape,
    dt: f64,
    validation: &Dataset,
    file: &str,
    valfile: &str,
) -> CliResult<()> {
    if (train.n_states, train.n_inputs) != (validation.n_states(), validation.n_inputs()) {
        bail!(
            "{file} has p = {}, q = {} but {valfile} has p = {}, q = {}",
            train.n_states,
            train.n_inputs,
            validation.n_states(),
            validation.n_inputs()
        );
    }
    if (dt - validation.dt()).abs() > 1e-9 * dt {
        bail!(
            "{file} has dt = {dt} but {valfile} has dt = {}",
            validation.dt()
        );
    }
    if validation.horizon() > train.horizon {
        bail!(
            "{valfile} has trajectories of {} steps, longer than the {} steps of {file} (the model covers only the training horizon)",
            validation.horizon(),
            train.horizon
        );
    }
    Ok(())
}

/// What every `identify` run checks of its settings: the hyperparameters with `--lambda`
/// folded in, the grid (an empty object when none is given) and whether λ is `auto`.
struct Settings {
    params: Value,
    grid: Value,
    auto: bool,
}

fn checked_settings(args: &Args, method: &dyn AnyMethod, context: &str) -> CliResult<Settings> {
    let defaults = method.default_params();
    let mut params = settings::hyperparameters(context, &args.set, &defaults)?;
    let auto = args.lambda == Some(LambdaArg::Auto);
    if auto && args.method != "cosmic" {
        bail!("{context}: --lambda auto (the L-curve) applies to cosmic only");
    }
    if auto && args.tune.is_some() {
        bail!("{context}: --lambda auto and --tune exclude each other (the L-curve needs no validation data)");
    }
    if let Some(LambdaArg::Value(lambda)) = args.lambda {
        if defaults.get("lambda").is_none() {
            bail!("{context}: --lambda does not apply to {}", args.method);
        }
        if args.tune.is_some() {
            bail!(
                "{context}: --lambda and --tune exclude each other (--grid sets the tuned values)"
            );
        }
        if params.get("lambda").is_some() {
            bail!("{context}: give λ once, as --lambda or --set lambda");
        }
        if !lambda.is_finite() {
            bail!("{context}: invalid parameter `lambda`: must be finite and > 0, got {lambda}");
        }
        params["lambda"] = json_number(lambda);
    }
    if args.grid.is_some() && args.tune.is_none() && !auto {
        bail!("{context}: --grid needs --tune VALFILE (or --lambda auto)");
    }
    let grid = match &args.grid {
        Some(text) => settings::grid(text, &method.default_grid()).context(context)?,
        None => Value::Object(Map::new()),
    };
    Ok(Settings { params, grid, auto })
}

/// The training data: read into memory, or, for a plain COSMIC fit of an archive whose samples
/// lie aligned in the file, borrowed from the mapped file where they lie.
enum Training<'a> {
    Read(Dataset),
    Mapped { view: DatasetView<'a>, free: usize },
}

impl Training<'_> {
    fn shape(&self) -> DataShape {
        match self {
            Training::Read(data) => DataShape::of(data),
            Training::Mapped { view, .. } => DataShape::of_view(view),
        }
    }

    fn len(&self) -> usize {
        self.shape().trajectories
    }

    fn describe(&self) -> String {
        match self {
            Training::Read(data) => describe_dataset(data),
            Training::Mapped { view, free } => describe_runs(view, *free),
        }
    }
}

pub fn run(args: Args) -> CliResult<()> {
    io::check_model_path(&args.out)?;
    let sources = io::dataset_sources(&args.data)?;
    let mut inputs: Vec<&std::path::Path> = sources.iter().map(PathBuf::as_path).collect();
    inputs.extend(args.tune.as_deref());
    io::check_not_an_input(&args.out, &inputs)?;
    let context = format!("identify --method {}", args.method);
    if sources.len() > 1 || args.data[0].is_dir() || sources[0] != args.data[0] {
        return streamed::run(&args, &sources, &context);
    }
    let data_path = &sources[0];
    if args.uncertainty && args.method != "cosmic" {
        bail!("{context}: --uncertainty applies to cosmic only");
    }
    let registry = Registry::builtin();
    let method = registry.get(&args.method).context(&context)?;
    let settings = checked_settings(&args, method, &context)?;
    let file = data_path.display().to_string();
    let plain_cosmic = args.method == "cosmic"
        && args.tune.is_none()
        && !settings.auto
        && !args.uncertainty
        && args.trajectories.is_none();
    let mapped = plain_cosmic.then(|| io::map_dataset(data_path)).flatten();
    let data = match &mapped {
        Some(mapped) => Training::Mapped {
            view: mapped.view().context(&file)?,
            free: mapped.free_runs(),
        },
        None => Training::Read(select(
            io::read_dataset(data_path)?,
            args.trajectories,
            &file,
        )?),
    };
    let fit_context = format!("{context} on {file}");
    let shape = data.shape();
    let tuned_grid = args.tune.as_ref().map(|_| &settings.grid);
    let need = method
        .working_bytes(&settings.params, tuned_grid, shape)
        .context(&fit_context)?;
    limits::check(
        &format!(
            "{fit_context} (N = {} steps, p = {}, q = {}{})",
            shape.horizon,
            shape.n_states,
            shape.n_inputs,
            if tuned_grid.is_some() { ", tuning" } else { "" }
        ),
        need,
    )?;
    let started = Instant::now();
    let (fit, extras) = match &data {
        Training::Mapped { view, .. } => {
            let fit = fit_view(&settings.params, view).context(&fit_context)?;
            (fit, Extras::default())
        }
        Training::Read(data) => fit_read(&args, method, &settings, data, &file, &fit_context)?,
    };
    let Extras {
        tuning,
        l_curve,
        uncertainty,
    } = extras;
    let seconds = started.elapsed().as_secs_f64();
    match &uncertainty {
        Some(u) => io::write_model_with_uncertainty(&args.out, &fit.model, u)?,
        None => io::write_model(&args.out, &fit.model)?,
    }
    for warning in warnings(&fit) {
        eprintln!("warning: {warning}");
    }
    if args.json {
        let mut summary = summary_json(&args, &file, data.len(), &fit, seconds, tuning.as_ref());
        if let Some(u) = &uncertainty {
            summary["uncertainty"] = uncertainty_json(u);
        }
        if let Some(curve) = &l_curve {
            summary["l_curve"] = serde_json::to_value(curve).unwrap_or(Value::Null);
        }
        print_json(&summary);
        return Ok(());
    }
    say!("data:  {file} ({})", data.describe());
    if let Some(curve) = &l_curve {
        print_l_curve(curve);
    }
    let chosen = match &tuning {
        Some(t) => {
            print_tuning(t);
            fit.description.clone()
        }
        None if l_curve.is_some() => fit.description.clone(),
        None => given(&settings.params),
    };
    say!(
        "fit:   {} ({chosen}) in {:.3} ms",
        args.method,
        seconds * 1e3
    );
    if let Some(u) = &uncertainty {
        say!(
            "uncertainty: noise covariance diagonal {} ({}), a_std and b_std written",
            u.noise_covariance()
                .diagonal()
                .iter()
                .map(|v| format!("{v:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            match u.degrees_of_freedom() {
                Some(dof) => format!("{dof:.1} degrees of freedom"),
                None => "given".to_string(),
            }
        );
    }
    say!(
        "wrote {}: {}",
        args.out.display(),
        describe_model(&fit.model)
    );
    Ok(())
}

/// What a fit reports besides its model: the tuning run, the L-curve and the uncertainty,
/// where asked for.
#[derive(Default)]
struct Extras {
    tuning: Option<Tuning>,
    l_curve: Option<LCurve>,
    uncertainty: Option<CosmicUncertainty>,
}

/// The fit `args` ask for, of data read into memory.
fn fit_read(
    args: &Args,
    method: &dyn AnyMethod,
    settings: &Settings,
    data: &Dataset,
    file: &str,
    fit_context: &str,
) -> CliResult<(FitSummary, Extras)> {
    let Settings { params, grid, auto } = settings;
    let mode = args.covariance_mode.unwrap_or_default();
    let (mut l_curve, mut uncertainty) = (None, None);
    let (fit, tuning) = match &args.tune {
        None if *auto => {
            let grid: CosmicGrid = match args.grid {
                Some(_) => serde_json::from_value(grid.clone())
                    .map_err(|e| ltvkit::Error::param("--grid", e.to_string()))
                    .context(fit_context)?,
                None => CosmicGrid {
                    lambda: L_CURVE_GRID,
                },
            };
            let (fit, curve) = Cosmic::fit_l_curve(data, &grid.lambda).context(fit_context)?;
            let chosen = CosmicParams {
                lambda: Lambda::Scalar(curve.corner_lambda()),
            };
            l_curve = Some(curve);
            (FitSummary::of::<Cosmic>(&chosen, fit), None)
        }
        None if args.uncertainty => {
            let (fit, u) = fit_with_uncertainty(params, data, mode).context(fit_context)?;
            uncertainty = Some(u);
            (fit, None)
        }
        None => (method.fit(params, data).context(fit_context)?, None),
        Some(valpath) => {
            let validation = io::read_dataset(valpath)?;
            let valfile = valpath.display().to_string();
            check_validation(DataShape::of(data), data.dt(), &validation, file, &valfile)?;
            let tuned = method
                .tune(params, grid, data, &validation)
                .context(fit_context)?;
            let TuneSummary {
                points,
                best,
                fit,
                edge,
            } = tuned;
            if let Some(edge) = &edge {
                eprintln!("warning: {fit_context}: {edge}; widen the grid with --grid");
            }
            let tuning = Tuning {
                validation: valfile,
                points,
                best,
                edge,
            };
            (fit, Some(tuning))
        }
    };
    if args.uncertainty && uncertainty.is_none() {
        // A tuned or L-curve fit: the uncertainty at its chosen λ (bitwise the same model).
        let (_, u) = fit_with_uncertainty(&fit.params, data, mode).context(fit_context)?;
        uncertainty = Some(u);
    }
    Ok((
        fit,
        Extras {
            tuning,
            l_curve,
            uncertainty,
        },
    ))
}

/// The plain COSMIC fit of borrowed data, as the registry's fit would give it.
fn fit_view(params: &Value, data: &DatasetView) -> ltvkit::Result<FitSummary> {
    let cosmic = params_from_json::<Cosmic>(params)?;
    let fit = cosmic.check()?.fit_view(data)?;
    Ok(FitSummary::of::<Cosmic>(&cosmic, fit))
}

/// The COSMIC fit with hyperparameters `params` (JSON, defaults filled in) and its posterior
/// uncertainty.
fn fit_with_uncertainty(
    params: &Value,
    data: &Dataset,
    mode: CovarianceMode,
) -> ltvkit::Result<(FitSummary, CosmicUncertainty)> {
    let params: CosmicParams = serde_json::from_value(params.clone())
        .map_err(|e| ltvkit::Error::param("cosmic hyperparameters", e.to_string()))?;
    let (fit, uncertainty) = params
        .check()?
        .fit_with_uncertainty(data, &Noise::Estimated(mode))?;
    Ok((FitSummary::of::<Cosmic>(&params, fit), uncertainty))
}

fn uncertainty_json(u: &CosmicUncertainty) -> Value {
    let sigma = u.noise_covariance();
    let rows: Vec<Vec<f64>> = sigma
        .row_iter()
        .map(|r| r.iter().copied().collect())
        .collect();
    json!({
        "noise_covariance": rows,
        "noise_variance": u.noise_variance(),
        "degrees_of_freedom": u.degrees_of_freedom(),
    })
}

/// The hyperparameters given on the command line as `k=v`, or `defaults`.
fn given(params: &Value) -> String {
    match params {
        Value::Object(m) if !m.is_empty() => m
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(", "),
        _ => "defaults".to_string(),
    }
}

/// The diagnostics' `warnings`, if the method reports any.
fn warnings(fit: &FitSummary) -> Vec<String> {
    match fit.diagnostics.get("warnings") {
        Some(Value::Array(items)) => items
            .iter()
            .filter_map(|w| w.as_str().map(str::to_string))
            .collect(),
        _ => Vec::new(),
    }
}

fn print_l_curve(curve: &LCurve) {
    say!("L-curve over lambda:");
    say!(
        "  {:>8}  {:>12}  {:>12}  curvature",
        "lambda",
        "fidelity",
        "variation"
    );
    for j in 0..curve.lambda.len() {
        let mark = if j == curve.corner { "*" } else { " " };
        say!(
            "{mark} {:>8.1e}  {:>12.6e}  {:>12.6e}  {:.3}",
            curve.lambda[j],
            curve.fidelity[j],
            curve.variation[j],
            curve.curvature[j]
        );
    }
}

fn print_tuning(t: &Tuning) {
    say!("tuning on {}:", t.validation);
    say!("  {:>16}  validation loss", "hyperparameters");
    for (i, point) in t.points.iter().enumerate() {
        let mark = if i == t.best { "*" } else { " " };
        let loss = match (&point.error, point.loss) {
            (Some(e), _) => format!("failed: {e}"),
            (None, l) if l.is_finite() => format!("{l:.6e}"),
            (None, _) => "diverged".to_string(),
        };
        say!("{mark} {:>16}  {loss}", point.description);
    }
}

fn summary_json(
    args: &Args,
    file: &str,
    trajectories: usize,
    fit: &FitSummary,
    seconds: f64,
    tuning: Option<&Tuning>,
) -> Value {
    let mut summary = json!({
        "method": args.method,
        "hyperparameters": fit.params,
        "description": fit.description,
        "diagnostics": fit.diagnostics,
        "fit_seconds": seconds,
        "data": file,
        "trajectories": trajectories,
        "out": args.out.display().to_string(),
        "horizon": fit.model.horizon(),
        "n_states": fit.model.n_states(),
        "n_inputs": fit.model.n_inputs(),
        "dt": fit.model.dt(),
    });
    if let Some(t) = tuning {
        let grid: Vec<Value> = t
            .points
            .iter()
            .map(|p| {
                json!({
                    "hyperparameters": p.params,
                    "description": p.description,
                    "loss": json_number(p.loss),
                    "error": p.error.as_ref().map(|e| e.to_string()),
                })
            })
            .collect();
        summary["tuning"] = json!({
            "validation": t.validation,
            "grid": grid,
            "best": t.best,
            "validation_loss": json_number(t.points[t.best].loss),
            "grid_edge": t.edge,
        });
    }
    summary
}
