//! Table 1 (test prediction loss) and Table 2 (closed-loop tracking) as Markdown, LaTeX and CSV.
//!
//! The files hold only deterministic numbers (no timings) in fixed formats, so two runs with the
//! same seed give byte-identical files. Best values are compared on their printed form, so equal
//! printed values are all marked, as in the paper.

use crate::plant::Scenario;
use crate::study::{ModelId, ModelKind, ModelResults, ScenarioResults, StudyResults};
use ltvkit::metrics::DIVERGENCE_FACTOR;

use super::document::{Cell, Table};
use super::format::{csv_value, tex, value};

/// One table in its three file formats plus the document form used by the report.
#[derive(Debug, Clone)]
pub struct TableFiles {
    pub md: String,
    pub tex: String,
    pub csv: String,
    pub table: Table,
}

/// The paper's Table 2 puts these controller models first, in this order.
pub const PAPER_CONTROLLERS: [ModelId; 3] =
    [ModelId::Cosmic, ModelId::Linearization, ModelId::NominalLti];

/// Paper equation labels, so `table2_tracking.tex` can replace the paper's `errors.tex`.
fn equation_label(scenario: Scenario) -> &'static str {
    match scenario {
        Scenario::Ltv => "eq:LTV:cont",
        Scenario::Nl => "eq:NL:cont",
        Scenario::Nld => "eq:NLD:cont",
        Scenario::InstReconfig => "eq:inst_reconfig:cont",
        Scenario::Reconfig => "eq:reconfig:cont",
    }
}

/// How a model did on the test split.
#[derive(Debug, Clone, PartialEq)]
pub enum Prediction {
    Ok { mean: f64, std: f64 },
    Diverged { trajectories: usize, of: usize },
    Failed(String),
}

impl Prediction {
    pub fn of(m: &ModelResults) -> Self {
        if let Some(reason) = &m.failure {
            return Prediction::Failed(reason.clone());
        }
        match &m.test_loss {
            None => Prediction::Failed("no model was fitted".to_string()),
            Some(loss) if loss.mean.is_finite() && loss.std.is_finite() => Prediction::Ok {
                mean: loss.mean,
                std: loss.std,
            },
            Some(loss) => Prediction::Diverged {
                trajectories: loss.diverged,
                of: loss.per_trajectory.len(),
            },
        }
    }

    pub fn mean(&self) -> Option<f64> {
        match self {
            Prediction::Ok { mean, .. } => Some(*mean),
            _ => None,
        }
    }

    fn std(&self) -> Option<f64> {
        match self {
            Prediction::Ok { std, .. } => Some(*std),
            _ => None,
        }
    }
}

/// The printed minimum of `values` (None entries ignored).
fn printed_min(values: impl Iterator<Item = Option<f64>>) -> Option<String> {
    values
        .flatten()
        .filter(|v| v.is_finite())
        .min_by(f64::total_cmp)
        .map(value)
}

fn is_best(v: Option<f64>, best: &Option<String>) -> bool {
    matches!((v, best), (Some(v), Some(b)) if v.is_finite() && value(v) == *b)
}

fn kind_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Identified => "identified",
        ModelKind::Baseline => "baseline",
    }
}

/// Printed best mean and std of the identified models of one scenario.
struct PredictionBest {
    mean: Option<String>,
    std: Option<String>,
}

fn prediction_best(s: &ScenarioResults) -> PredictionBest {
    let identified = || {
        s.models
            .iter()
            .filter(|m| m.model.kind() == ModelKind::Identified)
            .map(Prediction::of)
    };
    PredictionBest {
        mean: printed_min(identified().map(|p| p.mean())),
        std: printed_min(identified().map(|p| p.std())),
    }
}

pub(super) fn csv_string(rows: Vec<Vec<String>>) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    for row in rows {
        // Writing to a Vec cannot fail for I/O reasons, and every row has the header's width.
        if w.write_record(&row).is_err() {
            break;
        }
    }
    let bytes = w.into_inner().unwrap_or_default();
    String::from_utf8(bytes).unwrap_or_default()
}

