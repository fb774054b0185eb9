//! The package's exception, carrying the library's message; a file the system refuses is
//! Python's own `OSError` instead.

use pyo3::create_exception;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::PyErr;

create_exception!(
    ltvkit,
    LtvkitError,
    PyValueError,
    "Bad input or a failed computation; the message names the argument, array, index or field."
);

/// `LtvkitError(message)`.
pub fn raise(message: impl Into<String>) -> PyErr {
    LtvkitError::new_err(message.into())
}

/// A file error: the file system's refusal as `OSError` (its subclass by errno, e.g.
/// `FileNotFoundError`, with the file name), a bad file as `LtvkitError`.
pub fn file_error(e: ltvkit_io::Error) -> PyErr {
    match &e {
        ltvkit_io::Error::Io { path, source, .. } => match source.raw_os_error() {
            Some(errno) => PyOSError::new_err((errno, e.to_string(), path.clone())),
            None => PyOSError::new_err(e.to_string()),
        },
        _ => raise(e.to_string()),
    }
}

/// Library errors as `LtvkitError`.
pub trait OrRaise<T> {
    fn or_raise(self) -> Result<T, PyErr>;
    /// As `or_raise`, the message prefixed by `context` (the argument at fault).
    fn or_raise_in(self, context: &str) -> Result<T, PyErr>;
}

impl<T, E: std::fmt::Display> OrRaise<T> for Result<T, E> {
    fn or_raise(self) -> Result<T, PyErr> {
        self.map_err(|e| raise(e.to_string()))
    }

    fn or_raise_in(self, context: &str) -> Result<T, PyErr> {
        self.map_err(|e| raise(format!("{context}: {e}")))
    }
}
