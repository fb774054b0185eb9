//! Long-format CSV datasets: one row per state sample,
//! header `trajectory,k,t,x1..xp,u1..uq`; the u cells are empty on the last row (k = N) of each
//! trajectory, which has no input. Trajectories may have different lengths.
//!
//! An optional `free` column (0/1, constant within a trajectory) marks free-response runs; it is
//! written only when the dataset has any. `dt` and `t0` come from the `t` column (bit-exact
//! when t0 = 0, as the writer computes `t = t0 + k dt`). Floats are written in Rust's shortest
//! round-trip form, so a write/read cycle reproduces every value bit for bit.

use std::collections::HashMap;
use std::path::Path;

use ltvkit::Dataset;

use crate::atomic::write_atomically;
use crate::error::{excerpt, Error, Result};
use crate::long_format::{Row, Rows, EXPECTED_COLUMNS};

/// Column positions of a parsed header.
struct Columns {
    trajectory: usize,
    k: usize,
    t: usize,
    x: Vec<usize>,
    u: Vec<usize>,
    free: Option<usize>,
    width: usize,
}

const EXPECTED_HEADER: &str = EXPECTED_COLUMNS;

fn parse_header(file: &str, header: &csv::StringRecord) -> Result<Columns> {
    let mut named: HashMap<String, usize> = HashMap::new();
    let mut xs: HashMap<usize, usize> = HashMap::new();
    let mut us: HashMap<usize, usize> = HashMap::new();
    for (i, raw) in header.iter().enumerate() {
        let name = raw.trim().trim_start_matches('\u{feff}');
        let numbered = |prefix: char| {
            name.strip_prefix(prefix)
                .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
                .and_then(|d| d.parse::<usize>().ok())
                .filter(|&n| n >= 1)
        };
        let duplicate = match (name, numbered('x'), numbered('u')) {
            ("trajectory" | "k" | "t" | "free", _, _) => {
                named.insert(name.to_string(), i).is_some()
            }
            (_, Some(n), _) => xs.insert(n, i).is_some(),
            (_, _, Some(n)) => us.insert(n, i).is_some(),
            _ => {
                return Err(Error::format(
                    file,
                    format!(
                        "unknown column `{}` in the header (expected {EXPECTED_HEADER})",
                        excerpt(name)
                    ),
                ))
            }
        };
        if duplicate {
            return Err(Error::format(
                file,
                format!("column `{name}` appears twice in the header"),
            ));
        }
    }
    let need = |name: &str| {
        named.get(name).copied().ok_or_else(|| {
            Error::format(
                file,
                format!("missing column `{name}` (expected {EXPECTED_HEADER})"),
            )
        })
    };
    let (trajectory, k, t) = (need("trajectory")?, need("k")?, need("t")?);
    let numbered = |map: &HashMap<usize, usize>, prefix: char, at_least: usize| {
        let count = map.keys().copied().max().unwrap_or(0).max(at_least);
        (1..=count)
            .map(|n| {
                map.get(&n).copied().ok_or_else(|| {
                    Error::format(
                        file,
                        format!("missing column `{prefix}{n}` (expected {EXPECTED_HEADER})"),
                    )
                })
            })
            .collect::<Result<Vec<usize>>>()
    };
    Ok(Columns {
        trajectory,
        k,
        t,
        x: numbered(&xs, 'x', 1)?,
        u: numbered(&us, 'u', 0)?,
        free: named.get("free").copied(),
        width: header.len(),
    })
}

