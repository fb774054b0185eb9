//! Memory limits: a command estimates what it will hold from the configuration or the file
//! headers before any work, and refuses with the estimate when it would not fit.
//!
//! The limit is `LTVKIT_MEMORY_LIMIT` (bytes, or with a K, M, G or T suffix) when set, else the
//! memory the system reports available, else 8 GiB.

use crate::error::{Error, Result};

/// The environment variable that sets the limit.
pub const LIMIT_VAR: &str = "LTVKIT_MEMORY_LIMIT";

/// The limit when neither the variable nor the system says.
const FALLBACK: u64 = 8 << 30;

/// `"512M"`, `"8G"`, `"1048576"` as bytes.
pub fn parse_size(text: &str) -> Option<u64> {
    let text = text.trim();
    let (digits, unit) = match text.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&text[..i], c.to_ascii_uppercase()),
        _ => (text, 'B'),
    };
    let shift = match unit {
        'B' => 0,
        'K' => 10,
        'M' => 20,
        'G' => 30,
        'T' => 40,
        _ => return None,
    };
    let value: f64 = digits.trim().parse().ok()?;
    (value.is_finite() && value >= 0.0).then(|| (value * (1u64 << shift) as f64) as u64)
}

/// `MemAvailable` of `/proc/meminfo`, where there is one, read once per process: a command
/// checks every input and output against it before its work starts.
fn available() -> Option<u64> {
    static AVAILABLE: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        let info = std::fs::read_to_string("/proc/meminfo").ok()?;
        let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
        let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib * 1024)
    })
}

/// The limit and where it comes from.
pub fn memory_limit() -> Result<(u64, &'static str)> {
    match std::env::var(LIMIT_VAR) {
        Ok(text) => parse_size(&text).map(|v| (v, LIMIT_VAR)).ok_or_else(|| {
            Error::path(
                format!("{LIMIT_VAR} = `{}`", crate::excerpt(&text)),
                "not a size (bytes, or a number with K, M, G or T)",
            )
        }),
        Err(_) => Ok(available().map_or((FALLBACK, "the default"), |v| (v, "available memory"))),
    }
}

/// Bytes for messages: `1.2 GiB`.
pub fn bytes_text(bytes: u64) -> String {
    let b = bytes as f64;
    match bytes {
        0..1024 => format!("{bytes} B"),
        1024..1048576 => format!("{:.1} KiB", b / 1024.0),
        1048576..1073741824 => format!("{:.1} MiB", b / 1048576.0),
        _ => format!("{:.1} GiB", b / 1073741824.0),
    }
}

/// Refuses `what` when its estimated need exceeds the limit.
pub fn check(what: &str, need: u64) -> Result<()> {
    let (limit, source) = memory_limit()?;
    if need > limit {
        return Err(Error::Memory {
            what: what.to_string(),
            need,
            limit,
            source,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_and_without_a_unit() {
        assert_eq!(parse_size("1048576"), Some(1 << 20));
        assert_eq!(parse_size("512M"), Some(512 << 20));
        assert_eq!(parse_size("8g"), Some(8 << 30));
        assert_eq!(parse_size("1.5K"), Some(1536));
        for bad in ["", "G", "-1G", "12Q", "ten"] {
            assert_eq!(parse_size(bad), None, "{bad}");
        }
        assert_eq!(bytes_text(3 << 30), "3.0 GiB");
        assert_eq!(bytes_text(1536), "1.5 KiB");
    }
}
