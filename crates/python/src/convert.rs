//! Turning Python objects into the float32 buffers the kernels read, with errors that name the
//! expected shape. The fast path borrows a C-contiguous float32 array without a copy.

use numpy::{
    PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArray2, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Describe a shape the way numpy prints it: (5, 2), (3,).
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as a numpy array of a real numeric dtype (bool, int, unsigned, float), else TypeError.
fn as_numeric_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj,))?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
        return Err(PyTypeError::new_err(format!(
            "{what} must be a numeric array, got dtype {}",
            dtype.str()?
        )));
    }
    Ok(arr)
}

/// A readonly C-contiguous float32 (rows, cols) array from any array-like, with
/// `cols_ok(cols)` deciding the accepted column counts; `expected` is how the error names them,
/// e.g. "(N, C) with C >= 3".
pub fn as_f32_rows<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    expected: &str,
    cols_ok: impl Fn(usize) -> bool,
) -> PyResult<PyReadonlyArray2<'py, f32>> {
    if let Ok(arr) = obj.cast::<PyArray2<f32>>()
        && arr.is_c_contiguous()
        && cols_ok(arr.shape()[1])
    {
        return Ok(arr.readonly());
    }
    let arr = as_numeric_array(obj, what)?;
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    if shape.len() != 2 || !cols_ok(shape[1]) {
        return Err(PyValueError::new_err(format!(
            "{what} must be {expected}, got shape {}",
            shape_str(&shape)
        )));
    }
    let kwargs = PyDict::new(obj.py());
    kwargs.set_item("dtype", "float32")?;
    let np = obj.py().import("numpy")?;
    let contiguous = np.call_method("ascontiguousarray", (arr,), Some(&kwargs))?;
    Ok(contiguous.cast_into::<PyArray2<f32>>()?.readonly())
}

/// A readonly contiguous float32 vector from any array-like of shape (n,).
pub fn as_f32_vector<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<numpy::PyReadonlyArray1<'py, f32>> {
    if let Ok(arr) = obj.cast::<numpy::PyArray1<f32>>()
        && arr.is_c_contiguous()
    {
        return Ok(arr.readonly());
    }
    let arr = as_numeric_array(obj, what)?;
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    if shape.len() != 1 {
        return Err(PyValueError::new_err(format!(
            "{what} must be 1-D (n,), got shape {}",
            shape_str(&shape)
        )));
    }
    let kwargs = PyDict::new(obj.py());
    kwargs.set_item("dtype", "float32")?;
    let np = obj.py().import("numpy")?;
    let contiguous = np.call_method("ascontiguousarray", (arr,), Some(&kwargs))?;
    Ok(contiguous.cast_into::<numpy::PyArray1<f32>>()?.readonly())
}

/// `obj` as a readonly C-contiguous float32 array of exactly `shape`, copying only when it is not
/// one already. Wrong shapes raise ValueError naming both shapes, non-numeric dtypes TypeError.
pub fn as_f32_shaped<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    shape: &[usize],
) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    if let Ok(arr) = obj.cast::<PyArrayDyn<f32>>()
        && arr.is_c_contiguous()
        && arr.shape() == shape
    {
        return Ok(arr.readonly());
    }
    let arr = as_numeric_array(obj, what)?;
    let got: Vec<usize> = arr.getattr("shape")?.extract()?;
    if got != shape {
        return Err(PyValueError::new_err(format!(
            "{what} must be {}, got {}",
            shape_str(shape),
            shape_str(&got)
        )));
    }
    let kwargs = PyDict::new(obj.py());
    kwargs.set_item("dtype", "float32")?;
    let np = obj.py().import("numpy")?;
    let c = np.call_method("ascontiguousarray", (arr,), Some(&kwargs))?;
    Ok(c.cast_into::<PyArrayDyn<f32>>()?.readonly())
}

/// An f32 setting as the float it was written as (0.3, not 0.30000001192092896): the shortest
/// decimal that reads back as the same f32.
pub fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}
