//! Chunked loops on the asyncnav team (see [`mod@crate::team`]): the calling thread and the
//! team's spinning workers claim chunks from a shared counter. Safe code only: the team's
//! [`Claims`] hand each `&mut` chunk to exactly one task.
//!
//! A whole LiDAR frame is about half a millisecond of work, so a worker that must be woken up
//! (tens of microseconds here, milliseconds on a loaded machine) would cost a fixed share a
//! large part of its speed-up; claiming chunks lets a late worker take fewer of them. With one
//! thread the whole loop runs on the calling thread.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::{Claims, team};

/// Call `f(task, out_chunk, in_chunk)` for matching chunks of `out` (`out_chunk` items each)
/// and `input` (`in_chunk` items each), on the calling thread and the asyncnav team. True when
/// every call returned true.
pub fn chunked<T: Sync, U: Send>(
    out: &mut [U],
    out_chunk: usize,
    input: &[T],
    in_chunk: usize,
    f: impl Fn(usize, &mut [U], &[T]) -> bool + Sync,
) -> bool {
    let (out_chunk, in_chunk) = (out_chunk.max(1), in_chunk.max(1));
    let team = team();
    if team.threads() <= 1 {
        return out
            .chunks_mut(out_chunk)
            .zip(input.chunks(in_chunk))
            .enumerate()
            .fold(true, |ok, (k, (o, i))| f(k, o, i) && ok);
    }
    let claims = Claims::new(out.chunks_mut(out_chunk).zip(input.chunks(in_chunk)));
    let all_ok = AtomicBool::new(true);
    team.run(claims.len(), &|k| {
        let (o, i) = claims.take(k);
        if !f(k, o, i) {
            all_ok.store(false, Ordering::Relaxed);
        }
    });
    all_ok.into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chunk_is_visited_once_with_its_task_index() {
        for threads in [1, 2, 3] {
            crate::set_num_threads(threads).unwrap();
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
