//! The library's own thread pool. Parallel work runs here, never on rayon's
//! global pool, which the host application may be using for its own work.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

static REQUESTED: AtomicUsize = AtomicUsize::new(0);
static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();

/// Sets the number of worker threads (0: one per core, or `$MORPHFACE_THREADS`).
/// Effective only before the first parallel call; returns whether it took effect.
pub fn set_thread_count(threads: usize) -> bool {
    REQUESTED.store(threads, Ordering::SeqCst);
    POOL.get().is_none()
}

fn pool() -> &'static rayon::ThreadPool {
    POOL.get_or_init(|| {
        let mut n = REQUESTED.load(Ordering::SeqCst);
        if n == 0 {
            n = std::env::var("MORPHFACE_THREADS")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(0);
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("morphface-{i}"))
            .build()
            .expect("a thread pool")
    })
}

/// The number of threads parallel work uses.
pub fn thread_count() -> usize {
    pool().current_num_threads()
}

/// Runs `f` inside the library's pool (rayon calls in `f` use its threads).
pub fn install<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    pool().install(f)
}
