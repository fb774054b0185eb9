//! Trajectory data from numpy: `x` as `(L, N+1, p)`, `(N+1, p)` or a list of `(N_l+1, p)`
//! arrays, `u` likewise with `N` rows, time first as in the .npz files.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::DMatrix;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
use rayon::prelude::*;

use ltvkit::data::{DatasetView, Samples};
use ltvkit::Dataset;
use ltvkit_io as io;

use crate::arrays::{float_array, matrix_from_rows, rows_from_matrix, stack_rows, FloatArray};
use crate::error::{file_error, raise, OrRaise};
use crate::threads::compute;

/// Trajectory data: the input of every method.
///
/// Parameters
/// ----------
/// x : array_like or list of array_like
///     States, ``(L, N+1, p)``, ``(N+1, p)`` or a list of ``(N_l+1, p)`` arrays.
/// u : array_like or list of array_like
///     Inputs, ``(L, N, q)``, ``(N, q)`` or a list of ``(N_l, q)`` arrays.
/// dt : float, default 1.0
///     Sample time.
/// t0 : float, default 0.0
///     Start time of every trajectory.
/// free : sequence of bool, optional
///     Which trajectories are free responses (``u = 0``), as TVERA and TVOKID use them.
#[pyclass(name = "Dataset", module = "ltvkit", frozen)]
#[derive(Clone)]
pub struct PyDataset {
    pub inner: Arc<Dataset>,
}

#[pymethods]
impl PyDataset {
    #[new]
    #[pyo3(signature = (x, u, *, dt = 1.0, t0 = 0.0, free = None))]
    fn new(
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        dt: f64,
        t0: f64,
        free: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        Ok(PyDataset {
            inner: Arc::new(dataset(x, u, free, dt, t0)?),
        })
    }

    /// Number of trajectories L.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }

    #[getter]
    fn n_inputs(&self) -> usize {
        self.inner.n_inputs()
    }

    /// The longest trajectory's number of steps N.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }

    #[getter]
    fn t0(&self) -> f64 {
        self.inner.t0()
    }

    /// The states: ``(L, N+1, p)`` when all trajectories have the same length, else a list.
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let items = self.inner.trajectories().iter().map(|t| t.x().clone());
        self.stacked(py, items.collect(), 1, self.inner.n_states())
    }

    /// The inputs: ``(L, N, q)`` when all trajectories have the same length, else a list.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let items = self.inner.trajectories().iter().map(|t| t.u().clone());
        self.stacked(py, items.collect(), 0, self.inner.n_inputs())
    }

    /// Which trajectories are free responses.
    #[getter]
    fn free(&self) -> Vec<bool> {
        self.inner
            .trajectories()
            .iter()
            .map(|t| t.is_free())
            .collect()
    }

    /// Writes the dataset as .npz, .csv or .parquet (by extension), atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let data = self.inner.clone();
        compute(py, || io::write_dataset(&path, &data)).map_err(file_error)
    }

    /// Pickled as its arrays and flags (exact: the conversions copy values).
    fn __reduce__<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let data = slf.get();
        let rebuild = py.import("ltvkit._native")?.getattr("dataset_from_parts")?;
        let args =
            (data.x(py)?, data.u(py)?, data.dt(), data.t0(), data.free()).into_pyobject(py)?;
        PyTuple::new(py, [rebuild, args.into_any()])
    }

    fn __repr__(&self) -> String {
        let d = &self.inner;
        format!(
            "Dataset({} trajectories, horizon {}, {} states, {} inputs, dt {})",
            d.len(),
            d.horizon(),
            d.n_states(),
            d.n_inputs(),
            d.dt()
        )
    }
}

impl PyDataset {
    fn stacked<'py>(
        &self,
        py: Python<'py>,
        items: Vec<DMatrix<f64>>,
        extra: usize,
        n: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        if self.inner.is_uniform() {
            let steps = self.inner.horizon() + extra;
            return Ok(stack_rows(py, items, (steps, n)).into_any());
        }
        let list = PyList::empty(py);
        for m in items {
            list.append(rows_from_matrix(py, m))?;
        }
        Ok(list.into_any())
    }
}

/// Rebuilds a dataset from its parts (the pickle constructor).
#[pyfunction]
pub fn dataset_from_parts(
    x: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
    dt: f64,
    t0: f64,
    free: &Bound<'_, PyAny>,
) -> PyResult<PyDataset> {
    PyDataset::new(x, u, dt, t0, Some(free))
}

/// Reads a dataset file (.npz, .csv or .parquet), as the command line writes them.
#[pyfunction]
pub fn load_dataset(py: Python<'_>, path: PathBuf) -> PyResult<PyDataset> {
    let data = compute(py, || io::read_dataset(&path)).map_err(file_error)?;
    Ok(PyDataset {
        inner: Arc::new(data),
    })
}

