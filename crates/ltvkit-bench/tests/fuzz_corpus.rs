//! The fuzz targets' inputs replayed: every seed (`fuzz/seeds/<target>/`), every past crash
//! (`fuzz/regressions/<target>/`) and, where a local fuzzing run left one, the working corpus
//! (`fuzz/corpus/<target>/`) go through the same entry points as `cargo fuzz` and must give a
//! result or an error, never a panic.

use std::path::{Path, PathBuf};

use ltvkit_bench::config_file;
use ltvkit_io::fuzzing::{Target, TARGETS};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

#[test]
fn every_seed_crash_and_corpus_input_replays_without_a_panic() {
    // Declared sizes beyond this are refused, as in a fuzzing run.
    std::env::set_var("LTVKIT_MEMORY_LIMIT", "256M");
    let config: (&str, Target) = ("config_toml", config_file::fuzz);
    for (target, run) in TARGETS.into_iter().chain([config]) {
        let seeds = files(&fuzz_dir().join("seeds").join(target));
        assert!(seeds.len() >= 2, "{target}: {} seeds", seeds.len());
        let mut all = seeds;
        all.extend(files(&fuzz_dir().join("regressions").join(target)));
        all.extend(files(&fuzz_dir().join("corpus").join(target)));
        for path in all {
            // A running fuzzer may have just removed a corpus entry.
            let Ok(bytes) = std::fs::read(&path) else {
                continue;
            };
            let outcome = std::panic::catch_unwind(|| run(&bytes));
            assert!(outcome.is_ok(), "{target}: {} panics", path.display());
        }
    }
}

/// The valid seeds are valid: the replay exercises the readers' whole path, not only their
/// first check.
#[test]
fn the_valid_seeds_read() {
    let seeds = fuzz_dir().join("seeds");
    for name in ["ensemble.npz", "train.npz", "aligned.npz"] {
        ltvkit_io::read_dataset(&seeds.join("npz_dataset").join(name)).unwrap();
    }
    // Written by ltvkit: its samples are borrowed from the mapped file.
    let aligned = seeds.join("npz_dataset/aligned.npz");
    let mapped = ltvkit_io::npz::MappedDataset::open(&aligned).unwrap();
    mapped.view().unwrap();
    ltvkit_io::read_dataset(&seeds.join("csv_dataset/ensemble.csv")).unwrap();
    for name in ["cosmic.npz", "linearization.npz"] {
        ltvkit_io::read_model(&seeds.join("npz_model").join(name)).unwrap();
    }
    for name in ["default.toml", "short.toml"] {
        config_file::load(&seeds.join("config_toml").join(name)).unwrap();
    }
}
