//! Kernels against an independent float64 brute force over every prism and the ground.

use crate::*;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

mod body;
mod movers;
mod properties;
mod shapes;

/// Float64 slab test of a ray against every box, plus the ground; no acceleration at all.
fn brute_ray(prisms: &[Prism], o: [f32; 3], d: [f32; 3], max_range: f64) -> f64 {
    let o = o.map(f64::from);
    let n = d.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>().sqrt();
    let d = d.map(|v| f64::from(v) / n);
    let mut best = if o[2] <= 0.0 {
        0.0
    } else if d[2] < 0.0 {
        -o[2] / d[2]
    } else {
        f64::INFINITY
    };
    for p in prisms {
        let (s, c) = f64::from(p.yaw).sin_cos();
        let rel = [0, 1, 2].map(|k| o[k] - f64::from(p.center[k]));
        let lo = [c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]];
        let ld = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
        let (mut tn, mut tf) = (0.0f64, f64::INFINITY);
        let mut miss = false;
        for k in 0..3 {
            let h = 0.5 * f64::from(p.size[k]);
            if ld[k].abs() < 1e-300 {
                if lo[k].abs() > h {
                    miss = true;
                }
                continue;
            }
            let a = (-h - lo[k]) / ld[k];
            let b = (h - lo[k]) / ld[k];
            tn = tn.max(a.min(b));
            tf = tf.min(a.max(b));
        }
        if !miss && tn <= tf {
            best = best.min(tn);
        }
    }
    if best < max_range {
        best
    } else {
        f64::INFINITY
    }
}

fn brute_distance(prisms: &[Prism], q: [f32; 3]) -> f64 {
    let q = q.map(f64::from);
    let mut best = q[2].max(0.0);
    for p in prisms {
        let (s, c) = f64::from(p.yaw).sin_cos();
        let rel = [0, 1, 2].map(|k| q[k] - f64::from(p.center[k]));
        let l = [c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]];
        let e: f64 = (0..3)
            .map(|k| (l[k].abs() - 0.5 * f64::from(p.size[k])).max(0.0).powi(2))
            .sum();
        best = best.min(e.sqrt());
    }
    best
}

fn random_world(seed: u64, n: usize) -> Vec<Prism> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let h = rng.random_range(0.5f32..6.0);
            let floating = rng.random_bool(0.2);
            Prism {
                center: [
                    rng.random_range(-2.0f32..25.0),
                    rng.random_range(-8.0f32..8.0),
                    if floating {
                        rng.random_range(1.0f32..5.0)
                    } else {
                        0.5 * h
                    },
                ],
                size: [
                    rng.random_range(0.2f32..2.0),
                    rng.random_range(0.2f32..2.0),
                    h,
                ],
                yaw: rng.random_range(-4.0f32..4.0),
            }
        })
        .collect()
}

/// n origins in and around the random worlds' footprint, some below the ground.
fn random_origins(rng: &mut Pcg64Mcg, n: usize) -> Vec<[f32; 3]> {
    (0..n)
        .map(|_| {
            [
                rng.random_range(-6.0f32..30.0),
                rng.random_range(-12.0f32..12.0),
                rng.random_range(-0.5f32..8.0),
            ]
        })
        .collect()
}

fn random_dir(rng: &mut Pcg64Mcg) -> [f32; 3] {
    loop {
        let d = [0; 3].map(|_| rng.random_range(-1.0f32..1.0));
        let n2: f32 = d.iter().map(|v| v * v).sum();
        if n2 > 1e-4 && n2 <= 1.0 {
            // Not unit on purpose: cast_rays normalises.
            return d.map(|v| v * 3.0);
        }
    }
}

fn close(a: f32, b: f64) -> bool {
    if b.is_infinite() {
        return a.is_infinite();
    }
    (f64::from(a) - b).abs() <= 2e-4 * (1.0 + b)
}

