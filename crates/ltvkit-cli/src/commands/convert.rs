//! `ltvkit convert`: a dataset between .npz, .csv and .parquet (bit-exact every way).

use std::path::PathBuf;

use crate::error::CliResult;
use ltvkit_io as io;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input dataset (.npz, .csv or .parquet).
    input: PathBuf,
    /// Output dataset (.npz, .csv or .parquet); written atomically.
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
