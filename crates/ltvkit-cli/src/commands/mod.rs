//! One file per subcommand; each has clap `Args` and `run(args) -> CliResult<()>`.

pub mod baseline;
pub mod config;
pub mod convert;
pub mod cosmic_io;
pub mod identify;
pub mod paper;
pub mod predict;
pub mod settings;
pub mod simulate;
pub mod track;
pub mod validate;

use ltvkit::data::DatasetView;
use ltvkit::{Dataset, LtvModel};

/// A JSON number, or `null` for NaN / ±inf (JSON has no such numbers).
pub fn json_number(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// Prints exactly one JSON object on stdout.
pub fn print_json(value: &serde_json::Value) {
    say!("{value}");
}

/// One-line description of a dataset for human output.
pub fn describe_dataset(data: &Dataset) -> String {
    let free = data.trajectories().iter().filter(|t| t.is_free()).count();
    describe_runs(&data.view(), free)
}

/// [`describe_dataset`] of borrowed runs, `free` of them free responses.
pub fn describe_runs(data: &DatasetView, free: usize) -> String {
    let shortest = data.trajectories().iter().map(|t| t.len()).min();
    let lengths = match shortest {
        Some(min) if min < data.horizon() => format!("N = {min}..{} steps", data.horizon()),
        _ => format!("N = {} steps", data.horizon()),
    };
    let plural = if data.len() == 1 { "y" } else { "ies" };
    format!(
        "{} trajector{plural} ({} forced, {free} free), {lengths}, p = {}, q = {}, dt = {}",
        data.len(),
        data.len() - free,
        data.n_states(),
        data.n_inputs(),
        data.dt()
    )
}

/// One-line description of a model for human output.
pub fn describe_model(model: &LtvModel) -> String {
    format!(
        "N = {} steps, p = {}, q = {}, dt = {}",
        model.horizon(),
        model.n_states(),
        model.n_inputs(),
        model.dt()
    )
}

/// The model `mfile` describes the system of the dataset `dfile` (same p, q and dt) and covers
/// every trajectory's steps.
pub fn check_model_covers(
    model: &ltvkit::LtvModel,
    data: &ltvkit::Dataset,
    mfile: &str,
    dfile: &str,
) -> crate::error::CliResult<()> {
    if (model.n_states(), model.n_inputs()) != (data.n_states(), data.n_inputs()) {
        bail!(
            "{mfile} has p = {}, q = {} but {dfile} has p = {}, q = {}",
            model.n_states(),
            model.n_inputs(),
            data.n_states(),
            data.n_inputs()
        );
    }
    if let Some((l, t)) = data
        .trajectories()
        .iter()
        .enumerate()
        .find(|(_, t)| t.len() > model.horizon())
    {
        bail!(
            "{mfile} covers {} steps but trajectory {l} of {dfile} has {}",
            model.horizon(),
            t.len()
        );
    }
    if (model.dt() - data.dt()).abs() > 1e-9 * data.dt() {
        bail!(
            "{mfile} has dt = {} but {dfile} has dt = {}",
            model.dt(),
            data.dt()
        );
    }
    Ok(())
}
