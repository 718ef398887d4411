//! The per-scan acceleration structure of a LiDAR frame: every ray starts at one origin, so
//! the prisms are binned once by the azimuth interval they cover as seen from it and sorted by
//! their horizontal distance. A ray then tests only the prisms of its azimuth bucket, nearest
//! first, and stops as soon as the next one lies farther away horizontally than its best hit.
//!
//! Azimuth is measured with the "diamond angle" `p(x, y)` in [0, 4), a monotone function of the
//! true angle that needs one division instead of an atan2: a footprint's interval is the
//! diamond angles of its two extreme corners, which is exact because the map is monotone.
//! Building costs O(prisms x buckets covered), microseconds for the paper's forests, and is
//! counted in every figure of BENCHMARKS.md.

use crate::prism::{PrismGeometry, fmax, fmin};

/// Buckets over the diamond angle [0, 4). 1024 keeps a bucket near 0.35 deg on average, below
/// the angle a 0.4 m prism subtends at 40 m, so most buckets hold only the prisms truly ahead.
pub(crate) const BUCKETS: usize = 1024;
/// Widening of every footprint interval, in diamond-angle units (about 3e-4 rad), to absorb
/// float32 rounding of the angles of corners and rays.
const PAD: f32 = 2e-4;
/// A footprint closer than this to the origin horizontally (metres) goes into every bucket.
pub(crate) const INSIDE: f32 = 1e-4;

/// A prism seen from the scan origin: the origin in its frame is precomputed.
#[derive(Debug, Clone, Copy)]
struct Entry {
    local_origin: [f32; 3],
    cos: f32,
    sin: f32,
    half: [f32; 3],
    /// Squared horizontal distance from the origin to the footprint (square metres).
    near_sq: f32,
}

/// The prisms around one origin, bucketed by azimuth and sorted by distance in each bucket.
#[derive(Debug, Clone)]
pub struct SectorIndex {
    origin: [f32; 3],
    offsets: Vec<u32>,
    entries: Vec<Entry>,
    /// Highest top and lowest bottom of the prisms kept: a ray leaving that z span hits none.
    z_min: f32,
    z_max: f32,
}

/// The "diamond angle" of (x, y) in [0, 4]: a monotone, branch-free stand-in for the polar
/// angle with one division. 0 (and 4) along -y, 1 along +x, 2 along +y, 3 along -x.
#[inline(always)]
pub(crate) fn diamond_angle(x: f32, y: f32) -> f32 {
    let s = x.abs() + y.abs();
    // 0/0 for the zero vector: NaN, which `bucket_of` sends to bucket 0 (any bucket is right
    // for a vertical ray: its reach is 0, so only prisms over the origin, in every bucket, count).
    let r = y / s;
    (if x >= 0.0 { r } else { 2.0 - r }) + 1.0
}

#[inline(always)]
pub(crate) fn bucket_of(a: f32) -> usize {
    // `as usize` saturates and sends NaN to 0.
    ((a * (BUCKETS as f32 / 4.0)) as usize).min(BUCKETS - 1)
}

