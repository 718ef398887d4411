//! Movers against their analytic motion (paths, free fall, a pendulum's period), and the
//! world's queries on movers against a world holding the same shapes at rest.

use super::shapes::random_shapes;
use super::*;

const DT: f64 = 0.01;

fn ball(center: [f32; 3], radius: f32) -> Shape {
    Shape::upright(ShapeKind::Ball { radius }, center)
}

fn world_of(movers: Vec<Mover>) -> World {
    World::from_prisms(Vec::new())
        .unwrap()
        .with_movers(movers)
        .unwrap()
}

fn centre(w: &World, k: usize) -> [f32; 3] {
    w.moving_scene().unwrap().placements()[k].0
}

fn assert_near(a: [f32; 3], b: [f64; 3], tol: f64, what: &str) {
    let d = (0..3)
        .map(|i| (f64::from(a[i]) - b[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d <= tol, "{what}: {a:?} is {d} m from {b:?}");
}

#[test]
fn kinematic_paths_follow_their_analytic_positions() {
    let start = [2.0f32, -3.0, 1.0];
    let w0 = world_of(vec![
        Mover {
            shape: ball(start, 0.3),
            motion: Motion::Straight {
                velocity: [0.5, 1.2, 0.0],
            },
        },
        Mover {
            shape: Shape::upright(
                ShapeKind::Capsule {
                    radius: 0.25,
                    height: 1.2,
                },
                [5.0, 0.0, 0.85],
            ),
            motion: Motion::BackAndForth {
                to: [5.0, 4.0, 0.85],
                speed: 1.5,
            },
        },
    ]);
    let mut w = w0.clone();
    for n in 1..=700 {
        w.advance(DT).unwrap();
        let t = n as f64 * DT;
        let straight = [0, 1, 2].map(|k| f64::from(start[k]) + [0.5, 1.2, 0.0][k] * t);
        assert_near(centre(&w, 0), straight, 1e-4, &format!("straight at {t} s"));
        // A triangle wave between y = 0 and 4 m at 1.5 m/s: period 16 / 3 s.
        let phase = (1.5 * t) % 8.0;
        let y = if phase <= 4.0 { phase } else { 8.0 - phase };
        assert_near(
            centre(&w, 1),
            [5.0, y, 0.85],
            1e-4,
            &format!("back and forth at {t} s"),
        );
    }
    // With a dynamic mover beside them, rapier's pipeline moves them: to the same poses.
    let mut stepped = w0.clone();
    let mut movers = w0.moving_scene().unwrap().movers().to_vec();
    movers.push(Mover {
        shape: ball([0.0, 8.0, 2.0], 0.2),
        motion: Motion::Falling,
    });
    let mut piped = world_of(movers);
    for _ in 0..300 {
        stepped.advance(DT).unwrap();
        piped.advance(DT).unwrap();
        for k in 0..2 {
            let c = centre(&stepped, k).map(f64::from);
            assert_near(centre(&piped, k), c, 1e-5, "the pipeline's kinematic pose");
        }
    }
    // The clone taken at time 0 is untouched; the same steps bring it to the same state.
    assert_eq!(centre(&w0, 0), start);
    let mut again = w0.clone();
    for _ in 0..700 {
        again.advance(DT).unwrap();
    }
    assert_eq!(
        again.moving_scene().unwrap().placements(),
        w.moving_scene().unwrap().placements()
    );
}

#[test]
fn a_falling_ball_falls_at_g_and_lands_on_the_ground() {
    let mut w = world_of(vec![Mover {
        shape: ball([0.0, 0.0, 3.0], 0.2),
        motion: Motion::Falling,
    }]);
    for n in 1..=50 {
        w.advance(DT).unwrap();
        let t = n as f64 * DT;
        let z = 3.0 - 0.5 * f64::from(GRAVITY) * t * t;
        // Semi-implicit Euler falls g dt t / 2 ahead of the exact parabola.
        let tol = f64::from(GRAVITY) * DT * t + 1e-4;
        assert_near(centre(&w, 0), [0.0, 0.0, z], tol, &format!("at {t} s"));
    }
    for _ in 0..250 {
        w.advance(DT).unwrap();
    }
    let rest = centre(&w, 0);
    assert!(
        (rest[2] - 0.2).abs() < 0.02,
        "resting on the ground: {rest:?}"
    );
}

#[test]
fn a_hanging_ball_swings_with_the_pendulum_period() {
    let (length, radius, theta0) = (1.0f64, 0.1f64, 0.3f64);
    let anchor = [0.0f32, 0.0, 3.0];
    let center = [
        (length * theta0.sin()) as f32,
        0.0,
        (3.0 - length * theta0.cos()) as f32,
    ];
    let mut w = world_of(vec![Mover {
        shape: ball(center, radius as f32),
        motion: Motion::Hanging { anchor },
    }]);
    // The physical pendulum: I = m (L^2 + 2 r^2 / 5) about the anchor, with the first
    // finite-amplitude correction.
    let i_over_m = length * length + 0.4 * radius * radius;
    let period = 2.0
        * std::f64::consts::PI
        * (i_over_m / (f64::from(GRAVITY) * length)).sqrt()
        * (1.0 + theta0 * theta0 / 16.0);
    let mut crossings = Vec::new();
    let mut last_x = f64::from(center[0]);
    for n in 1..=600 {
        w.advance(DT).unwrap();
        let p = centre(&w, 0);
        let x = f64::from(p[0]);
        if last_x > 0.0 && x <= 0.0 {
            // Interpolated time of the downward crossing.
            crossings.push((n as f64 - x / (x - last_x)) * DT);
        }
        last_x = x;
        let link = ((0..3).map(|k| (p[k] - anchor[k]).powi(2)).sum::<f32>()).sqrt();
        assert!(
            (f64::from(link) - length).abs() < 0.01,
            "the link stretched: {link}"
        );
    }
    assert!(crossings.len() >= 3, "{crossings:?}");
    let measured = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    assert!(
        (measured - period).abs() < 0.02 * period,
        "period {measured} s, analytic {period} s"
    );
}

/// The shapes of `w`'s movers where they are now, as a world of shapes at rest.
fn frozen(w: &World) -> World {
    let scene = w.moving_scene().unwrap();
    let shapes = scene
        .movers()
        .iter()
        .zip(scene.placements())
        .map(|(m, (center, rotation))| Shape {
            center,
            rotation,
            ..m.shape
        })
        .collect();
    World::new(Vec::new(), shapes, Vec::new()).unwrap()
}

#[test]
fn queries_see_the_movers_where_rapier_put_them() {
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    let movers: Vec<Mover> = random_shapes(9, 8)
        .into_iter()
        .enumerate()
        .map(|(k, shape)| Mover {
            shape,
            motion: if k % 2 == 0 {
                Motion::Straight {
                    velocity: [0.0, 1.0, 0.2],
                }
            } else {
                Motion::Hanging {
                    anchor: [
                        shape.center[0] + 0.5,
                        shape.center[1],
                        shape.center[2] + 1.5,
                    ],
                }
            },
        })
        .collect();
    let mut w = world_of(movers);
    for _ in 0..37 {
        w.advance(DT).unwrap();
    }
    let still = frozen(&w);
    let origins = random_origins(&mut rng, 400);
    let dirs: Vec<[f32; 3]> = (0..400).map(|_| random_dir(&mut rng)).collect();
    for backend in [Backend::Kernel, Backend::Parry] {
        let (mut a, mut b) = (vec![0.0f32; 400], vec![0.0f32; 400]);
        w.cast_rays(Origins::PerRay(&origins), &dirs, 30.0, backend, &mut a)
            .unwrap();
        still
            .cast_rays(Origins::PerRay(&origins), &dirs, 30.0, backend, &mut b)
            .unwrap();
        for k in 0..400 {
            assert!(
                close(a[k], f64::from(b[k])),
                "ray {k}: {} vs {}",
                a[k],
                b[k]
            );
        }
    }
    let (mut a, mut b) = (vec![0.0f32; 400], vec![0.0f32; 400]);
    w.distance(&origins, Backend::Kernel, &mut a).unwrap();
    still.distance(&origins, Backend::Kernel, &mut b).unwrap();
    for k in 0..400 {
        assert!(
            (a[k] - b[k]).abs() < 1e-4,
            "point {k}: {} vs {}",
            a[k],
            b[k]
        );
    }
}

#[test]
fn a_frame_sees_each_mover_where_it_was_when_each_ray_fired() {
    // A wall of a ball sweeping across the sensor's view at 5 m/s.
    let velocity = [0.0f32, 5.0, 0.0];
    let start = [6.0f32, -2.0, 1.5];
    let mut w = world_of(vec![Mover {
        shape: ball(start, 0.5),
        motion: Motion::Straight { velocity },
    }]);
    for _ in 0..40 {
        w.advance(DT).unwrap();
    }
    let (origin, span) = ([0.0f32, 0.0, 1.5], 0.1);
    let FrameCaster::Shaped(caster) = w.frame_caster(origin, 30.0, span) else {
        panic!("a world with movers casts through the shaped caster");
    };
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    for _ in 0..300 {
        let fired: f32 = rng.random_range(0.0..1.0);
        let d = {
            let y: f32 = rng.random_range(-0.3..0.3);
            let z: f32 = rng.random_range(-0.1..0.1);
            let n = (1.0 + y * y + z * z).sqrt();
            [1.0 / n, y / n, z / n]
        };
        // Where the ball was when the ray fired: 0.4 s - span (1 - fired).
        let t = 0.4 - span * f64::from(1.0 - fired);
        let at = [0, 1, 2].map(|k| start[k] + velocity[k] * t as f32);
        let then = World::new(Vec::new(), vec![ball(at, 0.5)], Vec::new()).unwrap();
        let mut want = [0.0f32];
        then.cast_rays(
            Origins::Shared(origin),
            &[d],
            30.0,
            Backend::Kernel,
            &mut want,
        )
        .unwrap();
        let got = caster.cast(d, 30.0, fired);
        assert!(
            close(got, f64::from(want[0])),
            "fired {fired}: {got} vs {}",
            want[0]
        );
    }
}

#[test]
fn frames_with_many_movers_see_every_one() {
    // 70 balls on a ring round the sensor: more movers than a bin mask has bits.
    let movers: Vec<Mover> = (0..70)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 70.0;
            Mover {
                shape: ball([5.0 * a.cos(), 5.0 * a.sin(), 1.5], 0.15),
                motion: Motion::Straight {
                    velocity: [0.0, 0.0, 0.1],
                },
            }
        })
        .collect();
    let w = world_of(movers.clone());
    let still = frozen(&w);
    let FrameCaster::Shaped(caster) = w.frame_caster([0.0, 0.0, 1.5], 30.0, 0.0) else {
        panic!("shaped");
    };
    for k in 0..70 {
        let a = k as f32 * std::f32::consts::TAU / 70.0;
        let d = [a.cos(), a.sin(), 0.0];
        let mut want = [0.0f32];
        still
            .cast_rays(
                Origins::Shared([0.0, 0.0, 1.5]),
                &[d],
                30.0,
                Backend::Kernel,
                &mut want,
            )
            .unwrap();
        assert!((caster.cast(d, 30.0, 1.0) - 4.85).abs() < 1e-4, "mover {k}");
        assert!((want[0] - 4.85).abs() < 1e-4);
    }
}

