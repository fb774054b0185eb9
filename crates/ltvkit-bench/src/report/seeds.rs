//! The study over several seeds: `seeds.md` and `seeds.csv` (each cell's mean and 95 % interval
//! over seeds), and every seed's own tables under `data/seeds/<seed>/`.

use std::path::{Path, PathBuf};

use crate::published;
use crate::study::{summarize, OverSeeds, StudyResults};

use super::document::{Cell, Table};
use super::format::{csv_value, value};
use super::tables::{self, csv_string};
use super::{write_atomic, ReportError};

/// `mean ± half-width`, or why there is none.
fn interval(cell: &OverSeeds) -> String {
    match (cell.mean, cell.half_width) {
        // Equal values leave a round-off half-width; it is shown as the zero it is.
        (Some(mean), Some(half)) if half.is_finite() => {
            let half = if half <= 1e-12 * mean.abs() {
                0.0
            } else {
                half
            };
            format!("{} ± {}", value(mean), value(half))
        }
        (Some(mean), _) => format!("{} (one seed)", value(mean)),
        _ => "no finite value".to_string(),
    }
}

/// Every cell over the seeds beside the paper's value, as a report table and as CSV rows
/// (header first).
pub fn summary(runs: &[StudyResults]) -> (Table, Vec<Vec<String>>) {
    let summary = summarize(runs);
    let mut table = Table {
        header: [
            "Scenario",
            "Method",
            "Test loss (mean ± 95 %)",
            "Seeds without",
            "Paper",
            "Tracking mean error (mean ± 95 %)",
            "Seeds without",
            "Paper",
            "Best identified",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
        group_starts: Vec::new(),
    };
    let mut csv_rows = vec![[
        "scenario",
        "key",
        "test_loss_mean",
        "test_loss_half_width",
        "test_loss_seeds_without",
        "paper_test_loss_mean",
        "tracking_mean",
        "tracking_mean_half_width",
        "tracking_mean_seeds_without",
        "paper_tracking_mean",
        "best_identified",
        "seeds",
    ]
    .map(String::from)
    .to_vec()];
    let mut last = None;
    for m in &summary {
        if last != Some(m.scenario) {
            table.group_starts.push(table.rows.len());
            last = Some(m.scenario);
        }
        let paper_loss = published::prediction(m.scenario, m.model).map(|(mean, _)| mean);
        let paper_tracking = published::tracking(m.scenario, m.model).map(|(mean, _, _)| mean);
        let shown = |v: Option<f64>| v.map(value).unwrap_or_else(|| "-".to_string());
        table.rows.push(vec![
            Cell::plain(m.scenario.label()),
            Cell::plain(m.model.name()),
            Cell::plain(interval(&m.test_loss)),
            Cell::plain(m.test_loss.missing.to_string()),
            Cell::plain(shown(paper_loss)),
            Cell::plain(interval(&m.tracking_mean)),
            Cell::plain(m.tracking_mean.missing.to_string()),
            Cell::plain(shown(paper_tracking)),
            Cell::plain(format!("{} of {}", m.best_identified, runs.len())),
        ]);
        let number = |v: Option<f64>| v.map(csv_value).unwrap_or_default();
        csv_rows.push(vec![
            m.scenario.name().to_string(),
            m.model.key().to_string(),
            number(m.test_loss.mean),
            number(m.test_loss.half_width),
            m.test_loss.missing.to_string(),
            number(paper_loss),
            number(m.tracking_mean.mean),
            number(m.tracking_mean.half_width),
            m.tracking_mean.missing.to_string(),
            number(paper_tracking),
            m.best_identified.to_string(),
            runs.len().to_string(),
        ]);
    }
    (table, csv_rows)
}

/// Each of the paper's claims with the seeds in which it holds, one line each.
pub fn claims(runs: &[StudyResults]) -> Vec<String> {
    published::claims(runs)
        .iter()
        .map(|c| format!("{}: holds in {} of {} seeds.", c.claim, c.holds, c.of))
        .collect()
}

/// What the summary's columns mean.
pub const SUMMARY_NOTE: &str = "Each cell: the mean over the seeds with a finite value and the \
     half-width of its 95 % interval (Student's t); \"seeds without\" counts seeds whose fit \
     failed or whose rollout or closed loop diverged; \"paper\" is the value the paper \
     publishes (Table 1's mean test loss, Table 2's mean tracking error); \"best identified\" \
     counts the seeds in which the model had the lowest mean test loss of the identified \
     models.";

/// Writes the summary over `runs` (one study per seed, in order) and each seed's tables into
/// `out_dir`; returns the paths written, relative to `out_dir`.
pub fn write_seeds(runs: &[StudyResults], out_dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    for run in runs {
        let dir = PathBuf::from("data")
            .join("seeds")
            .join(run.config.seed.to_string());
        for (name, text) in [
            ("table1_prediction.csv", tables::prediction(run).csv),
            ("table2_tracking.csv", tables::tracking(run).csv),
        ] {
            write_atomic(&out_dir.join(&dir).join(name), text.as_bytes())?;
            files.push(dir.join(name));
        }
    }
    let seeds: Vec<String> = runs.iter().map(|r| r.config.seed.to_string()).collect();
    let (table, csv_rows) = summary(runs);
    let claims: String = claims(runs).iter().map(|c| format!("- {c}\n")).collect();
    let md = format!(
        "# Over seeds {}\n\n{SUMMARY_NOTE} Each seed's tables are in data/seeds/.\n\n{}\n\
         ## The paper's claims\n\n{claims}",
        seeds.join(", "),
        super::markdown::table(&table)
    );
    for (name, text) in [("seeds.md", md), ("seeds.csv", csv_string(csv_rows))] {
        write_atomic(&out_dir.join(name), text.as_bytes())?;
        files.push(PathBuf::from(name));
    }
    Ok(files)
}
