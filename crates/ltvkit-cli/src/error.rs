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
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::error::CliError::new(format!($($arg)*)))
    };
}

/// `println!` that ends the process quietly when stdout is a closed pipe
/// (`ltvkit config | head`), instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*) {
            $crate::error::stdout_failed(e);
        }
    }};
}

/// Handles a failed write to stdout: a closed pipe ends the process successfully, anything
/// else is reported on stderr.
pub fn stdout_failed(e: std::io::Error) {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("error: cannot write to stdout: {e}");
    std::process::exit(1);
}

impl From<ltvkit_io::Error> for CliError {
    fn from(e: ltvkit_io::Error) -> Self {
        CliError::new(e.to_string())
    }
}
