//! `ltvkit track`: LQR designed on a model, run in closed loop on the true plant.

use std::path::PathBuf;

use serde_json::json;

use crate::error::{CliResult, Context};
use ltvkit::Dataset;
use ltvkit_bench::config_file;
use ltvkit_bench::plant::{Plant, Scenario};
use ltvkit_bench::tracking::track;
use ltvkit_io as io;

use super::{describe_model, json_number, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model (.npz) to design the controller on.
    #[arg(long, value_name = "MODEL.npz")]
    model: PathBuf,
    /// True plant: ltv, nl, nld, inst-reconfig or reconfig.
    #[arg(long)]
    scenario: Scenario,
    /// TOML configuration merged over the defaults (plant, `[control]` weights, reference,
    /// initial conditions).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seed of the plant's disturbances [default: `seed` of the configuration, 42].
    #[arg(long)]
    seed: Option<u64>,
    /// Write the closed-loop runs (one trajectory per initial condition) as a dataset, .npz or
    /// .csv; the .npz also holds `reference` (N+1, 2) and `error` (L, N+1).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print the statistics as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult<()> {
    if let Some(out) = &args.out {
        io::Format::of(out)?;
        io::check_not_an_input(out, &[&args.model])?;
    }
    let config = config_file::load_or_default(args.config.as_deref())?;
    let seed = args.seed.unwrap_or(config.seed);
    let model = io::read_model(&args.model)?;
    let mfile = args.model.display().to_string();
    let context = format!("track {} on {}", mfile, args.scenario);
    let plant = Plant::new(args.scenario, &config.plant).context(&context)?;
    if (model.n_states(), model.n_inputs()) != (2, 1) {
        bail!(
            "{mfile} has p = {}, q = {}; the spring-mass-damper plants have p = 2, q = 1",
            model.n_states(),
            model.n_inputs()
        );
    }
    let result = track(&plant, &model, &config.control, seed).context(&context)?;
    // A diverged loop is a result, flagged the same way with or without --out: the statistics
    // are shown, nothing is written, and the command fails.
    let diverged: Vec<[f64; 2]> = config
        .control
        .initial_conditions
        .iter()
        .zip(&result.per_run)
        .filter(|(_, s)| !s.mean.is_finite())
        .map(|(x0, _)| *x0)
        .collect();
    if let (Some(out), true) = (&args.out, diverged.is_empty()) {
        let trajectories = result
            .runs
            .iter()
            .map(|r| (r.run.x.clone(), r.run.u.clone(), false));
        let runs = Dataset::from_parts(trajectories, model.dt(), 0.0).context(&context)?;
        let n1 = model.horizon() + 1;
        let reference: Vec<f64> = (0..n1)
            .flat_map(|k| [result.reference[(0, k)], result.reference[(1, k)]])
            .collect();
        let errors: Vec<f64> = result
            .runs
            .iter()
            .flat_map(|r| r.error.iter().copied())
            .collect();
        match io::Format::of(out)? {
            io::Format::Npz => io::npz::write_dataset_with(
                out,
                &runs,
                &[
                    ("reference", vec![n1, 2], reference),
                    ("error", vec![runs.len(), n1], errors),
                ],
            )?,
            io::Format::Csv | io::Format::Parquet => io::write_dataset(out, &runs)?,
        }
    }
    let stats = &result.stats;
    if args.json {
        let per_run: Vec<_> = config
            .control
            .initial_conditions
            .iter()
            .zip(&result.per_run)
            .map(|(x0, s)| {
                json!({
                    "x0": x0,
                    "mean": json_number(s.mean),
                    "std": json_number(s.std),
                    "rmse": json_number(s.rmse),
                })
            })
            .collect();
        print_json(&json!({
            "scenario": args.scenario.name(),
            "model": mfile,
            "mean": json_number(stats.mean),
            "std": json_number(stats.std),
            "rmse": json_number(stats.rmse),
            "per_initial_condition": per_run,
            "diverged": !diverged.is_empty(),
            "seed": seed,
        }));
        return diverged_verdict(&diverged, &mfile, &args);
    }
    say!("model: {mfile} ({})", describe_model(&model));
    say!("plant: {} (seed {seed})", args.scenario);
    say!(
        "{:>16}  {:>12}  {:>12}  {:>12}",
        "x0",
        "mean |e|",
        "std",
        "rmse"
    );
    for (x0, s) in config
        .control
        .initial_conditions
        .iter()
        .zip(&result.per_run)
    {
        say!(
            "{:>16}  {:>12}  {:>12}  {:>12}",
            format!("({}, {})", x0[0], x0[1]),
            shown(s.mean),
            shown(s.std),
            shown(s.rmse)
        );
    }
    say!(
        "tracking |x1 - r1|: mean {}, std {}, rmse {}",
        shown(stats.mean),
        shown(stats.std),
        shown(stats.rmse)
    );
    diverged_verdict(&diverged, &mfile, &args)?;
    if let Some(out) = &args.out {
        say!(
            "wrote {}: {} closed-loop runs",
            out.display(),
            result.runs.len()
        );
    }
    Ok(())
}

/// A statistic, or `diverged` where the loop diverged.
fn shown(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4e}")
    } else {
        "diverged".to_string()
    }
}

/// The command's failure when any loop diverged (after the statistics are printed).
fn diverged_verdict(diverged: &[[f64; 2]], model: &str, args: &Args) -> CliResult<()> {
    if diverged.is_empty() {
        return Ok(());
    }
    let starts: Vec<String> = diverged
        .iter()
        .map(|x0| format!("({}, {})", x0[0], x0[1]))
        .collect();
    let written = match &args.out {
        Some(out) => format!("; {} was not written", out.display()),
        None => String::new(),
    };
    bail!(
        "the LQR designed on {model} does not stabilize the {} plant: the closed loop diverged \
         from initial condition(s) {}{written}",
        args.scenario,
        starts.join(", ")
    )
}
