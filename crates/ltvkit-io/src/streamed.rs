//! The per-step statistics of several dataset files, read one at a time: each file is read (or
//! mapped, where its samples can be borrowed in place), added to the statistics and dropped
//! before the next, so memory holds one file and the statistics whatever the total.

use std::path::PathBuf;

use ltvkit::identify::StepStatistics;

use crate::error::{Error, Result};

/// The statistics of every file, their shared sample time and trajectory count.
pub struct Streamed {
    pub stats: StepStatistics,
    pub dt: f64,
    pub trajectories: usize,
}

/// Adds the files one at a time; every file must describe the same system (p, q, dt).
pub fn statistics_of(sources: &[PathBuf]) -> Result<Streamed> {
    let mut streamed: Option<Streamed> = None;
    for path in sources {
        let file = path.display().to_string();
        let mapped = crate::map_dataset(path);
        let read;
        let data = match &mapped {
            Some(mapped) => mapped.view().map_err(|e| Error::data(&file, e))?,
            None => {
                read = crate::read_dataset(path)?;
                read.view()
            }
        };
        let s = streamed.get_or_insert_with(|| Streamed {
            stats: StepStatistics::new(data.n_states(), data.n_inputs()),
            dt: data.dt(),
            trajectories: 0,
        });
        let (p, q) = (s.stats.n_states(), s.stats.n_inputs());
        if (data.n_states(), data.n_inputs()) != (p, q) {
            return Err(Error::format(
                &file,
                format!(
                    "p = {}, q = {}, but the files before it have p = {p}, q = {q}",
                    data.n_states(),
                    data.n_inputs()
                ),
            ));
        }
        if (data.dt() - s.dt).abs() > 1e-9 * s.dt {
            return Err(Error::format(
                &file,
                format!(
                    "dt = {}, but the files before it have dt = {}",
                    data.dt(),
                    s.dt
                ),
            ));
        }
        s.stats
            .accumulate(&data)
            .map_err(|e| Error::data(&file, e))?;
        s.trajectories += data.len();
    }
    streamed.ok_or_else(|| Error::path("the dataset files", "none given"))
}
