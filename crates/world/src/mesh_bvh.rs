//! Ray casts into a triangle mesh through obvhs's compressed eight-wide BVH (CWBVH), whose
//! traversal casts about twice as fast as parry3d's binary BVH; parry's `TriMesh` stays the
//! scene's mesh for distances.
//!
//! The traversal is compiled twice: a portable build and, chosen at run time where the CPU has
//! them, an AVX2 build whose child-box test runs a node's eight children in one register
//! (together about 1.4x the baseline x86-64 build; Embree also dispatches on the CPU it
//! finds). A test holds the two builds' ranges bit for bit equal.

use glam::Vec3A;
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::node::{CwBvhNode, extract_byte64};
use obvhs::ray::Ray;
use obvhs::triangle::Triangle;

/// A mesh's BVH and its triangles, stored in the BVH's leaf order so that a leaf's triangles
/// are adjacent in memory.
#[derive(Clone)]
pub(crate) struct MeshBvh {
    bvh: CwBvh,
    triangles: Vec<PackedTriangle>,
    /// The CPU runs the AVX2 build of the traversal.
    wide: bool,
}

impl MeshBvh {
    /// The BVH of `triangles` (rows of three indices into `vertices`, all in range).
    pub(crate) fn new(vertices: &[[f32; 3]], triangles: &[[u32; 3]]) -> Self {
        let tris: Vec<Triangle> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| Vec3A::from(vertices[i as usize]));
                Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                }
            })
            .collect();
        // Without spatial splits every triangle sits in exactly one leaf, so the leaf order is
        // a permutation of the triangles. obvhs's slowest build: a mesh is built once per
        // world and cast every frame, and its tree casts about 6 % faster than the medium
        // build's at 100k triangles for 3x the build time (0.37 s there).
        let params = BvhBuildParams {
            pre_split: false,
            ..BvhBuildParams::very_slow_build()
        };
        let bvh = build_cwbvh_from_tris(&tris, params, &mut Default::default());
        let ordered = bvh
            .primitive_indices
            .iter()
            .map(|&k| PackedTriangle::new(&tris[k as usize]))
            .collect();
        Self {
            bvh,
            triangles: ordered,
            wide: has_avx2(),
        }
    }

    /// Distance along the unit ray `o + t d` to the first triangle (either side) if below
    /// `t_best`, else `t_best`.
    #[inline]
    pub(crate) fn cast(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is set only where the CPU reports every feature `cast_avx2`
            // is compiled with.
            return unsafe { self.cast_avx2(o, d, t_best) };
        }
        self.cast_any_cpu(o, d, t_best)
    }

    /// The portable build of [`Self::cast`].
    fn cast_any_cpu(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        self.traverse(o, d, t_best, intersect_children)
    }

    /// The AVX2 build of [`Self::cast`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn cast_avx2(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        self.traverse(o, d, t_best, |node, ray, oct| {
            // SAFETY: this function runs only on CPUs with AVX2 (see `cast`).
            unsafe { intersect_children_avx2(node, ray, oct) }
        })
    }

    /// The closest-hit traversal, inlined into each CPU's build; `children` tests a node's
    /// eight child boxes and returns obvhs's hit mask.
    #[inline(always)]
    fn traverse(
        &self,
        o: [f32; 3],
        d: [f32; 3],
        t_best: f32,
        children: impl Fn(&CwBvhNode, &Ray, u32) -> u32,
    ) -> f32 {
        use glam::UVec2;
        // obvhs orders a node's slabs by `direction < 0` but divides by the direction, so a
        // -0.0 component would swap the slab bounds and miss; + 0.0 turns -0.0 into +0.0.
        let d = d.map(|c| c + 0.0);
        let mut ray = Ray::new(Vec3A::from(o), Vec3A::from(d), 0.0, t_best);
        let mut state = self.bvh.new_traversal(ray.direction);
        let mut node;
        obvhs::traverse!(
            self.bvh,
            node,
            state,
            children(node, &ray, state.oct_inv4),
            {
                let t = self.triangles[state.primitive_id as usize].intersect(&ray);
                if t < ray.tmax {
                    ray.tmax = t;
                }
            }
        );
        ray.tmax
    }
}

/// A triangle as obvhs's `RtTriangle` lays it out for its intersection test (v0, e1 = v0 - v1,
/// e2 = v2 - v0 and the unnormalised normal e1 x e2), without its four-lane padding: 48 bytes
/// instead of 64, so that a large mesh's triangles take three quarters of the cache.
#[derive(Clone, Copy)]
struct PackedTriangle {
    v0: [f32; 3],
    e1: [f32; 3],
    e2: [f32; 3],
    ng: [f32; 3],
}

