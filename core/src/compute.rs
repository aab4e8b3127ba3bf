//! Where small CPU tensor work runs.
//!
//! candle's CPU kernels (softmax, layer norm, copies) split their loops with rayon. For the batch-1
//! tensors of interactive inference a split costs more than it saves: each kernel called from an
//! ordinary thread hands its chunks to rayon's global pool and sleeps until a worker finishes, two
//! context switches per kernel, hundreds per prediction. [`run_inline`] runs a closure on a
//! dedicated one-thread pool instead, so every nested rayon call executes inline on that thread.

/// Runs `f` where rayon work stays on the calling worker (native), or directly (wasm).
pub fn run_inline<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    #[cfg(not(target_arch = "wasm32"))]
    {
        use std::sync::OnceLock;
        static POOL: OnceLock<Option<rayon::ThreadPool>> = OnceLock::new();
        let pool = POOL.get_or_init(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .thread_name(|_| "lilac-inference".to_string())
                .build()
                .ok()
        });
        if let Some(pool) = pool {
            return pool.install(f);
        }
    }
    f()
}

/// Makes candle's CPU kernels single-threaded unless the user chose a thread count.
///
/// candle reads `RAYON_NUM_THREADS` at every matrix product and, when it is above one, splits even
/// batch-1 products across threads; on this project's models that made a prediction about 60 %
/// slower (`lilac bench infer`: p50 11–12 ms with two threads against 7 ms with one). Interactive
/// binaries call this first thing in `main`, before any other thread exists (setting the environment
/// is only sound then). Returns whether it set the variable. Does nothing on wasm.
pub fn single_thread_kernels_by_default() -> bool {
    #[cfg(not(target_arch = "wasm32"))]
    {
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            std::env::set_var("RAYON_NUM_THREADS", "1");
            return true;
        }
    }
    false
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests {
    use super::*;

    #[test]
    fn run_inline_runs_nested_rayon_work_on_one_thread() {
        use rayon::prelude::*;
        let (threads, sum, same_thread) = run_inline(|| {
            let me = std::thread::current().id();
            let sum: u64 = (0..10_000u64).into_par_iter().sum();
            let same = (0..64)
                .into_par_iter()
                .all(|_| std::thread::current().id() == me);
            (rayon::current_num_threads(), sum, same)
        });
        assert_eq!(threads, 1);
        assert_eq!(sum, 49_995_000);
        assert!(same_thread, "nested rayon work left the inference thread");
    }
}
