//! The README's figures over seeds 1 to 10, recomputed: every line of its excerpt is in the
//! `seeds.md` of `paper --seeds 10 --seed 1` (defaults) or of the `paper-severe` preset, and
//! NLD is at least 3x harder to predict than NL for COSMIC and LTVModels.

mod common;

use std::fs;
use std::path::Path;

use common::{ltvkit, ok};

fn readme_excerpt() -> Vec<String> {
    let readme =
        fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md")).unwrap();
    let begin = "<!-- excerpt over seeds 1 to 10: begin -->";
    let end = "<!-- excerpt over seeds 1 to 10: end -->";
    let start = readme
        .find(begin)
        .expect("README has the excerpt's begin marker");
    let stop = readme
        .find(end)
        .expect("README has the excerpt's end marker");
    readme[start + begin.len()..stop]
        .lines()
        .filter(|l| l.starts_with('|') || l.starts_with("- "))
        .map(str::to_string)
        .collect()
}

/// The mean test loss of `key` on `scenario` in a `seeds.csv`.
fn mean_loss(csv: &str, scenario: &str, key: &str) -> f64 {
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    let column = |name: &str| header.iter().position(|h| h == name).unwrap();
    reader
        .records()
        .map(Result::unwrap)
        .find(|r| &r[column("scenario")] == scenario && &r[column("key")] == key)
        .unwrap_or_else(|| panic!("no {scenario}/{key} row"))[column("test_loss_mean")]
    .parse()
    .unwrap()
}

#[test]
fn the_readme_excerpt_over_ten_seeds_is_what_the_program_prints() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&ltvkit(
        d,
        &[
            "paper", "--quiet", "--seeds", "10", "--seed", "1", "--out", "defaults",
        ],
    ));
    ok(&ltvkit(
        d,
        &[
            "paper",
            "--quiet",
            "--preset",
            "paper-severe",
            "--seeds",
            "10",
            "--seed",
            "1",
            "--out",
            "severe",
        ],
    ));
    let defaults = fs::read_to_string(d.join("defaults/seeds.md")).unwrap();
    let severe = fs::read_to_string(d.join("severe/seeds.md")).unwrap();
    let lines = readme_excerpt();
    assert!(lines.len() >= 20, "the excerpt holds {} lines", lines.len());
    for line in lines {
        assert!(
            defaults.lines().chain(severe.lines()).any(|l| l == line),
            "README line not in the program's seeds.md: {line}"
        );
    }
    let csv = fs::read_to_string(d.join("defaults/seeds.csv")).unwrap();
    for key in ["cosmic", "tv"] {
        let ratio = mean_loss(&csv, "nld", key) / mean_loss(&csv, "nl", key);
        assert!(ratio >= 3.0, "{key}: NLD / NL test loss {ratio}");
    }
}