impl PackedTriangle {
    fn new(t: &Triangle) -> Self {
        let (e1, e2) = (t.v0 - t.v1, t.v2 - t.v0);
        Self {
            v0: t.v0.into(),
            e1: e1.into(),
            e2: e2.into(),
            ng: e1.cross(e2).into(),
        }
    }

    /// obvhs's `RtTriangle::intersect` (Möller-Trumbore, either side), the same arithmetic:
    /// the distance along the ray within [tmin, tmax], else infinity.
    #[inline(always)]
    fn intersect(&self, ray: &Ray) -> f32 {
        let (v0, e1, e2, ng) = (
            Vec3A::from(self.v0),
            Vec3A::from(self.e1),
            Vec3A::from(self.e2),
            Vec3A::from(self.ng),
        );
        let c = v0 - ray.origin;
        let r = ray.direction.cross(c);
        let inv_det = 1.0 / ng.dot(ray.direction);
        let u = r.dot(e2) * inv_det;
        let v = r.dot(e1) * inv_det;
        let w = 1.0 - u - v;
        // The sign bits of u, v and w together: a -0.0 counts as outside, as in obvhs.
        let outside = (u.to_bits() | v.to_bits() | w.to_bits()) & 0x8000_0000 != 0;
        if inv_det != 0.0 && !outside {
            let t = ng.dot(c) * inv_det;
            if t >= ray.tmin && t <= ray.tmax {
                return t;
            }
        }
        f32::INFINITY
    }
}

/// The child-box test of obvhs (`CwBvhNode::intersect_ray`) on all eight children at once,
/// for any CPU. It differs from obvhs's in one respect: boxes are entered from t = 0, not
/// 1e-4 m, so that a wall within 0.1 mm of the origin is still hit, as parry3d and the
/// primitives report it.
#[inline(always)]
fn intersect_children(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    let scale = node.compute_extent() * ray.inv_direction;
    let offset = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
    let dir = ray.direction;
    let mut t_in = [0.0f32; 8];
    let mut t_out = [ray.tmax; 8];
    for (lo, hi, negative, s, o) in [
        (
            &node.child_min_x,
            &node.child_max_x,
            dir.x < 0.0,
            scale.x,
            offset.x,
        ),
        (
            &node.child_min_y,
            &node.child_max_y,
            dir.y < 0.0,
            scale.y,
            offset.y,
        ),
        (
            &node.child_min_z,
            &node.child_max_z,
            dir.z < 0.0,
            scale.z,
            offset.z,
        ),
    ] {
        let (near, far) = if negative { (hi, lo) } else { (lo, hi) };
        for k in 0..8 {
            let (a, b) = (f32::from(near[k]) * s + o, f32::from(far[k]) * s + o);
            // Comparisons rather than f32::max/min, which would add NaN fix-ups per lane.
            t_in[k] = if a > t_in[k] { a } else { t_in[k] };
            t_out[k] = if b < t_out[k] { b } else { t_out[k] };
        }
    }
    let mut hits = 0u32;
    for k in 0..8 {
        hits |= u32::from(t_in[k] <= t_out[k]) << k;
    }
    traversal_mask(node, oct_inv4, hits)
}

/// obvhs's traversal mask of a node from the bits (one per child slot) of the children hit:
/// inner children in the high byte by traversal priority, leaves' triangles in the low bits.
#[inline(always)]
fn traversal_mask(node: &CwBvhNode, oct_inv4: u32, mut hits: u32) -> u32 {
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let mut mask = 0;
    while hits != 0 {
        let k = hits.trailing_zeros() as usize;
        hits &= hits - 1;
        mask |= extract_byte64(child_bits8, k) << extract_byte64(bit_index8, k);
    }
    mask
}

