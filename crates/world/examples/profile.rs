//! Per-ray cost of the ray kernels on the reference scene, robust to a shared machine: the
//! minimum wall time over many repeats, one worker thread.
mod common;
use asyncnav_world::{Backend, Origins, World};

fn main() {
    let only_any = std::env::args().any(|a| a == "--any");
    let (s, w) = (common::SENSOR, common::reference_forest());
    let dirs = common::frame_directions();
    let origins = vec![s; dirs.len()];
    let mut out = vec![0.0; dirs.len()];
    let n = dirs.len();
    let wall = |f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..200 {
            let t = std::time::Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64() * 1e9 / n as f64);
        }
        best
    };
    let build = wall(&mut || {
        std::hint::black_box(w.sector_index(s, 20.0));
    });
    let ix = w.sector_index(s, 20.0);
    let cast = wall(&mut || World::cast_unit_from_index(&ix, &dirs, 20.0, &mut out));
    println!(
        "per-scan index build {build:.2} ns/ray ({} entries), shared-origin cast {cast:.2} ns/ray",
        ix.num_entries()
    );
    // cast_rays runs on the pool: time it in wall-clock minimum instead.
    asyncnav_core::set_num_threads(1).expect("pool");
    if only_any {
        let b = wall(&mut || {
            w.cast_rays(
                Origins::PerRay(&origins),
                &dirs,
                20.0,
                Backend::Kernel,
                &mut out,
            )
            .expect("rays")
        });
        println!("any-origin {b:.1} ns/ray");
        return;
    }
    let a = wall(&mut || {
        w.cast_rays(Origins::Shared(s), &dirs, 20.0, Backend::Kernel, &mut out)
            .expect("rays")
    });
    let b = wall(&mut || {
        w.cast_rays(
            Origins::PerRay(&origins),
            &dirs,
            20.0,
            Backend::Kernel,
            &mut out,
        )
        .expect("rays")
    });
    let c = wall(&mut || {
        w.cast_rays(Origins::Shared(s), &dirs, 20.0, Backend::Parry, &mut out)
            .expect("rays")
    });
    println!(
        "cast_rays (min wall, 1 thread): shared {a:.1} ns/ray, any-origin {b:.1}, parry {c:.1}"
    );
}
