//! What can go wrong with a file, by kind, so that a front end can answer each kind in its own
//! way (Python raises `OSError` for [`Error::Io`]). Every message names the file, and where it
//! helps the line, row or array.

use std::fmt;

/// A file that could not be read or written.
#[derive(Debug)]
pub enum Error {
    /// The file system refused: opening, reading, writing or renaming `path`.
    Io {
        path: String,
        /// What was being done, e.g. `cannot open`, `write failed`.
        doing: &'static str,
        source: std::io::Error,
    },
    /// The contents are not a dataset or model of the file's format. `at` names the file, and
    /// the line, row or array where it can.
    Format { at: String, message: String },
    /// Well-formed contents that the library refuses (a shape, a non-finite value).
    Data { at: String, source: ltvkit::Error },
    /// The work would need more memory than the limit ([`crate::limits`]).
    Memory {
        what: String,
        need: u64,
        limit: u64,
        /// Where the limit comes from: the environment variable, the available memory.
        source: &'static str,
    },
    /// A path that names no usable file: its extension, a directory, an input given as the
    /// output, a pattern that matches nothing.
    Path { path: String, message: String },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn io(path: impl fmt::Display, doing: &'static str, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_string(),
            doing,
            source,
        }
    }

    pub fn format(at: impl fmt::Display, message: impl Into<String>) -> Self {
        Error::Format {
            at: at.to_string(),
            message: message.into(),
        }
    }

    pub fn data(at: impl fmt::Display, source: ltvkit::Error) -> Self {
        Error::Data {
            at: at.to_string(),
            source,
        }
    }

    pub fn path(path: impl fmt::Display, message: impl Into<String>) -> Self {
        Error::Path {
            path: path.to_string(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Error::Io {
                path,
                doing,
                source,
            } => format!("{path}: {doing}: {source}"),
            Error::Format { at, message } => format!("{at}: {message}"),
            Error::Data { at, source } => format!("{at}: {source}"),
            Error::Memory {
                what,
                need,
                limit,
                source,
            } => format!(
                "{what} would need about {} of memory, more than the limit of {} ({source}); \
                 set {} to change the limit",
                crate::limits::bytes_text(*need),
                crate::limits::bytes_text(*limit),
                crate::limits::LIMIT_VAR,
            ),
            Error::Path { path, message } => format!("{path}: {message}"),
        };
        // One line, whatever a source error printed.
        f.write_str(&text.split_whitespace().collect::<Vec<_>>().join(" "))
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            Error::Data { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The most characters of an input text (a cell, a key) an error message quotes.
pub const QUOTED_CHARS: usize = 64;

/// `text` for quoting in a message: whole when short, else its first [`QUOTED_CHARS`]
/// characters and its length, so a huge input cell never becomes a huge error line.
pub fn excerpt(text: &str) -> String {
    excerpt_chars(text, QUOTED_CHARS)
}

/// [`excerpt`] with a limit of `max` characters (for a parser's message that may quote input).
pub fn excerpt_chars(text: &str, max: usize) -> String {
    match text.char_indices().nth(max) {
        None => text.to_string(),
        Some((cut, _)) => format!("{}… ({} bytes)", &text[..cut], text.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_is_whole_and_long_text_is_cut_at_a_character() {
        assert_eq!(excerpt("1.5x"), "1.5x");
        let long = "é".repeat(10_000);
        let shown = excerpt(&long);
        assert!(shown.starts_with(&"é".repeat(QUOTED_CHARS)));
        assert!(shown.ends_with("… (20000 bytes)"), "{shown}");
        assert!(shown.chars().count() < QUOTED_CHARS + 20);
    }

    #[test]
    fn messages_are_one_line_and_name_the_file() {
        let e = Error::io(
            "data/x.npz",
            "cannot open",
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such\nfile"),
        );
        assert_eq!(e.to_string(), "data/x.npz: cannot open: no such file");
        let e = Error::format("d.csv line 3", "column `x1` is `abc`");
        assert_eq!(e.to_string(), "d.csv line 3: column `x1` is `abc`");
    }
}
