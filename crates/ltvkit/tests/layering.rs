//! The core knows nothing of the paper: `ltvkit` neither depends on `ltvkit-bench` (not even
//! for its tests) nor names it or the paper's plants, splits and configuration anywhere in its
//! sources. The paper's crate is one client of the core's public API.

use std::fs;
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn the_core_manifest_has_no_paper_dependency() {
    let manifest =
        fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    assert!(
        !manifest.contains("ltvkit-bench"),
        "crates/ltvkit/Cargo.toml depends on ltvkit-bench"
    );
}

#[test]
fn no_core_source_names_the_paper_crate_or_its_modules() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["src", "tests", "benches"] {
        rust_files(&root.join(dir), &mut files);
    }
    assert!(files.len() > 20, "found only {} source files", files.len());
    let forbidden = [
        "ltvkit_bench",
        "mod paper",
        "paper::",
        "PlantConfig",
        "ControlConfig",
        "TuningConfig",
        "Scenario::",
        "Split::Train",
        "Split::Ensemble",
    ];
    let this = Path::new(file!()).file_name().unwrap();
    let mut found = Vec::new();
    for file in files.iter().filter(|f| f.file_name() != Some(this)) {
        let text = fs::read_to_string(file).unwrap();
        for (line, content) in text.lines().enumerate() {
            for word in forbidden {
                if content.contains(word) {
                    found.push(format!("{}:{}: {word}", file.display(), line + 1));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "the core names the paper:\n{}",
        found.join("\n")
    );
}
