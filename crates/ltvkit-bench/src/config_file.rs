//! TOML configuration files: parse into [`crate::Config`] and explain mistakes in one line.
//!
//! Every section denies unknown keys and defaults what it omits, so a file naming only
//! `[plant] dt = 0.005` changes just that value. Errors name the file, line and dotted key.

use std::path::Path;

use crate::Config;

use ltvkit_io::{excerpt, excerpt_chars, Error, Result};

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<Config> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::io(&file, "cannot read configuration", e))?;
    parse(&file, &text)
}

/// The configuration of `--config` if given, else the defaults.
pub fn load_or_default(path: Option<&Path>) -> Result<Config> {
    match path {
        Some(p) => load(p),
        None => Ok(Config::default()),
    }
}

/// Parses and validates TOML text; `file` names the source in messages.
pub fn parse(file: &str, text: &str) -> Result<Config> {
    let config: Config = toml::from_str(text).map_err(|e| describe(file, text, &e))?;
    config.validate().map_err(|e| Error::data(file, e))?;
    Ok(config)
}

/// The full default configuration as TOML, with a short header.
pub fn default_toml() -> Result<String> {
    let body = toml::to_string(&Config::default()).map_err(|e| {
        Error::format(
            "the default configuration",
            format!("cannot serialize: {e}"),
        )
    })?;
    Ok(format!(
        "# ltvkit configuration (defaults). Every key is optional: a file that names only some\n\
         # keys overrides just those. Unknown keys are errors.\n\n{body}"
    ))
}

/// One-line description of a TOML error: file, line, dotted key and the parser's message.
fn describe(file: &str, text: &str, error: &toml::de::Error) -> Error {
    // The parser's message may quote a value of the file whole.
    let message = excerpt_chars(error.message().trim(), 400);
    let Some(span) = error.span() else {
        return Error::format(file, message);
    };
    let start = span.start.min(text.len());
    let line_no = text[..start].matches('\n').count() + 1;
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let line = &text[line_start..line_end];
    let section = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let key = line
        .split_once('=')
        .map(|(k, _)| excerpt(k.trim().trim_matches('"')))
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    let header = line
        .trim()
        .strip_prefix('[')
        .map(|h| excerpt(h.trim_matches(|c| c == '[' || c == ']').trim()));
    let dotted = match (header, section, key) {
        (Some(h), _, _) => Some(h),
        (None, Some(s), Some(k)) => Some(format!("{s}.{k}")),
        (None, None, Some(k)) => Some(k),
        (None, Some(s), None) => Some(s),
        (None, None, None) => None,
    };
    match dotted {
        Some(k) => Error::format(
            format!("{file} line {line_no}"),
            format!("key `{k}`: {message}"),
        ),
        None => Error::format(format!("{file} line {line_no}"), message),
    }
}

/// The fuzz target of the configuration file: any bytes, a configuration or an error, never a
/// panic.
pub fn fuzz(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = parse("fuzz.toml", text);
    }
}
