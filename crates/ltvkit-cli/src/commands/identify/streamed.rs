//! `identify` over several data files: each file is read (or mapped, where its samples can be
//! borrowed in place), added to COSMIC's statistics and dropped before the next, so memory
//! holds one file and the statistics whatever the total; the fit, the λ grid or the L-curve
//! then run on the statistics.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::Value;

use crate::error::{CliResult, Context};
use ltvkit::identify::cosmic::{CosmicGrid, L_CURVE_GRID};
use ltvkit::identify::{
    params_from_json, Cosmic, CosmicParams, CosmicStats, DataShape, FitSummary, Lambda, Lti,
    Method, Params, Registry, TuneSummary,
};
use ltvkit_io as io;

use super::{
    check_validation, checked_settings, print_l_curve, print_tuning, summary_json, Args, Settings,
    Tuning,
};
use crate::commands::{describe_model, print_json};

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
        let mapped = io::map_dataset(path);
        let read;
        let data = match &mapped {
            Some(mapped) => mapped.view().context(&file)?,
            None => {
                read = io::read_dataset(path)?;
                read.view()
            }
        };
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
        s.stats.accumulate_view(&data).context(&file)?;
        s.trajectories += data.len();
    }
    streamed.ok_or_else(|| crate::error::CliError::new("--data: no files"))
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
    let Settings { params, grid, auto } = checked_settings(args, entry, context)?;
    if method != "cosmic" && (args.tune.is_some() || args.grid.is_some()) {
        bail!("{context}: --tune and --grid over streamed files apply to cosmic only");
    }
    let grid: CosmicGrid = match (&args.grid, auto) {
        (None, true) => CosmicGrid {
            lambda: L_CURVE_GRID,
        },
        _ => serde_json::from_value(grid)
            .map_err(|e| ltvkit::Error::param("--grid", e.to_string()))
            .context(context)?,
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
            let shape = DataShape {
                n_states: stats.n_states(),
                n_inputs: stats.n_inputs(),
                horizon: stats.horizon(),
                trajectories,
            };
            check_validation(shape, dt, &validation, &files, &valfile)?;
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