/// Table 1: test trajectory prediction loss per scenario and model.
pub fn prediction(results: &StudyResults) -> TableFiles {
    let mut table = Table {
        header: [
            "Scenario",
            "Method",
            "Kind",
            "Hyperparameters",
            "Mean",
            "Std",
            "Note",
        ]
        .map(String::from)
        .to_vec(),
        ..Table::default()
    };
    let mut csv_rows = vec![[
        "scenario",
        "label",
        "method",
        "key",
        "kind",
        "hyperparameters",
        "status",
        "mean",
        "std",
        "diverged_trajectories",
        "test_trajectories",
        "best",
        "failure",
    ]
    .map(String::from)
    .to_vec()];

    for s in &results.scenarios {
        table.group_starts.push(table.rows.len());
        let best = prediction_best(s);
        for m in &s.models {
            let p = Prediction::of(m);
            let identified = m.model.kind() == ModelKind::Identified;
            let best_mean = identified && is_best(p.mean(), &best.mean);
            let best_std = identified && is_best(p.std(), &best.std);
            let hyper = if m.hyperparameters.is_empty() {
                "-".to_string()
            } else {
                m.hyperparameters.clone()
            };
            let (mean, std, note) = match &p {
                Prediction::Ok { mean, std } => (
                    value(*mean),
                    value(*std),
                    [
                        best_mean.then(|| "best identified".to_string()),
                        m.grid_edge.clone(),
                    ]
                    .into_iter()
                    .flatten()
                    .collect::<Vec<_>>()
                    .join("; "),
                ),
                Prediction::Diverged { trajectories, of } => (
                    "diverged".to_string(),
                    "diverged".to_string(),
                    format!("diverged on {trajectories} of {of} test trajectories"),
                ),
                Prediction::Failed(reason) => (
                    "failed".to_string(),
                    "failed".to_string(),
                    format!("failed: {reason}"),
                ),
            };
            table.rows.push(vec![
                Cell::plain(s.scenario.label()),
                Cell::bold_if(m.model.name(), best_mean),
                Cell::plain(kind_name(m.model.kind())),
                Cell::plain(hyper),
                Cell::bold_if(mean, best_mean),
                Cell::bold_if(std, best_std),
                Cell::plain(note),
            ]);

            let (status, cmean, cstd, diverged, count, failure) = match (&p, &m.test_loss) {
                (Prediction::Ok { .. } | Prediction::Diverged { .. }, Some(loss)) => (
                    if matches!(p, Prediction::Ok { .. }) {
                        "ok"
                    } else {
                        "diverged"
                    },
                    csv_value(loss.mean),
                    csv_value(loss.std),
                    loss.diverged.to_string(),
                    loss.per_trajectory.len().to_string(),
                    String::new(),
                ),
                (Prediction::Failed(reason), _) => failed_csv(reason),
                // `Prediction::of` maps a missing loss to `Failed`.
                (_, None) => failed_csv("no model was fitted"),
            };
            csv_rows.push(vec![
                s.scenario.name().to_string(),
                s.scenario.label().to_string(),
                m.model.name().to_string(),
                m.model.key().to_string(),
                kind_name(m.model.kind()).to_string(),
                m.hyperparameters.clone(),
                status.to_string(),
                cmean,
                cstd,
                diverged,
                count,
                best_mean.to_string(),
                failure,
            ]);
        }
    }

    let md = format!(
        "# Table 1: test trajectory prediction loss\n\n\
         Mean and standard deviation over the test trajectories of the per-trajectory RMSE of the \
         open-loop prediction from the true initial state. Bold: lowest mean (and lowest std) among \
         the identified models of each scenario. A prediction has diverged once a state is not \
         finite or exceeds {:e} times the largest recorded state (at least 1).\n\n{}",
        DIVERGENCE_FACTOR,
        super::markdown::table(&table)
    );
    TableFiles {
        md,
        tex: prediction_tex(results),
        csv: csv_string(csv_rows),
        table,
    }
}

fn failed_csv(reason: &str) -> (&'static str, String, String, String, String, String) {
    (
        "failed",
        String::new(),
        String::new(),
        String::new(),
        String::new(),
        reason.to_string(),
    )
}