/// Reads a CSV dataset, naming the line and column of every problem.
pub fn read_dataset(path: &Path) -> Result<Dataset> {
    let file = path.display().to_string();
    // Parsed values take less room than their text; the rows and the dataset hold them twice.
    if let Ok(meta) = std::fs::metadata(path) {
        crate::limits::check(&format!("{file}: reading"), meta.len().saturating_mul(2))?;
    }
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| csv_error(&file, "cannot open", e))?;
    let header = reader
        .headers()
        .map_err(|e| csv_error(&file, "cannot read", e))?
        .clone();
    if header.is_empty() || (header.len() == 1 && header[0].is_empty()) {
        return Err(Error::format(
            &file,
            format!("empty file (expected the header {EXPECTED_HEADER})"),
        ));
    }
    let cols = parse_header(&file, &header)?;
    let q = cols.u.len();
    let mut rows = Rows::new(&file, "line", q);
    let mut record = csv::StringRecord::new();
    let (mut x, mut u) = (Vec::with_capacity(cols.x.len()), Vec::with_capacity(q));
    loop {
        match reader.read_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(&file, "cannot read", e)),
        }
        let line = record.position().map_or(0, |pos| pos.line());
        let at = rows.at(line);
        if record.len() == 1 && record[0].is_empty() {
            continue; // blank line
        }
        if record.len() != cols.width {
            return Err(Error::format(
                &at,
                format!(
                    "{} fields, but the header has {} (ragged row)",
                    record.len(),
                    cols.width
                ),
            ));
        }
        let cell = |i: usize| record[i].trim();
        let id: i64 = cell(cols.trajectory).parse().map_err(|_| {
            Error::format(
                &at,
                format!(
                    "column `trajectory` = `{}` is not an integer",
                    excerpt(cell(cols.trajectory))
                ),
            )
        })?;
        let k: u64 = cell(cols.k).parse().map_err(|_| {
            Error::format(
                &at,
                format!(
                    "column `k` = `{}` is not a non-negative integer",
                    excerpt(cell(cols.k))
                ),
            )
        })?;
        let number = |i: usize, name: &str| -> Result<f64> {
            let text = cell(i);
            text.parse().map_err(|_| {
                Error::format(
                    &at,
                    format!("column `{name}` = `{}` is not a number", excerpt(text)),
                )
            })
        };
        let t = number(cols.t, "t")?;
        x.clear();
        for (j, &c) in cols.x.iter().enumerate() {
            x.push(number(c, &format!("x{}", j + 1))?);
        }
        let empty = cols.u.iter().filter(|&&c| cell(c).is_empty()).count();
        let missing = q > 0 && empty == q;
        u.clear();
        if !missing {
            for (j, &c) in cols.u.iter().enumerate() {
                let name = format!("u{}", j + 1);
                if cell(c).is_empty() {
                    bail!(
                        format!("{at} (trajectory {id}, k = {k})"),
                        "column `{name}` is empty while other u cells are not"
                    );
                }
                u.push(number(c, &name)?);
            }
        }
        let free = match cols.free.map(cell) {
            None => None,
            Some("0" | "false" | "False") => Some(false),
            Some("1" | "true" | "True") => Some(true),
            Some(other) => bail!(&at, "column `free` = `{}`, expected 0 or 1", excerpt(other)),
        };
        let u = (!missing).then_some(u.as_slice());
        rows.push(
            line,
            Row {
                trajectory: id,
                k,
                t,
                x: &x,
                u,
                free,
            },
        )?;
    }
    rows.finish()
}

/// A CSV reader's or writer's error: the file system's as [`Error::Io`], a malformed file's as
/// [`Error::Format`].
fn csv_error(file: &str, doing: &'static str, e: csv::Error) -> Error {
    let message = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(source) => Error::io(file, doing, source),
        _ => Error::format(file, message),
    }
}

/// Shortest text that parses back to the same f64.
pub fn format_f64(v: f64) -> String {
    let magnitude = v.abs();
    if v == 0.0 || (1e-5..1e16).contains(&magnitude) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Writes a dataset as long-format CSV.
pub fn write_dataset(path: &Path, data: &Dataset) -> Result<()> {
    let shown = path.display().to_string();
    let (p, q) = (data.n_states(), data.n_inputs());
    let any_free = data.trajectories().iter().any(|t| t.is_free());
    write_atomically(path, |out| {
        let mut w = csv::WriterBuilder::new().from_writer(out);
        let fail = |e: csv::Error| Error::format(&shown, format!("write failed: {e}"));
        let mut header: Vec<String> = ["trajectory", "k", "t"].map(String::from).to_vec();
        header.extend((1..=p).map(|i| format!("x{i}")));
        header.extend((1..=q).map(|i| format!("u{i}")));
        if any_free {
            header.push("free".into());
        }
        w.write_record(&header).map_err(fail)?;
        let mut row: Vec<String> = Vec::with_capacity(header.len());
        for (l, t) in data.trajectories().iter().enumerate() {
            let n = t.len();
            for k in 0..=n {
                row.clear();
                row.push(l.to_string());
                row.push(k.to_string());
                row.push(format_f64(data.t0() + k as f64 * data.dt()));
                row.extend(t.x().column(k).iter().map(|&v| format_f64(v)));
                if k < n {
                    row.extend(t.u().column(k).iter().map(|&v| format_f64(v)));
                } else {
                    row.extend((0..q).map(|_| String::new()));
                }
                if any_free {
                    row.push(if t.is_free() { "1" } else { "0" }.into());
                }
                w.write_record(&row).map_err(fail)?;
            }
        }
        w.flush()
            .map_err(|e| Error::format(&shown, format!("write failed: {e}")))
    })
}
