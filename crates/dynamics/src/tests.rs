//! Behaviour of the batch: hover, free fall, torque-free spin, heading frame, step response,
//! randomisation, argument errors.

use crate::{
    DynamicsError, QuadrotorBatch, QuadrotorParams, Randomization, ResetState, SampledParam,
    StateField,
};

fn state(b: &QuadrotorBatch, f: StateField) -> Vec<f32> {
    let mut out = vec![0.0; b.num_envs() * f.columns()];
    b.write_state(f, &mut out).unwrap();
    out
}

fn reset_at(b: &mut QuadrotorBatch, yaw: f32, rotor_thrusts: Option<&[f32]>, w: Option<&[f32]>) {
    let n = b.num_envs();
    let pos: Vec<f32> = (0..n).flat_map(|i| [i as f32, 0.0, 2.0]).collect();
    b.reset(&ResetState {
        positions: &pos,
        yaws: &vec![yaw; n],
        velocities: None,
        angular_velocities: w,
        rotor_thrusts,
    })
    .unwrap();
}

#[test]
fn hover_holds_position() {
    // 11 envs: one full block and a padded one.
    let mut b = QuadrotorBatch::new(11, QuadrotorParams::default(), 0.01, 0).unwrap();
    reset_at(&mut b, 0.3, None, None);
    let start = state(&b, StateField::Position);
    let cmd = vec![0.0; 33];
    for _ in 0..1000 {
        b.step(&cmd, None, 0.01).unwrap();
    }
    let end = state(&b, StateField::Position);
    let drift = start
        .iter()
        .zip(&end)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(drift < 1e-3, "drift {drift} m after 10 s");
    let q = state(&b, StateField::Quaternion);
    let half = 0.15f32;
    assert!((q[0] - half.cos()).abs() < 1e-4 && (q[3] - half.sin()).abs() < 1e-4);
}

#[test]
fn free_fall_is_half_g_t_squared() {
    let params = QuadrotorParams {
        drag_linear: [0.0; 3],
        ..Default::default()
    };
    let mut b = QuadrotorBatch::new(3, params, 0.01, 0).unwrap();
    reset_at(&mut b, 0.0, Some(&[0.0; 12]), None);
    for _ in 0..100 {
        b.step_rotors(&[0.0; 12], 0.01).unwrap();
    }
    let p = state(&b, StateField::Position);
    let want = 2.0 - 0.5 * 9.81 * 1.0;
    for e in 0..3 {
        assert!(
            (p[e * 3 + 2] - want).abs() < 1e-4,
            "z {} vs {want}",
            p[e * 3 + 2]
        );
        assert!((p[e * 3] - e as f32).abs() < 1e-6);
    }
}

#[test]
fn torque_free_spin_conserves_angular_momentum() {
    let params = QuadrotorParams {
        inertia: [0.005, 0.007, 0.012],
        drag_linear: [0.0; 3],
        ..Default::default()
    };
    let j = params.inertia;
    let mut b = QuadrotorBatch::new(1, params, 0.0025, 0).unwrap();
    let w0 = [3.0f32, 0.2, 5.0];
    reset_at(&mut b, 0.0, Some(&[0.0; 4]), Some(&w0));
    let momentum = |b: &QuadrotorBatch| {
        let q = state(b, StateField::Quaternion);
        let w = state(b, StateField::AngularVelocity);
        let r = crate::math::rotation([q[0], q[1], q[2], q[3]]);
        crate::math::mul(&r, [j[0] * w[0], j[1] * w[1], j[2] * w[2]])
    };
    let l0 = momentum(&b);
    for _ in 0..200 {
        b.step_rotors(&[0.0; 4], 0.01).unwrap();
    }
    let l1 = momentum(&b);
    let norm = crate::math::dot(l0, l0).sqrt();
    let err = (0..3).map(|k| (l1[k] - l0[k]).abs()).fold(0.0, f32::max) / norm;
    assert!(err < 1e-4, "relative momentum change {err}");
    let w = state(&b, StateField::AngularVelocity);
    assert!(
        (w[0] - w0[0]).abs() > 0.01,
        "the body must actually tumble: {w:?}"
    );
}

#[test]
fn command_at_90_deg_yaw_moves_along_body_x() {
    let mut b = QuadrotorBatch::new(2, QuadrotorParams::default(), 0.01, 0).unwrap();
    reset_at(&mut b, std::f32::consts::FRAC_PI_2, None, None);
    let cmd = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0];
    for _ in 0..400 {
        b.step(&cmd, None, 0.01).unwrap();
    }
    let v = state(&b, StateField::Velocity);
    assert!(
        v[0].abs() < 0.02 && (v[1] - 1.0).abs() < 0.02 && v[2].abs() < 0.02,
        "{v:?}"
    );
}