/// The paper's layout of Table 1: methods as columns, mean / std / hyperparameter rows per scenario.
fn prediction_tex(results: &StudyResults) -> String {
    // Union of the models, in order of first appearance.
    let mut columns: Vec<ModelId> = Vec::new();
    for s in &results.scenarios {
        for m in &s.models {
            if !columns.contains(&m.model) {
                columns.push(m.model);
            }
        }
    }
    let mut out = String::new();
    out.push_str(&format!(
        "\\begin{{tabular}}{{ll{}}}\n",
        "c".repeat(columns.len())
    ));
    out.push_str("\\hline\n\\textbf{System} & \\textbf{RMSE}");
    for id in &columns {
        out.push_str(&format!(" & \\textbf{{{}}}", tex(id.name())));
    }
    out.push_str(" \\\\\n\\hline\n");
    for s in &results.scenarios {
        let best = prediction_best(s);
        let find = |id: ModelId| s.models.iter().find(|m| m.model == id);
        let cell =
            |id: ModelId, pick: fn(&Prediction) -> Option<f64>, best: &Option<String>| match find(
                id,
            ) {
                None => "--".to_string(),
                Some(m) => {
                    let p = Prediction::of(m);
                    match &p {
                        Prediction::Failed(_) => "failed".to_string(),
                        Prediction::Diverged { .. } => "diverged".to_string(),
                        Prediction::Ok { .. } => {
                            let v = pick(&p);
                            let text = v.map(value).unwrap_or_default();
                            if m.model.kind() == ModelKind::Identified && is_best(v, best) {
                                format!("\\textbf{{{text}}}")
                            } else {
                                text
                            }
                        }
                    }
                }
            };
        let system = format!(
            "{} \\eqref{{{}}}",
            tex(s.scenario.label()),
            equation_label(s.scenario)
        );
        let mut mean_row = format!("{system} & mean");
        let mut std_row = " & std".to_string();
        let mut hyper_row = " & hyper.".to_string();
        for &id in &columns {
            mean_row.push_str(&format!(" & {}", cell(id, Prediction::mean, &best.mean)));
            std_row.push_str(&format!(" & {}", cell(id, Prediction::std, &best.std)));
            let h = find(id)
                .map(|m| m.hyperparameters.as_str())
                .filter(|h| !h.is_empty())
                .map(tex)
                .unwrap_or_else(|| "--".to_string());
            hyper_row.push_str(&format!(" & {h}"));
        }
        out.push_str(&format!(
            "{mean_row} \\\\\n{std_row} \\\\\n{hyper_row} \\\\\n\\hline\n"
        ));
    }
    out.push_str("\\end{tabular}\n");
    out
}

/// How the LQR designed on a model tracked.
#[derive(Debug, Clone, PartialEq)]
pub enum Tracking {
    Ok { mean: f64, std: f64, rmse: f64 },
    Diverged,
    Missing(String),
}

impl Tracking {
    pub fn of(m: &ModelResults) -> Self {
        match (&m.tracking, &m.failure) {
            (Some(t), _) if t.mean.is_finite() && t.std.is_finite() && t.rmse.is_finite() => {
                Tracking::Ok {
                    mean: t.mean,
                    std: t.std,
                    rmse: t.rmse,
                }
            }
            (Some(_), _) => Tracking::Diverged,
            (None, Some(reason)) => Tracking::Missing(format!("failed: {reason}")),
            (None, None) => Tracking::Missing("not run".to_string()),
        }
    }

    pub fn values(&self) -> Option<[f64; 3]> {
        match self {
            Tracking::Ok { mean, std, rmse } => Some([*mean, *std, *rmse]),
            _ => None,
        }
    }
}

/// The models of a scenario in Table 2 order: the paper's three controllers first, then the rest.
pub fn tracking_order(s: &ScenarioResults) -> Vec<&ModelResults> {
    let mut ordered: Vec<&ModelResults> = PAPER_CONTROLLERS
        .iter()
        .filter_map(|id| s.models.iter().find(|m| m.model == *id))
        .collect();
    ordered.extend(
        s.models
            .iter()
            .filter(|m| !PAPER_CONTROLLERS.contains(&m.model)),
    );
    ordered
}

/// Printed best (lowest) mean, std and RMSE over all controllers of a scenario.
fn tracking_best(models: &[&ModelResults]) -> [Option<String>; 3] {
    let values: Vec<Option<[f64; 3]>> = models.iter().map(|m| Tracking::of(m).values()).collect();
    [0, 1, 2].map(|c| printed_min(values.iter().map(|v| v.map(|v| v[c]))))
}

