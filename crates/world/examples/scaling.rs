//! Thread scaling of `World::cast_rays` on the reference scene: wall time of 1 and 2 workers,
//! alternating, minimum over repeats.
use asyncnav_lidar::{Lidar, LidarConfig};
use asyncnav_world::{Backend, ForestParams, Origins, World};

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
    let frame = Lidar::new(LidarConfig::default())
        .expect("lidar")
        .directions(0.0)
        .expect("frame")
        .to_vec();
    for reps in [1usize, 10, 50] {
        let dirs: Vec<[f32; 3]> = (0..reps).flat_map(|_| frame.iter().copied()).collect();
        let mut out = vec![0.0f32; dirs.len()];
        let mut best = [f64::INFINITY; 2];
        for round in 0..(400 / reps).max(6) {
            let threads = 1 + round % 2;
            asyncnav_core::set_num_threads(threads).expect("pool");
            let t = std::time::Instant::now();
            w.cast_rays(Origins::Shared(s), &dirs, 20.0, Backend::Kernel, &mut out)
                .expect("rays");
            best[threads - 1] = best[threads - 1].min(t.elapsed().as_secs_f64());
        }
        println!(
            "{} rays: 1 thread {:.3} ms, 2 threads {:.3} ms, ratio {:.2}",
            dirs.len(),
            best[0] * 1e3,
            best[1] * 1e3,
            best[0] / best[1]
        );
    }
}
