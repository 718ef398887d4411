//! Ray kernels on the reference scene: 160 prisms over 40 x 20 m (density 0.2, 10 m
//! tall), the sensor at 1.5 m inside the forest, one 20k-ray Mid-360-like frame, 20 m range.
//! One worker thread, so figures are per core.

use asyncnav_lidar::{Lidar, LidarConfig};
use asyncnav_world::{Backend, Origins};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

// The reference scene, shared with the examples.
#[path = "../examples/common/mod.rs"]
mod common;
use common::{SENSOR, reference_forest as scene};

/// The first 20k-ray frame of the Mid-360-like pattern, as the Python benchmark casts it.
fn frame() -> Vec<[f32; 3]> {
    let lidar = Lidar::new(LidarConfig::default()).expect("the default sensor");
    lidar.directions(0.0).expect("frame 0").to_vec()
}

fn bench(c: &mut Criterion) {
    asyncnav_core::set_num_threads(1).expect("one worker");
    let world = scene();
    let dirs = frame();
    let rays = dirs.len();
    let origins = vec![SENSOR; rays];
    let mut out = vec![0.0f32; rays];
    let mut g = c.benchmark_group("reference_frame_1_thread");
    g.throughput(Throughput::Elements(rays as u64));
    g.bench_function("shared_origin_sector_index", |b| {
        b.iter(|| {
            world
                .cast_rays(
                    Origins::Shared(SENSOR),
                    black_box(&dirs),
                    20.0,
                    Backend::Kernel,
                    &mut out,
                )
                .expect("valid rays")
        })
    });
    g.bench_function("per_scan_index_build_only", |b| {
        b.iter(|| black_box(world.sector_index(SENSOR, 20.0)))
    });
    g.bench_function("any_origin_grid_dda", |b| {
        b.iter(|| {
            world
                .cast_rays(
                    Origins::PerRay(&origins),
                    black_box(&dirs),
                    20.0,
                    Backend::Kernel,
                    &mut out,
                )
                .expect("valid rays")
        })
    });
    g.bench_function("parry3d_bvh", |b| {
        b.iter(|| {
            world
                .cast_rays(
                    Origins::Shared(SENSOR),
                    black_box(&dirs),
                    20.0,
                    Backend::Parry,
                    &mut out,
                )
                .expect("valid rays")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
