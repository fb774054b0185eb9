//! `ltvkit paper --quick` end to end: every report file is written and valid, the tables cover
//! every scenario and method, and the table files do not depend on the thread count.

use std::fs;
use std::path::Path;
use std::process::Command;

const SCENARIOS: [&str; 5] = ["ltv", "nl", "nld", "inst-reconfig", "reconfig"];
const MODELS: [&str; 8] = [
    "cosmic",
    "cosmic-single",
    "tv",
    "tvera",
    "tvokid",
    "lti",
    "linearization",
    "nominal-lti",
];
const TABLES: [&str; 6] = [
    "table1_prediction.md",
    "table1_prediction.tex",
    "table1_prediction.csv",
    "table2_tracking.md",
    "table2_tracking.tex",
    "table2_tracking.csv",
];

fn run_quick(out: &Path, threads: usize) {
    let output = Command::new(env!("CARGO_BIN_EXE_ltvkit"))
        .args(["paper", "--quick", "--quiet", "--out"])
        .arg(out)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .expect("run ltvkit");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "ltvkit paper failed: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// `(scenario, key)` of every row of a table CSV, whose first column is the scenario and whose
/// column named `key` is the model.
fn rows(csv: &str) -> Vec<(String, String)> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let key = header.iter().position(|h| *h == "key").expect("key column");
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            (cells[0].to_string(), cells[key].to_string())
        })
        .collect()
}

