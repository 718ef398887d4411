//! Cost of the movers: a step of five walkers (and, with a dynamic mover, rapier's pipeline
//! step), the frame caster's build, a collision test, and a 20k-ray frame through the shaped
//! caster with them against the prism forest's frame alone (minimum over repeats, one thread).
//!
//!     cargo run --release -p asyncnav-world --example movers

use std::time::Instant;

use asyncnav_world::{FrameCast, FrameCaster, Motion, Mover, Shape, ShapeKind};

mod common;

fn walkers() -> Vec<Mover> {
    (0..5)
        .map(|k| Mover {
            shape: Shape::upright(
                ShapeKind::Capsule {
                    radius: 0.25,
                    height: 1.2,
                },
                [15.0 + 2.0 * k as f32, -4.0 + k as f32, 0.85],
            ),
            motion: Motion::Straight {
                velocity: [0.0, 1.2, 0.0],
            },
        })
        .collect()
}

fn min_time(repeats: usize, mut f: impl FnMut()) -> f64 {
    (0..repeats)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    asyncnav_core::set_num_threads(1).expect("pool");
    let forest = common::reference_forest();
    let mut moving = forest.clone().with_movers(walkers()).expect("movers");
    let step = min_time(2000, || moving.advance(0.01).expect("step"));
    println!(
        "a step of 5 kinematic walkers (no pipeline): {:.1} us",
        step * 1e6
    );
    let mut swinging = walkers();
    swinging.push(Mover {
        shape: Shape::upright(ShapeKind::Ball { radius: 0.2 }, [10.0, 0.5, 2.0]),
        motion: Motion::Hanging {
            anchor: [10.0, 0.0, 3.0],
        },
    });
    let mut piped = forest.clone().with_movers(swinging).expect("movers");
    let step = min_time(2000, || piped.advance(0.01).expect("step"));
    println!(
        "a rapier pipeline step, 5 walkers and a hanging ball: {:.1} us",
        step * 1e6
    );
    for (name, w) in [("prisms alone", &forest), ("with 5 walkers", &moving)] {
        let build = min_time(2000, || {
            std::hint::black_box(w.frame_caster(common::SENSOR, 20.0, 0.1));
        });
        let mut hit = [false];
        let collide = min_time(2000, || {
            w.collides(&[common::SENSOR], 0.3, &mut hit)
                .expect("collides");
        });
        println!(
            "{name}: frame caster built in {:.1} us, a collision test {:.2} us",
            build * 1e6,
            collide * 1e6
        );
    }
    let dirs = common::frame_directions();
    let mut out = vec![0.0f32; dirs.len()];
    for (name, w) in [("prisms alone", &forest), ("with 5 walkers", &moving)] {
        let t = min_time(200, || {
            let caster = w.frame_caster(common::SENSOR, 20.0, 0.1);
            let n = dirs.len() as f32;
            for (k, (d, r)) in dirs.iter().zip(out.iter_mut()).enumerate() {
                let fired = (k as f32 + 0.5) / n;
                *r = match &caster {
                    FrameCaster::Prisms(c) => FrameCast::cast(c, *d, 20.0, fired),
                    FrameCaster::Shaped(c) => c.cast(*d, 20.0, fired),
                };
            }
        });
        println!("frame of {} rays, {name}: {:.1} us", dirs.len(), t * 1e6);
    }
}
