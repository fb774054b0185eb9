//! `ltvkit baseline`: the models built from the plant rather than from data.

use std::path::PathBuf;

use crate::error::{CliResult, Context};
use ltvkit_bench::baseline::{baseline, BaselineKind};
use ltvkit_bench::config_file;
use ltvkit_bench::plant::{Plant, Scenario};
use ltvkit_io as io;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Plant: ltv, nl, nld, inst-reconfig or reconfig.
    #[arg(long)]
    scenario: Scenario,
    /// linearization (parameters frozen at each step, ZOH) or nominal-lti (nominal constants).
    #[arg(long)]
    kind: BaselineKind,
    /// TOML configuration merged over the defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output model (.npz).
    #[arg(long, value_name = "MODEL.npz")]
    out: PathBuf,
}

pub fn run(args: Args) -> CliResult<()> {
    io::check_model_path(&args.out)?;
    let config = config_file::load_or_default(args.config.as_deref())?;
    let what = format!("baseline {} {}", args.scenario, args.kind);
    let plant = Plant::new(args.scenario, &config.plant).context(&what)?;
    let model = baseline(&plant, args.kind).context(&what)?;
    io::write_model(&args.out, &model)?;
    say!(
        "wrote {}: {} model of {}, {}",
        args.out.display(),
        args.kind,
        args.scenario,
        super::describe_model(&model)
    );
    Ok(())
}
