//! The long format shared by the CSV and Parquet datasets: one row per state sample,
//! `trajectory, k, t, x1..xp, u1..uq` and an optional `free`, the u values missing on the last
//! row (k = N) of each trajectory. [`Rows`] checks the rows as they come (a trajectory's rows
//! contiguous, k = 0, 1, 2, ..., values finite, `free` constant per trajectory) and assembles
//! the dataset; each reader numbers its rows its own way (CSV lines, Parquet rows).

use std::collections::HashSet;

use nalgebra::DMatrix;

use ltvkit::Dataset;

use crate::error::{Error, Result};

/// The long-format header, as the errors describe it.
pub const EXPECTED_COLUMNS: &str = "trajectory,k,t,x1..xp,u1..uq (and optionally free)";

/// One row's values; `u` is `None` where its cells are missing.
pub struct Row<'a> {
    pub trajectory: i64,
    pub k: u64,
    pub t: f64,
    pub x: &'a [f64],
    pub u: Option<&'a [f64]>,
    pub free: Option<bool>,
}

/// One trajectory's rows while it is being read.
struct Block {
    id: i64,
    /// Where its first row is, for messages.
    first: u64,
    times: Vec<f64>,
    x: Vec<f64>,
    u: Vec<Option<Vec<f64>>>,
    /// Where each row is, for messages.
    places: Vec<u64>,
    free: bool,
}

/// Rows of `p` states and `q` inputs, checked and collected into trajectories.
pub struct Rows {
    file: String,
    /// What the row numbers count: `line` or `row`.
    unit: &'static str,
    q: usize,
    blocks: Vec<Block>,
    seen: HashSet<i64>,
}

impl Rows {
    pub fn new(file: &str, unit: &'static str, q: usize) -> Self {
        Rows {
            file: file.to_string(),
            unit,
            q,
            blocks: Vec::new(),
            seen: HashSet::new(),
        }
    }

    /// Where row `index` is: `file line 7`, `file row 6`.
    pub fn at(&self, index: u64) -> String {
        format!("{} {} {index}", self.file, self.unit)
    }

    /// Adds row `index`; every value must be finite.
    pub fn push(&mut self, index: u64, row: Row<'_>) -> Result<()> {
        let at = &self.at(index);
        let Row {
            trajectory: id,
            k,
            t,
            x,
            u,
            free,
        } = row;
        let finite = |name: String, v: f64| -> Result<()> {
            if !v.is_finite() {
                bail!(
                    format!("{at} (trajectory {id}, k = {k})"),
                    "column `{name}` is {v}, values must be finite"
                );
            }
            Ok(())
        };
        finite("t".into(), t)?;
        for (j, &v) in x.iter().enumerate() {
            finite(format!("x{}", j + 1), v)?;
        }
        for (j, &v) in u.unwrap_or(&[]).iter().enumerate() {
            finite(format!("u{}", j + 1), v)?;
        }
        let start_new = !matches!(self.blocks.last(), Some(b) if b.id == id);
        if start_new {
            if !self.seen.insert(id) {
                bail!(&at,"trajectory {id} appears again after other trajectories (the rows of a trajectory must be contiguous)");
            }
            if k != 0 {
                bail!(&at, "trajectory {id} starts at k = {k}, expected k = 0");
            }
            self.blocks.push(Block {
                id,
                first: index,
                times: Vec::new(),
                x: Vec::new(),
                u: Vec::new(),
                places: Vec::new(),
                free: free.unwrap_or(false),
            });
        }
        let block = self.blocks.last_mut().expect("a block was pushed above");
        let expected_k = block.times.len() as u64;
        if k != expected_k {
            bail!(
                &at,
                "trajectory {id} jumps from k = {} to k = {k} (k must be contiguous: 0, 1, 2, ...)",
                expected_k - 1
            );
        }
        if free.is_some_and(|f| f != block.free) {
            bail!(
                &at,
                "column `free` changes within trajectory {id} (it must be constant per trajectory)"
            );
        }
        block.times.push(t);
        block.x.extend_from_slice(x);
        block.u.push(u.map(<[f64]>::to_vec));
        block.places.push(index);
        Ok(())
    }

