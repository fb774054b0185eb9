//! `ltvkit identify`: fit one model from a dataset file.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::{json, Map, Value};

use ltvkit::identify::cosmic::CosmicParams;
use ltvkit::identify::lti::LtiParams;
use ltvkit::{Dataset, Identifier, Method};
use ltvkit_cli::error::{CliResult, Context};
use ltvkit_cli::{bail, io};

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
    /// Method hyperparameters, `key=value` (repeatable or comma-separated), e.g. `--set ridge=1e-9`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Use only the first L trajectories of the data (e.g. 1 for a single-trajectory fit).
    #[arg(long, value_name = "L")]
    trajectories: Option<usize>,
    /// Output model (.npz).
    #[arg(long, value_name = "MODEL.npz")]
    out: PathBuf,
    /// Print the fit summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// A validated identifier and its hyperparameters for the summary.
struct Fitter {
    identifier: Box<dyn Identifier>,
    hyperparameters: Map<String, Value>,
}

fn build(method: Method, lambda: Option<f64>, settings: &mut Settings) -> CliResult<Fitter> {
    let context = format!("identify --method {method}");
    let uses_lambda = matches!(method, Method::Cosmic | Method::Tv);
    let lambda = if uses_lambda {
        match (lambda, settings.take::<f64>("lambda", "a number > 0")?) {
            (Some(_), Some(_)) => bail!("{context}: give λ once, as --lambda or --set lambda"),
            (a, b) => a.or(b),
        }
    } else if lambda.is_some() {
        bail!("{context}: --lambda does not apply to {method}")
    } else {
        None
    };
    let mut hyper = Map::new();
    let identifier: Box<dyn Identifier> = match method {
        Method::Cosmic => {
            let Some(lambda) = lambda else {
                bail!("{context}: needs --lambda X (the smoothness weight λ > 0)");
            };
            hyper.insert("lambda".into(), json_number(lambda));
            Box::new(CosmicParams { lambda }.check().context(&context)?)
        }
        Method::Lti => {
            let ridge = settings
                .take::<f64>("ridge", "a number >= 0")?
                .unwrap_or(LtiParams::default().ridge);
            hyper.insert("ridge".into(), json_number(ridge));
            Box::new(LtiParams { ridge }.check().context(&context)?)
        }
        Method::Tv | Method::Tvera | Method::Tvokid => {
            bail!("{context}: this method is not part of this build yet")
        }
    };
    Ok(Fitter {
        identifier,
        hyperparameters: hyper,
    })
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

pub fn run(args: Args) -> CliResult<()> {
    io::check_model_path(&args.out)?;
    let context = format!("identify --method {}", args.method);
    let mut settings = Settings::parse(&context, &args.set)?;
    let fitter = build(args.method, args.lambda, &mut settings)?;
    settings.finish()?;
    let file = args.data.display().to_string();
    let data = select(io::read_dataset(&args.data)?, args.trajectories, &file)?;
    let start = Instant::now();
    let model = fitter
        .identifier
        .fit(&data)
        .context(format!("{context} on {file}"))?;
    let seconds = start.elapsed().as_secs_f64();
    io::write_model(&args.out, &model)?;
    if args.json {
        print_json(&json!({
            "method": args.method.name(),
            "hyperparameters": Value::Object(fitter.hyperparameters),
            "fit_seconds": seconds,
            "data": file,
            "trajectories": data.len(),
            "out": args.out.display().to_string(),
            "horizon": model.horizon(),
            "n_states": model.n_states(),
            "n_inputs": model.n_inputs(),
            "dt": model.dt(),
        }));
    } else {
        println!("data:  {file} ({})", describe_dataset(&data));
        println!(
            "fit:   {} ({}) in {:.3} ms",
            args.method,
            fitter.identifier.hyperparameters(),
            seconds * 1e3
        );
        println!("wrote {}: {}", args.out.display(), describe_model(&model));
    }
    Ok(())
}
