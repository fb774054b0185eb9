//! `ltvkit identify`: fit one model from dataset files, with fixed hyperparameters, tuned on a
//! validation file, or at the corner of the L-curve. Every method goes through the library's
//! registry: its hyperparameters are the JSON of `--set` and `--lambda`, its grid the JSON of
//! `--grid`, and tuning is the same code the paper's study runs. Nothing here names a method:
//! what a method does not do (fit streamed statistics, an L-curve, an uncertainty) is the
//! registry's error.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::{json, Map, Value};

use crate::error::{CliResult, Context};
use ltvkit::data::DatasetView;
use ltvkit::identify::{
    AnyMethod, CosmicUncertainty, CovarianceMode, DataShape, FitSummary, LCurve, LCurveSummary,
    Noise, Registry, Training, TuneSummary, TunedPoint,
};
use ltvkit::Dataset;
use ltvkit_io as io;
use ltvkit_io::limits;
use ltvkit_io::npz::MappedDataset;
use ltvkit_io::streamed::{statistics_of, Streamed};

use super::settings;
use super::{describe_model, describe_runs, json_number, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The identification method.
    #[arg(long, value_parser = methods())]
    method: String,
    /// Training dataset (.npz, .csv or .parquet); for tvera / tvokid an ensemble with its `free` flags.
    /// Several files, a directory (its .npz, .csv and .parquet files) or a quoted glob (`'shards/*.npz'`)
    /// are streamed, one file at a time, into the per-step statistics (for the methods that fit
    /// from them, cosmic and lti): memory holds one file and the statistics, whatever the total.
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
    /// Also the posterior standard deviation of every entry of A(k) and B(k) (cosmic), written
    /// beside the model as `a_std`, `b_std` (and the noise covariance as `noise_cov`), with the
    /// noise covariance estimated from the one-step residuals.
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

/// The registry's methods as the values of `--method`, each with its summary for `--help`.
fn methods() -> clap::builder::PossibleValuesParser {
    let registry = Registry::builtin();
    let values: Vec<clap::builder::PossibleValue> = registry
        .methods()
        .map(|m| clap::builder::PossibleValue::new(m.name()).help(m.summary()))
        .collect();
    clap::builder::PossibleValuesParser::new(values)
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
    /// The chosen values on an edge of the grid, in words.
    edge: Option<String>,
    best: usize,
}

/// The validation data must describe the same system as the training data.
/// `train` is the training data's shape and `dt` its sample time.
fn check_validation(
    train: DataShape,
    dt: f64,
    validation: &DatasetView,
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
/// folded in, the grid (if `--grid` is given) and whether λ is `auto`.
struct Settings {
    params: Value,
    grid: Option<Value>,
    auto: bool,
}

fn checked_settings(args: &Args, method: &dyn AnyMethod, context: &str) -> CliResult<Settings> {
    let defaults = method.default_params();
    let mut params = settings::hyperparameters(context, &args.set, &defaults)?;
    let auto = args.lambda == Some(LambdaArg::Auto);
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
        Some(text) => Some(settings::grid(text, &method.default_grid()).context(context)?),
        None => None,
    };
    Ok(Settings { params, grid, auto })
}

/// The training data: one file's runs (borrowed from the mapped file where they lie, else
/// read), or the per-step statistics of several files.
enum Source {
    Read(Dataset),
    Mapped(MappedDataset),
    Streamed(Streamed),
}

/// The training data as the methods take it, with what the summary says of it.
struct TrainingData<'a> {
    held: Held<'a>,
    shape: DataShape,
    /// One line for the human output.
    description: String,
}

