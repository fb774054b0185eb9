//! `ltvkit predict`: open-loop trajectory prediction loss (mean, std, per trajectory).

use std::path::PathBuf;

use serde_json::json;

use crate::error::{CliResult, Context};
use ltvkit::metrics::prediction_loss;
use ltvkit_io as io;

use super::{check_model_covers, describe_dataset, describe_model, json_number, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model (.npz with a, b, dt).
    #[arg(long, value_name = "MODEL.npz")]
    model: PathBuf,
    /// Dataset (.npz, .csv or .parquet).
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult<()> {
    let model = io::read_model(&args.model)?;
    let data = io::read_dataset(&args.data)?;
    let (mfile, dfile) = (args.model.display(), args.data.display());
    check_model_covers(&model, &data, &mfile.to_string(), &dfile.to_string())?;
    let loss = prediction_loss(&model, &data.view()).context(format!("predict {dfile}"))?;
    if args.json {
        print_json(&json!({
            "mean": json_number(loss.mean),
            "std": json_number(loss.std),
            "per_trajectory": loss.per_trajectory.iter().map(|&v| json_number(v)).collect::<Vec<_>>(),
            "diverged": loss.diverged,
            "trajectories": data.len(),
        }));
        return Ok(());
    }
    say!("model: {mfile} ({})", describe_model(&model));
    say!("data:  {dfile} ({})", describe_dataset(&data));
    say!("trajectory  rmse");
    for (l, v) in loss.per_trajectory.iter().enumerate() {
        let kind = if data.trajectories()[l].is_free() {
            " (free)"
        } else {
            ""
        };
        if v.is_finite() {
            say!("{l:>10}  {v:.6e}{kind}");
        } else {
            say!("{l:>10}  diverged{kind}");
        }
    }
    if loss.diverged > 0 {
        say!(
            "prediction loss: diverged ({} of {} trajectories)",
            loss.diverged,
            data.len()
        );
    } else {
        say!(
            "prediction loss: mean {:.6e}, std {:.6e} over {} trajectories",
            loss.mean,
            loss.std,
            data.len()
        );
    }
    Ok(())
}
