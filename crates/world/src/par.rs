//! Chunked loops on the asyncnav worker pool, with the calling thread taking a share.
//!
//! Handing a job to a sleeping worker and waking the caller again costs two thread wake-ups per
//! call: tens of microseconds on a quiet machine and up to milliseconds on a loaded one, against
//! about half a millisecond for a whole LiDAR frame. So the calling thread (which holds no GIL
//! here) works through the first 1/threads of the chunks itself while the pool takes the rest:
//! one wake-up is saved and the other overlaps the caller's share. With a one-thread pool the
//! whole loop runs on the calling thread.

use rayon::prelude::*;

/// Call `f(task, out_chunk, in_chunk)` for matching chunks of `out` (`out_chunk` items each)
/// and `input` (`in_chunk` items each): the calling thread takes the first share in order, the
/// asyncnav pool the rest in parallel. True when every call returned true.
pub fn chunked<T: Sync, U: Send>(
    out: &mut [U],
    out_chunk: usize,
    input: &[T],
    in_chunk: usize,
    f: impl Fn(usize, &mut [U], &[T]) -> bool + Sync,
) -> bool {
    let (out_chunk, in_chunk) = (out_chunk.max(1), in_chunk.max(1));
    let sequential = |out: &mut [U], input: &[T], first_task: usize| {
        out.chunks_mut(out_chunk)
            .zip(input.chunks(in_chunk))
            .enumerate()
            .fold(true, |ok, (k, (o, i))| f(first_task + k, o, i) && ok)
    };
    let threads = asyncnav_core::num_threads();
    let tasks = out
        .len()
        .div_ceil(out_chunk)
        .min(input.len().div_ceil(in_chunk));
    if threads <= 1 || tasks <= 1 {
        return sequential(out, input, 0);
    }
    let own = tasks.div_ceil(threads);
    let (out_own, out_rest) = out.split_at_mut((own * out_chunk).min(out.len()));
    let (in_own, in_rest) = input.split_at((own * in_chunk).min(input.len()));
    let mut rest_ok = true;
    let pool = asyncnav_core::pool();
    let own_ok = pool.in_place_scope(|scope| {
        scope.spawn(|_| {
            rest_ok = out_rest
                .par_chunks_mut(out_chunk)
                .zip(in_rest.par_chunks(in_chunk))
                .enumerate()
                .map(|(k, (o, i))| f(own + k, o, i))
                .reduce(|| true, |a, b| a && b);
        });
        sequential(out_own, in_own, 0)
    });
    own_ok && rest_ok
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chunk_is_visited_once_with_its_task_index() {
        for threads in [1, 2, 3] {
            asyncnav_core::set_num_threads(threads).unwrap();
            for n in [0usize, 1, 5, 64, 1000, 1003] {
                let input: Vec<usize> = (0..n).collect();
                let mut out = vec![usize::MAX; n];
                let ok = chunked(&mut out, 7, &input, 7, |task, o, i| {
                    for (o, &i) in o.iter_mut().zip(i) {
                        *o = i * 10 + usize::from(i / 7 == task);
                    }
                    true
                });
                assert!(ok);
                let expected: Vec<usize> = (0..n).map(|i| i * 10 + 1).collect();
                assert_eq!(out, expected, "threads {threads} n {n}");
                let fails = chunked(&mut out, 7, &input, 7, |task, _, _| task != 3);
                assert_eq!(fails, n <= 21, "threads {threads} n {n}");
            }
        }
    }
}
