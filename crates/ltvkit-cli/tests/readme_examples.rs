//! Every shell example of the README works as written: its ```sh blocks (the build, test and
//! install commands of the first screen aside) run in order in one empty directory, with the
//! `ltvkit` binary on the PATH, and each must succeed. Synopses are ```text blocks.

use std::path::Path;
use std::process::Command;

/// The README's ```sh blocks that run `ltvkit`, in order.
fn examples() -> Vec<String> {
    let readme = include_str!("../../../README.md");
    readme
        .split("```sh\n")
        .skip(1)
        .filter_map(|rest| rest.split("\n```").next())
        .filter(|block| !block.contains("cargo ") && !block.contains("pip install"))
        .map(str::to_string)
        .collect()
}

#[test]
fn every_readme_shell_example_runs_as_written() {
    let blocks = examples();
    assert!(blocks.len() >= 2, "{} example blocks", blocks.len());
    let bin = Path::new(env!("CARGO_BIN_EXE_ltvkit")).parent().unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let dir = tempfile::tempdir().unwrap();
    for block in blocks {
        let out = Command::new("bash")
            .args(["-euo", "pipefail", "-c", &block])
            .current_dir(dir.path())
            .env("PATH", &path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "README example failed:\n{block}\nstderr: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(dir.path().join("quick-report/report.html").is_file());
    assert!(dir.path().join("runs.npz").is_file() && dir.path().join("test.csv").is_file());
}
