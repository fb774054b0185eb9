//! The one Python exception of the package, carrying the library's message.

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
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

/// Library and command-line errors as `LtvkitError`.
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
