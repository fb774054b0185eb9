//! The report directory of `ltvkit paper`: tables, figures with their data, `report.md`,
//! a self-contained `report.html` and `run.json`.
//!
//! Everything is computed from `crate::study::StudyResults`; nothing is recomputed or
//! hand-written. Every file is written atomically (temporary file in the same directory, then
//! rename), so a reader never sees a half-written file.

pub mod chart;
mod document;
mod figures;
mod findings;
mod format;
mod html;
mod markdown;
mod reproduction;
mod run_json;
mod seeds;
mod tables;
#[cfg(test)]
mod testdata;

use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};

use crate::study::{ModelId, Reproduction, StudyResults};
use rayon::prelude::*;

use document::{Block, Cell, Document, FigureRef, Table};
use seeds::write_seeds;

/// The files written, as paths under the report directory, in writing order.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    pub dir: PathBuf,
    /// Paths relative to `dir`.
    pub files: Vec<PathBuf>,
}

/// A report file that could not be written or rendered; names the file.
#[derive(Debug)]
pub enum ReportError {
    Io(ltvkit_io::Error),
    Render { path: PathBuf, message: String },
}

impl fmt::Display for ReportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReportError::Io(e) => write!(f, "cannot write report file {e}"),
            ReportError::Render { path, message } => {
                write!(f, "cannot render report file {}: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for ReportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReportError::Io(e) => Some(e),
            ReportError::Render { .. } => None,
        }
    }
}

fn io_error(path: &Path, source: std::io::Error) -> ReportError {
    ReportError::Io(ltvkit_io::Error::io(
        path.display(),
        "cannot create directory",
        source,
    ))
}

/// Writes `bytes` to `path` atomically, creating the parent directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(|e| io_error(parent, e))?;
    }
    ltvkit_io::atomic::write_bytes(path, bytes).map_err(ReportError::Io)
}

/// A rendered figure: its document entry and the relative paths of its three files.
struct RenderedFigure {
    group: &'static str,
    figure: FigureRef,
    files: [PathBuf; 3],
}

fn render_figure(fig: &figures::Figure, out_dir: &Path) -> Result<RenderedFigure, ReportError> {
    let svg_rel = PathBuf::from("figures").join(format!("{}.svg", fig.stem));
    let png_rel = PathBuf::from("figures").join(format!("{}.png", fig.stem));
    let data_rel = PathBuf::from("data").join(format!("{}.csv", fig.stem));
    let svg_path = out_dir.join(&svg_rel);
    let svg = chart::svg(&fig.chart).map_err(|message| ReportError::Render {
        path: svg_path.clone(),
        message,
    })?;
    write_atomic(&svg_path, svg.as_bytes())?;
    let png_path = out_dir.join(&png_rel);
    let png = chart::png(&fig.chart).map_err(|message| ReportError::Render {
        path: png_path.clone(),
        message,
    })?;
    write_atomic(&png_path, &png)?;
    write_atomic(
        &out_dir.join(&data_rel),
        chart::data_csv(&fig.chart).as_bytes(),
    )?;
    let slash = |p: &Path| p.to_string_lossy().replace('\\', "/");
    Ok(RenderedFigure {
        group: fig.group,
        figure: FigureRef {
            caption: fig.caption.clone(),
            svg_path: slash(&svg_rel),
            png_path: slash(&png_rel),
            data_path: slash(&data_rel),
            svg,
        },
        files: [svg_rel, png_rel, data_rel],
    })
}

