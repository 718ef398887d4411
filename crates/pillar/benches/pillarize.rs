//! criterion: the pillarize kernel at N = 1k, 20k (one 10 Hz Mid-360 frame) and 200k points,
//! one thread, and the bound ray pillarizer on a 20k-ray frame.

use asyncnav_pillar::{CloudView, PillarGrid, RayPillarizer};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

/// Points scattered around the sensor over the whole sphere, ranges 0.2..20 m, in a
/// deterministic order unrelated to the bins (the worst case for the scatter's locality).
fn cloud(n: usize) -> Vec<f32> {
    let mut s = 0x1234_5678_u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..n)
        .flat_map(|_| {
            let z = 2.0 * next() - 1.0;
            let a = std::f32::consts::TAU * next();
            let r = 0.2 + 19.8 * next();
            let h = (1.0 - z * z).sqrt();
            [r * h * a.cos(), r * h * a.sin(), r * z]
        })
        .collect()
}

fn bench_pillarize(c: &mut Criterion) {
    let grid = PillarGrid::default();
    let mut group = c.benchmark_group("pillarize");
    for n in [1_000usize, 20_000, 200_000] {
        let data = cloud(n);
        let view = CloudView::new(&data, 3).unwrap();
        let mut out = vec![0.0; grid.len()];
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &view, |b, v| {
            b.iter(|| grid.pillarize_into(black_box(*v), &mut out).unwrap())
        });
    }
    group.finish();

    let n = 20_000;
    let data = cloud(n);
    let dirs: Vec<[f32; 3]> = data.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    let ranges: Vec<f32> = dirs
        .iter()
        .map(|d| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
        .collect();
    let rays = RayPillarizer::new(grid, &dirs).unwrap();
    let mut out = vec![0.0; grid.len()];
    let mut group = c.benchmark_group("ray_pillarizer");
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("20000", |b| {
        b.iter(|| rays.image_into(black_box(&ranges), &mut out).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_pillarize);
criterion_main!(benches);