    /// The dataset of the rows: `t0` and `dt` from the `t` column.
    pub fn finish(self) -> Result<Dataset> {
        let file = self.file;
        if self.blocks.is_empty() {
            bail!(&file, "no data rows");
        }
        let at = |index: u64| format!("{file} {} {index}", self.unit);
        let (t0, dt) = sample_times(&file, &self.blocks, &at)?;
        let q = self.q;
        let mut trajectories = Vec::with_capacity(self.blocks.len());
        for b in self.blocks {
            let n1 = b.times.len();
            if n1 < 2 {
                bail!(
                    at(b.first),
                    "trajectory {} has a single row; at least two (k = 0 and 1) are needed",
                    b.id
                );
            }
            let p = b.x.len() / n1;
            let n = n1 - 1;
            let mut u = DMatrix::zeros(q, n);
            for (k, row) in b.u.iter().take(n).enumerate() {
                match row {
                    Some(values) => u.column_mut(k).copy_from_slice(values),
                    None if q == 0 => {}
                    None => bail!(
                        format!("{} (trajectory {}, k = {k})", at(b.places[k]), b.id),
                        "the u cells are empty (or null); only the last row (k = N) of a trajectory may leave them out"
                    ),
                }
            }
            trajectories.push((DMatrix::from_column_slice(p, n1, &b.x), u, b.free));
        }
        Dataset::from_parts(trajectories, dt, t0).map_err(|e| Error::data(file, e))
    }
}

/// Recovers `t0` and `dt` from the `t` column and checks that it is uniform, `t = t0 + k dt`.
fn sample_times(file: &str, blocks: &[Block], at: &dyn Fn(u64) -> String) -> Result<(f64, f64)> {
    let t0 = blocks[0].times[0];
    let longest = blocks
        .iter()
        .max_by_key(|b| b.times.len())
        .expect("at least one block");
    let steps = longest.times.len() - 1;
    if steps == 0 {
        bail!(
            at(longest.first),
            "trajectory {} has a single row; at least two (k = 0 and 1) are needed",
            longest.id
        );
    }
    let span = (longest.times[steps] - t0) / steps as f64;
    let first = longest.times[1] - longest.times[0];
    let mut candidates = vec![first, span];
    if span > 0.0 && span.is_finite() {
        // The neighbouring doubles of the averaged step, one of which is usually the exact dt.
        let bits = span.to_bits();
        for d in 1..=3 {
            candidates.extend([
                f64::from_bits(bits + d),
                f64::from_bits(bits.saturating_sub(d)),
            ]);
        }
    }
    let exact = |dt: f64| {
        blocks.iter().all(|b| {
            b.times
                .iter()
                .enumerate()
                .all(|(k, &t)| t0 + k as f64 * dt == t)
        })
    };
    if let Some(&dt) = candidates.iter().find(|&&dt| dt > 0.0 && exact(dt)) {
        return Ok((t0, dt));
    }
    let dt = span;
    if !(dt > 0.0 && dt.is_finite()) {
        bail!(
            &file,
            "column `t` does not increase (t0 = {t0}, dt estimated as {dt})"
        );
    }
    for b in blocks {
        for (k, &t) in b.times.iter().enumerate() {
            let expected = t0 + k as f64 * dt;
            if (t - expected).abs() > 1e-6 * dt {
                bail!(
                    format!("{} (trajectory {}, k = {k})", at(b.places[k]), b.id),
                    "t = {t}, but uniform sampling from t0 = {t0} with dt = {dt} gives {expected}"
                );
            }
        }
    }
    Ok((t0, dt))
}