/// Count of rays that disagree with the reference; a disagreement is allowed only for rays
/// that graze an edge (the reference itself flips when the ray moves by 1e-4 rad).
fn mismatches(
    prisms: &[Prism],
    got: &[f32],
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
    r: f64,
) -> usize {
    mismatches_against(|o, d| brute_ray(prisms, o, d, r), got, origins, dirs)
}

/// [`mismatches`] against any reference `range(origin, direction)`.
fn mismatches_against(
    range: impl Fn([f32; 3], [f32; 3]) -> f64,
    got: &[f32],
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
) -> usize {
    let mut bad = 0;
    for k in 0..dirs.len() {
        let want = range(origins[k], dirs[k]);
        if !close(got[k], want) {
            // Grazing: some direction within 1e-4 of the ray gives our answer.
            let grazing = [-1e-4f32, 1e-4].iter().any(|&e| {
                (0..3).any(|i| {
                    let mut d2 = dirs[k];
                    d2[i] += e * (d2[0].abs() + d2[1].abs() + d2[2].abs());
                    close(got[k], range(origins[k], d2))
                })
            });
            if !grazing {
                bad += 1;
                eprintln!(
                    "ray {k}: o {:?} d {:?} got {} want {}",
                    origins[k], dirs[k], got[k], want
                );
            }
        }
    }
    bad
}

#[test]
fn any_origin_grid_matches_brute_force() {
    for seed in 0..6 {
        let prisms = random_world(seed, 120);
        let world = World::from_prisms(prisms.clone()).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(100 + seed);
        let n = 5_000;
        let origins = random_origins(&mut rng, n);
        let dirs: Vec<[f32; 3]> = (0..n).map(|_| random_dir(&mut rng)).collect();
        for backend in [Backend::Kernel, Backend::Parry] {
            let mut out = vec![0.0; n];
            world
                .cast_rays(Origins::PerRay(&origins), &dirs, 30.0, backend, &mut out)
                .unwrap();
            let bad = mismatches(&prisms, &out, &origins, &dirs, 30.0);
            assert_eq!(bad, 0, "seed {seed} backend {backend:?}");
        }
    }
}

#[test]
fn shared_origin_index_matches_brute_force() {
    for seed in 0..6 {
        let prisms = random_world(seed, 150);
        let world = World::from_prisms(prisms.clone()).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(200 + seed);
        for _ in 0..4 {
            let o = [
                rng.random_range(0.0f32..20.0),
                rng.random_range(-5.0f32..5.0),
                rng.random_range(0.2f32..4.0),
            ];
            let n = 2000;
            let dirs: Vec<[f32; 3]> = (0..n).map(|_| random_dir(&mut rng)).collect();
            let mut out = vec![0.0; n];
            world
                .cast_rays(Origins::Shared(o), &dirs, 25.0, Backend::Kernel, &mut out)
                .unwrap();
            let origins = vec![o; n];
            assert_eq!(
                mismatches(&prisms, &out, &origins, &dirs, 25.0),
                0,
                "seed {seed} o {o:?}"
            );
        }
    }
}

#[test]
fn distance_matches_brute_force() {
    for seed in 0..4 {
        let prisms = random_world(seed, 100);
        let world = World::from_prisms(prisms.clone()).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(300 + seed);
        let pts: Vec<[f32; 3]> = (0..5000)
            .map(|_| {
                [
                    rng.random_range(-15.0f32..40.0),
                    rng.random_range(-20.0f32..20.0),
                    rng.random_range(-1.0f32..9.0),
                ]
            })
            .collect();
        for backend in [Backend::Kernel, Backend::Parry] {
            let mut out = vec![0.0; pts.len()];
            world.distance(&pts, backend, &mut out).unwrap();
            for (k, p) in pts.iter().enumerate() {
                let want = brute_distance(&prisms, *p);
                assert!(
                    (f64::from(out[k]) - want).abs() < 1e-4 * (1.0 + want),
                    "{backend:?} point {p:?}: got {} want {want}",
                    out[k]
                );
            }
        }
    }
}

