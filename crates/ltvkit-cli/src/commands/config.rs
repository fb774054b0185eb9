//! `ltvkit config`: the configuration as TOML.

use std::path::PathBuf;

use ltvkit_cli::config_file;
use ltvkit_cli::error::{CliError, CliResult};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Merge this TOML file over the defaults (and validate it) before printing.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

pub fn run(args: Args) -> CliResult<()> {
    match args.config {
        None => print!("{}", config_file::default_toml()?),
        Some(path) => {
            let config = config_file::load(&path)?;
            let text = toml::to_string(&config)
                .map_err(|e| CliError::new(format!("cannot serialize the configuration: {e}")))?;
            print!("{text}");
        }
    }
    Ok(())
}