/// [`intersect_children`] in AVX2: the node's quantised planes widened to f32 in one register
/// per plane, the same arithmetic (multiply, then add) and the same hit mask.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
#[inline]
unsafe fn intersect_children_avx2(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    use std::arch::x86_64::*;
    /// Eight quantised planes as f32.
    macro_rules! planes {
        ($v:expr) => {
            // SAFETY: `$v` is 8 bytes, exactly what the 64-bit load reads.
            _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(unsafe {
                _mm_loadl_epi64($v.as_ptr() as *const __m128i)
            }))
        };
    }
    /// Entry and exit times through the slabs of one axis.
    macro_rules! slab {
        ($lo:expr, $hi:expr, $negative:expr, $scale:expr, $offset:expr) => {{
            let (near, far) = if $negative {
                (planes!($hi), planes!($lo))
            } else {
                (planes!($lo), planes!($hi))
            };
            let (s, o) = (_mm256_set1_ps($scale), _mm256_set1_ps($offset));
            (
                _mm256_add_ps(_mm256_mul_ps(near, s), o),
                _mm256_add_ps(_mm256_mul_ps(far, s), o),
            )
        }};
    }
    let scale = node.compute_extent() * ray.inv_direction;
    let offset = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
    let dir = ray.direction;
    let (x0, x1) = slab!(
        node.child_min_x,
        node.child_max_x,
        dir.x < 0.0,
        scale.x,
        offset.x
    );
    let (y0, y1) = slab!(
        node.child_min_y,
        node.child_max_y,
        dir.y < 0.0,
        scale.y,
        offset.y
    );
    let (z0, z1) = slab!(
        node.child_min_z,
        node.child_max_z,
        dir.z < 0.0,
        scale.z,
        offset.z
    );
    let t_in = _mm256_max_ps(
        _mm256_max_ps(x0, _mm256_max_ps(y0, z0)),
        _mm256_setzero_ps(),
    );
    let t_out = _mm256_min_ps(
        _mm256_min_ps(x1, _mm256_min_ps(y1, z1)),
        _mm256_set1_ps(ray.tmax),
    );
    let hits = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t_in, t_out)) as u32;
    traversal_mask(node, oct_inv4, hits)
}

#[cfg(target_arch = "x86_64")]
fn has_avx2() -> bool {
    is_x86_feature_detected!("avx2")
        && is_x86_feature_detected!("fma")
        && is_x86_feature_detected!("bmi1")
        && is_x86_feature_detected!("bmi2")
        && is_x86_feature_detected!("lzcnt")
        && is_x86_feature_detected!("popcnt")
}

#[cfg(not(target_arch = "x86_64"))]
fn has_avx2() -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    /// The packed triangles answer every ray exactly as obvhs's `RtTriangle` does.
    #[test]
    fn packed_triangles_intersect_as_obvhs_does() {
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let point =
            |rng: &mut Pcg64Mcg| Vec3A::from([0; 3].map(|_| rng.random_range(-3.0f32..3.0)));
        let mut hits = 0;
        for _ in 0..20_000 {
            let tri = Triangle {
                v0: point(&mut rng),
                v1: point(&mut rng),
                v2: point(&mut rng),
            };
            // Aimed at a point of the triangle's plane near it: about half the rays hit.
            let (u, v) = (
                rng.random_range(-0.3f32..1.0),
                rng.random_range(-0.3f32..1.0),
            );
            let aim = tri.v0 + u * (tri.v1 - tri.v0) + v * (tri.v2 - tri.v0);
            let o = point(&mut rng);
            let ray = Ray::new(o, (aim - o).normalize_or(Vec3A::X), 0.0, 10.0);
            let want = obvhs::rt_triangle::RtTriangle::from(&tri).intersect(&ray);
            let got = PackedTriangle::new(&tri).intersect(&ray);
            hits += usize::from(want.is_finite());
            assert_eq!(got.to_bits(), want.to_bits(), "{tri:?} {ray:?}");
        }
        assert!(hits > 5000, "{hits} hits of 20000");
    }

    /// The CPU-specific build answers every ray exactly as the baseline build does.
    #[test]
    fn every_build_of_the_traversal_gives_the_same_ranges() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut point = || [0; 3].map(|_| rng.random_range(-5.0f32..5.0));
        let vertices: Vec<[f32; 3]> = (0..600).map(|_| point()).collect();
        let triangles: Vec<[u32; 3]> = (0..200).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect();
        let bvh = MeshBvh::new(&vertices, &triangles);
        let mut hits = 0;
        for _ in 0..2000 {
            let (o, v) = (point(), point());
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let d = v.map(|c| c / n);
            let t = bvh.cast_any_cpu(o, d, 20.0);
            hits += usize::from(t < 20.0);
            assert_eq!(bvh.cast(o, d, 20.0).to_bits(), t.to_bits(), "{o:?} {d:?}");
        }
        assert!(hits > 500, "{hits} hits of 2000");
    }
}