#[test]
fn quick_report_is_complete_valid_and_thread_independent() {
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    run_quick(&one, 1);
    run_quick(&two, 2);

    for file in TABLES
        .iter()
        .chain(&["report.md", "report.html", "run.json", "config.toml"])
    {
        let bytes = fs::read(one.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(!bytes.is_empty(), "{file} is empty");
    }
    for table in TABLES {
        assert_eq!(
            fs::read(one.join(table)).unwrap(),
            fs::read(two.join(table)).unwrap(),
            "{table} differs between 1 and 2 threads"
        );
    }

    for table in ["table1_prediction.csv", "table2_tracking.csv"] {
        let found = rows(&fs::read_to_string(one.join(table)).unwrap());
        for s in SCENARIOS {
            for m in MODELS {
                let hit = found.iter().any(|(fs, fm)| fs == s && fm == m);
                assert!(hit, "{table} has no row for scenario {s}, model {m}");
            }
        }
        assert_eq!(found.len(), SCENARIOS.len() * MODELS.len(), "{table}");
    }

    let mut figures = fs::read_dir(one.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect::<Vec<_>>();
    figures.sort();
    let expected_stems = SCENARIOS
        .iter()
        .flat_map(|s| ["schedule", "variation", "ecdf", "response"].map(|f| format!("{f}_{s}")))
        .chain(["lambda_cost".to_string(), "lambda_scores".to_string()]);
    for stem in expected_stems {
        let svg = fs::read_to_string(one.join("figures").join(format!("{stem}.svg")))
            .unwrap_or_else(|e| panic!("{stem}.svg: {e}"));
        assert!(
            svg.contains("<svg") && svg.trim_end().ends_with("</svg>"),
            "{stem}.svg"
        );
        assert!(svg.len() > 1000, "{stem}.svg is nearly empty");
        let png = fs::read(one.join("figures").join(format!("{stem}.png")))
            .unwrap_or_else(|e| panic!("{stem}.png: {e}"));
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{stem}.png signature"
        );
        assert!(png.len() > 1000, "{stem}.png is nearly empty");
    }
    assert!(figures.len() >= 44, "{} figure files", figures.len());

    let html = fs::read_to_string(one.join("report.html")).unwrap();
    for external in ["<script", "<link", "src=\"http", "href=\"http", "url(http"] {
        assert!(
            !html.contains(external),
            "report.html is not self-contained: {external}"
        );
    }
    assert!(
        html.matches("<svg").count() >= 22,
        "report.html inlines the figures"
    );
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(one.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["quick"], serde_json::Value::Bool(true));
}

#[test]
fn quick_study_over_three_seeds_writes_the_summary_and_each_seeds_tables() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for args in [
        "paper --quick --quiet --seeds 3 --seed 7 --out many",
        "paper --quick --quiet --seed 8 --out one",
    ] {
        let output = Command::new(env!("CARGO_BIN_EXE_ltvkit"))
            .current_dir(d)
            .args(args.split(' '))
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{args}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let many = d.join("many");
    // The second seed's tables are those of a single-seed run with that seed.
    for table in ["table1_prediction.csv", "table2_tracking.csv"] {
        assert_eq!(
            fs::read(many.join("data/seeds/8").join(table)).unwrap(),
            fs::read(d.join("one").join(table)).unwrap(),
            "{table}"
        );
    }
    assert!(many.join("data/seeds/7").is_dir() && many.join("data/seeds/9").is_dir());
    let csv = fs::read_to_string(many.join("seeds.csv")).unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    assert!(
        header.iter().any(|h| h == "test_loss_half_width"),
        "{header:?}"
    );
    let column = |name: &str| header.iter().position(|h| h == name).unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 5 * 8);
    for row in &rows {
        assert_eq!(&row[column("seeds")], "3");
        // No tracking figure is a huge number: a diverged loop counts as a seed without one.
        let tracking = &row[column("tracking_mean")];
        if !tracking.is_empty() {
            assert!(tracking.parse::<f64>().unwrap() < 1e6, "{row:?}");
        }
    }
    // The paper's values beside ours: its COSMIC test loss on LTV, its time-invariant
    // tracking error on LTV inst reconfig.
    let find = |scenario: &str, key: &str| {
        rows.iter()
            .find(|r| &r[column("scenario")] == scenario && &r[column("key")] == key)
            .unwrap()
    };
    assert_eq!(
        &find("ltv", "cosmic")[column("paper_test_loss_mean")],
        "1.000000e-2"
    );
    assert_eq!(
        &find("inst-reconfig", "nominal-lti")[column("paper_tracking_mean")],
        "1.399920e1"
    );
    let md = fs::read_to_string(many.join("seeds.md")).unwrap();
    assert!(
        md.contains("# Over seeds 7, 8, 9") && md.contains(" ± "),
        "{md}"
    );
    let claims: Vec<&str> = md.lines().filter(|l| l.contains(": holds in ")).collect();
    assert_eq!(claims.len(), 4, "{md}");
    assert!(
        claims.iter().all(|c| c.ends_with(" of 3 seeds.")),
        "{claims:?}"
    );

    // The report itself shows the same: the intervals, the paper's values and the claims, then
    // the explaining experiments with their figures.
    let report = fs::read_to_string(many.join("report.md")).unwrap();
    for needle in [
        "## Reproduction: the paper beside this study",
        "Over 3 seed(s) (7, 8, 9)",
        "| Test loss (mean ± 95 %) | Seeds without | Paper |",
        "| LTV inst reconfig | Time-invariant |",
        "| 13.9992 |",
        "## Explaining experiments",
        "### Reconfiguration severity",
        "### Preset paper-severe",
        "### Velocity jumps",
        "### TVERA's Markov parameters",
        "### NLD's disturbance",
        "figures/explain_severity.svg",
        "figures/explain_tvera_markov.svg",
    ] {
        assert!(report.contains(needle), "report.md lacks {needle}");
    }
    let claims = report.lines().filter(|l| l.contains(": holds in ")).count();
    assert_eq!(claims, 4, "report.md lists every claim with its hit rate");
    // No tracking number above 1e6: a diverged loop is shown as such.
    let tracking = fs::read_to_string(many.join("table2_tracking.csv")).unwrap();
    let mut reader = csv::Reader::from_reader(tracking.as_bytes());
    let header = reader.headers().unwrap().clone();
    for row in reader.records() {
        let row = row.unwrap();
        for name in ["mean", "std", "rmse"] {
            let cell = &row[header.iter().position(|h| h == name).unwrap()];
            if let Ok(v) = cell.parse::<f64>() {
                assert!(!v.is_finite() || v < 1e6, "{name} = {cell} in {row:?}");
            }
        }
    }
    let explained: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(many.join("explain.json")).unwrap()).unwrap();
    assert_eq!(explained["severity"].as_array().unwrap().len(), 2 * 5);
    for stem in ["explain_severity", "explain_tvera_markov"] {
        let svg = fs::read_to_string(many.join("figures").join(format!("{stem}.svg"))).unwrap();
        assert!(svg.len() > 1000, "{stem}.svg is nearly empty");
    }
}

/// Piped stderr gets one plain line per finished stage with its time; `--quiet` silences it.
#[test]
fn progress_without_a_terminal_is_one_line_per_stage() {
    let dir = tempfile::tempdir().unwrap();
    let run = |quiet: bool| {
        let mut args = vec!["paper", "--quick", "--out", "r"];
        if quiet {
            args.push("--quiet");
        }
        let output = Command::new(env!("CARGO_BIN_EXE_ltvkit"))
            .current_dir(dir.path())
            .args(&args)
            .output()
            .unwrap();
        assert!(output.status.success());
        String::from_utf8(output.stderr).unwrap()
    };
    let stderr = run(false);
    for stage in ["datasets", "COSMIC", "LTVModels", "explaining experiments"] {
        let line = stderr
            .lines()
            .find(|l| l.starts_with(&format!("{stage}: done in ")))
            .unwrap_or_else(|| panic!("no line for {stage}: {stderr}"));
        assert!(line.ends_with(" s"), "{line}");
    }
    assert!(!run(true).contains(": done in "));
}
