//! `identify` over several data files: each file is read, added to COSMIC's statistics and
//! dropped before the next, so memory holds one file and the statistics whatever the total;
//! the fit, the λ grid or the L-curve then run on the statistics.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::Value;

use ltvkit::identify::cosmic::{CosmicGrid, L_CURVE_GRID};
use ltvkit::identify::{
    params_from_json, Cosmic, CosmicParams, CosmicStats, FitSummary, Lambda, Lti, Method, Params,
    Registry, TuneSummary,
};
use ltvkit_cli::error::{CliResult, Context};
use ltvkit_cli::{bail, io, say};

use super::{print_l_curve, print_tuning, settings, summary_json, Args, LambdaArg, Tuning};
use crate::commands::{describe_model, json_number, print_json};

/// The statistics of every file, their shared sample time and trajectory count.
struct Streamed {
    stats: CosmicStats,
    dt: f64,
    trajectories: usize,
}

/// Adds the files one at a time; every file must describe the same system (p, q, dt).
fn accumulate(sources: &[PathBuf]) -> CliResult<Streamed> {
    let mut streamed: Option<Streamed> = None;
    for path in sources {
        let file = path.display().to_string();
        let data = io::read_dataset(path)?;
        let s = streamed.get_or_insert_with(|| Streamed {
            stats: CosmicStats::new(data.n_states(), data.n_inputs()),
            dt: data.dt(),
            trajectories: 0,
        });
        let (p, q) = (s.stats.n_states(), s.stats.n_inputs());
        if (data.n_states(), data.n_inputs()) != (p, q) {
            bail!(
                "{file} has p = {}, q = {} but the files before it have p = {p}, q = {q}",
                data.n_states(),
                data.n_inputs()
            );
        }
        if (data.dt() - s.dt).abs() > 1e-9 * s.dt {
            bail!(
                "{file} has dt = {} but the files before it have dt = {}",
                data.dt(),
                s.dt
            );
        }
        s.stats
            .accumulate_chunk(data.trajectories())
            .context(&file)?;
        s.trajectories += data.len();
    }
    streamed.ok_or_else(|| ltvkit_cli::error::CliError::new("--data: no files"))
}

pub(super) fn run(args: &Args, sources: &[PathBuf], context: &str) -> CliResult<()> {
    let method = args.method.as_str();
    if method != "cosmic" && method != "lti" {
        bail!("{context}: several data files are streamed into COSMIC's statistics, which serve cosmic and lti; {method} reads one file");
    }
    if args.uncertainty {
        bail!("{context}: --uncertainty needs the residuals of one data file, not several streamed ones");
    }
    if args.trajectories.is_some() {
        bail!("{context}: --trajectories selects from one data file, not several streamed ones");
    }
    let registry = Registry::builtin();
    let entry = registry.get(method).context(context)?;
    let defaults = entry.default_params();
    let mut params = settings::hyperparameters(context, &args.set, &defaults)?;
    if let Some(LambdaArg::Value(lambda)) = args.lambda {
        if method != "cosmic" {
            bail!("{context}: --lambda does not apply to {method}");
        }
        params["lambda"] = json_number(lambda);
    }
    let auto = args.lambda == Some(LambdaArg::Auto);
    if (auto || args.tune.is_some() || args.grid.is_some()) && method != "cosmic" {
        bail!(
            "{context}: --tune, --grid and --lambda auto over streamed files apply to cosmic only"
        );
    }
    if auto && args.tune.is_some() {
        bail!("{context}: --lambda auto and --tune exclude each other (the L-curve needs no validation data)");
    }
    if args.lambda.is_some() && args.tune.is_some() {
        bail!("{context}: --lambda and --tune exclude each other (--grid sets the tuned values)");
    }
    if args.grid.is_some() && args.tune.is_none() && !auto {
        bail!("{context}: --grid needs --tune VALFILE (or --lambda auto)");
    }
    let grid: CosmicGrid = match &args.grid {
        Some(text) => {
            serde_json::from_value(settings::grid(text, &entry.default_grid()).context(context)?)
                .map_err(|e| ltvkit::Error::param("--grid", e.to_string()))
                .context(context)?
        }
        None if auto => CosmicGrid {
            lambda: L_CURVE_GRID,
        },
        None => CosmicGrid::default(),
    };
    let files = format!("{} files", sources.len());
    let fit_context = format!("{context} on {files}");
    let started = Instant::now();
    let Streamed {
        stats,
        dt,
        trajectories,
    } = accumulate(sources)?;
    let (mut tuning, mut l_curve) = (None, None);
    let fit = match (method, &args.tune) {
        ("lti", _) => {
            let lti = params_from_json::<Lti>(&params).context(context)?;
            let fit = lti
                .check()
                .context(context)?
                .solve_fit(&stats, dt)
                .context(&fit_context)?;
            FitSummary::of::<Lti>(&lti, fit)
        }
        (_, Some(valpath)) => {
            let validation = io::read_dataset(valpath)?;
            let valfile = valpath.display().to_string();
            if (validation.n_states(), validation.n_inputs())
                != (stats.n_states(), stats.n_inputs())
            {
                bail!(
                    "{valfile} has p = {}, q = {} but the training files have p = {}, q = {}",
                    validation.n_states(),
                    validation.n_inputs(),
                    stats.n_states(),
                    stats.n_inputs()
                );
            }
            let TuneSummary {
                points,
                best,
                fit,
                edge,
            } = stats.tune(&grid, &validation, dt).context(&fit_context)?;
            if let Some(edge) = &edge {
                eprintln!("warning: {fit_context}: {edge}; widen the grid with --grid");
            }
            tuning = Some(Tuning {
                validation: valfile,
                points,
                best,
                edge,
            });
            fit
        }
        _ if auto => {
            let curve = stats.l_curve(&grid.lambda).context(&fit_context)?;
            let chosen = CosmicParams {
                lambda: Lambda::Scalar(curve.corner_lambda()),
            };
            let fit = stats.solve(&chosen.lambda, dt).context(&fit_context)?;
            l_curve = Some(curve);
            FitSummary::of::<Cosmic>(&chosen, fit)
        }
        _ => {
            let cosmic = params_from_json::<Cosmic>(&params).context(context)?;
            let fit = stats
                .solve(&cosmic.check().context(context)?.params().lambda, dt)
                .context(&fit_context)?;
            FitSummary::of::<Cosmic>(&cosmic, fit)
        }
    };
    let seconds = started.elapsed().as_secs_f64();
    io::write_model(&args.out, &fit.model)?;
    if args.json {
        let mut summary = summary_json(args, &files, trajectories, &fit, seconds, tuning.as_ref());
        summary["files"] = Value::from(
            sources
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>(),
        );
        if let Some(curve) = &l_curve {
            summary["l_curve"] = serde_json::to_value(curve).unwrap_or(Value::Null);
        }
        print_json(&summary);
        return Ok(());
    }
    say!(
        "data:  {files} streamed ({trajectories} trajectories, N = {} steps, p = {}, q = {}, dt = {dt})",
        stats.horizon(),
        stats.n_states(),
        stats.n_inputs()
    );
    if let Some(curve) = &l_curve {
        print_l_curve(curve);
    }
    if let Some(t) = &tuning {
        print_tuning(t);
    }
    say!(
        "fit:   {method} ({}) in {:.3} ms",
        fit.description,
        seconds * 1e3
    );
    say!(
        "model: {} ({})",
        args.out.display(),
        describe_model(&fit.model)
    );
    Ok(())
}
