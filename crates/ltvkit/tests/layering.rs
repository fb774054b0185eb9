//! The core knows nothing of the paper: `ltvkit` neither depends on `ltvkit-bench` (not even
//! for its tests) nor names it or the paper's plants, splits and configuration anywhere in its
//! sources. The paper's crate is one client of the core's public API. And no layer below the
//! front ends decides anything by a method's name: the core, the files and the Python package
//! reach every method through the registry.

use std::fs;
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    source_files(dir, "rs", out);
}

fn source_files(dir: &Path, extension: &str, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            source_files(&path, extension, out);
        } else if path.extension().is_some_and(|e| e == extension) {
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

/// No source of the core, the file crate or the Python package compares a method's name with a
/// literal (`== "cosmic"`, a `"tv" =>` match arm, `in ("tvera", ...)`): a method's behaviour is
/// its own, reached through the registry.
#[test]
fn no_layer_below_the_front_ends_compares_a_method_name() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    rust_files(&crates.join("ltvkit/src"), &mut files);
    rust_files(&crates.join("ltvkit-io/src"), &mut files);
    rust_files(&crates.join("ltvkit-py/src"), &mut files);
    source_files(&crates.join("ltvkit-py/python"), "py", &mut files);
    assert!(files.len() > 60, "found only {} source files", files.len());
    let names = ltvkit::Registry::builtin().names();
    let mut found = Vec::new();
    for file in &files {
        let text = fs::read_to_string(file).unwrap();
        for (line, content) in text.lines().enumerate() {
            let code = content.split("//").next().unwrap_or_default();
            let code = code.split('#').next().unwrap_or_default();
            for name in &names {
                let quoted = [format!("\"{name}\""), format!("'{name}'")];
                for q in &quoted {
                    let compared = [
                        format!("== {q}"),
                        format!("!= {q}"),
                        format!("{q} =="),
                        format!("{q} !="),
                        format!("{q} =>"),
                        format!("{q} |"),
                        format!("| {q}"),
                        format!("in ({q}"),
                        format!("in [{q}"),
                        format!("Some({q})"),
                    ];
                    if compared.iter().any(|c| code.contains(c.as_str())) {
                        found.push(format!(
                            "{}:{}: {}",
                            file.display(),
                            line + 1,
                            content.trim()
                        ));
                    }
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "method names compared with literals:\n{}",
        found.join("\n")
    );
}
