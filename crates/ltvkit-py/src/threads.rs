//! Where the library's parallel work runs when Python calls it.
//!
//! Every call runs with the GIL released, on a rayon pool of the calling Python thread's own
//! (`RAYON_NUM_THREADS` threads, default one per core). With one shared pool, two Python
//! threads fitting at once would queue their work on the same workers; with a pool each,
//! they run side by side. Results do not depend on the number of threads.

use pyo3::Python;
use rayon::{ThreadPool, ThreadPoolBuilder};

thread_local! {
    static POOL: Option<ThreadPool> = ThreadPoolBuilder::new()
        .thread_name(|i| format!("ltvkit-{i}"))
        .build()
        .ok();
}

/// Runs `work` with the GIL released on the calling thread's pool (on rayon's global pool if
/// the system refused to start one).
pub fn compute<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> T {
    py.detach(|| {
        POOL.with(|pool| match pool {
            Some(pool) => pool.install(work),
            None => work(),
        })
    })
}
