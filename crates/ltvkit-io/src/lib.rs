//! ltvkit's files: datasets as `.npz` (NumPy archive), `.csv` or `.parquet` (long format), models
//! as `.npz`, chosen by extension. Every reader names the file, line, row or array at fault and
//! checks declared sizes against the memory limit before it allocates; every writer writes a
//! temporary file beside the target and renames it into place.

/// `return Err(Error::format(at, format!(...)))`.
macro_rules! bail {
    ($at:expr, $($arg:tt)*) => {
        return Err($crate::error::Error::format($at, format!($($arg)*)))
    };
}

pub mod atomic;
pub mod csv;
mod error;
pub mod fuzzing;
pub mod limits;
mod long_format;
pub mod npz;
#[cfg(feature = "parquet")]
pub mod parquet;
pub mod streamed;

use std::path::{Path, PathBuf};

use ltvkit::identify::CosmicUncertainty;
use ltvkit::{Dataset, LtvModel};

pub use error::{excerpt, excerpt_chars, Error, Result, QUOTED_CHARS};

/// A file format chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Npz,
    Parquet,
    Csv,
}

impl Format {
    /// The format of `path`, or an error naming the unsupported extension.
    pub fn of(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("npz") => Ok(Format::Npz),
            Some("csv") => Ok(Format::Csv),
            Some("parquet") => Ok(Format::Parquet),
            Some(other) => Err(Error::path(
                path.display(),
                format!("unsupported extension `.{other}` (expected .npz, .csv or .parquet)"),
            )),
            None => Err(Error::path(
                path.display(),
                "no file extension (expected .npz, .csv or .parquet)",
            )),
        }
    }
}

/// Checks before any work is done that `path` can name a model file (`.npz`).
pub fn check_model_path(path: &Path) -> Result<()> {
    match Format::of(path)? {
        Format::Npz => Ok(()),
        Format::Csv | Format::Parquet => Err(Error::path(
            path.display(),
            "models are stored as .npz (arrays a, b, dt), not as a table",
        )),
    }
}

/// Refuses an output path that is one of the inputs: the write would replace the data the
/// command reads (e.g. `identify --data train.npz --out train.npz`).
pub fn check_not_an_input(out: &Path, inputs: &[&Path]) -> Result<()> {
    let Ok(out_real) = std::fs::canonicalize(out) else {
        return Ok(()); // the output does not exist yet
    };
    for input in inputs {
        if std::fs::canonicalize(input).is_ok_and(|real| real == out_real) {
            return Err(Error::path(
                out.display(),
                "the output file is also an input; choose another --out",
            ));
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
pub fn read_dataset(path: &Path) -> Result<Dataset> {
    match Format::of(path)? {
        Format::Npz => npz::read_dataset(path),
        Format::Csv => csv::read_dataset(path),
        Format::Parquet => read_parquet(path),
    }
}

/// Reads a dataset of measured outputs (`.npz` with `y` in place of `x`), as Output-COSMIC
/// takes them.
pub fn read_outputs(path: &Path) -> Result<Dataset> {
    match Format::of(path)? {
        Format::Npz => npz::read_outputs(path),
        Format::Csv | Format::Parquet => Err(Error::path(
            path.display(),
            "output data (y) are read from .npz files (arrays y, u, dt)",
        )),
    }
}

/// Writes a dataset (`.npz` or `.csv`), atomically.
pub fn write_dataset(path: &Path, data: &Dataset) -> Result<()> {
    match Format::of(path)? {
        Format::Npz => npz::write_dataset(path, data),
        Format::Csv => csv::write_dataset(path, data),
        Format::Parquet => write_parquet(path, data),
    }
}

/// Reads a model (`.npz`).
pub fn read_model(path: &Path) -> Result<LtvModel> {
    check_model_path(path)?;
    npz::read_model(path)
}

/// Writes a model (`.npz`), atomically.
pub fn write_model(path: &Path, model: &LtvModel) -> Result<()> {
    check_model_path(path)?;
    npz::write_model(path, model)
}

/// Writes a model with COSMIC's posterior standard deviations beside it: `a_std` `(N, p, p)`,
/// `b_std` `(N, p, q)` and the noise covariance `noise_cov` `(p, p)`.
pub fn write_model_with_uncertainty(
    path: &Path,
    model: &LtvModel,
    uncertainty: &CosmicUncertainty,
) -> Result<()> {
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
pub fn dataset_sources(args: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for arg in args {
        let text = arg.to_string_lossy();
        let found: Vec<PathBuf> = if arg.is_dir() {
            let entries =
                std::fs::read_dir(arg).map_err(|e| Error::io(arg.display(), "cannot list", e))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && Format::of(p).is_ok())
                .collect();
            found.sort();
            found
        } else if text.contains(['*', '?', '[']) {
            let paths = glob::glob(&text)
                .map_err(|e| Error::path(&text, format!("not a valid pattern ({e})")))?;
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
            return Err(Error::path(
                &text,
                "no dataset files (.npz, .csv, .parquet) there",
            ));
        }
        files.extend(found);
    }
    Ok(files)
}

#[cfg(feature = "parquet")]
fn read_parquet(path: &Path) -> Result<Dataset> {
    parquet::read_dataset(path)
}

#[cfg(feature = "parquet")]
fn write_parquet(path: &Path, data: &Dataset) -> Result<()> {
    parquet::write_dataset(path, data)
}

#[cfg(not(feature = "parquet"))]
fn read_parquet(path: &Path) -> Result<Dataset> {
    Err(no_parquet(path))
}

#[cfg(not(feature = "parquet"))]
fn write_parquet(path: &Path, _data: &Dataset) -> Result<()> {
    Err(no_parquet(path))
}

#[cfg(not(feature = "parquet"))]
fn no_parquet(path: &Path) -> Error {
    Error::path(
        path.display(),
        "this build reads and writes no Parquet (the `parquet` feature of ltvkit-io is off)",
    )
}
