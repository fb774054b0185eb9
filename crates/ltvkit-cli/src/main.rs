//! `ltvkit`: identify linear time-varying models from trajectory data, design LQR on them, and
//! benchmark the methods. A thin shell over the `ltvkit` and `ltvkit-bench` libraries: argument
//! parsing, files, printing.

#[macro_use]
mod error;
mod commands;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use commands::{
    baseline, config, convert, cosmic_io, identify, paper, predict, simulate, track, validate,
};

/// As in the Python package: a command allocates and frees large buffers stage after stage,
/// which the system allocator maps and unmaps each time (fresh pages faulted in again), while
/// mimalloc reuses them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Linear time-varying system identification and LQR benchmarks.
#[derive(Debug, Parser)]
#[command(name = "ltvkit", version, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the paper's whole study (five plants, every method, LQR tracking) into a report.
    Paper(paper::Args),
    /// Print the configuration as TOML: the defaults, or a file merged over them.
    Config(config::Args),
    /// Simulate a dataset split of a scenario (.npz, .csv or .parquet by extension).
    Simulate(simulate::Args),
    /// Fit one model from a dataset, by any of the library's methods.
    Identify(identify::Args),
    /// Output-COSMIC: an LTV model from partial observations y = H x with a known H.
    CosmicIo(cosmic_io::Args),
    /// Build a plant-derived model: the linearization (L-LTV) or the nominal time-invariant model.
    Baseline(baseline::Args),
    /// Open-loop trajectory prediction loss of a model on a dataset.
    Predict(predict::Args),
    /// Residual diagnostics of a model on a dataset: whiteness and independence from the inputs.
    Validate(validate::Args),
    /// Design LQR on a model and track the reference on the true plant.
    Track(track::Args),
    /// Convert a dataset between .npz and .csv.
    Convert(convert::Args),
}

/// Exit status after SIGINT, SIGTERM or SIGHUP (128 + SIGINT's number, as shells report it).
const INTERRUPTED: i32 = 130;

fn main() -> ExitCode {
    // An interrupted command removes its unfinished outputs, as a failed one does.
    let _ = ctrlc::set_handler(|| {
        ltvkit_io::atomic::remove_temporaries();
        eprintln!("interrupted: unfinished outputs removed");
        std::process::exit(INTERRUPTED);
    });
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            if !e.use_stderr() {
                // --help and --version
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            let text = e.render().to_string();
            let first = text
                .lines()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("error");
            // An invalid value's alternatives (a method's name, a scenario) belong to its line.
            let choices = text
                .lines()
                .find_map(|l| l.trim().strip_prefix("[possible values: "))
                .map(|v| format!(", expected one of {}", v.trim_end_matches(']')))
                .unwrap_or_default();
            eprintln!("{first}{choices} (see `ltvkit --help`)");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Paper(args) => paper::run(args),
        Command::Config(args) => config::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Identify(args) => identify::run(args),
        Command::CosmicIo(args) => cosmic_io::run(args),
        Command::Baseline(args) => baseline::run(args),
        Command::Predict(args) => predict::run(args),
        Command::Validate(args) => validate::run(args),
        Command::Track(args) => track::run(args),
        Command::Convert(args) => convert::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