/// Table 2: closed-loop tracking error statistics per scenario and controller model.
pub fn tracking(results: &StudyResults) -> TableFiles {
    let mut table = Table {
        header: ["Scenario", "Controller", "Mean", "Std", "RMSE", "Note"]
            .map(String::from)
            .to_vec(),
        ..Table::default()
    };
    let mut csv_rows = vec![[
        "scenario",
        "label",
        "controller",
        "key",
        "kind",
        "status",
        "mean",
        "std",
        "rmse",
        "failure",
    ]
    .map(String::from)
    .to_vec()];
    let mut tex_out = String::new();

    for (si, s) in results.scenarios.iter().enumerate() {
        table.group_starts.push(table.rows.len());
        if si > 0 {
            tex_out.push_str("\\hline\n");
        }
        let models = tracking_order(s);
        let best = tracking_best(&models);
        for (row, m) in models.iter().enumerate() {
            let t = Tracking::of(m);
            let marks: [bool; 3] = match t.values() {
                Some(v) => [0, 1, 2].map(|c| is_best(Some(v[c]), &best[c])),
                None => [false; 3],
            };
            let texts: [String; 3] = match &t {
                Tracking::Ok { .. } => t.values().unwrap_or_default().map(value),
                Tracking::Diverged => ["diverged", "diverged", "diverged"].map(String::from),
                Tracking::Missing(_) => ["--", "--", "--"].map(String::from),
            };
            let note = match &t {
                Tracking::Missing(reason) => reason.clone(),
                Tracking::Diverged => "closed loop diverged".to_string(),
                Tracking::Ok { .. } => String::new(),
            };
            table.rows.push(vec![
                Cell::plain(s.scenario.label()),
                Cell::plain(m.model.name()),
                Cell::bold_if(&texts[0], marks[0]),
                Cell::bold_if(&texts[1], marks[1]),
                Cell::bold_if(&texts[2], marks[2]),
                Cell::plain(note),
            ]);

            let (status, nums, failure) = match (&t, &m.tracking) {
                (Tracking::Ok { .. }, Some(st)) => (
                    "ok",
                    [st.mean, st.std, st.rmse].map(csv_value),
                    String::new(),
                ),
                (Tracking::Diverged, Some(st)) => (
                    "diverged",
                    [st.mean, st.std, st.rmse].map(csv_value),
                    String::new(),
                ),
                (_, _) => (
                    "missing",
                    [String::new(), String::new(), String::new()],
                    m.failure.clone().unwrap_or_default(),
                ),
            };
            let [cm, cs, cr] = nums;
            csv_rows.push(vec![
                s.scenario.name().to_string(),
                s.scenario.label().to_string(),
                m.model.name().to_string(),
                m.model.key().to_string(),
                kind_name(m.model.kind()).to_string(),
                status.to_string(),
                cm,
                cs,
                cr,
                failure,
            ]);

            // The paper's errors.tex row format.
            let system = match row {
                0 => format!(
                    "{} \\eqref{{{}}}",
                    tex(s.scenario.label()),
                    equation_label(s.scenario)
                ),
                _ => tex(s.scenario.label()),
            };
            let controller = if m.model == ModelId::Cosmic {
                format!("\\textbf{{{}}}", tex(m.model.name()))
            } else {
                tex(m.model.name())
            };
            let cells: Vec<String> = texts
                .iter()
                .zip(marks)
                .map(|(text, bold)| {
                    if bold {
                        format!("\\textbf{{{text}}}")
                    } else {
                        text.clone()
                    }
                })
                .collect();
            tex_out.push_str(&format!(
                "{system}\t&\t {controller}\t&\t {} \t&\t {} \t&\t {} \\\\\n",
                cells[0], cells[1], cells[2]
            ));
        }
    }

    let md = format!(
        "# Table 2: closed-loop reference tracking\n\n\
         Mean, standard deviation and RMSE of the absolute position tracking error |x1 - r1| of the \
         finite-horizon LQR designed on each model and applied to the true plant, over all initial \
         conditions and steps. Bold: lowest value per scenario and column. A closed loop has \
         diverged once a state is not finite or exceeds {:e} times the largest reference value \
         (at least 1).\n\n{}",
        DIVERGENCE_FACTOR,
        super::markdown::table(&table)
    );
    TableFiles {
        md,
        tex: tex_out,
        csv: csv_string(csv_rows),
        table,
    }
}
