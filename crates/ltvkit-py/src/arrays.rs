//! numpy arrays in and out: any floating dtype and memory order in (converted to C-ordered
//! float64), C-ordered float64 out; everything else refused with the argument's name.

use nalgebra::{DMatrix, DMatrixView};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::error::raise;
use crate::threads::compute;

/// An array of floats read from `obj`: float64 in C order, borrowed from Python.
pub struct FloatArray<'py> {
    array: PyReadonlyArrayDyn<'py, f64>,
    pub shape: Vec<usize>,
}

impl FloatArray<'_> {
    /// The values in C order.
    pub fn values(&self) -> &[f64] {
        self.array
            .as_slice()
            .expect("numpy.asarray(order='C') gives a C-contiguous array")
    }

    pub fn ndim(&self) -> usize {
        self.shape.len()
    }

    /// The shape as numpy prints it, e.g. `(3, 11, 2)`.
    pub fn shape_text(&self) -> String {
        shape_text(&self.shape)
    }

    /// The values of item `i` along the first axis.
    pub fn item(&self, i: usize) -> &[f64] {
        let size: usize = self.shape[1..].iter().product();
        &self.values()[i * size..(i + 1) * size]
    }
}

pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as float64 values: numpy arrays, nested sequences and numbers of a floating dtype;
/// integers, booleans, complex numbers and objects are refused, naming `name`.
pub fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<FloatArray<'py>> {
    let py = obj.py();
    let numpy = py.import("numpy")?;
    let array = numpy
        .call_method1("asarray", (obj,))
        .map_err(|e| raise(format!("{name}: not an array of numbers ({e})")))?;
    let dtype = array.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if kind != "f" {
        return Err(raise(format!(
            "{name}: expected floating-point values, got dtype {}",
            dtype.str()?
        )));
    }
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", numpy.getattr("float64")?)?;
    kwargs.set_item("order", "C")?;
    let array = numpy
        .call_method("asarray", (array,), Some(&kwargs))?
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| raise(format!("{name}: {e}")))?;
    let array = array.readonly();
    Ok(FloatArray {
        shape: array.shape().to_vec(),
        array,
    })
}

/// A float array of exactly `ndim` dimensions.
pub fn float_array_nd<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    ndim: usize,
    layout: &str,
) -> PyResult<FloatArray<'py>> {
    let array = float_array(obj, name)?;
    if array.ndim() != ndim {
        return Err(raise(format!(
            "{name}: expected {layout}, got shape {}",
            array.shape_text()
        )));
    }
    Ok(array)
}

/// A time-major `(steps, n)` array (C order) as the `n x steps` column-major matrix the
/// library stores: the same values in the same order.
pub fn matrix_from_rows(values: &[f64], steps: usize, n: usize) -> DMatrix<f64> {
    DMatrix::from_vec(n, steps, values.to_vec())
}

/// An `n x steps` column-major matrix as the time-major `(steps, n)` array.
pub fn rows_from_matrix<'py>(py: Python<'py>, m: DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let (n, steps) = m.shape();
    let values: Vec<f64> = m.data.into();
    Array2::from_shape_vec((steps, n), values)
        .expect("the shape holds the matrix's values")
        .into_pyarray(py)
}

/// Blocks `0..count` as a `(count, rows, cols)` array, each block in row-major order (copied
/// with the GIL released).
pub fn stack<'py, 'm>(
    py: Python<'py>,
    count: usize,
    (rows, cols): (usize, usize),
    block: impl Fn(usize) -> DMatrixView<'m, f64> + Sync,
) -> Bound<'py, PyArray3<f64>> {
    let values = compute(py, || {
        let mut values = Vec::with_capacity(count * rows * cols);
        for k in 0..count {
            let m = block(k);
            for i in 0..rows {
                values.extend((0..cols).map(|j| m[(i, j)]));
            }
        }
        values
    });
    array3(py, (count, rows, cols), values)
}

/// `values` in C order as a `shape` array.
pub fn array3<'py>(
    py: Python<'py>,
    shape: (usize, usize, usize),
    values: Vec<f64>,
) -> Bound<'py, PyArray3<f64>> {
    Array3::from_shape_vec(shape, values)
        .expect("the shape holds the values")
        .into_pyarray(py)
}

/// Time-major arrays of equal shape `(steps, n)` as one `(count, steps, n)` array.
pub fn stack_rows<'py>(
    py: Python<'py>,
    items: Vec<DMatrix<f64>>,
    (steps, n): (usize, usize),
) -> Bound<'py, PyArray3<f64>> {
    let count = items.len();
    let mut values = Vec::with_capacity(count * steps * n);
    for m in items {
        values.extend_from_slice(m.as_slice());
    }
    Array3::from_shape_vec((count, steps, n), values)
        .expect("the shape holds the items' values")
        .into_pyarray(py)
}

pub fn vector<'py>(py: Python<'py>, values: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(values).into_pyarray(py)
}

/// A square weight matrix of size `n`: a scalar (times the identity), a vector (the diagonal)
/// or an `n x n` array.
pub fn weight(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<DMatrix<f64>> {
    Weight::read(obj, name)?.matrix(n)
}

/// A weight argument read from Python, its size checked later (when the data tell it).
pub struct Weight {
    name: String,
    shape: Vec<usize>,
    values: Vec<f64>,
}

impl Weight {
    pub fn read(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        let array = float_array(obj, name)?;
        Ok(Weight {
            name: name.to_string(),
            shape: array.shape.clone(),
            values: array.values().to_vec(),
        })
    }

    /// The `n x n` matrix: a scalar times the identity, a vector as the diagonal, or the array.
    pub fn matrix(&self, n: usize) -> PyResult<DMatrix<f64>> {
        match self.shape.as_slice() {
            [] => Ok(DMatrix::identity(n, n) * self.values[0]),
            [len] if *len == n => Ok(DMatrix::from_diagonal(
                &nalgebra::DVector::from_column_slice(&self.values),
            )),
            [rows, cols] if (*rows, *cols) == (n, n) => {
                Ok(DMatrix::from_row_slice(n, n, &self.values))
            }
            shape => Err(raise(format!(
                "{}: expected a scalar, a vector of {n} or a ({n}, {n}) array, got shape {}",
                self.name,
                shape_text(shape)
            ))),
        }
    }
}
