//! The CLI's error: one line of text that names the file, array, column or index at fault.
//!
//! Library errors already name the trajectory / step / field; the CLI adds where the data came
//! from (the file) so the message is actionable on its own.

use std::fmt;

/// A one-line, user-facing error message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CliError(String);

/// Result alias of the CLI crate.
pub type CliResult<T> = Result<T, CliError>;

impl CliError {
    pub fn new(message: impl Into<String>) -> Self {
        // Keep messages on one line whatever the source error printed.
        let text: String = message.into();
        CliError(text.split_whitespace().collect::<Vec<_>>().join(" "))
    }

    pub fn message(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CliError {}

/// Adds a context prefix (usually the file name) to a library or I/O error.
pub trait Context<T> {
    fn context(self, prefix: impl fmt::Display) -> CliResult<T>;
}

impl<T, E: fmt::Display> Context<T> for Result<T, E> {
    fn context(self, prefix: impl fmt::Display) -> CliResult<T> {
        self.map_err(|e| CliError::new(format!("{prefix}: {e}")))
    }
}

/// Shorthand for an `Err(CliError)` built with `format!`.
#[macro_export]
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::error::CliError::new(format!($($arg)*)))
    };
}
