//! Where a 4096-env step's time goes, without Python: closed-loop steps with 1 and 2 RK4 substeps,
//! an open-loop step (no controller), and semi-implicit Euler, interleaved block by block on one
//! thread; medians, ns per env-step.
//!
//!     cargo run --release -p asyncnav-dynamics --example parts [rounds]

use std::time::Instant;

use asyncnav_dynamics::{Integrator, QuadrotorBatch, QuadrotorParams};

const ENVS: usize = 4096;
const BLOCK: usize = 20;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(300);
    asyncnav_core::set_num_threads(1).expect("threads");
    let cmd: Vec<f32> = (0..ENVS * 3)
        .map(|i| ((i * 37 % 101) as f32 / 101.0 - 0.5) * 2.0)
        .collect();
    let thrusts: Vec<f32> = (0..ENVS * 4).map(|i| 1.6 + (i % 5) as f32 * 0.05).collect();
    let new = |dt: f32, integrator| {
        let mut b = QuadrotorBatch::new(ENVS, QuadrotorParams::default(), dt, 0).expect("batch");
        b.set_integrator(integrator);
        b
    };
    let mut cases: Vec<(&str, QuadrotorBatch, bool)> = vec![
        (
            "rk4 1 substep, closed loop",
            new(0.01, Integrator::Rk4),
            true,
        ),
        (
            "rk4 2 substeps, closed loop",
            new(0.005, Integrator::Rk4),
            true,
        ),
        (
            "rk4 1 substep, open loop",
            new(0.01, Integrator::Rk4),
            false,
        ),
        (
            "semi-implicit 1 substep, closed loop",
            new(0.01, Integrator::SemiImplicitEuler),
            true,
        ),
    ];
    let mut t = vec![Vec::new(); cases.len()];
    for _ in 0..rounds {
        for (k, (_, b, closed)) in cases.iter_mut().enumerate() {
            let run = |b: &mut QuadrotorBatch| {
                if *closed {
                    b.step(&cmd, None, 0.01).expect("step");
                } else {
                    b.step_rotors(&thrusts, 0.01).expect("step");
                }
            };
            run(b);
            let t0 = Instant::now();
            for _ in 0..BLOCK {
                run(b);
            }
            t[k].push(t0.elapsed().as_secs_f64() * 1e9 / (BLOCK * ENVS) as f64);
        }
    }
    let m: Vec<f64> = t.iter_mut().map(|v| median(v)).collect();
    for ((name, _, _), v) in cases.iter().zip(&m) {
        println!("{name:<40} {v:6.2} ns/env-step");
    }
    println!(
        "derived: one RK4 substep {:.2} ns, controller + rest {:.2} ns, closed - open {:.2} ns",
        m[1] - m[0],
        2.0 * m[0] - m[1],
        m[0] - m[2]
    );
}
