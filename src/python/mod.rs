//! PyO3 bindings only: argument conversion, GIL release and error mapping. No numerics here.

use pyo3::prelude::*;

mod bspline;
mod convert;
mod defaults;
mod errors;
mod evolver;
mod geometry;
mod operators;
mod pool;

pub use errors::NumericalError;

/// The private extension module `lbspline_rs._core`; the public API re-exports it.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    let numerical = m.py().get_type::<NumericalError>();
    // Report the public home of the exception in tracebacks.
    numerical.setattr("__module__", "lbspline_rs")?;
    m.add("NumericalError", numerical)?;
    bspline::register(m)?;
    defaults::register(m)?;
    evolver::register(m)?;
    geometry::register(m)?;
    operators::register(m)?;
    pool::register(m)?;
    Ok(())
}
