//! Thread scaling of `World::cast_rays` on the reference scene: wall time of 1 and 2 threads,
//! alternating call by call, minimum and median over repeats, shared and per-ray origins.
mod common;
use asyncnav_lidar::{Lidar, LidarConfig};
use asyncnav_world::{Backend, Origins};

fn main() {
    let (s, w) = (common::SENSOR, common::reference_forest());
    let frame = Lidar::new(LidarConfig::default())
        .expect("lidar")
        .directions(0.0)
        .expect("frame")
        .to_vec();
    // Medians as well as minima: on a shared machine the minimum shows what the code can do,
    // the median what a caller gets.
    let stats = |t: &mut Vec<f64>| {
        t.sort_by(f64::total_cmp);
        (t[0], t[t.len() / 2])
    };
    for reps in [1usize, 10, 50] {
        let dirs: Vec<[f32; 3]> = (0..reps).flat_map(|_| frame.iter().copied()).collect();
        let origins = vec![s; dirs.len()];
        let mut out = vec![0.0f32; dirs.len()];
        for (name, per_ray) in [("shared origin", false), ("any origin", true)] {
            let mut times = [Vec::new(), Vec::new()];
            for round in 0..(2000 / reps).max(20) {
                let threads = 1 + round % 2;
                asyncnav_core::set_num_threads(threads).expect("pool");
                let o = if per_ray {
                    Origins::PerRay(&origins)
                } else {
                    Origins::Shared(s)
                };
                let t = std::time::Instant::now();
                w.cast_rays(o, &dirs, 20.0, Backend::Kernel, &mut out)
                    .expect("rays");
                times[threads - 1].push(t.elapsed().as_secs_f64());
            }
            let (min1, med1) = stats(&mut times[0]);
            let (min2, med2) = stats(&mut times[1]);
            println!(
                "{name}, {} rays: 1 thread {:.3} ms (median {:.3}), 2 threads {:.3} ms \
                 (median {:.3}), ratio {:.2} of minima, {:.2} of medians",
                dirs.len(),
                min1 * 1e3,
                med1 * 1e3,
                min2 * 1e3,
                med2 * 1e3,
                min1 / min2,
                med1 / med2
            );
        }
    }
}
