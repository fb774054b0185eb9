//! `ltvkit convert`: a dataset from .npz to .csv or back (bit-exact both ways).

use std::path::PathBuf;

use ltvkit_cli::error::CliResult;
use ltvkit_cli::io;
use ltvkit_cli::say;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input dataset (.npz or .csv).
    input: PathBuf,
    /// Output dataset (.npz or .csv); written atomically.
    output: PathBuf,
}

pub fn run(args: Args) -> CliResult<()> {
    io::Format::of(&args.output)?;
    io::check_not_an_input(&args.output, &[&args.input])?;
    let data = io::read_dataset(&args.input)?;
    io::write_dataset(&args.output, &data)?;
    say!(
        "wrote {}: {}",
        args.output.display(),
        super::describe_dataset(&data)
    );
    Ok(())
}
