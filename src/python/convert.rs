//! numpy arrays in and out (after rust-numpy's examples): inputs are read as float64 views of any
//! layout, outputs are fresh C-contiguous arrays.

use numpy::{
    PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Copy a 1-D array into a Vec (contiguous arrays are a memcpy).
pub fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    }
}

/// Copy a 2-D array row-major; returns the data and the number of columns.
pub fn vec2(a: &PyReadonlyArray2<'_, f64>) -> (Vec<f64>, usize) {
    let cols = a.shape()[1];
    let data = match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    };
    (data, cols)
}

/// The rows of an `(N, 3)` array as points (read straight from a contiguous array, in parallel:
/// no flat copy first), or `None` for another number of columns.
pub fn points3(a: &PyReadonlyArray2<'_, f64>) -> Option<Vec<[f64; 3]>> {
    use rayon::prelude::*;
    if a.shape()[1] != 3 {
        return None;
    }
    Some(match a.as_slice() {
        Ok(s) => s
            .par_chunks_exact(3)
            .with_min_len(4096)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        Err(_) => a
            .as_array()
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2]])
            .collect(),
    })
}

/// Copy a 3-D array row-major; returns the data and its shape.
pub fn vec3(a: &PyReadonlyArray3<'_, f64>) -> (Vec<f64>, [usize; 3]) {
    let s = a.shape();
    let shape = [s[0], s[1], s[2]];
    let data = match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    };
    (data, shape)
}

/// A new array of `shape` holding `data` (row-major).
pub fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(PyValueError::new_err(format!(
            "internal error: {} values for shape {shape:?}",
            data.len()
        )));
    }
    Ok(PyArray1::from_vec(py, data).reshape(shape)?.into_any())
}