/// The data argument of a method: a `Dataset` (then `u`, `free` and `dt` must be absent: it
/// has its own), or `x` and `u` arrays sampled at `dt` (default 1).
pub fn data_arg(
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    free: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
) -> PyResult<Arc<Dataset>> {
    if let Ok(data) = x.cast::<PyDataset>() {
        if u.is_some_and(|u| !u.is_none()) || free.is_some_and(|f| !f.is_none()) {
            return Err(raise(
                "u, free: give either a Dataset or the arrays x and u (with free), not both",
            ));
        }
        return dataset_as_is(data, dt, "x");
    }
    match u {
        Some(u) if !u.is_none() => Ok(Arc::new(dataset(x, u, free, dt.unwrap_or(1.0), 0.0)?)),
        _ => Err(raise("u: missing (the inputs of the trajectories in x)")),
    }
}

/// Runs `work` on the data argument as a borrowed [`DatasetView`]: a `Dataset`'s own storage,
/// or the numpy buffers of `x` and `u` in place (no copy), with the GIL released. Their
/// values are left to `work` to check as it reads them ([`DatasetView::shapes_only`]).
pub fn with_view<T: Send>(
    x: &Bound<'_, PyAny>,
    u: Option<&Bound<'_, PyAny>>,
    free: Option<&Bound<'_, PyAny>>,
    dt: Option<f64>,
    work: impl FnOnce(&DatasetView) -> PyResult<T> + Send,
) -> PyResult<T> {
    let py = x.py();
    if let Ok(data) = x.cast::<PyDataset>() {
        if u.is_some_and(|u| !u.is_none()) || free.is_some_and(|f| !f.is_none()) {
            return Err(raise(
                "u, free: give either a Dataset or the arrays x and u (with free), not both",
            ));
        }
        let data = dataset_as_is(data, dt, "x")?;
        return compute(py, || work(&data.view()));
    }
    let Some(u) = u.filter(|u| !u.is_none()) else {
        return Err(raise("u: missing (the inputs of the trajectories in x)"));
    };
    let (xs, us) = arrays(x, u, "x")?;
    let (xs, us) = (xs.blocks(), us.blocks());
    let flags = free_flags(free, xs.len())?;
    let parts: Vec<_> = xs
        .iter()
        .zip(&us)
        .map(|(x, u)| (x.samples(), u.samples()))
        .collect();
    let dt = dt.unwrap_or(1.0);
    compute(py, || {
        let view = DatasetView::shapes_only(parts, dt)
            .and_then(|view| view.with_free(&flags))
            .or_raise_in("data (x, u)")?;
        work(&view)
    })
}

/// The `free` argument: one flag per trajectory, all false when absent.
fn free_flags(free: Option<&Bound<'_, PyAny>>, runs: usize) -> PyResult<Vec<bool>> {
    match free {
        Some(f) if !f.is_none() => {
            let flags: Vec<bool> = f
                .extract()
                .map_err(|_| raise("free: expected a sequence of bool, one per trajectory"))?;
            if flags.len() != runs {
                return Err(raise(format!(
                    "free: {} flags for {runs} trajectories",
                    flags.len()
                )));
            }
            Ok(flags)
        }
        _ => Ok(vec![false; runs]),
    }
}

/// A `Dataset` argument's data; a `dt` beside it is refused rather than ignored.
fn dataset_as_is(
    data: &Bound<'_, PyDataset>,
    dt: Option<f64>,
    name: &str,
) -> PyResult<Arc<Dataset>> {
    let inner = &data.get().inner;
    match dt {
        Some(dt) if dt != inner.dt() => Err(raise(format!(
            "dt: {name} is a Dataset sampled at dt = {}; its dt is not replaced by dt = {dt}",
            inner.dt()
        ))),
        _ => Ok(inner.clone()),
    }
}

/// A `(x, u)` or `(x, u, free)` tuple, or a `Dataset`, named `name` in errors.
pub fn split_arg(obj: &Bound<'_, PyAny>, name: &str, dt: Option<f64>) -> PyResult<Arc<Dataset>> {
    if let Ok(data) = obj.cast::<PyDataset>() {
        return dataset_as_is(data, dt, name);
    }
    let parts = obj.cast::<PyTuple>().map_err(|_| {
        raise(format!(
            "{name}: expected a Dataset or an (x, u) or (x, u, free) tuple"
        ))
    })?;
    match parts.len() {
        2 | 3 => {
            let free = parts.get_item(2).ok();
            dataset(
                &parts.get_item(0)?,
                &parts.get_item(1)?,
                free.as_ref(),
                dt.unwrap_or(1.0),
                0.0,
            )
            .map(Arc::new)
            .map_err(|e| raise(format!("{name}: {}", e.value(obj.py()))))
        }
        n => Err(raise(format!(
            "{name}: expected an (x, u) or (x, u, free) tuple, got {n} items"
        ))),
    }
}

