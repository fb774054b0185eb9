//! `ltvkit config`: the configuration as TOML.

use std::path::PathBuf;

use crate::error::{CliError, CliResult};
use ltvkit_bench::config_file;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Merge this TOML file over the defaults (and validate it) before printing.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

pub fn run(args: Args) -> CliResult<()> {
    match args.config {
        None => print_text(&config_file::default_toml()?),
        Some(path) => {
            let config = config_file::load(&path)?;
            let text = toml::to_string(&config)
                .map_err(|e| CliError::new(format!("cannot serialize the configuration: {e}")))?;
            print_text(&text);
        }
    }
    Ok(())
}

/// Writes `text` to stdout, ending quietly on a closed pipe.
fn print_text(text: &str) {
    use std::io::Write as _;
    if let Err(e) = std::io::stdout().write_all(text.as_bytes()) {
        crate::error::stdout_failed(e);
    }
}
