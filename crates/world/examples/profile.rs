use asyncnav_world::{Backend, ForestParams, Origins, World};
struct Instant(u64);
impl Instant {
    fn now() -> Self {
        Instant(cpu_ns())
    }
    fn elapsed(&self) -> std::time::Duration {
        std::time::Duration::from_nanos(cpu_ns() - self.0)
    }
}
/// On-CPU time of this thread (the machine is shared; wall time is not ours).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}
fn proc_ns() -> u64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()) * 10_000_000
}
fn main() {
    asyncnav_core::set_num_threads(1).unwrap();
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
    .unwrap();
    let (lo, hi) = ((-7f32).to_radians(), 52f32.to_radians());
    let dirs: Vec<[f32; 3]> = (0..20000)
        .map(|k| {
            let az = (k as f32 * 1.3f32.to_radians()) % 6.2831855;
            let el = lo + (hi - lo) * ((k as f32 * 0.618034) % 1.0);
            [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
        })
        .collect();
    let mut out = vec![0.0; 20000];
    let reps = 1000;
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(w.sector_index(s, 20.0));
    }
    println!(
        "build {:.1} us",
        t.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    let ix = w.sector_index(s, 20.0);
    let t = Instant::now();
    for _ in 0..reps {
        World::cast_unit_from_index(&ix, &dirs, 20.0, &mut out);
    }
    println!(
        "cast only {:.1} ns/ray",
        t.elapsed().as_secs_f64() / reps as f64 / 20000.0 * 1e9
    );
    let t = proc_ns();
    for _ in 0..reps {
        w.cast_rays(Origins::Shared(s), &dirs, 20.0, Backend::Kernel, &mut out)
            .unwrap();
    }
    println!(
        "cast_rays {:.1} ns/ray (process cpu)",
        (proc_ns() - t) as f64 * 1e-9 / reps as f64 / 20000.0 * 1e9
    );
    let hits = out.iter().filter(|r| r.is_finite()).count();
    println!("hits {hits}");
}