/// Builds and checks the dataset; errors name `x`, `u` or `free`, and the library names the
/// trajectory, step and entry at fault. The copy into the library's storage and the checks run
/// with the GIL released, in parallel over trajectories.
fn dataset(
    x: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
    free: Option<&Bound<'_, PyAny>>,
    dt: f64,
    t0: f64,
) -> PyResult<Dataset> {
    let (xs, us) = arrays(x, u, "x")?;
    let (xs, us) = (xs.blocks(), us.blocks());
    let flags = free_flags(free, xs.len())?;
    compute(x.py(), || {
        let parts: Vec<_> = xs
            .par_iter()
            .zip(&us)
            .zip(&flags)
            .map(|((x, u), &free)| (x.matrix(), u.matrix(), free))
            .collect();
        Dataset::from_parts(parts, dt, t0)
    })
    .or_raise_in("data (x, u)")
}

/// The arrays of `x` and `u`, holding as many trajectories.
/// `name` is the sampled argument's name (`x`, or `y` for outputs).
fn arrays<'py>(
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<(Trajectories<'py>, Trajectories<'py>)> {
    let xs = Trajectories::read(
        x,
        name,
        "(L, N+1, p), (N+1, p) or a list of (N_l+1, p) arrays",
    )?;
    let us = Trajectories::read(u, "u", "(L, N, q), (N, q) or a list of (N_l, q) arrays")?;
    let (nx, nu) = (xs.count(), us.count());
    if nx != nu {
        return Err(raise(format!(
            "{name}, u: {name} holds {nx} trajectories but u holds {nu}"
        )));
    }
    Ok((xs, us))
}

/// Measured outputs `y` and inputs `u` as a dataset whose "states" are the outputs (what
/// Output-COSMIC takes); errors name `y` and `u`.
pub fn outputs(y: &Bound<'_, PyAny>, u: &Bound<'_, PyAny>, dt: f64) -> PyResult<Dataset> {
    let (ys, us) = arrays(y, u, "y")?;
    let (ys, us) = (ys.blocks(), us.blocks());
    compute(y.py(), || {
        let parts: Vec<_> = ys
            .par_iter()
            .zip(&us)
            .map(|(y, u)| (y.matrix(), u.matrix(), false))
            .collect();
        Dataset::from_parts(parts, dt, 0.0)
    })
    .or_raise_in("data (y, u)")
}

/// One trajectory's values in an array read from Python: `steps` rows of `n`, time first.
struct Block<'a> {
    values: &'a [f64],
    steps: usize,
    n: usize,
}

impl Block<'_> {
    fn matrix(&self) -> DMatrix<f64> {
        matrix_from_rows(self.values, self.steps, self.n)
    }

    fn samples(&self) -> Samples<'_> {
        Samples {
            values: self.values,
            samples: self.steps,
            width: self.n,
        }
    }
}

/// The arrays of one argument (one 3-D or 2-D array, or a list of 2-D arrays), held while
/// their values are copied.
struct Trajectories<'py> {
    arrays: Vec<FloatArray<'py>>,
    /// A 3-D array holds one trajectory per item; a 2-D array is one trajectory.
    stacked: bool,
}

impl<'py> Trajectories<'py> {
    fn read(obj: &Bound<'py, PyAny>, name: &str, layout: &str) -> PyResult<Self> {
        if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
            let items: Vec<Bound<'py, PyAny>> = obj.try_iter()?.collect::<PyResult<_>>()?;
            if items.is_empty() {
                return Err(raise(format!("{name}: an empty list (no trajectories)")));
            }
            let ndarray = obj.py().import("numpy")?.getattr("ndarray")?;
            if items
                .iter()
                .all(|item| item.is_instance(&ndarray).unwrap_or(false))
            {
                let arrays = items
                    .iter()
                    .enumerate()
                    .map(|(l, item)| {
                        let what = format!("{name}[{l}]");
                        let array = float_array(item, &what)?;
                        if array.ndim() != 2 {
                            return Err(raise(format!(
                                "{what}: expected a 2-D (steps, dimension) array, got shape {}",
                                array.shape_text()
                            )));
                        }
                        Ok(array)
                    })
                    .collect::<PyResult<_>>()?;
                return Ok(Trajectories {
                    arrays,
                    stacked: false,
                });
            }
        }
        let array = float_array(obj, name)?;
        match *array.shape.as_slice() {
            [0, _, _] => Err(raise(format!(
                "{name}: no trajectories (shape {})",
                array.shape_text()
            ))),
            [_, _, _] | [_, _] => Ok(Trajectories {
                stacked: array.ndim() == 3,
                arrays: vec![array],
            }),
            _ => Err(raise(format!(
                "{name}: expected {layout}, got shape {}",
                array.shape_text()
            ))),
        }
    }

    /// The number of trajectories.
    fn count(&self) -> usize {
        if self.stacked {
            self.arrays[0].shape[0]
        } else {
            self.arrays.len()
        }
    }

    fn blocks(&self) -> Vec<Block<'_>> {
        if self.stacked {
            let array = &self.arrays[0];
            let (steps, n) = (array.shape[1], array.shape[2]);
            return (0..array.shape[0])
                .map(|l| Block {
                    values: array.item(l),
                    steps,
                    n,
                })
                .collect();
        }
        self.arrays
            .iter()
            .map(|array| Block {
                values: array.values(),
                steps: array.shape[0],
                n: array.shape[1],
            })
            .collect()
    }
}
