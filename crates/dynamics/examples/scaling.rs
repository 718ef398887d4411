//! Two threads against one on a 4096-env RK4 step, without Python in the loop: the thread
//! counts alternate block by block, and the cost of an empty team job is printed beside them.
//!
//!     cargo run --release -p asyncnav-dynamics --example scaling [--synthetic | --two-batches | --solo]

use std::time::Instant;

use asyncnav_dynamics::{QuadrotorBatch, QuadrotorParams};

const ENVS: usize = 4096;
const BLOCK: usize = 50;
const SYNTH_ITERS: usize = 1300;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let cmd: Vec<f32> = (0..ENVS * 3)
        .map(|i| ((i * 37 % 101) as f32 / 101.0 - 0.5) * 2.0)
        .collect();
    let mut batch = QuadrotorBatch::new(ENVS, QuadrotorParams::default(), 0.01, 0).expect("batch");
    if std::env::args().any(|a| a == "--synthetic") {
        // 16 compute-only tasks of about 5 us: the team's own overhead, no memory traffic.
        let work = |k: usize| {
            let mut x = k as f64;
            for _ in 0..SYNTH_ITERS {
                x = std::hint::black_box(x * 1.000001 + 0.5);
            }
            std::hint::black_box(x);
        };
        let mut r = [Vec::new(), Vec::new()];
        for _ in 0..200 {
            for (slot, threads) in [1usize, 2].into_iter().enumerate() {
                asyncnav_core::set_num_threads(threads).expect("threads");
                let team = asyncnav_core::team();
                team.run(16, &work);
                let t0 = Instant::now();
                for _ in 0..BLOCK {
                    team.run(16, &work);
                }
                r[slot].push(t0.elapsed().as_secs_f64() * 1e6 / BLOCK as f64);
            }
        }
        let (a, b) = (median(&mut r[0]), median(&mut r[1]));
        println!(
            "synthetic: 1 thread {a:.1} us, 2 threads {b:.1} us, ratio {:.2}",
            a / b
        );
        return;
    }
    if std::env::args().any(|a| a == "--two-batches") {
        // Two independent 2048-env batches, one per OS thread, no team: what the hardware gives.
        asyncnav_core::set_num_threads(1).expect("threads");
        let half = &cmd[..ENVS / 2 * 3];
        let mut a = QuadrotorBatch::new(ENVS / 2, QuadrotorParams::default(), 0.01, 0).expect("a");
        let mut b = QuadrotorBatch::new(ENVS / 2, QuadrotorParams::default(), 0.01, 1).expect("b");
        let (mut seq, mut par) = (Vec::new(), Vec::new());
        for _ in 0..100 {
            let t0 = Instant::now();
            for _ in 0..BLOCK {
                a.step(half, None, 0.01).expect("a");
                b.step(half, None, 0.01).expect("b");
            }
            seq.push(t0.elapsed().as_secs_f64() * 1e6 / BLOCK as f64);
            let t0 = Instant::now();
            std::thread::scope(|s| {
                s.spawn(|| (0..BLOCK).for_each(|_| a.step(half, None, 0.01).expect("a")));
                s.spawn(|| (0..BLOCK).for_each(|_| b.step(half, None, 0.01).expect("b")));
            });
            par.push(t0.elapsed().as_secs_f64() * 1e6 / BLOCK as f64);
        }
        let (x, y) = (median(&mut seq), median(&mut par));
        println!(
            "two batches: one thread {x:.1} us per step of both, two threads {y:.1}, ratio {:.2}",
            x / y
        );
        return;
    }
    if std::env::args().any(|a| a == "--solo") {
        // One thread only: run two of these at once to see whether the cores slow each other.
        asyncnav_core::set_num_threads(1).expect("threads");
        let mut v = Vec::new();
        for _ in 0..400 {
            let t0 = Instant::now();
            for _ in 0..BLOCK {
                batch.step(&cmd, None, 0.01).expect("step");
            }
            v.push(t0.elapsed().as_secs_f64() * 1e6 / BLOCK as f64);
        }
        println!("solo 1-thread step {:.1} us", median(&mut v));
        return;
    }
    let mut us = [Vec::new(), Vec::new()];
    let mut empty = Vec::new();
    for _ in 0..200 {
        for (slot, threads) in [1usize, 2].into_iter().enumerate() {
            asyncnav_core::set_num_threads(threads).expect("threads");
            for _ in 0..3 {
                batch.step(&cmd, None, 0.01).expect("step");
            }
            let t0 = Instant::now();
            for _ in 0..BLOCK {
                batch.step(&cmd, None, 0.01).expect("step");
            }
            us[slot].push(t0.elapsed().as_secs_f64() * 1e6 / BLOCK as f64);
            if threads == 2 {
                let team = asyncnav_core::team();
                let t0 = Instant::now();
                for _ in 0..BLOCK {
                    team.run(16, &|k| {
                        std::hint::black_box(k);
                    });
                }
                empty.push(t0.elapsed().as_secs_f64() * 1e6 / BLOCK as f64);
            }
        }
    }
    let (one, two) = (median(&mut us[0]), median(&mut us[1]));
    println!(
        "4096-env RK4 step: 1 thread {one:.1} us ({:.2} ns/env), 2 threads {two:.1} us, \
         ratio {:.2}; empty 16-task team job {:.2} us",
        one * 1e3 / ENVS as f64,
        one / two,
        median(&mut empty)
    );
}
