//! Map the core's `LbError` onto Python exceptions.

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

use crate::error::LbError;

create_exception!(
    _core,
    NumericalError,
    PyRuntimeError,
    "A computation failed numerically (singular fit, divergence, ...)."
);

pub fn to_py(err: LbError) -> PyErr {
    match err {
        LbError::InvalidArgument { .. } => PyValueError::new_err(err.to_string()),
        LbError::Numerical(message) => NumericalError::new_err(message),
    }
}

/// `result.map_err(to_py)` in one word.
pub trait IntoPyResult<T> {
    fn py_err(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, LbError> {
    fn py_err(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}