impl SectorIndex {
    /// Index `prisms` as seen from `origin` for rays up to `max_range` metres.
    pub(crate) fn new<'a>(
        origin: [f32; 3],
        prisms: impl IntoIterator<Item = &'a PrismGeometry>,
        max_range: f32,
    ) -> Self {
        // (entry, first bucket, bucket count) of every prism within range.
        let mut kept: Vec<(Entry, usize, usize)> = Vec::new();
        let (mut z_min, mut z_max) = (f32::INFINITY, f32::NEG_INFINITY);
        for g in prisms {
            let k = g.k;
            let near = k.footprint_distance(origin);
            if near > max_range {
                continue;
            }
            let (lo, hi) = (k.cz - k.hz, k.cz + k.hz);
            z_min = z_min.min(lo);
            z_max = z_max.max(hi);
            let (first, count) = if near <= INSIDE {
                (0, BUCKETS)
            } else {
                interval_buckets(origin, &g.corners)
            };
            let entry = Entry {
                local_origin: k.local_point(origin),
                cos: k.cos,
                sin: k.sin,
                half: [k.hx, k.hy, k.hz],
                near_sq: near * near,
            };
            kept.push((entry, first, count));
        }
        let (offsets, entries) = bucketed(kept, |e| e.near_sq);
        Self {
            origin,
            offsets,
            entries,
            z_min,
            z_max,
        }
    }

    /// Number of (bucket, prism) entries: the index's size, for diagnostics.
    pub fn num_entries(&self) -> usize {
        self.entries.len()
    }

    /// The origin the index was built for.
    pub fn origin(&self) -> [f32; 3] {
        self.origin
    }

    /// Range of the unit ray from the origin along `d` to the first prism or the ground below
    /// `max_range`, else +inf (0 when the origin is inside a prism or below the ground).
    #[inline]
    pub fn cast(&self, d: [f32; 3], max_range: f32) -> f32 {
        let o = self.origin;
        let inv_z = 1.0 / d[2];
        // The ground, and the time at which the ray leaves the prisms' z span.
        let ground = if o[2] <= 0.0 {
            0.0
        } else if d[2] < 0.0 {
            -o[2] * inv_z
        } else {
            f32::INFINITY
        };
        let mut best = ground.min(max_range);
        let z_bound = if d[2] >= 0.0 { self.z_max } else { self.z_min };
        let t_z = (z_bound - o[2]) * inv_z;
        let inside_span = o[2] >= self.z_min && o[2] <= self.z_max;
        // A negative (or NaN) time only for a ray away from the span, or for a horizontal ray
        // whose dz is -0 or that lies on a bound: inside the span that ray never leaves it.
        let t_z = if t_z >= 0.0 {
            Some(t_z)
        } else if inside_span {
            Some(f32::INFINITY)
        } else {
            None
        };
        if let Some(t_z) = t_z {
            let horizontal_sq = d[0] * d[0] + d[1] * d[1];
            let b = bucket_of(diamond_angle(d[0], d[1]));
            let list = &self.entries[self.offsets[b] as usize..self.offsets[b + 1] as usize];
            let bound = best.min(t_z);
            let mut reach_sq = bound * bound * horizontal_sq;
            for e in list {
                if e.near_sq > reach_sq {
                    break;
                }
                let t = upright_slab(e, d, inv_z);
                if t < best {
                    best = t;
                    let bound = best.min(t_z);
                    reach_sq = bound * bound * horizontal_sq;
                }
            }
        }
        if best < max_range {
            best
        } else {
            f32::INFINITY
        }
    }
}

/// Slab test of an upright prism with the ray's 1/dz shared by all prisms.
#[inline(always)]
fn upright_slab(e: &Entry, d: [f32; 3], inv_z: f32) -> f32 {
    let o = e.local_origin;
    let ix = 1.0 / (e.cos * d[0] + e.sin * d[1]);
    let iy = 1.0 / (e.cos * d[1] - e.sin * d[0]);
    let (x0, x1) = ((-e.half[0] - o[0]) * ix, (e.half[0] - o[0]) * ix);
    let (y0, y1) = ((-e.half[1] - o[1]) * iy, (e.half[1] - o[1]) * iy);
    let (z0, z1) = ((-e.half[2] - o[2]) * inv_z, (e.half[2] - o[2]) * inv_z);
    // Plain compare-selects (one minss/maxss each): a NaN from an origin exactly on a slab
    // plane with a parallel ray (0 x inf) decides that grazing case either way.
    let t_near = fmax(fmax(fmin(x0, x1), fmin(y0, y1)), fmax(fmin(z0, z1), 0.0));
    let t_far = fmin(fmin(fmax(x0, x1), fmax(y0, y1)), fmax(z0, z1));
    if t_near <= t_far {
        t_near
    } else {
        f32::INFINITY
    }
}

