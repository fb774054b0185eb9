//! `ltvkit paper`: the whole study of the paper in one command, written as a report directory.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::error::{CliResult, Context};
use ltvkit::progress::Progress;
use ltvkit_bench::config_file;
use ltvkit_bench::study::{quick_config, reproduce, reproduction_bytes};
use ltvkit_bench::Preset;
use ltvkit_io::limits;

use ltvkit_bench::report::write_study;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// TOML configuration merged over the embedded defaults (`ltvkit config` prints them).
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// A named configuration instead of the defaults: `paper-severe` (dt = 0.1 s, no velocity
    /// jumps, a light third frame) reproduces the paper's time-invariant collapse.
    #[arg(long, value_name = "NAME")]
    preset: Option<String>,
    /// Report directory (created if missing; files in it are replaced).
    #[arg(long, value_name = "DIR", default_value = "report")]
    out: PathBuf,
    /// Small grids and fewer trajectories: runs in seconds (first contact, CI).
    #[arg(long)]
    quick: bool,
    /// Master seed [default: `seed` of the configuration, 42].
    #[arg(long)]
    seed: Option<u64>,
    /// Run the study for K seeds (the master seed and the K - 1 after it): the report is the
    /// first seed's, `seeds.md`/`seeds.csv` give every cell's mean and 95 % interval over the
    /// seeds, and each seed's tables go to `data/seeds/`.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=1000))]
    seeds: u64,
    /// No progress on stderr (bars on a terminal, one line per stage otherwise).
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: Args) -> CliResult<()> {
    let mut config = match &args.preset {
        Some(name) => name.parse::<Preset>().context("paper --preset")?.config(),
        None => config_file::load_or_default(args.config.as_deref())?,
    };
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if args.quick {
        config = quick_config(&config);
    }
    let studies_at_once = (args.seeds as usize).min(rayon::current_num_threads()) as u64;
    let need = reproduction_bytes(&config, args.quick, studies_at_once);
    let at_once = match studies_at_once {
        1 => "one study at a time".to_string(),
        n => format!("{n} studies at once"),
    };
    limits::check(
        &format!(
            "paper (N = {} steps per trajectory, {at_once})",
            config.plant.steps().unwrap_or(0)
        ),
        need.unwrap_or(u64::MAX),
    )?;
    // Before the study, not after it: an output that cannot be a directory fails at once.
    if args.out.exists() && !args.out.is_dir() {
        bail!(
            "paper: --out {} is a file, not a directory (the report is a directory of files)",
            args.out.display()
        );
    }
    std::fs::create_dir_all(&args.out).map_err(|e| {
        crate::error::CliError::new(format!(
            "paper: cannot create the report directory {}: {e}",
            args.out.display()
        ))
    })?;
    let started = Instant::now();
    let progress = Bars::new(args.quiet);
    let study = reproduce(&config, args.quick, args.seeds as usize, &progress).context("paper")?;
    let files = write_study(&study, &args.out).context("paper")?;
    let results = &study.runs[0];
    for s in &results.scenarios {
        for m in &s.models {
            if let Some(edge) = &m.grid_edge {
                eprintln!(
                    "warning: {} {}: {edge}; widen [tuning] in the configuration",
                    s.scenario.label(),
                    m.model.name()
                );
            }
        }
    }
    let dir = args.out.display();
    for table in ["table1_prediction.md", "table2_tracking.md", "seeds.md"] {
        if let Ok(text) = std::fs::read_to_string(args.out.join(table)) {
            say!("{text}");
        }
    }
    say!(
        "wrote {} files to {dir}/ in {:.1} s; open {dir}/report.html or {dir}/report.md",
        files.files.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Progress on stderr: one indicatif bar per stage on a terminal, one plain line per finished
/// stage (with its elapsed time) when stderr is piped or logged; nothing with `--quiet`.
struct Bars {
    quiet: bool,
    terminal: bool,
    current: Mutex<Option<Stage>>,
}

/// The running stage: its bar on a terminal, its name and start time otherwise.
struct Stage {
    bar: Option<ProgressBar>,
    name: String,
    started: Instant,
}

impl Bars {
    fn new(quiet: bool) -> Self {
        Bars {
            quiet,
            terminal: std::io::stderr().is_terminal(),
            current: Mutex::new(None),
        }
    }

    fn with_stage(&self, f: impl FnOnce(&Stage)) {
        if let Ok(guard) = self.current.lock() {
            if let Some(stage) = guard.as_ref() {
                f(stage);
            }
        }
    }
}

impl Progress for Bars {
    fn start(&self, stage: &str, total: u64) {
        if self.quiet {
            return;
        }
        let bar = self.terminal.then(|| {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            if let Ok(style) = ProgressStyle::with_template(
                "{prefix:>24} [{bar:30}] {pos}/{len} {elapsed_precise}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.set_prefix(stage.to_string());
            bar
        });
        if let Ok(mut guard) = self.current.lock() {
            *guard = Some(Stage {
                bar,
                name: stage.to_string(),
                started: Instant::now(),
            });
        }
    }

    fn advance(&self) {
        self.with_stage(|stage| {
            if let Some(bar) = &stage.bar {
                bar.inc(1);
            }
        });
    }

    fn finish(&self) {
        self.with_stage(|stage| match &stage.bar {
            Some(bar) => bar.finish(),
            None => eprintln!(
                "{}: done in {:.1} s",
                stage.name,
                stage.started.elapsed().as_secs_f64()
            ),
        });
    }
}
