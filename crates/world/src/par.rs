//! Chunked loops on the asyncnav worker pool, or inline when the pool has one thread.
//!
//! Handing a job to a sleeping worker and waking the caller again costs two thread wake-ups per
//! call: tens of microseconds on a quiet machine and up to milliseconds on a loaded one, against
//! about half a millisecond for a whole LiDAR frame. With a one-thread pool the work runs on the
//! calling thread instead (the GIL is released there), which is the same single thread of work
//! without the hand-off.

use rayon::prelude::*;

/// Call `f(task, out_chunk, in_chunk)` for matching chunks of `out` (`out_chunk` items each)
/// and `input` (`in_chunk` items each), in parallel on the asyncnav pool when it has more than
/// one thread, else in order on the calling thread. True when every call returned true.
pub fn chunked<T: Sync, U: Send>(
    out: &mut [U],
    out_chunk: usize,
    input: &[T],
    in_chunk: usize,
    f: impl Fn(usize, &mut [U], &[T]) -> bool + Sync,
) -> bool {
    let (out_chunk, in_chunk) = (out_chunk.max(1), in_chunk.max(1));
    if asyncnav_core::num_threads() <= 1 {
        return out
            .chunks_mut(out_chunk)
            .zip(input.chunks(in_chunk))
            .enumerate()
            .fold(true, |ok, (k, (o, i))| f(k, o, i) && ok);
    }
    asyncnav_core::install(|| {
        out.par_chunks_mut(out_chunk)
            .zip(input.par_chunks(in_chunk))
            .enumerate()
            .map(|(k, (o, i))| f(k, o, i))
            .reduce(|| true, |a, b| a && b)
    })
}
