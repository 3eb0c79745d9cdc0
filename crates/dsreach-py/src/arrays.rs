//! numpy in and out: every array argument is checked here (dtype, then shape) and copied into
//! plain Rust data before the GIL is released; results go back as float64 arrays.

use crate::errors::{Failure, Result};
use nalgebra::{SMatrix, SVector};
use numpy::{
    PyArray1, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// A real-valued array argument copied out of Python: its entries in row-major order and its shape.
pub struct Array {
    /// The entries, row-major (C order), as f64.
    pub data: Vec<f64>,
    /// The shape.
    pub shape: Vec<usize>,
}

/// The dtype kinds accepted and cast to float64: floats, signed and unsigned integers.
fn real_kind(kind: u8) -> bool {
    matches!(kind, b'f' | b'i' | b'u')
}

/// Copies `obj` (a numpy array or anything `numpy.asarray` takes) as float64. A dtype that is not
/// a real number (bool, complex, object, string) is a `DtypeError` naming `what`.
pub fn array(obj: &Bound<'_, PyAny>, what: &str) -> Result<Array> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        return Ok(copy(&a));
    }
    let py = obj.py();
    let asarray = ASARRAY.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("numpy")?.getattr("asarray")?.unbind())
    })?;
    let converted = asarray
        .bind(py)
        .call1((obj,))
        .map_err(|e| Failure::dtype(format!("{what} is not an array of real numbers ({e})")))?;
    let untyped = converted
        .cast::<numpy::PyUntypedArray>()
        .map_err(|_| Failure::dtype(format!("{what} is not an array of real numbers")))?;
    let dtype = untyped.dtype();
    if !real_kind(dtype.kind()) {
        return Err(Failure::dtype(format!(
            "{what} must hold real numbers (float or integer dtype), found dtype {}",
            dtype.str()?
        )));
    }
    let as_float = converted.call_method1("astype", ("float64",))?;
    let a = as_float.extract::<PyReadonlyArrayDyn<'_, f64>>()?;
    Ok(copy(&a))
}

fn copy(a: &PyReadonlyArrayDyn<'_, f64>) -> Array {
    let data = match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    };
    Array {
        data,
        shape: a.shape().to_vec(),
    }
}

fn shape_text(shape: &[usize]) -> String {
    let inner: Vec<String> = shape.iter().map(|s| s.to_string()).collect();
    if inner.len() == 1 {
        format!("({},)", inner[0])
    } else {
        format!("({})", inner.join(", "))
    }
}

/// States of dimension `dim`: one state of shape `(dim,)` or a batch of shape `(n, dim)`.
pub struct States {
    /// The entries, row-major.
    pub data: Vec<f64>,
    /// Number of states.
    pub rows: usize,
    /// Whether the argument was a batch (2-D).
    pub batch: bool,
}

impl States {
    /// State `i` as a fixed-size vector.
    pub fn state<const N: usize>(&self, i: usize) -> SVector<f64, N> {
        SVector::from_column_slice(&self.data[i * N..(i + 1) * N])
    }
}

/// Reads states of dimension `dim` from `obj` (`ShapeError` for any other shape).
pub fn states(obj: &Bound<'_, PyAny>, dim: usize, what: &str) -> Result<States> {
    let a = array(obj, what)?;
    match a.shape.as_slice() {
        [d] if *d == dim => Ok(States {
            data: a.data,
            rows: 1,
            batch: false,
        }),
        [n, d] if *d == dim => Ok(States {
            data: a.data,
            rows: *n,
            batch: true,
        }),
        _ => Err(Failure::shape(format!(
            "{what} must have shape ({dim},) or (n, {dim}), found {}",
            shape_text(&a.shape)
        ))),
    }
}

/// Reads an array of exactly `shape` (`ShapeError` otherwise).
pub fn exact(obj: &Bound<'_, PyAny>, shape: &[usize], what: &str) -> Result<Vec<f64>> {
    let a = array(obj, what)?;
    if a.shape != shape {
        return Err(Failure::shape(format!(
            "{what} must have shape {}, found {}",
            shape_text(shape),
            shape_text(&a.shape)
        )));
    }
    Ok(a.data)
}

/// Reads a vector of length 2 or 3 (the dimensions dsreach binds), returning its entries.
pub fn point(obj: &Bound<'_, PyAny>, what: &str) -> Result<Vec<f64>> {
    let a = array(obj, what)?;
    match a.shape.as_slice() {
        [2] | [3] => Ok(a.data),
        _ => Err(Failure::shape(format!(
            "{what} must have shape (2,) or (3,), found {}",
            shape_text(&a.shape)
        ))),
    }
}

/// Reads a vector of length `N`.
pub fn vector<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> Result<SVector<f64, N>> {
    Ok(SVector::from_column_slice(&exact(obj, &[N], what)?))
}

/// Reads an `N x N` matrix (rows first, as numpy stores it).
pub fn matrix<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> Result<SMatrix<f64, N, N>> {
    Ok(SMatrix::from_row_slice(&exact(obj, &[N, N], what)?))
}

/// Reads a list of points `(m, N)`.
pub fn points<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> Result<Vec<SVector<f64, N>>> {
    let a = array(obj, what)?;
    match a.shape.as_slice() {
        [_, d] if *d == N => Ok(a
            .data
            .chunks_exact(N)
            .map(SVector::from_column_slice)
            .collect()),
        _ => Err(Failure::shape(format!(
            "{what} must have shape (m, {N}), found {}",
            shape_text(&a.shape)
        ))),
    }
}

/// A float64 array of `shape` holding `data` (row-major).
pub fn output<'py>(py: Python<'py>, data: Vec<f64>, shape: &[usize]) -> Result<Bound<'py, PyAny>> {
    let flat = PyArray1::from_vec(py, data);
    if shape.len() == 1 {
        return Ok(flat.into_any());
    }
    let shaped: Bound<'py, PyArrayDyn<f64>> = flat.reshape(shape.to_vec())?;
    Ok(shaped.into_any())
}

/// A vector as a 1-D float64 array.
pub fn vector_out<'py, const N: usize>(
    py: Python<'py>,
    v: &SVector<f64, N>,
) -> Result<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, v.as_slice()).into_any())
}

/// A matrix as a 2-D float64 array (rows first).
pub fn matrix_out<'py, const N: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, N, N>,
) -> Result<Bound<'py, PyAny>> {
    output(py, m.transpose().as_slice().to_vec(), &[N, N])
}

/// Writes a matrix row-major into `out` (length N * N).
pub fn push_rows<const N: usize>(out: &mut Vec<f64>, m: &SMatrix<f64, N, N>) {
    for i in 0..N {
        for j in 0..N {
            out.push(m[(i, j)]);
        }
    }
}
