//! `--set key=value` hyperparameters: parsed once, taken by name by the method that uses them,
//! and any key left over is an error naming the keys the method accepts.

use std::str::FromStr;

use ltvkit_cli::error::{CliError, CliResult};

/// The `key=value` pairs of the command line (`--set a=1 --set b=2` or `--set a=1,b=2`).
pub struct Settings {
    context: String,
    pairs: Vec<(String, String)>,
    accepted: Vec<&'static str>,
}

impl Settings {
    /// Parses the raw `--set` arguments; `context` prefixes messages (e.g. `identify --method tv`).
    pub fn parse(context: impl Into<String>, raw: &[String]) -> CliResult<Settings> {
        let context = context.into();
        let mut pairs: Vec<(String, String)> = Vec::new();
        for item in raw.iter().flat_map(|r| r.split(',')) {
            let item = item.trim();
            if item.is_empty() {
                continue;
            }
            let Some((key, value)) = item.split_once('=') else {
                return Err(CliError::new(format!(
                    "{context}: --set `{item}` is not of the form key=value"
                )));
            };
            let key = key.trim().to_string();
            if pairs.iter().any(|(k, _)| *k == key) {
                return Err(CliError::new(format!(
                    "{context}: --set key `{key}` is given twice"
                )));
            }
            pairs.push((key, value.trim().to_string()));
        }
        Ok(Settings {
            context,
            pairs,
            accepted: Vec::new(),
        })
    }

    /// Removes and parses `key` if it was given.
    pub fn take<T: FromStr>(&mut self, key: &'static str, expected: &str) -> CliResult<Option<T>> {
        self.accepted.push(key);
        let Some(i) = self.pairs.iter().position(|(k, _)| k == key) else {
            return Ok(None);
        };
        let (_, value) = self.pairs.remove(i);
        value.parse::<T>().map(Some).map_err(|_| {
            CliError::new(format!(
                "{}: --set {key}={value}: expected {expected}",
                self.context
            ))
        })
    }

    /// Removes and returns every remaining pair (for parameter structs parsed by serde, which
    /// report unknown keys themselves).
    pub fn drain(&mut self) -> Vec<(String, String)> {
        std::mem::take(&mut self.pairs)
    }

    /// Fails if any key was not taken by the method.
    pub fn finish(&self) -> CliResult<()> {
        if let Some((key, _)) = self.pairs.first() {
            let accepted = if self.accepted.is_empty() {
                "no --set keys".to_string()
            } else {
                format!("accepted keys: {}", self.accepted.join(", "))
            };
            return Err(CliError::new(format!(
                "{}: unknown --set key `{key}` ({accepted})",
                self.context
            )));
        }
        Ok(())
    }
}
