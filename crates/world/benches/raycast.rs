//! Ray kernels on the reference scene: 160 prisms over 40 x 20 m (density 0.2, 10 m
//! tall), the sensor at 1.5 m inside the forest, one 20k-ray frame over the Mid-360's field of
//! view (elevation -7..52 deg), 20 m range. One worker thread, so figures are per core.

use asyncnav_world::{Backend, ForestParams, Origins, World};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

const SENSOR: [f32; 3] = [20.0, 0.0, 1.5];
const RAYS: usize = 20_000;

fn scene() -> World {
    World::forest(&ForestParams {
        length: 40.0,
        width: 20.0,
        density: 0.2,
        side: (0.4, 0.6),
        height: (10.0, 10.0),
        keep_clear: vec![[SENSOR[0], SENSOR[1], 0.5]],
        seed: 0,
    })
    .expect("the reference forest")
}

/// 20k directions over 360 deg x -7..52 deg, spread by a golden-ratio sequence.
fn frame() -> Vec<[f32; 3]> {
    let (lo, hi) = ((-7f32).to_radians(), 52f32.to_radians());
    (0..RAYS)
        .map(|k| {
            let az = (k as f32 * 1.3f32.to_radians()) % std::f32::consts::TAU;
            let el = lo + (hi - lo) * ((k as f32 * 0.618_034) % 1.0);
            [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    asyncnav_core::set_num_threads(1).expect("one worker");
    let world = scene();
    let dirs = frame();
    let origins = vec![SENSOR; RAYS];
    let mut out = vec![0.0f32; RAYS];
    let mut g = c.benchmark_group("reference_frame_1_thread");
    g.throughput(Throughput::Elements(RAYS as u64));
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
