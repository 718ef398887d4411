//! The body box against a sampling reference: points filling the box, each asked for its
//! distance to the world (ground included).

use super::shapes::{random_meshes, random_rotation, random_shapes};
use super::*;

/// Rotate `v` by the unit quaternion `q` (w, x, y, z), in float64.
fn rotate(q: [f32; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q.map(f64::from);
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [0, 1, 2].map(|i| v[i] + w * t[i] + ut[i])
}

/// Points of an n^3 lattice filling the box, corners and faces included.
fn box_samples(c: [f32; 3], q: [f32; 4], half: [f32; 3], n: usize) -> Vec<[f32; 3]> {
    let at = |k: usize, h: f32| f64::from(h) * (2.0 * k as f64 / (n - 1) as f64 - 1.0);
    let mut out = Vec::with_capacity(n * n * n);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let r = rotate(q, [at(i, half[0]), at(j, half[1]), at(k, half[2])]);
                out.push([0, 1, 2].map(|a| (f64::from(c[a]) + r[a]) as f32));
            }
        }
    }
    out
}

/// `world.box_collides` for the box, asserted against points filling it: a box that touches has
/// a sample within a lattice cell's half-diagonal of a surface, one that does not has no sample
/// inside a solid.
fn box_collides_checked(world: &World, c: [f32; 3], q: [f32; 4], half: [f32; 3]) -> bool {
    let n = 9;
    let got = world.box_collides(c, q, half).unwrap();
    let pts = box_samples(c, q, half, n);
    let mut dist = vec![0.0f32; pts.len()];
    world.distance(&pts, Backend::Kernel, &mut dist).unwrap();
    let nearest = dist.iter().copied().fold(f32::INFINITY, f32::min);
    let cell = half.map(|h| 2.0 * h / (n - 1) as f32);
    let slack = 0.5 * (cell[0] * cell[0] + cell[1] * cell[1] + cell[2] * cell[2]).sqrt();
    if got {
        assert!(
            nearest <= slack + 1e-4,
            "{c:?} {q:?} {half:?}: {nearest} > {slack}"
        );
    } else {
        assert!(nearest > 0.0, "{c:?} {q:?} {half:?}: a sample inside");
    }
    got
}

#[test]
fn body_boxes_agree_with_points_filling_them() {
    let prisms = random_world(4, 60);
    let shapes = random_shapes(4, 16);
    let meshes = random_meshes(4);
    let world = World::new(prisms, shapes, meshes).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    let (mut hits, mut misses) = (0, 0);
    for _ in 0..3000 {
        let c = random_origins(&mut rng, 1)[0];
        let q = random_rotation(&mut rng);
        let half = [0; 3].map(|_| rng.random_range(0.05f32..0.6));
        if box_collides_checked(&world, c, q, half) {
            hits += 1;
        } else {
            misses += 1;
        }
    }
    assert!(hits > 300 && misses > 300, "{hits} hits, {misses} misses");
}

/// Boxes near walkers that rapier has moved, against the same sampling reference.
#[test]
fn body_boxes_meet_movers_where_they_are_now() {
    let walker = |x: f32, vy: f32| Mover {
        shape: Shape::upright(
            ShapeKind::Capsule {
                radius: 0.25,
                height: 1.2,
            },
            [x, -2.0, 0.85],
        ),
        motion: Motion::Straight {
            velocity: [0.0, vy, 0.0],
        },
    };
    let mut world = World::from_prisms(Vec::new())
        .unwrap()
        .with_movers(vec![walker(3.0, 1.0), walker(6.0, 1.5)])
        .unwrap();
    world.advance(1.5).unwrap(); // the walkers are at y = -0.5 and 0.25
    let mut rng = Pcg64Mcg::seed_from_u64(10);
    let mut hits = 0;
    for _ in 0..1500 {
        let c = [
            rng.random_range(2.0f32..7.0),
            rng.random_range(-1.5f32..1.2),
            rng.random_range(0.5f32..2.2),
        ];
        let q = random_rotation(&mut rng);
        let half = [0; 3].map(|_| rng.random_range(0.05f32..0.4));
        hits += usize::from(box_collides_checked(&world, c, q, half));
    }
    assert!(hits > 100, "{hits} hits");
}

#[test]
fn a_rod_touches_a_wall_only_when_turned_towards_it() {
    let wall = Prism {
        center: [1.0, 0.0, 2.0],
        size: [0.2, 4.0, 4.0],
        yaw: 0.0,
    };
    let world = World::from_prisms(vec![wall]).unwrap();
    // A 1.2 m rod (half 0.6 along its x) whose centre is 0.5 m from the wall's face at x = 0.9.
    let (c, half) = ([0.4, 0.0, 2.0], [0.6, 0.05, 0.05]);
    let along_y = [0.5f32.sqrt(), 0.0, 0.0, 0.5f32.sqrt()]; // 90 deg about z
    assert!(!world.box_collides(c, along_y, half).unwrap());
    assert!(world.box_collides(c, IDENTITY, half).unwrap());
    // The sphere of the same half-diagonal would touch in both orientations.
    let mut hit = [false];
    world.collides(&[c], 0.61, &mut hit).unwrap();
    assert!(hit[0]);
    // The ground: a rod 0.5 m up touches it when stood on end, not when level.
    let open = World::from_prisms(Vec::new()).unwrap();
    let on_end = [0.5f32.sqrt(), 0.0, 0.5f32.sqrt(), 0.0]; // 90 deg about y
    assert!(!open.box_collides([0.0, 0.0, 0.5], IDENTITY, half).unwrap());
    assert!(open.box_collides([0.0, 0.0, 0.5], on_end, half).unwrap());
    let bad = open.box_collides([0.0, 0.0, f32::NAN], IDENTITY, half);
    assert!(bad.unwrap_err().to_string().contains("must be finite"));
}
