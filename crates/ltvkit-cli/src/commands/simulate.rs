//! `ltvkit simulate`: one dataset split of one scenario, deterministic in the seed.

use std::path::PathBuf;

use crate::error::{CliResult, Context};
use ltvkit_bench::config_file;
use ltvkit_bench::experiment::{self, Split};
use ltvkit_bench::plant::Scenario;
use ltvkit_io as io;
use ltvkit_io::limits;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Plant: ltv, nl, nld, inst-reconfig or reconfig.
    #[arg(long)]
    scenario: Scenario,
    /// Split: train, validation, test or ensemble.
    #[arg(long)]
    split: Split,
    /// Number of forced (chirp-excited) runs [default: the split's, from the configuration].
    #[arg(long, value_name = "L")]
    trajectories: Option<usize>,
    /// Number of free-response runs (u = 0) [default: the split's, from the configuration].
    #[arg(long, value_name = "M")]
    free: Option<usize>,
    /// Master seed [default: `seed` of the configuration, 42].
    #[arg(long)]
    seed: Option<u64>,
    /// TOML configuration merged over the defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output dataset, .npz, .csv or .parquet.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

pub fn run(args: Args) -> CliResult<()> {
    io::Format::of(&args.out)?;
    let config = config_file::load_or_default(args.config.as_deref())?;
    let seed = args.seed.unwrap_or(config.seed);
    let split = args.split.config(&config.splits);
    let (forced, free) = (
        args.trajectories.unwrap_or(split.forced),
        args.free.unwrap_or(split.free),
    );
    let steps = config.plant.steps().unwrap_or(0);
    let context = format!("simulate {} {}", args.scenario, args.split);
    // The dataset, and as much again while it is written.
    let bytes = experiment::dataset_bytes(forced, free, steps).context(&context)?;
    limits::check(
        &format!("simulate ({} trajectories of {steps} steps)", forced + free),
        bytes.saturating_mul(2),
    )?;
    let data = experiment::generate_with(
        &config,
        args.scenario,
        args.split,
        seed,
        args.trajectories,
        args.free,
    )
    .context(&context)?;
    io::write_dataset(&args.out, &data)?;
    say!(
        "wrote {}: {} {} split, seed {seed}, {}",
        args.out.display(),
        args.scenario,
        args.split,
        super::describe_dataset(&data)
    );
    Ok(())
}