#[test]
fn forest_honours_its_parameters() {
    let params = ForestParams {
        keep_clear: vec![[0.0, 0.0, 1.5], [20.0, 0.0, 2.0]],
        seed: 7,
        ..ForestParams::default()
    };
    let a = forest(&params).unwrap();
    assert_eq!(a.len(), 40);
    assert_eq!(a, forest(&params).unwrap());
    assert_ne!(
        a,
        forest(&ForestParams {
            seed: 8,
            ..params.clone()
        })
        .unwrap()
    );
    for p in &a {
        assert!((0.0..=20.0).contains(&p.center[0]) && p.center[1].abs() <= 5.0);
        assert!(p.size[..2].iter().all(|s| (0.4..=0.6).contains(s)));
        assert!((3.0..=6.0).contains(&p.size[2]));
        assert!((p.center[2] - 0.5 * p.size[2]).abs() < 1e-6);
        for d in &params.keep_clear {
            assert!(brute_distance(&[*p], [d[0], d[1], 100.0]) > 0.0);
            let k = crate::prism::PrismKernel::from(p);
            assert!(k.footprint_distance([d[0], d[1], 0.0]) > d[2]);
        }
    }
    let full = ForestParams {
        keep_clear: vec![[10.0, 0.0, 50.0]],
        ..ForestParams::default()
    };
    assert!(matches!(forest(&full), Err(WorldError::ForestFull { .. })));
    assert!(
        forest(&ForestParams {
            density: -1.0,
            ..ForestParams::default()
        })
        .is_err()
    );
}

#[test]
fn moving_obstacles_follow_their_velocity() {
    let p = Prism {
        center: [5.0, 0.0, 1.0],
        size: [1.0, 1.0, 2.0],
        yaw: 0.0,
    };
    let mut w = World::from_prisms(vec![]).unwrap();
    w.set_time(1.0).unwrap();
    w.add_moving(p, [0.0, 2.0, 0.0]).unwrap();
    w.advance(0.5).unwrap();
    let now = w.prisms()[0];
    assert!((now.center[1] - 1.0).abs() < 1e-6 && (now.center[0] - 5.0).abs() < 1e-6);
    let mut out = [0.0f32; 1];
    w.cast_rays(
        Origins::Shared([0.0, 1.0, 1.0]),
        &[[1.0, 0.0, 0.0]],
        50.0,
        Backend::Kernel,
        &mut out,
    )
    .unwrap();
    assert!((out[0] - 4.5).abs() < 1e-5, "{}", out[0]);
    w.cast_rays(
        Origins::Shared([0.0, 1.4, 1.0]),
        &[[1.0, 0.0, 0.0]],
        50.0,
        Backend::Parry,
        &mut out,
    )
    .unwrap();
    assert!((out[0] - 4.5).abs() < 1e-5, "{}", out[0]);
    w.cast_rays(
        Origins::Shared([0.0, 0.4, 1.0]),
        &[[1.0, 0.0, 0.0]],
        50.0,
        Backend::Kernel,
        &mut out,
    )
    .unwrap();
    assert!(out[0].is_infinite());
}