#[test]
fn velocity_step_response() {
    let mut b = QuadrotorBatch::new(1, QuadrotorParams::default(), 0.01, 0).unwrap();
    reset_at(&mut b, 0.0, None, None);
    let mut vx = vec![];
    for _ in 0..600 {
        b.step(&[2.0, 0.0, 0.0], None, 0.01).unwrap();
        vx.push(state(&b, StateField::Velocity)[0]);
    }
    let t10 = vx.iter().position(|&v| v >= 0.2).unwrap();
    let t90 = vx.iter().position(|&v| v >= 1.8).unwrap();
    let rise = (t90 - t10) as f32 * 0.01;
    let peak = vx.iter().cloned().fold(0.0, f32::max);
    let ss = (vx[599] - 2.0).abs();
    assert!(rise < 1.5, "rise {rise}");
    assert!(peak < 2.2, "overshoot {}", peak / 2.0 - 1.0);
    assert!(ss < 0.01, "steady-state {ss}");
}

#[test]
fn yaw_rate_input_turns_the_vehicle() {
    let mut b = QuadrotorBatch::new(1, QuadrotorParams::default(), 0.01, 0).unwrap();
    reset_at(&mut b, 0.0, None, None);
    for _ in 0..300 {
        b.step(&[0.0; 3], Some(&[0.5]), 0.01).unwrap();
    }
    let q = state(&b, StateField::Quaternion);
    let yaw = 2.0 * q[3].atan2(q[0]);
    // The heading setpoint turned 1.5 rad; the yaw loop lags it by about rate/bandwidth.
    assert!((yaw - 1.5).abs() < 0.35, "yaw {yaw}");
}

#[test]
fn randomisation_is_seeded_and_within_ranges() {
    let params = QuadrotorParams {
        randomization: Randomization::default_ranges(),
        ..Default::default()
    };
    let sample = |seed| {
        let b = QuadrotorBatch::new(100, params, 0.01, seed).unwrap();
        let mut m = vec![0.0; 100];
        b.write_sampled(SampledParam::Mass, &mut m).unwrap();
        m
    };
    let (a, a2, c) = (sample(1), sample(1), sample(2));
    assert_eq!(a, a2);
    assert_ne!(a, c);
    assert!(a.iter().all(|&m| (0.716 * 0.8..=0.716 * 1.2).contains(&m)));
    assert!(a.iter().any(|&m| m < 0.65) && a.iter().any(|&m| m > 0.78));
    let off = QuadrotorBatch::new(10, QuadrotorParams::default(), 0.01, 5).unwrap();
    let mut m = vec![0.0; 10];
    off.write_sampled(SampledParam::Mass, &mut m).unwrap();
    assert!(m.iter().all(|&x| x == 0.716));
}

#[test]
fn randomised_vehicles_hold_the_command() {
    let params = QuadrotorParams {
        randomization: Randomization::default_ranges(),
        ..Default::default()
    };
    let mut b = QuadrotorBatch::new(64, params, 0.01, 3).unwrap();
    reset_at(&mut b, 0.0, None, None);
    let cmd: Vec<f32> = (0..64).flat_map(|_| [1.5, -0.5, 0.3]).collect();
    for _ in 0..800 {
        b.step(&cmd, None, 0.01).unwrap();
    }
    let v = state(&b, StateField::Velocity);
    let worst = v
        .chunks(3)
        .map(|r| {
            (r[0] - 1.5)
                .abs()
                .max((r[1] + 0.5).abs())
                .max((r[2] - 0.3).abs())
        })
        .fold(0.0, f32::max);
    assert!(worst < 0.02, "worst velocity error {worst}");
}

#[test]
fn bad_arguments_are_errors() {
    let mut b = QuadrotorBatch::new(4, QuadrotorParams::default(), 0.01, 0).unwrap();
    assert!(matches!(
        b.step(&[0.0; 8], None, 0.01),
        Err(DynamicsError::Shape { .. })
    ));
    let mut cmd = [0.0; 12];
    cmd[5] = f32::NAN;
    let e = b.step(&cmd, None, 0.01).unwrap_err();
    assert!(e.to_string().contains("velocity_cmd"), "{e}");
    assert!(b.step(&[0.0; 12], None, 0.0).is_err());
    assert!(b.step(&[0.0; 12], None, 100.0).is_err());
    assert!(b.step_rotors(&[0.0; 12], 0.01).is_err());
    assert!(QuadrotorBatch::new(0, QuadrotorParams::default(), 0.01, 0).is_err());
    assert!(QuadrotorBatch::new(1, QuadrotorParams::default(), f32::NAN, 0).is_err());
}

fn run_path(path: crate::kernel::Path) -> QuadrotorBatch {
    let params = QuadrotorParams {
        randomization: Randomization::default_ranges(),
        drag_quadratic: 0.01,
        ..Default::default()
    };
    let mut b = QuadrotorBatch::new(37, params, 0.005, 9).unwrap();
    b.set_path(path);
    let cmd: Vec<f32> = (0..37 * 3)
        .map(|i| ((i * 13 % 17) as f32 - 8.0) * 0.3)
        .collect();
    let yaw: Vec<f32> = (0..37).map(|i| (i % 5) as f32 * 0.2 - 0.4).collect();
    for _ in 0..200 {
        b.step(&cmd, Some(&yaw), 0.01).unwrap();
    }
    b
}

