//! numpy arrays in and out (after rust-numpy's examples): inputs are read as float64 views of any
//! layout, outputs are fresh C-contiguous arrays.

use numpy::{
    PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::borrow::Cow;

/// Copy a 1-D array into a Vec (contiguous arrays are a memcpy).
pub fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    }
}

/// A contiguous 1-D array's data as it is, or a copy of a strided one.
pub fn view1<'a, T: numpy::Element + Copy>(a: &'a PyReadonlyArray1<'_, T>) -> Cow<'a, [T]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// A contiguous 2-D array's row-major data as it is, or a copy of a strided one; with the number
/// of columns.
pub fn view2<'a>(a: &'a PyReadonlyArray2<'_, f64>) -> (Cow<'a, [f64]>, usize) {
    let cols = a.shape()[1];
    match a.as_slice() {
        Ok(s) => (Cow::Borrowed(s), cols),
        Err(_) => (Cow::Owned(a.as_array().iter().copied().collect()), cols),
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
    let (data, cols) = view2(a);
    (cols == 3).then(|| {
        data.par_chunks_exact(3)
            .with_min_len(4096)
            .map(|c| [c[0], c[1], c[2]])
            .collect()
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