/// Writes the report of a study over one or more seeds with its explaining experiments: the
/// first seed's report directory with the reproduction sections, `explain.json` and, with more
/// seeds, the summary over them (`write_seeds`).
pub fn write_study(study: &Reproduction, out_dir: &Path) -> Result<ReportFiles, ReportError> {
    let Some(first) = study.runs.first() else {
        return Err(ReportError::Render {
            path: out_dir.to_path_buf(),
            message: "no study to report".to_string(),
        });
    };
    fs::create_dir_all(out_dir).map_err(|e| io_error(out_dir, e))?;
    // The reproduction's figures and the study's in one parallel batch.
    let mut rendered = reproduction::figures(study);
    let reproduction_figures = rendered.len();
    rendered.extend(figures::figures(first));
    let mut rendered = render_figures(&rendered, out_dir)?;
    let main_figures = rendered.split_off(reproduction_figures);
    let mut extra_files: Vec<PathBuf> = rendered.iter().flat_map(|r| r.files.clone()).collect();
    let json_path = out_dir.join("explain.json");
    let json =
        serde_json::to_string_pretty(&study.explanations).map_err(|e| ReportError::Render {
            path: json_path.clone(),
            message: e.to_string(),
        })?;
    write_atomic(&json_path, format!("{json}\n").as_bytes())?;
    extra_files.push(PathBuf::from("explain.json"));
    if study.runs.len() > 1 {
        extra_files.extend(write_seeds(&study.runs, out_dir)?);
    }
    let figures: Vec<FigureRef> = rendered.into_iter().map(|r| r.figure).collect();
    let blocks = reproduction::blocks(study, &figures);
    write_report_with(first, main_figures, blocks, extra_files, out_dir)
}

/// Writes the whole report directory for `results` into `out_dir` (created if needed).
pub fn write_report(results: &StudyResults, out_dir: &Path) -> Result<ReportFiles, ReportError> {
    fs::create_dir_all(out_dir).map_err(|e| io_error(out_dir, e))?;
    let rendered = render_figures(&figures::figures(results), out_dir)?;
    write_report_with(results, rendered, Vec::new(), Vec::new(), out_dir)
}

/// Figures are independent files: rendered in parallel, kept in report order.
fn render_figures(
    figures: &[figures::Figure],
    out_dir: &Path,
) -> Result<Vec<RenderedFigure>, ReportError> {
    figures
        .par_iter()
        .map(|f| render_figure(f, out_dir))
        .collect()
}

