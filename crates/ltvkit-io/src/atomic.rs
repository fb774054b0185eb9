//! Crash-safe output: write next to the target under a temporary name, then rename.
//!
//! A failure (bad data, full disk, a panic) leaves no half-written file and never clobbers an
//! existing one; the rename is atomic on the same file system. Every temporary is known to
//! [`remove_temporaries`], which the signal handler calls, so an interrupted or terminated
//! command leaves none behind either.

use std::collections::BTreeSet;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::error::{Error, Result};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// The temporaries not yet renamed into place or removed.
static OPEN: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

/// A temporary output file: removed when dropped unless [`Temporary::keep`] was called, and
/// removed by [`remove_temporaries`] meanwhile.
pub struct Temporary {
    path: PathBuf,
    keep: bool,
}

impl Temporary {
    /// Registers `path` (about to be created) as a temporary.
    pub fn new(path: PathBuf) -> Self {
        if let Ok(mut open) = OPEN.lock() {
            open.insert(path.clone());
        }
        Temporary { path, keep: false }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file was renamed into place: it is no longer a temporary.
    pub fn keep(mut self) {
        self.keep = true;
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        if !self.keep {
            let _ = fs::remove_file(&self.path);
        }
        if let Ok(mut open) = OPEN.lock() {
            open.remove(&self.path);
        }
    }
}

/// Removes every open temporary (for a signal handler, before the process exits).
pub fn remove_temporaries() {
    let open = match OPEN.lock() {
        Ok(open) => open,
        Err(poisoned) => poisoned.into_inner(),
    };
    for path in open.iter() {
        let _ = fs::remove_file(path);
    }
}

/// Runs `write` on a buffered temporary file in `path`'s directory and renames it to `path`
/// when it succeeds. Errors name `path`.
pub fn write_atomically<F>(path: &Path, write: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<()>,
{
    let shown = path.display();
    let name = path
        .file_name()
        .ok_or_else(|| Error::path(&shown, "not a file path"))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if path.is_dir() {
        return Err(Error::path(&shown, "is a directory"));
    }
    let (file, temp) = create_temp(&dir, &name.to_string_lossy())
        .map_err(|e| Error::io(&shown, "cannot create output file", e))?;
    let mut out = BufWriter::new(file);
    write(&mut out)?;
    let file = out
        .into_inner()
        .map_err(|e| Error::io(&shown, "write failed", e.into_error()))?;
    file.sync_all()
        .map_err(|e| Error::io(&shown, "write failed", e))?;
    drop(file);
    fs::rename(temp.path(), path)
        .map_err(|e| Error::io(&shown, "cannot move output into place", e))?;
    temp.keep();
    Ok(())
}

/// A new file `.{name}.{pid}.{n}.tmp` in `dir`, registered as a temporary before it exists.
fn create_temp(dir: &Path, name: &str) -> io::Result<(File, Temporary)> {
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let temp = Temporary::new(dir.join(format!(".{name}.{}.{n}.tmp", std::process::id())));
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(temp.path())
        {
            Ok(f) => return Ok((f, temp)),
            // Not ours to remove: forget the name and try the next.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => temp.keep(),
            Err(e) => return Err(e),
        }
    }
}

/// `write!`-style helper mapping I/O errors to a message naming the output file.
pub fn io_context(path: &Path) -> impl Fn(io::Error) -> Error + '_ {
    move |e| Error::io(path.display(), "write failed", e)
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |out| write_all(out, bytes, path))
}

/// Writes all of `bytes`; used by text writers.
pub fn write_all(out: &mut impl Write, bytes: &[u8], path: &Path) -> Result<()> {
    out.write_all(bytes).map_err(io_context(path))
}
