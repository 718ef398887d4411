//! Shapes and meshes against float64 references written from their definitions: signed distance
//! functions of each primitive in its own frame (sphere-traced for the rays), and every
//! triangle of a mesh one by one.

use super::*;

type V = [f64; 3];

fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: V) -> f64 {
    dot(a, a).sqrt()
}
fn axpy(o: V, t: f64, d: V) -> V {
    [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]]
}
fn f64s(v: [f32; 3]) -> V {
    v.map(f64::from)
}

/// The world vector `v` in the frame of the unit quaternion (w, x, y, z): R^T v.
fn to_local(q: [f32; 4], v: V) -> V {
    let n = q.iter().map(|c| f64::from(*c).powi(2)).sum::<f64>().sqrt();
    let [w, x, y, z] = q.map(|c| f64::from(c) / n);
    // R^T v = v + 2 w' (u' x v) + 2 u' x (u' x v) with the conjugate (w, -u).
    let u = [-x, -y, -z];
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [0, 1, 2].map(|k| v[k] + w * t[k] + ut[k])
}

/// Signed distance from the world point `p` to `s` (negative inside).
fn sdf(s: &Shape, p: V) -> f64 {
    let l = to_local(s.rotation, sub(p, f64s(s.center)));
    match s.kind {
        ShapeKind::Cuboid { size } => {
            let q = [0, 1, 2].map(|k| l[k].abs() - 0.5 * f64::from(size[k]));
            let out = norm(q.map(|c| c.max(0.0)));
            out + q[0].max(q[1]).max(q[2]).min(0.0)
        }
        ShapeKind::Cylinder { radius, height } => {
            let d = [
                l[0].hypot(l[1]) - f64::from(radius),
                l[2].abs() - 0.5 * f64::from(height),
            ];
            d[0].max(d[1]).min(0.0) + d[0].max(0.0).hypot(d[1].max(0.0))
        }
        ShapeKind::Ball { radius } => norm(l) - f64::from(radius),
        ShapeKind::Capsule { radius, height } => {
            let h = 0.5 * f64::from(height);
            norm([l[0], l[1], l[2] - l[2].clamp(-h, h)]) - f64::from(radius)
        }
    }
}

/// Sphere tracing of the unit ray against the union of `shapes`: the first t with a distance
/// below 1e-7 m, 0 from inside; +inf past `max_range` (or if it does not converge: a graze).
fn traced_ray(shapes: &[Shape], o: V, d: V, max_range: f64) -> f64 {
    let field = |p: V| {
        shapes
            .iter()
            .map(|s| sdf(s, p))
            .fold(f64::INFINITY, f64::min)
    };
    if field(o) <= 0.0 {
        return 0.0;
    }
    let mut t = 0.0;
    for _ in 0..200_000 {
        let f = field(axpy(o, t, d));
        if f < 1e-7 {
            return t;
        }
        t += f;
        if t > max_range {
            break;
        }
    }
    f64::INFINITY
}

/// Two-sided Moller-Trumbore over every triangle.
fn brute_mesh_ray(m: &Mesh, o: V, d: V) -> f64 {
    let mut best = f64::INFINITY;
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| f64s(m.vertices[i as usize]));
        let (e1, e2) = (sub(b, a), sub(c, a));
        let p = cross(d, e2);
        let det = dot(e1, p);
        if det.abs() < 1e-14 {
            continue;
        }
        let s = sub(o, a);
        let u = dot(s, p) / det;
        let q = cross(s, e1);
        let v = dot(d, q) / det;
        let tt = dot(e2, q) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && tt >= 0.0 {
            best = best.min(tt);
        }
    }
    best
}

/// Distance from `p` to triangle abc: the closest point by Voronoi regions (Ericson 5.1.5).
fn point_triangle(p: V, a: V, b: V, c: V) -> f64 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return norm(ap);
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return norm(bp);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return norm(sub(p, axpy(a, d1 / (d1 - d3), ab)));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return norm(cp);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return norm(sub(p, axpy(a, d2 / (d2 - d6), ac)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return norm(sub(p, axpy(b, w, sub(c, b))));
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    norm(sub(p, axpy(axpy(a, v, ab), w, ac)))
}

fn brute_mesh_distance(m: &Mesh, p: V) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| f64s(m.vertices[i as usize]));
            point_triangle(p, a, b, c)
        })
        .fold(f64::INFINITY, f64::min)
}