/// [`write_report`] with the study's figures already `rendered` into `out_dir` (which exists
/// therefore), `extra` blocks after Table 2 and `extra_files` (already written) listed in
/// run.json.
fn write_report_with(
    results: &StudyResults,
    rendered: Vec<RenderedFigure>,
    extra: Vec<Block>,
    extra_files: Vec<PathBuf>,
    out_dir: &Path,
) -> Result<ReportFiles, ReportError> {
    let mut files: Vec<PathBuf> = extra_files;

    let table1 = tables::prediction(results);
    let table2 = tables::tracking(results);
    for (name, text) in [
        ("table1_prediction.md", &table1.md),
        ("table1_prediction.tex", &table1.tex),
        ("table1_prediction.csv", &table1.csv),
        ("table2_tracking.md", &table2.md),
        ("table2_tracking.tex", &table2.tex),
        ("table2_tracking.csv", &table2.csv),
    ] {
        write_atomic(&out_dir.join(name), text.as_bytes())?;
        files.push(PathBuf::from(name));
    }

    for r in &rendered {
        files.extend(r.files.iter().cloned());
    }

    let doc = build_document(results, &table1.table, &table2.table, &rendered, extra);
    write_atomic(
        &out_dir.join("report.md"),
        markdown::render(&doc).as_bytes(),
    )?;
    files.push(PathBuf::from("report.md"));
    write_atomic(&out_dir.join("report.html"), html::render(&doc).as_bytes())?;
    files.push(PathBuf::from("report.html"));

    // The configuration as TOML, reusable as `ltvkit paper --config config.toml`.
    let config_path = out_dir.join("config.toml");
    let config_toml = toml::to_string(&results.config).map_err(|e| ReportError::Render {
        path: config_path.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&config_path, config_toml.as_bytes())?;
    files.push(PathBuf::from("config.toml"));

    files.push(PathBuf::from("run.json"));
    let run = run_json::run_json(results, &files);
    let json_path = out_dir.join("run.json");
    let text = serde_json::to_string_pretty(&run).map_err(|e| ReportError::Render {
        path: json_path.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&json_path, format!("{text}\n").as_bytes())?;

    Ok(ReportFiles {
        dir: out_dir.to_path_buf(),
        files,
    })
}

fn settings(results: &StudyResults) -> Vec<String> {
    let c = &results.config;
    let p = &c.plant;
    let steps = p
        .steps()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "invalid".to_string());
    let split = |name: &str, s: &crate::config::SplitConfig| {
        format!(
            "{name}: {} forced + {} free trajectories, chirp {}–{} rad/s, measurement noise σ_m = {}",
            s.forced, s.free, s.omega0, s.omega1, s.measurement_noise_std
        )
    };
    let grid =
        |g: &ltvkit::tune::LogGrid| format!("logspace({}, {}, {})", g.start, g.stop, g.points);
    let t = &c.tuning;
    let reference: Vec<String> = c
        .control
        .reference
        .iter()
        .map(|s| format!("{} sin({} t)", s.amplitude, s.frequency))
        .collect();
    let ics: Vec<String> = c
        .control
        .initial_conditions
        .iter()
        .map(|[z, v]| format!("({z}, {v})"))
        .collect();
    vec![
        format!("seed: {}", c.seed),
        format!("quick mode: {}", if results.quick { "yes" } else { "no" }),
        format!("ltvkit version: {}", env!("CARGO_PKG_VERSION")),
        format!(
            "plant: dt = {} s, horizon T = {} s (N = {steps} steps), m = {}, C_s = {}, C_d = {}, \
             ω_p = {} rad/s, RK4 substeps = {}",
            p.dt, p.horizon, p.mass, p.spring, p.damping, p.omega_p, p.substeps
        ),
        format!(
            "excitation: chirp amplitude {}, input noise σ_c = {}",
            c.excitation.amplitude, c.excitation.noise_std
        ),
        split("train", &c.splits.train),
        split("validation", &c.splits.validation),
        split("test", &c.splits.test),
        split("ensemble", &c.splits.ensemble),
        format!(
            "tuning grids: COSMIC λ {}, LTVModels λ {}, TVERA p = q ∈ {:?}, TVOKID o ∈ {:?} x p = q ∈ {:?}",
            grid(&t.cosmic_lambda),
            grid(&t.tv_lambda),
            t.tvera_pq,
            t.tvokid_order,
            t.tvokid_pq
        ),
        format!(
            "LQR: q_x = {}, q_v/q_x = {}, r/q_x = {}; reference r1(t) = {}; initial conditions {}",
            c.control.q_x,
            c.control.q_v_ratio,
            c.control.r_ratio,
            reference.join(" + "),
            ics.join(", ")
        ),
    ]
}

fn timing_tables(results: &StudyResults) -> (Table, Table) {
    let mut stages = Table {
        header: vec!["Stage".into(), "Seconds".into()],
        ..Table::default()
    };
    for t in &results.timings {
        stages.rows.push(vec![
            Cell::plain(&t.stage),
            Cell::plain(format::seconds(t.seconds)),
        ]);
    }
    let total: f64 = results.timings.iter().map(|t| t.seconds).sum();
    stages.rows.push(vec![
        Cell::bold_if("total", true),
        Cell::bold_if(format::seconds(total), true),
    ]);

    // Models as rows, scenarios as columns; a model absent from a scenario shows "-".
    let mut fits = Table {
        header: std::iter::once("Model (tuning + fit seconds)".to_string())
            .chain(
                results
                    .scenarios
                    .iter()
                    .map(|s| s.scenario.label().to_string()),
            )
            .collect(),
        ..Table::default()
    };
    let mut ids: Vec<ModelId> = Vec::new();
    for s in &results.scenarios {
        for m in &s.models {
            if !ids.contains(&m.model) {
                ids.push(m.model);
            }
        }
    }
    for id in ids {
        let mut row = vec![Cell::plain(id.name())];
        for s in &results.scenarios {
            row.push(Cell::plain(
                s.models
                    .iter()
                    .find(|m| m.model == id)
                    .map(|m| format::seconds(m.fit_seconds))
                    .unwrap_or_else(|| "-".to_string()),
            ));
        }
        fits.rows.push(row);
    }
    (stages, fits)
}

fn build_document(
    results: &StudyResults,
    table1: &Table,
    table2: &Table,
    rendered: &[RenderedFigure],
    extra: Vec<Block>,
) -> Document {
    let found = findings::findings(results);
    let mut blocks = vec![
        Block::Paragraph(format!(
            "Generated by ltvkit {} (ltvkit paper{}) from the study's results; every number and \
             every sentence of the findings below is computed, none is written by hand.",
            env!("CARGO_PKG_VERSION"),
            if results.quick { " --quick" } else { "" }
        )),
        Block::Heading(2, "Settings".into()),
        Block::Bullets(settings(results)),
        Block::Heading(2, "Findings".into()),
        Block::Paragraph(found.summary.clone()),
        Block::Heading(3, "Prediction (Table 1)".into()),
        Block::Bullets(found.prediction.clone()),
        Block::Heading(3, "Tracking (Table 2)".into()),
        Block::Bullets(found.tracking.clone()),
        Block::Heading(2, "Table 1: test trajectory prediction loss".into()),
        Block::Paragraph(
            "Mean and standard deviation over the test trajectories of the per-trajectory RMSE of \
             the open-loop prediction from the true initial state, with the hyperparameters chosen \
             on the validation split. Bold: lowest mean (and lowest std) among the identified models \
             of each scenario. Files: table1_prediction.md, .tex, .csv."
                .into(),
        ),
        Block::Table(table1.clone()),
        Block::Heading(2, "Table 2: closed-loop reference tracking".into()),
        Block::Paragraph(
            "Absolute position tracking error |x1 − r1| of the finite-horizon LQR designed on each \
             model and run on the true plant, over all initial conditions and steps. Bold: lowest \
             value per scenario and column. Files: table2_tracking.md, .tex (rows in the format of \
             the paper's errors.tex), .csv."
                .into(),
        ),
        Block::Table(table2.clone()),
    ];
    blocks.extend(extra);
    blocks.push(Block::Heading(2, "Figures".into()));
    let mut group = "";
    for r in rendered {
        if r.group != group {
            group = r.group;
            blocks.push(Block::Heading(3, group.to_string()));
        }
        blocks.push(Block::Figure(r.figure.clone()));
    }
    let (stages, fits) = timing_tables(results);
    blocks.extend([
        Block::Heading(2, "Timings".into()),
        Block::Paragraph(
            "Wall-clock seconds (not deterministic; they appear only here and in run.json). The \
             explaining experiments run beside the stages and share their threads."
                .into(),
        ),
        Block::Table(stages),
        Block::Heading(3, "Tuning and fit time per model and scenario".into()),
        Block::Table(fits),
        Block::Heading(2, "Configuration".into()),
        Block::Paragraph(
            "The full configuration the study ran with (also in run.json, and in config.toml, \
             which ltvkit paper --config accepts)."
                .into(),
        ),
        Block::Code {
            language: "toml".into(),
            text: toml::to_string(&results.config).unwrap_or_else(|e| {
                format!("# the configuration could not be written as TOML: {e}\n")
            }),
        },
    ]);
    Document {
        title: "ltvkit paper: LTV identification and LQR tracking study".into(),
        blocks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::Scenario;
    use testdata::MODELS;

    const SCENARIOS: [Scenario; 5] = Scenario::ALL;

    const TABLE_FILES: [&str; 6] = [
        "table1_prediction.md",
        "table1_prediction.tex",
        "table1_prediction.csv",
        "table2_tracking.md",
        "table2_tracking.tex",
        "table2_tracking.csv",
    ];

    fn written(steps: usize) -> (tempfile::TempDir, ReportFiles) {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("report");
        let files = write_report(&testdata::results(steps), &out).unwrap();
        (dir, files)
    }

    fn read(files: &ReportFiles, name: &str) -> String {
        fs::read_to_string(files.dir.join(name)).unwrap()
    }

    #[test]
    fn every_file_exists_and_is_well_formed() {
        let start = std::time::Instant::now();
        let (_dir, files) = written(1000);
        eprintln!("report written in {:.2} s", start.elapsed().as_secs_f64());
        for name in
            TABLE_FILES
                .iter()
                .chain(&["report.md", "report.html", "run.json", "config.toml"])
        {
            assert!(
                files.files.contains(&PathBuf::from(name)),
                "{name} not listed"
            );
        }
        let svgs = files
            .files
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "svg"));
        // 5 schedules, 5 variations, 5 ECDFs, 2 λ figures, 5 responses.
        assert_eq!(svgs.count(), 22);
        for rel in &files.files {
            let path = files.dir.join(rel);
            let bytes = fs::read(&path).unwrap();
            assert!(!bytes.is_empty(), "{} is empty", rel.display());
            match rel.extension().and_then(|e| e.to_str()) {
                Some("png") => assert!(
                    bytes.starts_with(&[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n']),
                    "{} is not a PNG",
                    rel.display()
                ),
                Some("svg") => {
                    let text = String::from_utf8(bytes).unwrap();
                    assert!(text.contains("<svg"), "{}", rel.display());
                    assert!(text.trim_end().ends_with("</svg>"), "{}", rel.display());
                    assert_eq!(text.matches("<svg").count(), text.matches("</svg>").count());
                }
                _ => {}
            }
            if rel.starts_with("figures") {
                let stem = rel.file_stem().unwrap().to_string_lossy().into_owned();
                assert!(files.dir.join("data").join(format!("{stem}.csv")).exists());
            }
        }
        // No temporary file is left behind.
        for sub in ["", "figures", "data"] {
            for entry in fs::read_dir(files.dir.join(sub)).unwrap() {
                let name = entry.unwrap().file_name().to_string_lossy().into_owned();
                assert!(!name.contains(".tmp"), "leftover {name}");
            }
        }
        let html = read(&files, "report.html");
        assert_eq!(html.matches("<svg").count(), 22);
        assert!(!html.contains("<script") && !html.contains("<link") && !html.contains("src="));
        assert!(html.contains("<table>") && html.contains("COSMIC"));
        let md = read(&files, "report.md");
        assert!(md.contains("(figures/ecdf_ltv.svg)"));
        assert!(
            md.contains("| tuning | 20.500 |")
                && md.contains("| COSMIC | 0.050 | 0.050 |")
                && md.contains("seed: 42")
        );
        let run: serde_json::Value = serde_json::from_str(&read(&files, "run.json")).unwrap();
        assert_eq!(run["seed"], 42);
        assert_eq!(run["version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(run["config"]["plant"]["dt"], 0.01);
        assert_eq!(run["timings"][1]["seconds"], 20.5);
        let config: crate::Config = toml::from_str(&read(&files, "config.toml")).unwrap();
        assert_eq!(config, crate::Config::default());
        assert_eq!(
            run["scenarios"][2]["models"][0]["prediction_status"],
            "diverged"
        );
        assert_eq!(
            run["scenarios"][4]["models"][1]["prediction_status"],
            "failed"
        );
        assert_eq!(run["files"].as_array().unwrap().len(), files.files.len());
    }

    #[test]
    fn tables_hold_every_scenario_and_model() {
        let (_dir, files) = written(100);
        let csv1 = read(&files, "table1_prediction.csv");
        let mut reader = csv::Reader::from_reader(csv1.as_bytes());
        let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
        assert_eq!(rows.len(), SCENARIOS.len() * MODELS.len());
        for scenario in SCENARIOS.map(|s| s.name()) {
            for key in MODELS.map(|(id, _)| id.key()) {
                let row = rows
                    .iter()
                    .find(|r| &r[0] == scenario && &r[3] == key)
                    .unwrap_or_else(|| panic!("{scenario}/{key} missing"));
                let expected = match (scenario, key) {
                    ("nld", "tvera") => "diverged",
                    ("reconfig", "tvokid") => "failed",
                    _ => "ok",
                };
                assert_eq!(&row[6], expected, "{scenario}/{key}");
            }
        }
        // Exactly one best identified model per scenario, and it is the known one.
        let best: Vec<(&str, &str)> = rows
            .iter()
            .filter(|r| &r[11] == "true")
            .map(|r| (r.get(0).unwrap(), r.get(3).unwrap()))
            .collect();
        assert_eq!(
            best,
            vec![
                ("ltv", "cosmic"),
                ("nl", "tv"),
                ("nld", "cosmic"),
                ("inst-reconfig", "cosmic"),
                ("reconfig", "cosmic")
            ]
        );

        let md1 = read(&files, "table1_prediction.md");
        let body: Vec<&str> = md1.lines().filter(|l| l.starts_with("| ")).collect();
        assert_eq!(body.len(), 1 + SCENARIOS.len() * MODELS.len());
        assert!(md1.contains("| LTV | **COSMIC** | identified | lambda=1e-2 | **0.0145** |"));
        assert!(md1.contains("failed: too few forced runs: need 12, have 8"));
        assert!(md1.contains("diverged on 1 of 3 test trajectories"));

        let tex1 = read(&files, "table1_prediction.tex");
        assert_eq!(tex1.lines().filter(|l| l.contains(" & mean & ")).count(), 5);
        assert!(tex1.contains("\\textbf{LTI least squares}"));
        let ltv_mean = tex1
            .lines()
            .find(|l| l.starts_with("LTV \\eqref{eq:LTV:cont} & mean"))
            .unwrap();
        assert_eq!(ltv_mean.matches(" & ").count(), 1 + MODELS.len());
        assert!(ltv_mean.contains("\\textbf{0.0145}"));
        assert!(tex1.contains("& failed &") && tex1.contains("& diverged &"));

        let tex2 = read(&files, "table2_tracking.tex");
        let lines: Vec<&str> = tex2.lines().collect();
        assert_eq!(lines.iter().filter(|l| **l == "\\hline").count(), 4);
        let rows2: Vec<&str> = lines.iter().copied().filter(|l| *l != "\\hline").collect();
        assert_eq!(rows2.len(), SCENARIOS.len() * MODELS.len());
        for row in &rows2 {
            // `System & Controller & Mean & std & RMSE \\` with tab-separated ampersands.
            let cells: Vec<&str> = row.split("\t&\t").collect();
            assert_eq!(cells.len(), 5, "{row:?}");
            assert!(row.ends_with(" \\\\"), "{row:?}");
            for cell in &cells[1..] {
                assert!(cell.starts_with(' '), "{row:?}");
            }
        }
        // Paper order within each scenario, equation reference on the first row only.
        for (i, (scenario, label)) in SCENARIOS.map(|s| (s.name(), s.label())).iter().enumerate() {
            let group = &rows2[i * MODELS.len()..(i + 1) * MODELS.len()];
            assert!(
                group[0].starts_with(&format!("{label} \\eqref{{")),
                "{scenario}"
            );
            assert!(group[0].contains("\t&\t \\textbf{COSMIC}\t&\t "));
            assert!(group[1].starts_with(&format!("{label}\t&\t Linearization\t&\t ")));
            assert!(group[2].starts_with(&format!("{label}\t&\t Time-invariant\t&\t ")));
        }
        // Synthetic tracking errors grow with the model index: TVERA is best on LTV, COSMIC is not.
        assert!(
            rows2[0].ends_with("\t&\t 0.2308 \t&\t 0.0172 \t&\t 0.2314 \\\\"),
            "{}",
            rows2[0]
        );
        assert!(rows2[3].starts_with("LTV\t&\t TVERA\t&\t \\textbf{0.1868} \t&\t \\textbf{0.0139}"));
        assert!(tex2.contains("TVERA/TVOKID\t&\t -- \t&\t -- \t&\t -- \\\\"));
        assert!(tex2.contains("TVERA\t&\t diverged \t&\t diverged \t&\t diverged \\\\"));

        let csv2 = read(&files, "table2_tracking.csv");
        assert_eq!(csv2.lines().count(), 1 + SCENARIOS.len() * MODELS.len());
    }

    #[test]
    fn table_and_figure_data_files_are_byte_identical_between_runs() {
        let (_a, first) = written(200);
        let (_b, second) = written(200);
        assert_eq!(first.files, second.files);
        for rel in &first.files {
            let name = rel.to_string_lossy();
            if TABLE_FILES.contains(&name.as_ref())
                || name.starts_with("data")
                || name.ends_with(".svg")
            {
                assert_eq!(
                    fs::read(first.dir.join(rel)).unwrap(),
                    fs::read(second.dir.join(rel)).unwrap(),
                    "{name} differs"
                );
            }
        }
        // The table files hold no timing.
        for name in TABLE_FILES {
            assert!(!read(&first, name).contains("20.5"), "{name}");
        }
    }

    #[test]
    fn findings_name_the_best_method_and_ratios() {
        let f = findings::findings(&testdata::results(50));
        assert_eq!(
            f.prediction[0],
            "LTV: COSMIC has the lowest mean test loss among the identified models (0.0145), \
             29.6× lower than the runner-up COSMIC single trajectory (0.4290), and 1.66× lower \
             than Linearization (0.0240)."
        );
        assert!(f.prediction[1].starts_with("NL: LTVModels has the lowest mean test loss"));
        assert!(
            f.prediction[2].ends_with("Diverged: TVERA."),
            "{}",
            f.prediction[2]
        );
        assert!(
            f.prediction[4].ends_with("Failed: TVERA/TVOKID."),
            "{}",
            f.prediction[4]
        );
        assert_eq!(
            f.summary,
            "Lowest mean test prediction loss among the identified models: COSMIC in 4 of 5 \
             (LTV, NLD, LTV inst reconfig, LTV reconfig); LTVModels in 1 of 5 (NL)."
        );
        // Reconfiguration: Time-invariant tracks with errors 13, 14, 15 -> RMSE sqrt(590/3).
        let ti = (590.0f64 / 3.0).sqrt();
        let cosmic = TrackingForTest::rmse(4, 1.0 + 0.25 * 4.0);
        let expected = format!(
            "{}× lower than Time-invariant ({})",
            format::ratio(ti / cosmic),
            format::value(ti)
        );
        assert!(
            f.tracking[4].contains(&expected),
            "{}\n{expected}",
            f.tracking[4]
        );
        let (c, l, ti0) = (
            TrackingForTest::rmse(4, 1.0),
            TrackingForTest::rmse(6, 1.0),
            TrackingForTest::rmse(7, 1.0),
        );
        assert_eq!(
            f.tracking[0],
            format!(
                "LTV: the tracking RMSE of the COSMIC controller is {}, {}× lower than Linearization \
                 ({}) and {}× lower than Time-invariant ({}); the lowest RMSE is that of TVERA ({}).",
                format::value(c),
                format::ratio(l / c),
                format::value(l),
                format::ratio(ti0 / c),
                format::value(ti0),
                format::value(TrackingForTest::rmse(0, 1.0)),
            )
        );
    }

    /// The synthetic COSMIC tracking errors, recomputed by hand: (0.17 + 0.01 mi)(1 + 0.1 (i mod 3)) s.
    struct TrackingForTest;
    impl TrackingForTest {
        fn rmse(mi: usize, scale: f64) -> f64 {
            let e = |i: usize| (0.17 + 0.01 * mi as f64) * (1.0 + (i % 3) as f64 * 0.1) * scale;
            ((0..100).map(|i| e(i) * e(i)).sum::<f64>() / 100.0).sqrt()
        }
    }

    #[test]
    fn unwritable_directory_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let blocker = dir.path().join("not-a-dir");
        fs::write(&blocker, b"x").unwrap();
        let err = write_report(&testdata::results(20), &blocker).unwrap_err();
        assert!(err.to_string().contains("not-a-dir"), "{err}");
    }

    #[test]
    fn degenerate_scenario_data_renders_without_panic() {
        let mut results = testdata::results(20);
        for s in results.scenarios.iter_mut() {
            s.schedule.time.clear();
            s.schedule.mass = vec![f64::NAN];
            s.time.clear();
            s.reference.clear();
            s.variation_cosmic = vec![0.0, f64::INFINITY, -1.0];
            s.variation_linearization.clear();
            s.cosmic_sweep.clear();
            s.reconfiguration_times = vec![f64::NAN, 1e300];
            for m in s.models.iter_mut() {
                m.residuals = vec![0.0, f64::INFINITY];
                m.responses = vec![vec![f64::NAN; 3]];
                if let Some(l) = m.test_loss.as_mut() {
                    l.mean = f64::NAN;
                }
                m.tracking = Some(ltvkit::metrics::TrackingStats {
                    mean: f64::NAN,
                    std: 0.0,
                    rmse: f64::INFINITY,
                });
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let files = write_report(&results, dir.path()).unwrap();
        let md = read(&files, "report.md");
        assert!(md.contains("no identified model produced a finite test loss"));
        assert!(md.contains("the COSMIC closed loop diverged"));
        assert!(read(&files, "table2_tracking.tex").contains("diverged"));
    }

    #[test]
    fn empty_study_still_writes_a_report() {
        let mut results = testdata::results(20);
        results.scenarios.clear();
        results.timings.clear();
        let dir = tempfile::tempdir().unwrap();
        let files = write_report(&results, dir.path()).unwrap();
        assert!(files.dir.join("report.md").exists());
        assert!(
            read(&files, "report.md").contains("No identified model produced a finite test loss")
        );
    }
}
