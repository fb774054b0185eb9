//! Dataset and model files. The format follows the extension: `.npz` (NumPy archive) or `.csv`
//! (datasets only).

pub mod atomic;
pub mod csv;
pub mod long_format;
pub mod npz;
pub mod parquet;

use std::path::{Path, PathBuf};

use ltvkit::identify::CosmicUncertainty;
use ltvkit::{Dataset, LtvModel};

use crate::error::{CliError, CliResult};

/// A file format chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Npz,
    Parquet,
    Csv,
}

impl Format {
    /// The format of `path`, or an error naming the unsupported extension.
    pub fn of(path: &Path) -> CliResult<Format> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("npz") => Ok(Format::Npz),
            Some("csv") => Ok(Format::Csv),
            Some("parquet") => Ok(Format::Parquet),
            Some(other) => Err(CliError::new(format!(
                "{}: unsupported extension `.{other}` (expected .npz, .csv or .parquet)",
                path.display()
            ))),
            None => Err(CliError::new(format!(
                "{}: no file extension (expected .npz, .csv or .parquet)",
                path.display()
            ))),
        }
    }
}

/// Checks before any work is done that `path` can name a model file (`.npz`).
pub fn check_model_path(path: &Path) -> CliResult<()> {
    match Format::of(path)? {
        Format::Npz => Ok(()),
        Format::Csv | Format::Parquet => Err(CliError::new(format!(
            "{}: models are stored as .npz (arrays a, b, dt), not as a table",
            path.display()
        ))),
    }
}

/// Refuses an output path that is one of the inputs: the write would replace the data the
/// command reads (e.g. `identify --data train.npz --out train.npz`).
pub fn check_not_an_input(out: &Path, inputs: &[&Path]) -> CliResult<()> {
    let Ok(out_real) = std::fs::canonicalize(out) else {
        return Ok(()); // the output does not exist yet
    };
    for input in inputs {
        if std::fs::canonicalize(input).is_ok_and(|real| real == out_real) {
            return Err(CliError::new(format!(
                "{}: the output file is also an input; choose another --out",
                out.display()
            )));
        }
    }
    Ok(())
}

/// A `.npz` dataset mapped, its samples borrowed where they lie in the file
/// ([`npz::MappedDataset`]); `None` for other formats and for archives that must be read.
pub fn map_dataset(path: &Path) -> Option<npz::MappedDataset> {
    match Format::of(path) {
        Ok(Format::Npz) => npz::MappedDataset::open(path),
        _ => None,
    }
}

/// Reads a dataset (`.npz` or `.csv`).
pub fn read_dataset(path: &Path) -> CliResult<Dataset> {
    match Format::of(path)? {
        Format::Npz => npz::read_dataset(path),
        Format::Csv => csv::read_dataset(path),
        Format::Parquet => parquet::read_dataset(path),
    }
}

/// Reads a dataset of measured outputs (`.npz` with `y` in place of `x`), as Output-COSMIC
/// takes them.
pub fn read_outputs(path: &Path) -> CliResult<Dataset> {
    match Format::of(path)? {
        Format::Npz => npz::read_outputs(path),
        Format::Csv | Format::Parquet => Err(CliError::new(format!(
            "{}: output data (y) are read from .npz files (arrays y, u, dt)",
            path.display()
        ))),
    }
}

/// Writes a dataset (`.npz` or `.csv`), atomically.
pub fn write_dataset(path: &Path, data: &Dataset) -> CliResult<()> {
    match Format::of(path)? {
        Format::Npz => npz::write_dataset(path, data),
        Format::Csv => csv::write_dataset(path, data),
        Format::Parquet => parquet::write_dataset(path, data),
    }
}

/// Reads a model (`.npz`).
pub fn read_model(path: &Path) -> CliResult<LtvModel> {
    check_model_path(path)?;
    npz::read_model(path)
}

/// Writes a model (`.npz`), atomically.
pub fn write_model(path: &Path, model: &LtvModel) -> CliResult<()> {
    check_model_path(path)?;
    npz::write_model(path, model)
}

/// Writes a model with COSMIC's posterior standard deviations beside it: `a_std` `(N, p, p)`,
/// `b_std` `(N, p, q)` and the noise covariance `noise_cov` `(p, p)`.
pub fn write_model_with_uncertainty(
    path: &Path,
    model: &LtvModel,
    uncertainty: &CosmicUncertainty,
) -> CliResult<()> {
    check_model_path(path)?;
    let (n, p, q) = (model.horizon(), model.n_states(), model.n_inputs());
    let sigma = uncertainty.noise_covariance();
    let extras = [
        ("a_std", vec![n, p, p], uncertainty.a_std_row_major()),
        ("b_std", vec![n, p, q], uncertainty.b_std_row_major()),
        (
            "noise_cov",
            vec![p, p],
            sigma.transpose().as_slice().to_vec(),
        ),
    ];
    npz::write_model_with(path, model, &extras)
}

/// The dataset files `args` name: each a file, a directory (its `.npz`, `.csv` and `.parquet` files, by
/// name) or a glob pattern (`shards/*.npz`, quoted for the shell), in the order given, each
/// pattern's and directory's files sorted by name. Refuses a pattern or directory that matches
/// no dataset file, naming it.
pub fn dataset_sources(args: &[PathBuf]) -> CliResult<Vec<PathBuf>> {
    let mut files = Vec::new();
    for arg in args {
        let text = arg.to_string_lossy();
        let found: Vec<PathBuf> = if arg.is_dir() {
            let entries = std::fs::read_dir(arg)
                .map_err(|e| CliError::new(format!("{}: {e}", arg.display())))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && Format::of(p).is_ok())
                .collect();
            found.sort();
            found
        } else if text.contains(['*', '?', '[']) {
            let paths = glob::glob(&text)
                .map_err(|e| CliError::new(format!("{text}: not a valid pattern ({e})")))?;
            let mut found: Vec<PathBuf> = paths
                .filter_map(|p| p.ok())
                .filter(|p| p.is_file())
                .collect();
            found.sort();
            found
        } else {
            vec![arg.clone()]
        };
        if found.is_empty() {
            return Err(CliError::new(format!(
                "{text}: no dataset files (.npz, .csv, .parquet) there"
            )));
        }
        files.extend(found);
    }
    Ok(files)
}