fn unit(d: [f32; 3]) -> V {
    let d = f64s(d);
    d.map(|c| c / norm(d))
}

/// Ground, shapes and meshes: the reference range of a ray below `max_range`.
fn reference_ray(shapes: &[Shape], meshes: &[Mesh], o: [f32; 3], d: [f32; 3], r: f64) -> f64 {
    let (o, d) = (f64s(o), unit(d));
    let ground = if o[2] <= 0.0 {
        0.0
    } else if d[2] < 0.0 {
        -o[2] / d[2]
    } else {
        f64::INFINITY
    };
    let best = meshes
        .iter()
        .map(|m| brute_mesh_ray(m, o, d))
        .fold(ground.min(traced_ray(shapes, o, d, r)), f64::min);
    if best < r { best } else { f64::INFINITY }
}

fn reference_distance(shapes: &[Shape], meshes: &[Mesh], p: [f32; 3]) -> f64 {
    let q = f64s(p);
    let solid = shapes.iter().map(|s| sdf(s, q).max(0.0));
    let surfaces = meshes.iter().map(|m| brute_mesh_distance(m, q));
    solid.chain(surfaces).fold(q[2].max(0.0), f64::min)
}

pub(super) fn random_rotation(rng: &mut Pcg64Mcg) -> [f32; 4] {
    let q = [0; 4].map(|_| rng.random_range(-1.0f32..1.0));
    let n = q.iter().map(|c| c * c).sum::<f32>().sqrt().max(1e-3);
    q.map(|c| c / n)
}

/// Shapes of every kind at random poses over 20 x 16 m.
pub(super) fn random_shapes(seed: u64, n: usize) -> Vec<Shape> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let mut s = |lo: f32, hi: f32| rng.random_range(lo..hi);
            let kind = match k % 4 {
                0 => ShapeKind::Cuboid {
                    size: [s(0.2, 2.0), s(0.2, 2.0), s(0.2, 3.0)],
                },
                1 => ShapeKind::Cylinder {
                    radius: s(0.1, 0.8),
                    height: s(0.3, 4.0),
                },
                2 => ShapeKind::Ball {
                    radius: s(0.1, 1.0),
                },
                _ => ShapeKind::Capsule {
                    radius: s(0.1, 0.6),
                    height: s(0.0, 3.0),
                },
            };
            let center = [s(-2.0, 20.0), s(-8.0, 8.0), s(0.3, 4.0)];
            Shape {
                kind,
                center,
                rotation: random_rotation(&mut rng),
            }
        })
        .collect()
}

/// A closed box room (a mesh of 12 triangles, 10 x 8 x 4 m from (-1, -4, 0)) and a bumpy
/// terrain patch of 2 * 8 * 8 triangles over x in [12, 20].
pub(super) fn random_meshes(seed: u64) -> Vec<Mesh> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let (lo, hi) = ([-1.0f32, -4.0, 0.0], [9.0f32, 4.0, 4.0]);
    let vertices: Vec<[f32; 3]> = (0..8)
        .map(|k| [0, 1, 2].map(|a| if k >> a & 1 == 1 { hi[a] } else { lo[a] }))
        .collect();
    let faces = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let room = Mesh {
        vertices,
        triangles: faces
            .iter()
            .flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]])
            .collect(),
    };
    let n = 9u32;
    let terrain = Mesh {
        vertices: (0..n * n)
            .map(|k| {
                let (i, j) = ((k / n) as f32, (k % n) as f32);
                [12.0 + i, -4.0 + j, rng.random_range(0.2f32..1.5)]
            })
            .collect(),
        triangles: (0..n - 1)
            .flat_map(|i| (0..n - 1).map(move |j| (i, j)))
            .flat_map(|(i, j)| {
                let a = i * n + j;
                [[a, a + 1, a + n], [a + 1, a + n + 1, a + n]]
            })
            .collect(),
    };
    vec![room, terrain]
}

