//! The readers as fuzz targets see them: arbitrary bytes in, a result or an error out, never a
//! panic. The `cargo fuzz` targets in `fuzz/` and the corpus replay test call these; the bench
//! crate adds its configuration file's reader.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate as io;

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// Runs `read` on `bytes` written to a fresh temporary file with extension `ext`.
pub fn through_file<T>(bytes: &[u8], ext: &str, read: impl FnOnce(&std::path::Path) -> T) {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let path: PathBuf =
        std::env::temp_dir().join(format!("ltvkit-fuzz-{}-{n}.{ext}", std::process::id()));
    if std::fs::write(&path, bytes).is_ok() {
        let _ = read(&path);
    }
    let _ = std::fs::remove_file(&path);
}

/// A dataset `.npz`, read, and mapped where its samples can be borrowed in place.
pub fn npz_dataset(bytes: &[u8]) {
    through_file(bytes, "npz", |path| {
        let read = io::npz::read_dataset(path);
        let mapped = io::npz::MappedDataset::open(path).map(|m| m.view().map(|v| v.len()));
        (read.is_ok(), mapped)
    });
}

/// A model `.npz`.
pub fn npz_model(bytes: &[u8]) {
    through_file(bytes, "npz", io::npz::read_model);
}

/// A dataset `.csv`.
pub fn csv_dataset(bytes: &[u8]) {
    through_file(bytes, "csv", io::csv::read_dataset);
}

/// A fuzz entry point: bytes in, nothing out, never a panic.
pub type Target = fn(&[u8]);

/// The targets by name, as the corpus directories are named.
pub const TARGETS: [(&str, Target); 3] = [
    ("npz_dataset", npz_dataset),
    ("npz_model", npz_model),
    ("csv_dataset", csv_dataset),
];