/// The bucket layout of `kept` (entry, first bucket, bucket count): offsets (BUCKETS + 1) into
/// the entries, each bucket's entries nearest first (by `near_sq`, >= 0) and ties in the order
/// met, as a stable sort would give. Sorted as (distance bits, position) keys: the squared
/// distances are >= 0, so their bits order like the values, and sorting 8-byte keys in place
/// took the reference frame's build from 10.6-10.9 to 9.5-9.6 us (examples/index_build.rs,
/// minima) against a stable sort of the 52-byte entries.
// Out of line: inlined into `SectorIndex::new` it built the reference frame's index 10 % slower
// (examples/index_build.rs, minima in one run).
#[inline(never)]
pub(crate) fn bucketed<T: Copy>(
    kept: Vec<(T, usize, usize)>,
    near_sq: impl Fn(&T) -> f32,
) -> (Vec<u32>, Vec<T>) {
    let mut order: Vec<u64> = kept
        .iter()
        .enumerate()
        .map(|(k, e)| (u64::from(near_sq(&e.0).to_bits()) << 32) | k as u64)
        .collect();
    order.sort_unstable();
    let kept: Vec<(T, usize, usize)> = order
        .iter()
        .map(|&key| kept[(key & 0xffff_ffff) as usize])
        .collect();
    let mut offsets = vec![0u32; BUCKETS + 1];
    for &(_, first, count) in &kept {
        for b in 0..count {
            offsets[(first + b) % BUCKETS + 1] += 1;
        }
    }
    for b in 1..=BUCKETS {
        offsets[b] += offsets[b - 1];
    }
    let mut fill = offsets.clone();
    let mut entries = Vec::with_capacity(offsets[BUCKETS] as usize);
    // Size with a placeholder, then write every slot through the running offsets.
    if let Some(&(e, _, _)) = kept.first() {
        entries.resize(offsets[BUCKETS] as usize, e);
    }
    for &(e, first, count) in &kept {
        for b in 0..count {
            let slot = &mut fill[(first + b) % BUCKETS];
            entries[*slot as usize] = e;
            *slot += 1;
        }
    }
    (offsets, entries)
}

/// First bucket and number of buckets of the azimuth interval the footprint covers from
/// `origin` (which lies outside it). The footprint is convex and misses the origin, so its
/// corners lie within less than half a turn and the sign of a cross product orders them.
pub(crate) fn interval_buckets(origin: [f32; 3], corners: &[[f32; 2]; 4]) -> (usize, usize) {
    let corners = corners.map(|c| [c[0] - origin[0], c[1] - origin[1]]);
    let cross = |a: [f32; 2], b: [f32; 2]| a[0] * b[1] - a[1] * b[0];
    let (mut lo, mut hi) = (corners[0], corners[0]);
    for &v in &corners[1..] {
        if cross(lo, v) < 0.0 {
            lo = v;
        }
        if cross(hi, v) > 0.0 {
            hi = v;
        }
    }
    let a0 = diamond_angle(lo[0], lo[1]) - PAD;
    let a1 = diamond_angle(hi[0], hi[1]) + PAD;
    // The interval may cross the seam at -y (4 == 0): unwrap both ends into [0, 4).
    let a0 = if a0 < 0.0 {
        a0 + 4.0
    } else if a0 >= 4.0 {
        a0 - 4.0
    } else {
        a0
    };
    let a1 = if a1 >= 4.0 {
        a1 - 4.0
    } else if a1 < 0.0 {
        a1 + 4.0
    } else {
        a1
    };
    let (b0, b1) = (bucket_of(a0), bucket_of(a1));
    let count = if b1 >= b0 {
        b1 - b0 + 1
    } else {
        BUCKETS - b0 + b1 + 1
    };
    (b0, count.min(BUCKETS))
}
