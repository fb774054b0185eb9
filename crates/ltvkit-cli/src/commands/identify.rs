//! `ltvkit identify`: fit one model from a dataset file, with fixed hyperparameters or tuned on
//! a validation file.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::{json, Map, Value};

use ltvkit::{Dataset, LtvModel, Method};
use ltvkit_cli::error::{CliResult, Context};
use ltvkit_cli::say;
use ltvkit_cli::{bail, config_file, io};

use super::methods::{self, Tuning};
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
    /// Tune the main hyperparameter on this validation dataset (smallest mean prediction loss):
    /// λ for cosmic and tv, p = q for tvera, the observer order for tvokid.
    #[arg(long, value_name = "VALFILE")]
    tune: Option<PathBuf>,
    /// Tuning grid: `a:b:n` (n values of λ log-spaced from 10^a to 10^b) for cosmic and tv, a
    /// list `4,6,8` for tvera and tvokid [default: the configuration's `[tuning]` grids].
    #[arg(long, value_name = "GRID", allow_hyphen_values = true)]
    grid: Option<String>,
    /// Method hyperparameters, `key=value` (repeatable or comma-separated), e.g.
    /// `--set p=10,q=10,o=10` (tvera, tvokid), `--set order=second,refit=true` (tv),
    /// `--set ridge=1e-9` (lti).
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

/// A fitted model with what produced it.
struct Outcome {
    model: LtvModel,
    hyperparameters: Map<String, Value>,
    description: String,
    seconds: f64,
    tuning: Option<Tuning>,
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
    if (data.dt() - validation.dt()).abs() > 1e-9 * data.dt() {
        bail!(
            "{file} has dt = {} but {valfile} has dt = {}",
            data.dt(),
            validation.dt()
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
    let mut inputs = vec![args.data.as_path()];
    inputs.extend(args.tune.as_deref());
    io::check_not_an_input(&args.out, &inputs)?;
    let context = format!("identify --method {}", args.method);
    let mut settings = Settings::parse(&context, &args.set)?;
    if args.grid.is_some() && args.tune.is_none() {
        bail!("{context}: --grid needs --tune VALFILE");
    }
    let lambda = methods::lambda_of(args.method, args.lambda, &mut settings, &context)?;
    let config = config_file::load_or_default(args.config.as_deref())?;
    let file = args.data.display().to_string();
    let (data, outcome) = match &args.tune {
        None => {
            let fixed = methods::fixed(args.method, lambda, &mut settings, &context)?;
            let data = select(io::read_dataset(&args.data)?, args.trajectories, &file)?;
            let start = Instant::now();
            let model = fixed
                .identifier
                .fit(&data)
                .context(format!("{context} on {file}"))?;
            let outcome = Outcome {
                model,
                hyperparameters: fixed.hyperparameters,
                description: fixed.identifier.hyperparameters(),
                seconds: start.elapsed().as_secs_f64(),
                tuning: None,
            };
            (data, outcome)
        }
        Some(valpath) => {
            if lambda.is_some() {
                bail!("{context}: --lambda and --tune exclude each other (--grid sets the tuned values)");
            }
            let data = select(io::read_dataset(&args.data)?, args.trajectories, &file)?;
            let validation = io::read_dataset(valpath)?;
            let valfile = valpath.display().to_string();
            check_validation(&data, &validation, &file, &valfile)?;
            let tuned = methods::tuned(
                args.method,
                args.grid.as_deref(),
                &mut settings,
                &config,
                &data,
                &validation,
                &valfile,
                &format!("{context} on {file}"),
            )?;
            let outcome = Outcome {
                model: tuned.model,
                hyperparameters: tuned.hyperparameters,
                description: tuned.description,
                seconds: tuned.seconds,
                tuning: Some(tuned.tuning),
            };
            (data, outcome)
        }
    };
    io::write_model(&args.out, &outcome.model)?;
    if args.json {
        print_json(&summary_json(&args, &file, &data, outcome));
        return Ok(());
    }
    say!("data:  {file} ({})", describe_dataset(&data));
    if let Some(t) = &outcome.tuning {
        say!("tuning {} on {}:", t.key, t.validation);
        say!("  {:>14}  validation loss", t.key);
        for i in 0..t.values.len() {
            let mark = if i == t.best { "*" } else { " " };
            let loss = match (&t.errors[i], t.losses[i]) {
                (Some(e), _) => format!("failed: {e}"),
                (None, l) if l.is_finite() => format!("{l:.6e}"),
                (None, _) => "diverged".to_string(),
            };
            say!("{mark} {:>14}  {loss}", t.labels[i]);
        }
    }
    say!(
        "fit:   {} ({}) in {:.3} ms",
        args.method,
        outcome.description,
        outcome.seconds * 1e3
    );
    say!(
        "wrote {}: {}",
        args.out.display(),
        describe_model(&outcome.model)
    );
    Ok(())
}

fn summary_json(args: &Args, file: &str, data: &Dataset, outcome: Outcome) -> Value {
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
    summary
}
