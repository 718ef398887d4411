//! Shared pieces of asyncnav: the worker pool and the chunked parallel loop, the per-env random
//! stream, and the rotation and frame algebra ([`geometry`]).
//!
//! Every batched kernel (pillarize over clouds, ray casting over envs, dynamics over envs) runs on
//! one process-wide worker pool whose size the user controls with [`set_num_threads`], so that a
//! benchmark can compare one thread with two inside one process. Rayon's global pool can be sized
//! only once, which is why the pool lives here instead.

pub mod geometry;
pub mod par;
mod rng;
pub mod team;

pub use par::chunked;

/// Most envs one batch (dynamics or simulator) takes: memory runs out long before (a
/// simulator env holds 0.1-0.2 MB), and a larger count would abort in an allocation.
pub const MAX_ENVS: usize = 1 << 20;
pub use rng::EnvRng;
pub use team::{Claims, Team};

use std::sync::{Arc, RwLock};

use rayon::{ThreadPool, ThreadPoolBuilder};

/// Errors of the shared runtime.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CoreError {
    /// A thread count of zero, or one the operating system refused.
    #[error("num_threads must be >= 1, got {0}")]
    InvalidThreadCount(usize),
    /// The operating system did not give us the worker threads.
    #[error("could not start {threads} worker threads: {reason}")]
    PoolStart { threads: usize, reason: String },
}

static POOL: RwLock<Option<Arc<ThreadPool>>> = RwLock::new(None);
static TEAM: RwLock<Option<Arc<Team>>> = RwLock::new(None);

fn default_threads() -> usize {
    std::env::var("ASYNCNAV_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n >= 1)
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
}

fn build_pool(threads: usize) -> Result<Arc<ThreadPool>, CoreError> {
    ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("asyncnav-worker-{i}"))
        .build()
        .map(Arc::new)
        .map_err(|e| CoreError::PoolStart {
            threads,
            reason: e.to_string(),
        })
}

/// The pool every batched kernel runs on, started on first use with `ASYNCNAV_NUM_THREADS` or
/// the number of available cores.
pub fn pool() -> Arc<ThreadPool> {
    if let Some(p) = POOL.read().unwrap_or_else(|e| e.into_inner()).as_ref() {
        return Arc::clone(p);
    }
    let mut slot = POOL.write().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = slot.as_ref() {
        return Arc::clone(p);
    }
    let threads = default_threads();
    // Falling back to one thread keeps kernels working if the OS refuses more.
    let p = build_pool(threads)
        .or_else(|_| build_pool(1))
        .expect("the operating system refused to start even one worker thread");
    *slot = Some(Arc::clone(&p));
    p
}

fn build_team(threads: usize) -> Result<Arc<Team>, CoreError> {
    Team::new(threads)
        .map(Arc::new)
        .map_err(|e| CoreError::PoolStart {
            threads,
            reason: e.to_string(),
        })
}

/// The spinning team (see [`mod@team`]) for short loops, of as many threads as [`pool`].
pub fn team() -> Arc<Team> {
    if let Some(t) = TEAM.read().unwrap_or_else(|e| e.into_inner()).as_ref() {
        return Arc::clone(t);
    }
    let mut slot = TEAM.write().unwrap_or_else(|e| e.into_inner());
    if let Some(t) = slot.as_ref() {
        return Arc::clone(t);
    }
    let threads = num_threads();
    let t = build_team(threads)
        .or_else(|_| build_team(1))
        .expect("a team of one thread starts no thread");
    *slot = Some(Arc::clone(&t));
    t
}

/// Replace the worker pool and the team by ones of `threads` threads. Work already running
/// finishes on the old ones.
pub fn set_num_threads(threads: usize) -> Result<(), CoreError> {
    if threads == 0 {
        return Err(CoreError::InvalidThreadCount(threads));
    }
    let p = build_pool(threads)?;
    let t = build_team(threads)?;
    *POOL.write().unwrap_or_else(|e| e.into_inner()) = Some(p);
    *TEAM.write().unwrap_or_else(|e| e.into_inner()) = Some(t);
    Ok(())
}

/// Number of threads of the current worker pool.
pub fn num_threads() -> usize {
    pool().current_num_threads()
}

/// Run `f` inside the worker pool, so that rayon's parallel iterators in it use that pool.
pub fn install<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    pool().install(f)
}

/// A copy of `src` made by the worker pool in parallel: for the multi-megabyte observation
/// buffers a batch hands to Python every step, where one thread's memcpy is the serial rest.
pub fn parallel_copy<T: Copy + Default + Send + Sync>(src: &[T]) -> Vec<T> {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 16;
    // A zeroed allocation of this size is fresh pages from the OS: the copy touches them first,
    // in parallel, so the zeroing costs nothing serial.
    let mut out = vec![T::default(); src.len()];
    if src.len() < 4 * CHUNK || num_threads() <= 1 {
        out.copy_from_slice(src);
        return out;
    }
    install(|| {
        out.par_chunks_mut(CHUNK)
            .zip(src.par_chunks(CHUNK))
            .for_each(|(o, s)| o.copy_from_slice(s))
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn pool_size_follows_set_num_threads() {
        set_num_threads(2).unwrap();
        assert_eq!(num_threads(), 2);
        let seen = install(rayon::current_num_threads);
        assert_eq!(seen, 2);
        set_num_threads(1).unwrap();
        assert_eq!(install(rayon::current_num_threads), 1);
        let sum: u64 = install(|| (0..1000u64).into_par_iter().sum());
        assert_eq!(sum, 499_500);
    }

    #[test]
    fn parallel_copy_is_a_copy() {
        for n in [0usize, 5, 1 << 18, (1 << 18) + 7] {
            let src: Vec<u32> = (0..n as u32).collect();
            assert_eq!(parallel_copy(&src), src);
        }
    }

    #[test]
    fn zero_threads_is_refused() {
        assert_eq!(set_num_threads(0), Err(CoreError::InvalidThreadCount(0)));
    }
}
