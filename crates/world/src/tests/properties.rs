//! Property tests: generated prism worlds (grounded and floating, any yaw, overlapping, some
//! moving) and queries, every kernel against the float64 brute force over all prisms of the
//! parent module. Deterministic by default (a fixed seed); `PROPTEST_RNG_SEED` picks another.

use proptest::prelude::*;
use proptest::test_runner::RngSeed;

use super::{brute_distance, mismatches};
use crate::*;

/// `cases` cases from a fixed seed unless `PROPTEST_RNG_SEED` is set; no regression files.
fn config(cases: u32) -> ProptestConfig {
    let base = ProptestConfig::default();
    ProptestConfig {
        cases,
        failure_persistence: None,
        rng_seed: match base.rng_seed {
            RngSeed::Random => RngSeed::Fixed(0x5EED_0F5E),
            fixed => fixed,
        },
        ..base
    }
}

/// A yaw: mostly any angle, sometimes an axis-aligned one (exact zeros in the slab test).
fn yaw() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => -4.0f32..4.0,
        1 => prop::sample::select(vec![0.0f32, std::f32::consts::FRAC_PI_2, std::f32::consts::PI]),
    ]
}

/// A prism standing on the ground or floating, thin to wide, short to tall.
fn prism() -> impl Strategy<Value = Prism> {
    (
        -10.0f32..10.0,
        -10.0f32..10.0,
        prop::option::weighted(0.25, 0.3f32..5.0),
        0.05f32..3.0,
        0.05f32..3.0,
        0.1f32..6.0,
        yaw(),
    )
        .prop_map(|(x, y, floating, sx, sy, h, yaw)| Prism {
            center: [x, y, floating.unwrap_or(0.5 * h)],
            size: [sx, sy, h],
            yaw,
        })
}

/// A world: static prisms, moving ones (prism, velocity) and the time to query it at.
type Scene = (Vec<Prism>, Vec<(Prism, [f32; 3])>, f64);

fn scene() -> impl Strategy<Value = Scene> {
    (
        prop::collection::vec(prism(), 0..14),
        prop::collection::vec((prism(), prop::array::uniform3(-2.0f32..2.0)), 0..3),
        0.0f64..3.0,
    )
}

/// The world of a scene at its time, and every prism it holds then.
fn build((statics, moving, t): &Scene) -> (World, Vec<Prism>) {
    let mut w = World::from_prisms(statics.clone()).expect("generated prisms are valid");
    for (p, v) in moving {
        w.add_moving(*p, *v)
            .expect("generated moving prism is valid");
    }
    w.set_time(*t).expect("finite time");
    let all = w.prisms();
    (w, all)
}

fn point() -> impl Strategy<Value = [f32; 3]> {
    (-13.0f32..13.0, -13.0f32..13.0, -0.5f32..7.0).prop_map(|(x, y, z)| [x, y, z])
}

/// A ray direction, not unit (`cast_rays` normalises): any, or along an axis or a diagonal.
fn direction() -> impl Strategy<Value = [f32; 3]> {
    prop_oneof![
        4 => prop::array::uniform3(-2.0f32..2.0)
            .prop_filter("non-zero", |d| d.iter().map(|v| v * v).sum::<f32>() > 1e-3),
        1 => prop::sample::select(vec![
            [1.0f32, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 1.0, 0.0],
            [-1.0, 0.5, -0.25],
        ]),
    ]
}

fn max_range() -> impl Strategy<Value = f32> {
    prop_oneof![3 => 0.5f32..40.0, 1 => Just(f32::INFINITY)]
}

proptest! {
    #![proptest_config(config(128))]

    /// Rays from one origin (the per-scan index, and parry's BVH) hit what the brute force
    /// hits, at the same range, except where a 1e-4 turn of the ray changes the answer.
    #[test]
    fn rays_from_one_origin_match_brute_force(
        s in scene(),
        origin in point(),
        dirs in prop::collection::vec(direction(), 1..120),
        r in max_range(),
    ) {
        let (world, prisms) = build(&s);
        let origins = vec![origin; dirs.len()];
        for backend in [Backend::Kernel, Backend::Parry] {
            let mut out = vec![0.0; dirs.len()];
            world.cast_rays(Origins::Shared(origin), &dirs, r, backend, &mut out).unwrap();
            prop_assert_eq!(
                mismatches(&prisms, &out, &origins, &dirs, f64::from(r)), 0, "{:?}", backend
            );
            prop_assert!(out.iter().all(|&d| d >= 0.0 && (d < r || d.is_infinite())));
        }
    }

    /// Rays from many origins (the grid walk, and parry) match the brute force the same way.
    #[test]
    fn rays_from_many_origins_match_brute_force(
        s in scene(),
        rays in prop::collection::vec((point(), direction()), 1..150),
        r in max_range(),
    ) {
        let (world, prisms) = build(&s);
        let (origins, dirs): (Vec<_>, Vec<_>) = rays.into_iter().unzip();
        for backend in [Backend::Kernel, Backend::Parry] {
            let mut out = vec![0.0; dirs.len()];
            world.cast_rays(Origins::PerRay(&origins), &dirs, r, backend, &mut out).unwrap();
            prop_assert_eq!(
                mismatches(&prisms, &out, &origins, &dirs, f64::from(r)), 0, "{:?}", backend
            );
        }
    }

    /// The distance to the nearest surface (ground included, 0 inside) is the brute force's,
    /// and `collides` says distance <= radius (up to that rounding at the boundary).
    #[test]
    fn distance_and_collision_match_brute_force(
        s in scene(),
        points in prop::collection::vec(point(), 1..100),
        radius in 0.0f32..2.0,
    ) {
        let (world, prisms) = build(&s);
        let want: Vec<f64> = points.iter().map(|p| brute_distance(&prisms, *p)).collect();
        for backend in [Backend::Kernel, Backend::Parry] {
            let mut out = vec![0.0; points.len()];
            world.distance(&points, backend, &mut out).unwrap();
            for k in 0..points.len() {
                prop_assert!(
                    (f64::from(out[k]) - want[k]).abs() <= 1e-4 * (1.0 + want[k]),
                    "{:?} {:?}: got {} want {}", backend, points[k], out[k], want[k]
                );
            }
        }
        let mut hit = vec![false; points.len()];
        world.collides(&points, radius, &mut hit).unwrap();
        for k in 0..points.len() {
            let margin = 1e-4 * (1.0 + want[k]);
            let r = f64::from(radius);
            let why = format!("{:?}: distance {} radius {}", points[k], want[k], radius);
            if want[k] <= r - margin {
                prop_assert!(hit[k], "no collision: {}", why);
            }
            if want[k] > r + margin {
                prop_assert!(!hit[k], "a collision: {}", why);
            }
        }
    }
}
