//! The per-scan index build alone, in a loop (for a profiler): minimum and median over calls.
mod common;

fn main() {
    let (s, w) = (common::SENSOR, common::reference_forest());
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