#[test]
fn bad_movers_and_clocks_name_what_was_expected() {
    let bad = |motion: Motion| {
        World::from_prisms(Vec::new())
            .unwrap()
            .with_movers(vec![Mover {
                shape: ball([0.0, 0.0, 1.0], 0.3),
                motion,
            }])
            .unwrap_err()
            .to_string()
    };
    let e = bad(Motion::BackAndForth {
        to: [0.0, 0.0, 1.0],
        speed: 1.0,
    });
    assert!(
        e.contains("mover 0 (back_and_forth)") && e.contains("must differ"),
        "{e}"
    );
    let e = bad(Motion::BackAndForth {
        to: [1.0, 0.0, 1.0],
        speed: 0.0,
    });
    assert!(e.contains("speed must be finite and > 0"), "{e}");
    let e = bad(Motion::Straight {
        velocity: [f32::NAN, 0.0, 0.0],
    });
    assert!(e.contains("velocity must be finite"), "{e}");
    let mut w = world_of(vec![Mover {
        shape: ball([0.0, 0.0, 1.0], 0.3),
        motion: Motion::Falling,
    }]);
    w.advance(0.05).unwrap();
    let e = w.advance(-0.01).unwrap_err().to_string();
    assert!(e.contains("runs forward only"), "{e}");
    let e = w.clone().with_movers(Vec::new()).unwrap_err().to_string();
    assert!(e.contains("placed at time 0"), "{e}");
}