const FIELDS: [StateField; 5] = [
    StateField::Position,
    StateField::Velocity,
    StateField::Quaternion,
    StateField::AngularVelocity,
    StateField::RotorSpeed,
];

/// The AVX builds fuse multiply-adds (one rounding) where the baseline build rounds twice, and
/// the AVX-512 build takes square roots and reciprocals from a 14-bit estimate and a Newton step
/// (within 1 ulp, `simd::tests`), so no two builds are bit-identical. Bound: 2 s of randomised
/// vehicles, quadratic drag, yaw rates and saturating commands (200 steps of 2 substeps) end
/// within 1e-5 of the baseline relative to max(1, |value|) (measured: 1.5e-6 worst, the AVX2
/// build's body rates; 9e-7 for AVX-512; float32's epsilon is 1.2e-7). Each step's rounding differences are of
/// the order of epsilon and the closed loop damps them; a difference that kept growing (a wrong
/// fused term, a lane mix-up, a bad estimate) would be far outside.
#[test]
fn simd_builds_match_the_baseline_to_rounding() {
    use crate::kernel::Path;
    let base = run_path(Path::Baseline);
    for path in [Path::Auto, Path::Avx2] {
        let a = run_path(path);
        for f in FIELDS {
            let (x, y) = (state(&a, f), state(&base, f));
            let worst = x
                .iter()
                .zip(&y)
                .map(|(p, q)| (p - q).abs() / q.abs().max(1.0))
                .fold(0.0, f32::max);
            println!("{path:?} {f:?}: worst relative difference {worst:e}");
            assert!(worst < 1e-5, "{path:?} {f:?}: SIMD vs baseline {worst:e}");
        }
    }
}

/// Quick timing while developing: `cargo test --release -p asyncnav-dynamics -- --ignored
/// --nocapture timing`. Prints the minimum over repeats, ns per env-step (4096 envs, 1 thread).
#[test]
#[ignore]
fn timing() {
    asyncnav_core::set_num_threads(1).unwrap();
    for (substeps, integrator) in [1usize, 2, 4].into_iter().flat_map(|s| {
        [
            (s, crate::Integrator::Rk4),
            (s, crate::Integrator::SemiImplicitEuler),
        ]
    }) {
        let mut b =
            QuadrotorBatch::new(4096, QuadrotorParams::default(), 0.01 / substeps as f32, 0)
                .unwrap();
        b.set_integrator(integrator);
        let cmd: Vec<f32> = (0..4096 * 3).map(|i| (i % 7) as f32 * 0.1).collect();
        let mut best = f64::MAX;
        for _ in 0..200 {
            let t = std::time::Instant::now();
            for _ in 0..10 {
                b.step(&cmd, None, 0.01).unwrap();
            }
            best = best.min(t.elapsed().as_secs_f64() / 10.0);
        }
        println!(
            "substeps {substeps}: {:.2} ns/env-step",
            best * 1e9 / 4096.0
        );
        let thrusts = vec![1.7f32; 4096 * 4];
        let mut best = f64::MAX;
        for _ in 0..200 {
            let t = std::time::Instant::now();
            for _ in 0..10 {
                b.step_rotors(&thrusts, 0.01).unwrap();
            }
            best = best.min(t.elapsed().as_secs_f64() / 10.0);
        }
        println!("  open loop: {:.2} ns/env-step", best * 1e9 / 4096.0);
    }
}

/// `cargo test --release -p asyncnav-dynamics -- --ignored --nocapture threads`: one thread vs
/// two, both schedules, RK4 one substep, 4096 envs; minimum over repeats.
#[test]
#[ignore]
fn timing_threads() {
    let cmd: Vec<f32> = (0..4096 * 3).map(|i| (i % 7) as f32 * 0.1).collect();
    for (threads, schedule) in [
        (1, crate::Schedule::Team),
        (2, crate::Schedule::Team),
        (2, crate::Schedule::Pool),
    ] {
        asyncnav_core::set_num_threads(threads).unwrap();
        let mut b = QuadrotorBatch::new(4096, QuadrotorParams::default(), 0.01, 0).unwrap();
        b.set_schedule(schedule);
        let mut best = f64::MAX;
        for _ in 0..300 {
            let t = std::time::Instant::now();
            for _ in 0..10 {
                b.step(&cmd, None, 0.01).unwrap();
            }
            best = best.min(t.elapsed().as_secs_f64() / 10.0);
        }
        println!(
            "threads {threads} {schedule:?}: {:.2} ns/env-step",
            best * 1e9 / 4096.0
        );
    }
}