/// The runs, or the statistics of streamed files.
enum Held<'a> {
    Runs(DatasetView<'a>),
    Statistics(&'a Streamed),
}

impl TrainingData<'_> {
    fn training(&self) -> Training<'_> {
        match &self.held {
            Held::Runs(data) => Training::Data(data),
            Held::Statistics(s) => Training::Statistics {
                stats: &s.stats,
                dt: s.dt,
            },
        }
    }

    /// The runs, unless the files were streamed.
    fn runs(&self) -> Option<&DatasetView<'_>> {
        match &self.held {
            Held::Runs(data) => Some(data),
            Held::Statistics(_) => None,
        }
    }

    fn dt(&self) -> f64 {
        self.training().dt()
    }
}

fn load(
    args: &Args,
    sources: &[PathBuf],
    method: &dyn AnyMethod,
    context: &str,
) -> CliResult<Source> {
    let streamed = sources.len() > 1 || args.data[0].is_dir() || sources[0] != args.data[0];
    if !streamed {
        let path = &sources[0];
        return Ok(match io::map_dataset(path) {
            Some(mapped) => Source::Mapped(mapped),
            None => Source::Read(io::read_dataset(path)?),
        });
    }
    if !method.fits_statistics() {
        bail!("{context}: several data files are streamed into per-step statistics, which {} does not fit from; give one file", args.method);
    }
    if args.uncertainty {
        bail!("{context}: --uncertainty needs the residuals of one data file, not several streamed ones");
    }
    if args.trajectories.is_some() {
        bail!("{context}: --trajectories selects from one data file, not several streamed ones");
    }
    Ok(Source::Streamed(statistics_of(sources)?))
}

fn training_data<'a>(source: &'a Source, args: &Args, file: &str) -> CliResult<TrainingData<'a>> {
    let view = match source {
        Source::Read(data) => data.view(),
        Source::Mapped(mapped) => mapped.view().context(file)?,
        Source::Streamed(s) => {
            let shape = DataShape {
                n_states: s.stats.n_states(),
                n_inputs: s.stats.n_inputs(),
                horizon: s.stats.horizon(),
                trajectories: s.trajectories,
            };
            let description = format!(
                "streamed ({} trajectories, N = {} steps, p = {}, q = {}, dt = {})",
                s.trajectories,
                s.stats.horizon(),
                s.stats.n_states(),
                s.stats.n_inputs(),
                s.dt
            );
            return Ok(TrainingData {
                held: Held::Statistics(s),
                shape,
                description,
            });
        }
    };
    let view = match args.trajectories {
        None => view,
        Some(0) => bail!("--trajectories must be >= 1"),
        Some(l) if l > view.len() => {
            bail!(
                "--trajectories {l}: {file} holds only {} trajectories",
                view.len()
            )
        }
        Some(l) => view.take(l).context(file)?,
    };
    let free = view.free().count();
    Ok(TrainingData {
        shape: DataShape::of(&view),
        description: describe_runs(&view, free),
        held: Held::Runs(view),
    })
}

