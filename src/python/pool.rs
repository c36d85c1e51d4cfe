//! The private rayon pools of `n_threads` (results do not depend on the thread count:
//! docs/architecture.md, "Determinism and threads").

use std::sync::atomic::{AtomicUsize, Ordering};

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

/// Threads of the pool that the last heavy call ran in (for the tests that check that every
/// heavy call honours `n_threads`).
static LAST_THREADS: AtomicUsize = AtomicUsize::new(0);

/// Run `f` inside `pool`: every rayon call it makes then uses that pool's threads.
pub fn in_pool<T: Send>(pool: &Option<rayon::ThreadPool>, f: impl FnOnce() -> T + Send) -> T {
    let run = || {
        LAST_THREADS.store(rayon::current_num_threads(), Ordering::Relaxed);
        f()
    };
    match pool {
        Some(p) => p.install(run),
        None => run(),
    }
}

/// Threads of the pool that the last heavy call (any that takes `n_threads`) ran in.
#[pyfunction]
fn last_pool_threads() -> usize {
    LAST_THREADS.load(Ordering::Relaxed)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(last_pool_threads, m)?)?;
    Ok(())
}
