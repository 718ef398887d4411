//! criterion: one 100 Hz closed-loop control step of 4096 envs with 1, 2 and 4 RK4 substeps on
//! one thread, and with 1 substep on two threads. Throughput is in env-steps.

use asyncnav_dynamics::{QuadrotorBatch, QuadrotorParams};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

const ENVS: usize = 4096;

fn commands() -> Vec<f32> {
    (0..ENVS * 3)
        .map(|i| ((i * 37 % 101) as f32 / 101.0 - 0.5) * 2.0)
        .collect()
}

fn bench_step(c: &mut Criterion) {
    let cmd = commands();
    let mut group = c.benchmark_group("quadrotor_step_4096");
    group.throughput(Throughput::Elements(ENVS as u64));
    for (threads, substeps) in [(1usize, 1usize), (1, 2), (1, 4), (2, 1)] {
        asyncnav_core::set_num_threads(threads).expect("thread pool");
        let physics_dt = 0.01 / substeps as f32;
        let mut batch =
            QuadrotorBatch::new(ENVS, QuadrotorParams::default(), physics_dt, 0).expect("batch");
        let id = BenchmarkId::new(format!("threads{threads}"), format!("substeps{substeps}"));
        group.bench_function(id, |b| {
            b.iter(|| batch.step(black_box(&cmd), None, 0.01).expect("step"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
