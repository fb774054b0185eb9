//! Fixed number formatting and escaping for the report's output formats.
//!
//! Every number in a table file goes through these functions so the files are byte-identical
//! between runs that produce bitwise-identical results.

/// A table value: 4 decimals in the usual range, 3-decimal scientific outside it, and a word
/// for the non-finite cases (`+inf` means the rollout diverged).
pub fn value(v: f64) -> String {
    if v.is_nan() {
        "NaN".to_string()
    } else if v.is_infinite() {
        if v > 0.0 {
            "diverged".to_string()
        } else {
            "-inf".to_string()
        }
    } else if v == 0.0 || (v.abs() >= 1e-3 && v.abs() < 1e5) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

/// A machine-readable CSV value: 7 significant digits in scientific notation, `inf` for +inf,
/// `nan` for NaN. Fixed precision keeps files identical when the results are.
pub fn csv_value(v: f64) -> String {
    if v.is_nan() {
        "nan".to_string()
    } else if v.is_infinite() {
        if v > 0.0 {
            "inf".to_string()
        } else {
            "-inf".to_string()
        }
    } else {
        format!("{v:.6e}")
    }
}

/// A ratio `a / b` for prose: 3 significant digits, or a word when undefined.
pub fn ratio(v: f64) -> String {
    if !v.is_finite() {
        return "unbounded".to_string();
    }
    let magnitude = v.abs();
    if magnitude >= 100.0 {
        format!("{v:.0}")
    } else if magnitude >= 10.0 {
        format!("{v:.1}")
    } else if magnitude >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.2e}")
    }
}

/// Seconds for the timing tables: milliseconds resolution.
pub fn seconds(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "n/a".to_string()
    }
}

/// Escapes text for a LaTeX table cell.
pub fn tex(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(c);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '\\' => out.push_str("\\textbackslash{}"),
            '\n' | '\r' | '\t' => out.push(' '),
            _ => out.push(c),
        }
    }
    out
}

/// Escapes text for HTML element content and attribute values.
pub fn html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// Escapes text for a Markdown table cell (pipes and line breaks would break the row).
pub fn md_cell(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '|' => out.push_str("\\|"),
            '\n' | '\r' => out.push(' '),
            '*' | '_' | '`' | '<' | '>' => {
                out.push('\\');
                out.push(c);
            }
            _ => out.push(c),
        }
    }
    out
}

/// A file-name-safe slug of a scenario key (`inst-reconfig` stays as is, odd characters become `-`).
pub fn slug(text: &str) -> String {
    let s: String = text
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    if s.is_empty() {
        "unnamed".to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_have_fixed_formats() {
        assert_eq!(value(0.17333), "0.1733");
        assert_eq!(value(13.99921), "13.9992");
        assert_eq!(value(0.0), "0.0000");
        assert_eq!(value(1.5e-5), "1.500e-5");
        assert_eq!(value(f64::INFINITY), "diverged");
        assert_eq!(csv_value(0.5), "5.000000e-1");
        assert_eq!(csv_value(f64::INFINITY), "inf");
    }

    #[test]
    fn escaping_covers_special_characters() {
        assert_eq!(tex("a_b & 50%"), "a\\_b \\& 50\\%");
        assert_eq!(html("<a & \"b\">"), "&lt;a &amp; &quot;b&quot;&gt;");
        assert_eq!(md_cell("a|b"), "a\\|b");
        assert_eq!(slug("inst reconfig/2"), "inst-reconfig-2");
        assert_eq!(ratio(12.345), "12.3");
        assert_eq!(ratio(1.0), "1.00");
    }
}
