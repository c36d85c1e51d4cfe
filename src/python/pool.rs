//! The private rayon pools of `n_threads` (results do not depend on the thread count:
//! docs/architecture.md, "Determinism and threads").

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A pool of `n_threads` threads, or `None` for rayon's global pool.
pub fn make_pool(n_threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match n_threads {
        None => Ok(None),
        Some(0) => Err(PyValueError::new_err("n_threads: must be at least 1")),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(Some)
            .map_err(|e| {
                PyValueError::new_err(format!("n_threads: could not start {n} threads ({e})"))
            }),
    }
}

/// Run `f` inside `pool`: every rayon call it makes then uses that pool's threads.
pub fn in_pool<T: Send>(pool: &Option<rayon::ThreadPool>, f: impl FnOnce() -> T + Send) -> T {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}
