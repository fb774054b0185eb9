//! `ltvkit validate`: residual diagnostics of a model on a dataset (whiteness of the
//! one-step-ahead residuals and their correlation with the inputs), with a figure.

use std::path::PathBuf;

use serde_json::json;

use crate::error::{CliResult, Context};
use ltvkit::residuals::{residual_test, ResidualTest};
use ltvkit_bench::report::chart::{self, Chart, Panel, Series, Stroke};
use ltvkit_io as io;

use super::{check_model_covers, describe_dataset, describe_model, print_json};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model (.npz with a, b, dt).
    #[arg(long, value_name = "MODEL.npz")]
    model: PathBuf,
    /// Dataset (.npz, .csv or .parquet).
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
    /// Largest lag tested [default: min(25, N/5) for the shortest trajectory's N steps].
    #[arg(long, value_name = "LAGS")]
    max_lag: Option<usize>,
    /// Write the correlations with their 99 % band as a figure (.svg).
    #[arg(long, value_name = "FIGURE")]
    plot: Option<PathBuf>,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult<()> {
    if let Some(plot) = &args.plot {
        if plot.extension().and_then(|e| e.to_str()) != Some("svg") {
            bail!("--plot {}: expected a .svg file", plot.display());
        }
    }
    let model = io::read_model(&args.model)?;
    let data = io::read_dataset(&args.data)?;
    let (mfile, dfile) = (
        args.model.display().to_string(),
        args.data.display().to_string(),
    );
    check_model_covers(&model, &data, &mfile, &dfile)?;
    let test = residual_test(&model, &data, args.max_lag)
        .context(format!("validate {mfile} on {dfile}"))?;
    if let Some(plot) = &args.plot {
        write_figure(&test, plot)?;
    }
    if args.json {
        print_json(&json!(test));
        return Ok(());
    }
    say!("model: {mfile} ({})", describe_model(&model));
    say!("data:  {dfile} ({})", describe_dataset(&data));
    say!(
        "one-step residuals: {} samples, lags 1..{}, 99 % band ±{:.4}",
        test.samples,
        test.max_lag,
        test.band
    );
    say!(
        "state  rms           largest |autocorr|  whiteness Q (< {:.1})  largest |cross-corr|  independence Q (< {:.1})",
        test.whiteness_threshold,
        test.independence_threshold
    );
    for i in 0..test.rms.len() {
        let auto = largest(&test.autocorrelation[i][1..]);
        let cross = largest(&test.cross_correlation[i].concat());
        let q_cross = test.independence_statistic[i]
            .iter()
            .fold(0.0, |m: f64, &v| m.max(v));
        say!(
            "{i:>5}  {:.6e}  {auto:>18.4}  {:>20.1}  {cross:>20.4}  {q_cross:>23.1}",
            test.rms[i],
            test.whiteness_statistic[i]
        );
    }
    say!(
        "whiteness: {}; independence from the inputs: {}",
        verdict(test.white),
        verdict(test.independent)
    );
    Ok(())
}

fn largest(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |m, v| v.abs().max(m))
}

fn verdict(pass: bool) -> &'static str {
    if pass {
        "pass"
    } else {
        "fail"
    }
}

/// The autocorrelation of each state and the cross-correlations, each with the band.
fn write_figure(test: &ResidualTest, path: &std::path::Path) -> CliResult<()> {
    let lags = |values: &[f64]| -> Vec<(f64, f64)> {
        values
            .iter()
            .enumerate()
            .map(|(tau, &v)| (tau as f64, v))
            .collect()
    };
    let band = |panel: &mut Panel| {
        for sign in [1.0, -1.0] {
            let mut line = Series::new(
                if sign > 0.0 { "99 % band" } else { "" },
                vec![
                    (0.0, sign * test.band),
                    (test.max_lag as f64, sign * test.band),
                ],
                0,
            );
            (line.stroke, line.color) = (Stroke::Dashed, None);
            panel.series.push(line);
        }
    };
    let mut auto = Panel::new("lag", "autocorrelation");
    for (i, r) in test.autocorrelation.iter().enumerate() {
        auto.series.push(Series::new(
            format!("x{}", i + 1),
            lags(&r[1..])
                .into_iter()
                .map(|(t, v)| (t + 1.0, v))
                .collect(),
            i + 1,
        ));
    }
    band(&mut auto);
    let mut cross = Panel::new("lag (input steps before)", "cross-correlation");
    for (i, per_input) in test.cross_correlation.iter().enumerate() {
        for (j, r) in per_input.iter().enumerate() {
            cross.series.push(Series::new(
                format!("x{} / u{}", i + 1, j + 1),
                lags(r),
                i * per_input.len() + j + 1,
            ));
        }
    }
    band(&mut cross);
    let figure = Chart {
        title: format!(
            "One-step residuals: whiteness {}, independence {}",
            verdict(test.white),
            verdict(test.independent)
        ),
        panels: vec![auto, cross],
    };
    chart::register_font().map_err(crate::error::CliError::new)?;
    let svg = chart::svg(&figure).map_err(crate::error::CliError::new)?;
    Ok(ltvkit_io::atomic::write_bytes(path, svg.as_bytes())?)
}
