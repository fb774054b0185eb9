//! The `ltvkit` Python package's native module: numpy arrays in, the library's results out.
//!
//! A thin shell over the `ltvkit`, `ltvkit-io` and `ltvkit-bench` libraries: it converts arrays and Python
//! values, releases the GIL around every fit, tuning sweep, solve and simulation, and turns the
//! library's errors into `LtvkitError`. No numerical code lives here.

mod arrays;
mod cosmic_io;
mod data;
mod error;
mod fit;
mod json;
mod lqr;
mod model;
mod paper;
mod stats;
mod threads;
mod uncertainty;

use pyo3::prelude::*;

/// Large buffers (trajectories, statistics, models) come and go with every call. The system
/// allocator maps and unmaps them each time, and unmapping stops every other thread of the
/// process to flush its address translations, so Python threads fitting at once slowed each
/// other down; mimalloc keeps freed memory for the next call.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LtvkitError", m.py().get_type::<error::LtvkitError>())?;
    m.add_class::<data::PyDataset>()?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<fit::PyFit>()?;
    m.add_class::<fit::PyTuned>()?;
    m.add_class::<lqr::PyLqr>()?;
    m.add_class::<stats::PyStatistics>()?;
    m.add_class::<uncertainty::PyUncertainty>()?;
    m.add_class::<cosmic_io::PyCosmicIoFit>()?;
    m.add_function(wrap_pyfunction!(data::load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(data::dataset_from_parts, m)?)?;
    m.add_function(wrap_pyfunction!(model::load_model, m)?)?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(cosmic_io::cosmic_io, m)?)?;
    m.add_function(wrap_pyfunction!(fit::tune, m)?)?;
    m.add_function(wrap_pyfunction!(fit::methods, m)?)?;
    m.add_function(wrap_pyfunction!(fit::method_summary, m)?)?;
    m.add_function(wrap_pyfunction!(fit::default_params, m)?)?;
    m.add_function(wrap_pyfunction!(fit::default_grid, m)?)?;
    m.add_function(wrap_pyfunction!(lqr::lqr, m)?)?;
    m.add_function(wrap_pyfunction!(stats::statistics_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(stats::cosmic_stats_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(paper::paper_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(paper::paper_baseline, m)?)?;
    m.add_function(wrap_pyfunction!(paper::paper_track, m)?)?;
    m.add_function(wrap_pyfunction!(paper::paper_run, m)?)?;
    m.add_function(wrap_pyfunction!(paper::paper_default_config, m)?)?;
    Ok(())
}