pub fn run(args: Args) -> CliResult<()> {
    io::check_model_path(&args.out)?;
    let sources = io::dataset_sources(&args.data)?;
    let mut inputs: Vec<&Path> = sources.iter().map(PathBuf::as_path).collect();
    inputs.extend(args.tune.as_deref());
    io::check_not_an_input(&args.out, &inputs)?;
    let context = format!("identify --method {}", args.method);
    let registry = Registry::builtin();
    let method = registry.get(&args.method).context(&context)?;
    let settings = checked_settings(&args, method, &context)?;
    let file = match sources.as_slice() {
        [one] => one.display().to_string(),
        many => format!("{} files", many.len()),
    };
    let source = load(&args, &sources, method, &context)?;
    let training = training_data(&source, &args, &file)?;
    let fit_context = format!("{context} on {file}");
    let shape = training.shape;
    let tuned_grid = args.tune.as_ref().and(settings.grid.as_ref());
    let need = method
        .working_bytes(&settings.params, tuned_grid, shape)
        .context(&fit_context)?;
    limits::check(
        &format!(
            "{fit_context} (N = {} steps, p = {}, q = {}{})",
            shape.horizon,
            shape.n_states,
            shape.n_inputs,
            if args.tune.is_some() { ", tuning" } else { "" }
        ),
        need,
    )?;
    let started = Instant::now();
    let Outcome {
        fit,
        tuning,
        l_curve,
        uncertainty,
    } = fit(&args, method, &settings, &training, &file, &fit_context)?;
    let seconds = started.elapsed().as_secs_f64();
    match &uncertainty {
        Some(u) => io::write_model_with_uncertainty(&args.out, &fit.model, u)?,
        None => io::write_model(&args.out, &fit.model)?,
    }
    for warning in warnings(&fit) {
        eprintln!("warning: {warning}");
    }
    if args.json {
        let mut summary = summary_json(
            &args,
            &file,
            shape.trajectories,
            &fit,
            seconds,
            tuning.as_ref(),
        );
        if sources.len() > 1 {
            summary["files"] = Value::from(
                sources
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>(),
            );
        }
        if let Some(u) = &uncertainty {
            summary["uncertainty"] = uncertainty_json(u);
        }
        if let Some(curve) = &l_curve {
            summary["l_curve"] = serde_json::to_value(curve).unwrap_or(Value::Null);
        }
        print_json(&summary);
        return Ok(());
    }
    say!("data:  {file} ({})", training.description);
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

/// The fit and what was asked for beside it: the tuning run, the L-curve, the uncertainty.
struct Outcome {
    fit: FitSummary,
    tuning: Option<Tuning>,
    l_curve: Option<LCurve>,
    uncertainty: Option<CosmicUncertainty>,
}

/// The fit `args` ask for.
fn fit(
    args: &Args,
    method: &dyn AnyMethod,
    settings: &Settings,
    training: &TrainingData,
    file: &str,
    fit_context: &str,
) -> CliResult<Outcome> {
    let Settings { params, grid, auto } = settings;
    let noise = Noise::Estimated(args.covariance_mode.unwrap_or_default());
    let (mut tuning, mut l_curve, mut uncertainty) = (None, None, None);
    let fit = match (&args.tune, *auto, training.runs()) {
        (None, true, _) => {
            let LCurveSummary { fit, curve } = method
                .fit_l_curve(params, grid.as_ref(), training.training())
                .context(fit_context)?;
            l_curve = Some(curve);
            fit
        }
        (None, false, Some(data)) if args.uncertainty => {
            let (fit, u) = method
                .fit_with_uncertainty(params, data, &noise)
                .context(fit_context)?;
            uncertainty = Some(u);
            fit
        }
        (None, false, _) => method
            .fit(params, training.training())
            .context(fit_context)?,
        (Some(valpath), _, _) => {
            let read = io::read_dataset(valpath)?;
            let validation = read.view();
            let valfile = valpath.display().to_string();
            check_validation(training.shape, training.dt(), &validation, file, &valfile)?;
            let grid = grid.clone().unwrap_or_else(|| Value::Object(Map::new()));
            let TuneSummary {
                points,
                best,
                fit,
                edges,
            } = method
                .tune(params, &grid, training.training(), &validation)
                .context(fit_context)?;
            let edge = (!edges.is_empty()).then(|| {
                edges
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; ")
            });
            if let Some(edge) = &edge {
                eprintln!("warning: {fit_context}: {edge}; widen the grid with --grid");
            }
            tuning = Some(Tuning {
                validation: valfile,
                points,
                best,
                edge,
            });
            fit
        }
    };
    if let (true, None, Some(data)) = (args.uncertainty, &uncertainty, training.runs()) {
        // A tuned or L-curve fit: the uncertainty at its chosen hyperparameters (bitwise the
        // same model).
        let (_, u) = method
            .fit_with_uncertainty(&fit.params, data, &noise)
            .context(fit_context)?;
        uncertainty = Some(u);
    }
    Ok(Outcome {
        fit,
        tuning,
        l_curve,
        uncertainty,
    })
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