/// Rays where ours and the reference disagree, but for grazes (see [`mismatches_against`]).
fn shape_mismatches(
    shapes: &[Shape],
    meshes: &[Mesh],
    got: &[f32],
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
    r: f64,
) -> usize {
    mismatches_against(
        |o, d| reference_ray(shapes, meshes, o, d, r),
        got,
        origins,
        dirs,
    )
}

#[test]
fn shape_rays_match_the_traced_reference_on_every_path() {
    for seed in 0..3 {
        let shapes = random_shapes(seed, 24);
        let meshes = random_meshes(seed);
        let world = World::new(Vec::new(), shapes.clone(), meshes.clone()).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(100 + seed);
        let n = 600;
        let origins = random_origins(&mut rng, n);
        let dirs: Vec<[f32; 3]> = (0..n).map(|_| random_dir(&mut rng)).collect();
        for backend in [Backend::Kernel, Backend::Parry] {
            let mut out = vec![0.0f32; n];
            world
                .cast_rays(Origins::PerRay(&origins), &dirs, 30.0, backend, &mut out)
                .unwrap();
            let bad = shape_mismatches(&shapes, &meshes, &out, &origins, &dirs, 30.0);
            assert_eq!(bad, 0, "seed {seed} {backend:?}: {bad} rays disagree");
        }
        // One origin: the frame caster of the LiDAR.
        let o = origins[0];
        let mut out = vec![0.0f32; n];
        world
            .cast_rays(Origins::Shared(o), &dirs, 30.0, Backend::Kernel, &mut out)
            .unwrap();
        let shared = vec![o; n];
        assert_eq!(
            shape_mismatches(&shapes, &meshes, &out, &shared, &dirs, 30.0),
            0
        );
    }
}

/// Upright cylinders (turned about z or not) go to the frame's cylinder index: its ranges from
/// origins beside, inside, over and under them against the traced reference.
#[test]
fn frames_cast_upright_cylinders_as_the_reference_does() {
    let mut rng = Pcg64Mcg::seed_from_u64(21);
    let cylinders: Vec<Shape> = (0..60)
        .map(|_| {
            let yaw: f32 = rng.random_range(-3.0..3.0);
            let height = rng.random_range(0.3f32..4.0);
            Shape {
                kind: ShapeKind::Cylinder {
                    radius: rng.random_range(0.1..0.8),
                    height,
                },
                center: [
                    rng.random_range(0.0..20.0),
                    rng.random_range(-8.0..8.0),
                    rng.random_range(0.2..3.0),
                ],
                rotation: [(0.5 * yaw).cos(), 0.0, 0.0, (0.5 * yaw).sin()],
            }
        })
        .collect();
    let world = World::new(Vec::new(), cylinders.clone(), Vec::new()).unwrap();
    assert_eq!(world.shape_scene().upright_cylinders().len(), 60);
    let n = 3000;
    let dirs: Vec<[f32; 3]> = (0..n).map(|_| random_dir(&mut rng)).collect();
    let c0 = cylinders[0].center;
    let origins = [
        [10.0, 0.0, 1.5],
        [2.0, -6.0, 0.5],
        [c0[0], c0[1], c0[2]],       // inside one
        [c0[0], c0[1], c0[2] + 5.0], // over it
        [c0[0], c0[1], 0.05],        // under it, or inside
        [c0[0] + 0.05, c0[1], 6.0],
    ];
    let mut side_hits = 0;
    for o in origins {
        let mut out = vec![0.0f32; n];
        world
            .cast_rays(Origins::Shared(o), &dirs, 30.0, Backend::Kernel, &mut out)
            .unwrap();
        let shared = vec![o; n];
        let bad = shape_mismatches(&cylinders, &[], &out, &shared, &dirs, 30.0);
        assert_eq!(bad, 0, "from {o:?}: {bad} rays disagree");
        side_hits += out.iter().filter(|t| t.is_finite() && **t > 0.0).count();
    }
    assert!(side_hits > 1000, "{side_hits}");
}

