//! The per-scan index build alone, in a loop (for a profiler): minimum and median over calls.
use asyncnav_world::{ForestParams, World};

fn main() {
    let s = [20.0f32, 0.0, 1.5];
    let w = World::forest(&ForestParams {
        length: 40.0,
        width: 20.0,
        density: 0.2,
        side: (0.4, 0.6),
        height: (10.0, 10.0),
        keep_clear: vec![[20.0, 0.0, 0.5]],
        seed: 0,
    })
    .expect("forest");
    let calls: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20_000);
    let mut t: Vec<f64> = (0..calls)
        .map(|_| {
            let t0 = std::time::Instant::now();
            std::hint::black_box(w.sector_index(std::hint::black_box(s), 20.0));
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    println!(
        "per-scan index build: min {:.2} us, median {:.2} us over {calls} calls",
        t[0],
        t[calls / 2]
    );
}