#[test]
fn bad_queries_are_errors() {
    let w = World::forest(&ForestParams::default()).unwrap();
    let mut out = [0.0f32; 1];
    let cast = |o: [f32; 3], d: [f32; 3], r: f32, out: &mut [f32]| {
        w.cast_rays(Origins::Shared(o), &[d], r, Backend::Kernel, out)
    };
    assert!(cast([f32::NAN, 0.0, 1.0], [1.0, 0.0, 0.0], 10.0, &mut out).is_err());
    assert!(cast([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 10.0, &mut out).is_err());
    assert!(cast([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], -1.0, &mut out).is_err());
    assert!(cast([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], f32::NAN, &mut out).is_err());
    assert!(cast([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 10.0, &mut []).is_err());
    assert!(cast([0.0, 0.0, 1.0], [f32::INFINITY, 0.0, 0.0], 10.0, &mut out).is_err());
    // Huge and tiny directions are normalised, not refused.
    let mut a = [0.0f32; 1];
    cast([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], 10.0, &mut a).unwrap();
    for scale in [1e30f32, 1e-30, 1e-44] {
        cast([0.0, 0.0, 1.0], [0.0, 0.0, -scale], 10.0, &mut out).unwrap();
        assert_eq!(out, a, "scale {scale}");
    }
    let bad = Prism {
        center: [0.0; 3],
        size: [0.0, 1.0, 1.0],
        yaw: 0.0,
    };
    assert!(matches!(
        World::from_prisms(vec![bad]),
        Err(WorldError::BadBox { index: 0, .. })
    ));
}

#[test]
fn ground_and_inside_rays() {
    let p = Prism {
        center: [0.0, 0.0, 1.0],
        size: [2.0, 2.0, 2.0],
        yaw: 0.3,
    };
    let w = World::from_prisms(vec![p]).unwrap();
    let mut out = [0.0f32; 2];
    let dirs = [[1.0, 0.0, -1.0], [0.0, 0.0, 1.0]];
    w.cast_rays(
        Origins::Shared([10.0, 0.0, 1.0]),
        &dirs,
        100.0,
        Backend::Kernel,
        &mut out,
    )
    .unwrap();
    assert!(
        (out[0] - 2f32.sqrt()).abs() < 1e-5 && out[1].is_infinite(),
        "{out:?}"
    );
    w.cast_rays(
        Origins::Shared([0.0, 0.0, 1.0]),
        &dirs,
        100.0,
        Backend::Kernel,
        &mut out,
    )
    .unwrap();
    assert_eq!(out, [0.0, 0.0]);
}

#[test]
fn any_origin_axis_aligned_rays_partial_blocks_and_moving_prisms() {
    // Directions with exact zero components (the DDA's infinite steps), ray counts that leave
    // a partial block and a partial task, and moving prisms at a non-zero time.
    let mut w = World::from_prisms(random_world(11, 80)).unwrap();
    w.add_moving(
        Prism {
            center: [5.0, 1.0, 1.0],
            size: [1.0, 2.0, 2.0],
            yaw: 0.4,
        },
        [1.0, -0.5, 0.0],
    )
    .unwrap();
    w.advance(0.75).unwrap();
    let prisms = w.prisms();
    let mut rng = Pcg64Mcg::seed_from_u64(77);
    let axes: [[f32; 3]; 8] = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 2.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -3.0],
        [1.0, 1.0, 0.0],
        [-0.0, 1.0, -0.5],
    ];
    for n in [1usize, 15, 17, 1003, 2061] {
        let origins = random_origins(&mut rng, n);
        let dirs: Vec<[f32; 3]> = (0..n)
            .map(|k| {
                if k % 3 == 0 {
                    random_dir(&mut rng)
                } else {
                    axes[k % axes.len()]
                }
            })
            .collect();
        let mut out = vec![0.0; n];
        w.cast_rays(
            Origins::PerRay(&origins),
            &dirs,
            30.0,
            Backend::Kernel,
            &mut out,
        )
        .unwrap();
        assert_eq!(mismatches(&prisms, &out, &origins, &dirs, 30.0), 0, "n {n}");
        // A bad direction in the middle of a block is an error that names it.
        if n > 5 {
            let mut bad = dirs.clone();
            bad[n / 2] = [0.0; 3];
            let err = w
                .cast_rays(
                    Origins::PerRay(&origins),
                    &bad,
                    30.0,
                    Backend::Kernel,
                    &mut out,
                )
                .unwrap_err();
            assert!(err.to_string().contains(&format!("[{}]", n / 2)), "{err}");
        }
    }
}
