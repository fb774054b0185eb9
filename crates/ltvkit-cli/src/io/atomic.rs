//! Crash-safe output: write next to the target under a temporary name, then rename.
//!
//! A failure (bad data, full disk, a panic) leaves no half-written file and never clobbers an
//! existing one; the rename is atomic on the same file system.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{CliError, CliResult};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// Removes the temporary file unless it was renamed into place.
struct TempGuard {
    path: PathBuf,
    keep: bool,
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        if !self.keep {
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Runs `write` on a buffered temporary file in `path`'s directory and renames it to `path`
/// when it succeeds. Errors name `path`.
pub fn write_atomically<F>(path: &Path, write: F) -> CliResult<()>
where
    F: FnOnce(&mut BufWriter<File>) -> CliResult<()>,
{
    let shown = path.display();
    let name = path
        .file_name()
        .ok_or_else(|| CliError::new(format!("{shown}: not a file path")))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if path.is_dir() {
        return Err(CliError::new(format!("{shown}: is a directory")));
    }
    let (file, temp) = create_temp(&dir, &name.to_string_lossy())
        .map_err(|e| CliError::new(format!("{shown}: cannot create output file: {e}")))?;
    let mut guard = TempGuard {
        path: temp,
        keep: false,
    };
    let mut out = BufWriter::new(file);
    write(&mut out)?;
    let file = out
        .into_inner()
        .map_err(|e| CliError::new(format!("{shown}: write failed: {}", e.error())))?;
    file.sync_all()
        .map_err(|e| CliError::new(format!("{shown}: write failed: {e}")))?;
    drop(file);
    fs::rename(&guard.path, path)
        .map_err(|e| CliError::new(format!("{shown}: cannot move output into place: {e}")))?;
    guard.keep = true;
    Ok(())
}

fn create_temp(dir: &Path, name: &str) -> io::Result<(File, PathBuf)> {
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let temp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        match OpenOptions::new().write(true).create_new(true).open(&temp) {
            Ok(f) => return Ok((f, temp)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// `write!`-style helper mapping I/O errors to a message naming the output file.
pub fn io_context(path: &Path) -> impl Fn(io::Error) -> CliError + '_ {
    move |e| CliError::new(format!("{}: write failed: {e}", path.display()))
}

/// Writes all of `bytes`; used by text writers.
pub fn write_all(out: &mut impl Write, bytes: &[u8], path: &Path) -> CliResult<()> {
    out.write_all(bytes).map_err(io_context(path))
}