/// Axis-aligned rays and rays with signed-zero components (a LiDAR frame has both: sin(0)
/// and -sin(0)) inside the room, on every path.
#[test]
fn mesh_rays_along_the_axes_and_signed_zeros_hit_the_walls() {
    let meshes = random_meshes(0);
    let world = World::new(Vec::new(), Vec::new(), meshes.clone()).unwrap();
    let values = [-1.0f32, -0.0, 0.0, 1.0];
    let dirs: Vec<[f32; 3]> = values
        .iter()
        .flat_map(|&x| values.iter().flat_map(move |&y| values.map(|z| [x, y, z])))
        .filter(|d| d.iter().any(|c| *c != 0.0))
        .chain([[0.6156615, -0.0, 0.7880108], [-0.0, 0.8, -0.6]])
        .collect();
    let o = [4.0, 0.5, 2.0];
    let shared = vec![o; dirs.len()];
    for (origins, backend) in [
        (Origins::Shared(o), Backend::Kernel),
        (Origins::PerRay(&shared), Backend::Kernel),
        (Origins::PerRay(&shared), Backend::Parry),
    ] {
        let mut out = vec![0.0f32; dirs.len()];
        world
            .cast_rays(origins, &dirs, 30.0, backend, &mut out)
            .unwrap();
        assert!(out.iter().all(|t| t.is_finite()), "{backend:?}: {out:?}");
        assert_eq!(
            shape_mismatches(&[], &meshes, &out, &shared, &dirs, 30.0),
            0,
            "{backend:?}"
        );
    }
}

#[test]
fn shape_distances_match_the_reference() {
    let shapes = random_shapes(5, 24);
    let meshes = random_meshes(5);
    let world = World::new(Vec::new(), shapes.clone(), meshes.clone()).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(6);
    let points = random_origins(&mut rng, 2000);
    for backend in [Backend::Kernel, Backend::Parry] {
        let mut out = vec![0.0f32; points.len()];
        world.distance(&points, backend, &mut out).unwrap();
        for (k, p) in points.iter().enumerate() {
            let want = reference_distance(&shapes, &meshes, *p);
            assert!(
                (f64::from(out[k]) - want).abs() <= 1e-4 * (1.0 + want),
                "point {p:?}: got {} want {want}",
                out[k]
            );
        }
    }
    // Inside a primitive the distance is 0; inside the room (a surface) it is to the walls.
    let ball = Shape::upright(ShapeKind::Ball { radius: 1.0 }, [4.0, 0.0, 2.0]);
    let room = random_meshes(0).remove(0);
    let w = World::new(Vec::new(), vec![ball], vec![room]).unwrap();
    let mut out = [0.0f32; 2];
    w.distance(
        &[[4.2, 0.0, 2.0], [0.0, 0.0, 2.0]],
        Backend::Kernel,
        &mut out,
    )
    .unwrap();
    assert_eq!(out[0], 0.0);
    assert!(
        (out[1] - 1.0).abs() < 1e-6,
        "1 m from the wall at x = -1: {}",
        out[1]
    );
}

#[test]
fn prisms_and_shapes_together_take_the_nearer() {
    let prisms = random_world(3, 40);
    let shapes = random_shapes(3, 12);
    let both = World::new(prisms.clone(), shapes.clone(), Vec::new()).unwrap();
    let only_prisms = World::from_prisms(prisms).unwrap();
    let only_shapes = World::new(Vec::new(), shapes, Vec::new()).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(4);
    let origins = random_origins(&mut rng, 500);
    let dirs: Vec<[f32; 3]> = (0..500).map(|_| random_dir(&mut rng)).collect();
    let cast = |w: &World, o: Origins<'_>| {
        let mut out = vec![0.0f32; 500];
        w.cast_rays(o, &dirs, 25.0, Backend::Kernel, &mut out)
            .unwrap();
        out
    };
    for o in [Origins::PerRay(&origins), Origins::Shared(origins[7])] {
        let (a, b, c) = (cast(&both, o), cast(&only_prisms, o), cast(&only_shapes, o));
        for k in 0..500 {
            assert_eq!(a[k], b[k].min(c[k]), "ray {k}");
        }
    }
}

