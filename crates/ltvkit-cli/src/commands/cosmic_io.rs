//! `ltvkit cosmic-io`: Output-COSMIC, an LTV model from partial observations `y = H x` with a
//! known H (the estimated states written beside the model).

use std::path::PathBuf;

use serde_json::json;

use crate::error::{CliResult, Context};
use ltvkit::identify::cosmic::DEFAULT_LAMBDA;
use ltvkit::identify::cosmic_io::{
    CosmicIoFit, CosmicIoParams, DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE,
};
use ltvkit::identify::{Method, Params};
use ltvkit::nalgebra::DMatrix;
use ltvkit_io as io;

use super::{describe_model, json_number, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output data (.npz with y (L, N+1, ny), u (L, N, q) and dt).
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
    /// The observation matrix H (ny x n), rows separated by `;` and entries by `,`: `1,0` is
    /// the first of two states measured.
    #[arg(long, value_name = "MATRIX", allow_hyphen_values = true)]
    h: String,
    /// Smoothness weight λ [default: COSMIC's].
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    lambda: Option<f64>,
    /// Measurement noise covariance R (ny x ny, same syntax as --h) [default: the identity].
    #[arg(long, value_name = "MATRIX", allow_hyphen_values = true)]
    noise_cov: Option<String>,
    /// The alternation stops when J changes by less than this, relative to max(J, 1).
    #[arg(long, value_name = "TOL", default_value_t = DEFAULT_TOLERANCE)]
    tolerance: f64,
    /// Cap on the alternation's iterations.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_ITERATIONS)]
    max_iterations: usize,
    /// Output model (.npz: a, b, dt, and h, the estimated states x_hat (L, N+1, n; NaN past
    /// a shorter trajectory's end) and the cost per iteration).
    #[arg(long, value_name = "MODEL.npz")]
    out: PathBuf,
    /// Print the fit summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult<()> {
    io::check_model_path(&args.out)?;
    io::check_not_an_input(&args.out, &[&args.data])?;
    let h = parse_matrix(&args.h, "--h")?;
    let noise = args
        .noise_cov
        .as_deref()
        .map(|text| parse_matrix(text, "--noise-cov"))
        .transpose()?;
    let data = io::read_outputs(&args.data)?;
    let file = args.data.display().to_string();
    let params = CosmicIoParams {
        noise,
        tolerance: args.tolerance,
        max_iterations: args.max_iterations,
        ..CosmicIoParams::new(h.clone(), args.lambda.unwrap_or(DEFAULT_LAMBDA))
    };
    let fit = params
        .check()
        .context("cosmic-io")?
        .fit(&data.view())
        .context(format!("cosmic-io on {file}"))?;
    write(&args.out, &fit, &h)?;
    let status = serde_json::to_value(fit.diagnostics.status).unwrap_or_default();
    if args.json {
        print_json(&json!({
            "model": args.out.display().to_string(),
            "status": status,
            "iterations": fit.diagnostics.iterations,
            "cost": fit.diagnostics.cost.iter().map(|&j| json_number(j)).collect::<Vec<_>>(),
            "initialized_in_h_basis": fit.diagnostics.initialized_in_h_basis,
        }));
        return Ok(());
    }
    say!(
        "data:  {file} ({} trajectories, ny = {}, q = {})",
        data.len(),
        data.n_states(),
        data.n_inputs()
    );
    say!(
        "model: {} ({})",
        args.out.display(),
        describe_model(&fit.model)
    );
    say!(
        "{}: {} iterations, J = {:.6e}",
        status.as_str().unwrap_or("done"),
        fit.diagnostics.iterations,
        fit.diagnostics.cost.last().copied().unwrap_or(f64::NAN)
    );
    Ok(())
}

/// A matrix written `a,b;c,d` (rows by `;`, entries by `,`).
fn parse_matrix(text: &str, flag: &str) -> CliResult<DMatrix<f64>> {
    let rows: Vec<Vec<f64>> = text
        .split(';')
        .map(|row| {
            row.split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<_, _>>()
        })
        .collect::<Result<_, _>>()
        .map_err(|e| {
            crate::error::CliError::new(format!("{flag} {text}: {e} (expected rows `a,b;c,d`)"))
        })?;
    let cols = rows[0].len();
    if let Some(r) = rows.iter().position(|r| r.len() != cols) {
        bail!(
            "{flag} {text}: row {r} has {} entries, row 0 has {cols}",
            rows[r].len()
        );
    }
    Ok(DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j]))
}

/// The model with `h`, the states (padded with NaN to the longest trajectory) and the cost.
fn write(path: &std::path::Path, fit: &CosmicIoFit, h: &DMatrix<f64>) -> CliResult<()> {
    let n = h.ncols();
    let samples = fit.model.horizon() + 1;
    let mut states = vec![f64::NAN; fit.diagnostics.states.len() * samples * n];
    for (l, x) in fit.diagnostics.states.iter().enumerate() {
        let start = l * samples * n;
        states[start..start + x.len()].copy_from_slice(x.as_slice());
    }
    let extras = [
        ("h", vec![h.nrows(), n], h.transpose().as_slice().to_vec()),
        (
            "x_hat",
            vec![fit.diagnostics.states.len(), samples, n],
            states,
        ),
        (
            "cost",
            vec![fit.diagnostics.cost.len()],
            fit.diagnostics.cost.clone(),
        ),
    ];
    Ok(io::npz::write_model_with(path, &fit.model, &extras)?)
}
