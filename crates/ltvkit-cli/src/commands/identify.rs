//! `ltvkit identify`: fit one model from a dataset file, with fixed hyperparameters or tuned on
//! a validation file.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::{json, Map, Value};

use ltvkit::config::LogGrid;
use ltvkit::identify::cosmic::{CosmicParams, CosmicStats, Lambda};
use ltvkit::identify::lti::LtiParams;
use ltvkit::tune::{tune, TuneResult};
use ltvkit::{Dataset, Identifier, LtvModel, Method};
use ltvkit_cli::error::{CliError, CliResult, Context};
use ltvkit_cli::{bail, config_file, io};

use super::settings::Settings;
use super::{describe_dataset, describe_model, json_number, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// cosmic, tv, tvera, tvokid or lti.
    #[arg(long)]
    method: Method,
    /// Training dataset (.npz or .csv); for tvera / tvokid an ensemble with its `free` flags.
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
    /// Regularization weight λ (cosmic, tv).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    lambda: Option<f64>,
    /// Tune the hyperparameter on this validation dataset (smallest mean prediction loss).
    #[arg(long, value_name = "VALFILE")]
    tune: Option<PathBuf>,
    /// Tuning grid: `a:b:n` = n values of λ log-spaced from 10^a to 10^b
    /// [default: the configuration's, e.g. -6:6:25 for cosmic].
    #[arg(long, value_name = "a:b:n", allow_hyphen_values = true)]
    grid: Option<String>,
    /// Method hyperparameters, `key=value` (repeatable or comma-separated), e.g. `--set ridge=1e-9`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Use only the first L trajectories of the data (e.g. 1 for a single-trajectory fit).
    #[arg(long, value_name = "L")]
    trajectories: Option<usize>,
    /// TOML configuration merged over the defaults (its `[tuning]` grids).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output model (.npz).
    #[arg(long, value_name = "MODEL.npz")]
    out: PathBuf,
    /// Print the fit summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// The tuning record: every grid point's validation loss and the chosen one.
struct Tuning {
    validation: String,
    key: &'static str,
    values: Vec<Value>,
    labels: Vec<String>,
    losses: Vec<f64>,
    errors: Vec<Option<String>>,
    best: usize,
}

impl Tuning {
    fn new<P>(
        validation: String,
        key: &'static str,
        result: &TuneResult<P>,
        to_json: impl Fn(&P) -> Value,
        label: impl Fn(&P) -> String,
    ) -> Tuning {
        Tuning {
            validation,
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
}

/// A fitted model with what produced it.
struct Outcome {
    model: LtvModel,
    hyperparameters: Map<String, Value>,
    description: String,
    seconds: f64,
    tuning: Option<Tuning>,
}

/// λ from `--lambda` or `--set lambda` (not both), for the methods that have one.
fn lambda_of(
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

/// A validated identifier with fixed hyperparameters.
fn build(
    method: Method,
    lambda: Option<f64>,
    settings: &mut Settings,
    context: &str,
) -> CliResult<(Box<dyn Identifier>, Map<String, Value>)> {
    let mut hyper = Map::new();
    let identifier: Box<dyn Identifier> = match method {
        Method::Cosmic => {
            let Some(lambda) = lambda else {
                bail!(
                    "{context}: needs --lambda X (the smoothness weight λ > 0) or --tune VALFILE"
                );
            };
            hyper.insert("lambda".into(), json_number(lambda));
            Box::new(CosmicParams { lambda }.check().context(context)?)
        }
        Method::Lti => {
            let ridge = settings
                .take::<f64>("ridge", "a number >= 0")?
                .unwrap_or(LtiParams::default().ridge);
            hyper.insert("ridge".into(), json_number(ridge));
            Box::new(LtiParams { ridge }.check().context(context)?)
        }
        Method::Tv | Method::Tvera | Method::Tvokid => {
            bail!("{context}: this method is not part of this build yet")
        }
    };
    Ok((identifier, hyper))
}

/// Parses `a:b:n` into a log grid.
fn parse_log_grid(text: &str) -> CliResult<LogGrid> {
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
    if grid.points == 0 || !grid.start.is_finite() || !grid.stop.is_finite() {
        return Err(bad());
    }
    Ok(grid)
}

fn tuned(
    args: &Args,
    settings: &mut Settings,
    config: &ltvkit::Config,
    data: &Dataset,
    validation: &Dataset,
    context: &str,
) -> CliResult<Outcome> {
    let valfile = args
        .tune
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    if lambda_of(args.method, args.lambda, settings, context)?.is_some() {
        bail!("{context}: --lambda and --tune exclude each other (--grid sets the tuned values)");
    }
    match args.method {
        Method::Cosmic => {
            let grid = match &args.grid {
                Some(text) => parse_log_grid(text)?,
                None => config.tuning.cosmic_lambda,
            }
            .values();
            settings.finish()?;
            let start = Instant::now();
            // The statistics are accumulated once; every λ is a solve on them.
            let stats = CosmicStats::from_dataset(data).context(context)?;
            let result = tune(
                &grid,
                |&lambda| stats.solve(&Lambda::Scalar(lambda), data.dt),
                validation,
            )
            .context(context)?;
            let seconds = start.elapsed().as_secs_f64();
            let mut hyper = Map::new();
            hyper.insert("lambda".into(), json_number(result.params));
            Ok(Outcome {
                description: format!("lambda={:e}", result.params),
                tuning: Some(Tuning::new(
                    valfile,
                    "lambda",
                    &result,
                    |&l| json_number(l),
                    |l| format!("{l:.3e}"),
                )),
                model: result.model,
                hyperparameters: hyper,
                seconds,
            })
        }
        Method::Lti => bail!("{context}: lti has no hyperparameter to tune"),
        Method::Tv | Method::Tvera | Method::Tvokid => {
            bail!("{context}: this method is not part of this build yet")
        }
    }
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
fn check_validation(
    data: &Dataset,
    validation: &Dataset,
    file: &str,
    valfile: &str,
) -> CliResult<()> {
    if (data.n_states(), data.n_inputs()) != (validation.n_states(), validation.n_inputs()) {
        bail!(
            "{file} has p = {}, q = {} but {valfile} has p = {}, q = {}",
            data.n_states(),
            data.n_inputs(),
            validation.n_states(),
            validation.n_inputs()
        );
    }
    if (data.dt - validation.dt).abs() > 1e-9 * data.dt {
        bail!(
            "{file} has dt = {} but {valfile} has dt = {}",
            data.dt,
            validation.dt
        );
    }
    if validation.horizon() > data.horizon() {
        bail!(
            "{valfile} has trajectories of {} steps, longer than the {} steps of {file} (the model covers only the training horizon)",
            validation.horizon(),
            data.horizon()
        );
    }
    Ok(())
}

pub fn run(args: Args) -> CliResult<()> {
    io::check_model_path(&args.out)?;
    let context = format!("identify --method {}", args.method);
    let mut settings = Settings::parse(&context, &args.set)?;
    if args.grid.is_some() && args.tune.is_none() {
        bail!("{context}: --grid needs --tune VALFILE");
    }
    let config = config_file::load_or_default(args.config.as_deref())?;
    let file = args.data.display().to_string();
    let outcome = match &args.tune {
        None => {
            let lambda = lambda_of(args.method, args.lambda, &mut settings, &context)?;
            let (identifier, hyperparameters) =
                build(args.method, lambda, &mut settings, &context)?;
            settings.finish()?;
            let data = select(io::read_dataset(&args.data)?, args.trajectories, &file)?;
            let start = Instant::now();
            let model = identifier
                .fit(&data)
                .context(format!("{context} on {file}"))?;
            (
                data,
                Outcome {
                    model,
                    hyperparameters,
                    description: identifier.hyperparameters(),
                    seconds: start.elapsed().as_secs_f64(),
                    tuning: None,
                },
            )
        }
        Some(valpath) => {
            let data = select(io::read_dataset(&args.data)?, args.trajectories, &file)?;
            let validation = io::read_dataset(valpath)?;
            let valfile = valpath.display().to_string();
            check_validation(&data, &validation, &file, &valfile)?;
            let context = format!("{context} on {file}");
            let outcome = tuned(&args, &mut settings, &config, &data, &validation, &context)?;
            (data, outcome)
        }
    };
    let (data, outcome) = outcome;
    io::write_model(&args.out, &outcome.model)?;
    if args.json {
        let mut summary = json!({
            "method": args.method.name(),
            "hyperparameters": Value::Object(outcome.hyperparameters),
            "fit_seconds": outcome.seconds,
            "data": file,
            "trajectories": data.len(),
            "out": args.out.display().to_string(),
            "horizon": outcome.model.horizon(),
            "n_states": outcome.model.n_states(),
            "n_inputs": outcome.model.n_inputs(),
            "dt": outcome.model.dt(),
        });
        if let Some(t) = &outcome.tuning {
            let grid: Vec<Value> = (0..t.values.len())
                .map(|i| {
                    json!({
                        t.key: t.values[i].clone(),
                        "loss": json_number(t.losses[i]),
                        "error": t.errors[i],
                    })
                })
                .collect();
            summary["tuning"] = json!({
                "validation": t.validation,
                "parameter": t.key,
                "grid": grid,
                "chosen": t.values[t.best].clone(),
                "validation_loss": json_number(t.losses[t.best]),
            });
        }
        print_json(&summary);
        return Ok(());
    }
    println!("data:  {file} ({})", describe_dataset(&data));
    if let Some(t) = &outcome.tuning {
        println!("tuning {} on {}:", t.key, t.validation);
        println!("  {:>12}  validation loss", t.key);
        for i in 0..t.values.len() {
            let mark = if i == t.best { "*" } else { " " };
            let loss = match (&t.errors[i], t.losses[i]) {
                (Some(e), _) => format!("failed: {e}"),
                (None, l) if l.is_finite() => format!("{l:.6e}"),
                (None, _) => "diverged".to_string(),
            };
            println!("{mark} {:>12}  {loss}", t.labels[i]);
        }
    }
    println!(
        "fit:   {} ({}) in {:.3} ms",
        args.method,
        outcome.description,
        outcome.seconds * 1e3
    );
    println!(
        "wrote {}: {}",
        args.out.display(),
        describe_model(&outcome.model)
    );
    Ok(())
}