#[test]
fn cylinder_forests_stand_where_the_prisms_do() {
    let params = ForestParams {
        seed: 11,
        keep_clear: vec![[0.0, 0.0, 1.5]],
        ..ForestParams::default()
    };
    let prisms = World::forest(&params).unwrap();
    let cylinders = World::forest(&ForestParams {
        trunk: Trunk::Cylinder,
        ..params.clone()
    })
    .unwrap();
    assert!(cylinders.static_prisms().is_empty());
    let shapes = cylinders.shape_scene().shapes();
    assert_eq!(shapes.len(), prisms.static_prisms().len());
    for (s, p) in shapes.iter().zip(prisms.static_prisms()) {
        let ShapeKind::Cylinder { radius, height } = s.kind else {
            panic!("a trunk is a cylinder, got {:?}", s.kind);
        };
        assert_eq!((s.center, height), (p.center, p.size[2]));
        assert_eq!(radius, 0.5 * p.size[0].min(p.size[1]));
    }
    // Inscribed: never nearer than the prisms; the keep-clear disc holds.
    let mut rng = Pcg64Mcg::seed_from_u64(12);
    let points = random_origins(&mut rng, 1000);
    let (mut dp, mut dc) = (vec![0.0f32; 1000], vec![0.0f32; 1000]);
    prisms.distance(&points, Backend::Kernel, &mut dp).unwrap();
    cylinders
        .distance(&points, Backend::Kernel, &mut dc)
        .unwrap();
    assert!(dp.iter().zip(&dc).all(|(p, c)| *c >= *p - 1e-5));
    let mut at_start = [0.0f32];
    cylinders
        .distance(&[[0.0, 0.0, 1.0]], Backend::Kernel, &mut at_start)
        .unwrap();
    assert!(at_start[0] >= 1.0 - 1e-5, "{}", at_start[0]);
    assert_eq!(Trunk::from_name("cylinder"), Ok(Trunk::Cylinder));
    let err = Trunk::from_name("cone").unwrap_err().to_string();
    assert!(
        err.contains("\"prism\", \"cylinder\"") && err.contains("cone"),
        "{err}"
    );
}

#[test]
fn bad_shapes_and_meshes_name_what_was_expected() {
    let ball = |radius: f32| Shape::upright(ShapeKind::Ball { radius }, [0.0, 0.0, 1.0]);
    let err = |r: Result<World, WorldError>| r.unwrap_err().to_string();
    let e = err(World::new(vec![], vec![ball(1.0), ball(-1.0)], vec![]));
    assert!(
        e.contains("shape 1 (sphere)") && e.contains("radius must be finite and > 0"),
        "{e}"
    );
    let turned = Shape {
        rotation: [1.0, 1.0, 0.0, 0.0],
        ..ball(1.0)
    };
    let e = err(World::new(vec![], vec![turned], vec![]));
    assert!(e.contains("unit quaternion (w, x, y, z)"), "{e}");
    let e = err(World::new(
        vec![],
        vec![Shape::upright(
            ShapeKind::Ball { radius: 1.0 },
            [f32::NAN, 0.0, 0.0],
        )],
        vec![],
    ));
    assert!(e.contains("centre must be finite"), "{e}");
    let capsule = Shape::upright(
        ShapeKind::Capsule {
            radius: 0.5,
            height: 0.0,
        },
        [0.0; 3],
    );
    assert!(World::new(vec![], vec![capsule], vec![]).is_ok());
    let tri = Mesh {
        vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        triangles: vec![[0, 1, 3]],
    };
    let e = err(World::new(
        vec![],
        vec![],
        vec![Mesh::default(), tri.clone()],
    ));
    assert!(e.contains("mesh 0 is invalid: it has no triangle"), "{e}");
    let e = err(World::new(vec![], vec![], vec![tri]));
    assert!(
        e.contains("triangles[0] = [0, 1, 3] indexes past the 3 vertices"),
        "{e}"
    );
    let nan = Mesh {
        vertices: vec![[0.0; 3], [f32::INFINITY, 0.0, 0.0], [0.0, 1.0, 0.0]],
        triangles: vec![[0, 1, 2]],
    };
    let e = err(World::new(vec![], vec![], vec![nan]));
    assert!(e.contains("vertices[1] must be finite"), "{e}");
}
