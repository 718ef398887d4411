//! The per-scan acceleration structure of a LiDAR frame: every ray starts at one origin, so
//! the prisms are binned once by the azimuth interval they cover as seen from it and sorted by
//! their horizontal distance. A ray then tests only the prisms of its azimuth bucket, nearest
//! first, and stops as soon as the next one lies farther away horizontally than its best hit.
//!
//! Azimuth is measured with the "diamond angle" `p(x, y)` in [0, 4), a monotone function of the
//! true angle that needs one division instead of an atan2: a footprint's interval is the
//! diamond angles of its two extreme corners, which is exact because the map is monotone.
//! Building costs O(prisms x buckets covered), microseconds for the forests, and is
//! counted in every figure of BENCHMARKS.md.

use crate::prism::{Prism, PrismKernel};

/// Buckets over the diamond angle [0, 4). 1024 keeps a bucket near 0.35 deg on average, below
/// the angle a 0.4 m prism subtends at 40 m, so most buckets hold only the prisms truly ahead.
const BUCKETS: usize = 1024;
/// Widening of every footprint interval, in diamond-angle units (about 3e-4 rad), to absorb
/// float32 rounding of the angles of corners and rays.
const PAD: f32 = 2e-4;
/// A footprint closer than this to the origin horizontally (metres) goes into every bucket.
const INSIDE: f32 = 1e-4;

/// A prism seen from the scan origin: the origin in its frame is precomputed.
#[derive(Debug, Clone, Copy)]
struct Entry {
    local_origin: [f32; 3],
    cos: f32,
    sin: f32,
    half: [f32; 3],
    /// Horizontal distance from the origin to the footprint (metres).
    near: f32,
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

/// The diamond angle of (x, y) in [0, 4): 0 along +x, 1 along +y, 2 along -x, 3 along -y.
#[inline(always)]
pub(crate) fn diamond_angle(x: f32, y: f32) -> f32 {
    let s = x.abs() + y.abs();
    if s == 0.0 {
        return 0.0;
    }
    let a = if y >= 0.0 {
        if x >= 0.0 { y / s } else { 1.0 - x / s }
    } else if x < 0.0 {
        2.0 - y / s
    } else {
        3.0 + x / s
    };
    if a >= 4.0 { 0.0 } else { a }
}

#[inline(always)]
fn bucket_of(a: f32) -> usize {
    ((a * (BUCKETS as f32 / 4.0)) as usize).min(BUCKETS - 1)
}

impl SectorIndex {
    /// Index `prisms` as seen from `origin` for rays up to `max_range` metres.
    pub fn new<'a>(
        origin: [f32; 3],
        prisms: impl IntoIterator<Item = &'a Prism>,
        max_range: f32,
    ) -> Self {
        // (entry, first bucket, bucket count) of every prism within range.
        let mut kept: Vec<(Entry, usize, usize)> = Vec::new();
        let (mut z_min, mut z_max) = (f32::INFINITY, f32::NEG_INFINITY);
        for p in prisms {
            let k = PrismKernel::from(p);
            let near = k.footprint_distance(origin);
            if near > max_range {
                continue;
            }
            let (lo, hi) = p.z_span();
            z_min = z_min.min(lo);
            z_max = z_max.max(hi);
            let (first, count) = if near <= INSIDE {
                (0, BUCKETS)
            } else {
                interval_buckets(origin, p)
            };
            let entry = Entry {
                local_origin: k.to_local(origin),
                cos: k.cos,
                sin: k.sin,
                half: [k.hx, k.hy, k.hz],
                near,
            };
            kept.push((entry, first, count));
        }
        kept.sort_by(|a, b| a.0.near.total_cmp(&b.0.near));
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
        Self {
            origin,
            offsets,
            entries,
            z_min,
            z_max,
        }
    }

    /// The origin the index was built for.
    pub fn origin(&self) -> [f32; 3] {
        self.origin
    }

    /// Entry time of the unit ray from the origin along `d` into the nearest prism, if below
    /// `t_best`, else `t_best`.
    #[inline]
    pub fn cast(&self, d: [f32; 3], t_best: f32) -> f32 {
        let o = self.origin;
        // Time at which the ray leaves the prisms' z span: no hit after it.
        let t_z = if d[2] > 0.0 {
            (self.z_max - o[2]) / d[2]
        } else if d[2] < 0.0 {
            (self.z_min - o[2]) / d[2]
        } else if o[2] >= self.z_min && o[2] <= self.z_max {
            f32::INFINITY
        } else {
            return t_best;
        };
        if t_z < 0.0 {
            return t_best;
        }
        let horizontal = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let b = bucket_of(diamond_angle(d[0], d[1]));
        let list = &self.entries[self.offsets[b] as usize..self.offsets[b + 1] as usize];
        let mut best = t_best;
        let mut reach = best.min(t_z) * horizontal;
        for e in list {
            if e.near > reach {
                break;
            }
            let ld = [
                e.cos * d[0] + e.sin * d[1],
                -e.sin * d[0] + e.cos * d[1],
                d[2],
            ];
            let t = crate::prism::slab(e.local_origin, ld, e.half);
            if t < best {
                best = t;
                reach = best.min(t_z) * horizontal;
            }
        }
        best
    }
}

/// First bucket and number of buckets of the azimuth interval the footprint covers from
/// `origin` (which lies outside it).
fn interval_buckets(origin: [f32; 3], p: &Prism) -> (usize, usize) {
    let centre = [
        f64::from(p.center[0] - origin[0]),
        f64::from(p.center[1] - origin[1]),
    ];
    let ac = centre[1].atan2(centre[0]);
    // The corners with the least and the greatest angle relative to the centre's direction.
    let (mut lo, mut hi) = (
        (f64::INFINITY, [0.0f32; 2]),
        (f64::NEG_INFINITY, [0.0f32; 2]),
    );
    for c in p.footprint_corners() {
        let v = [c[0] - origin[0], c[1] - origin[1]];
        let mut rel = f64::from(v[1]).atan2(f64::from(v[0])) - ac;
        if rel > std::f64::consts::PI {
            rel -= 2.0 * std::f64::consts::PI;
        } else if rel < -std::f64::consts::PI {
            rel += 2.0 * std::f64::consts::PI;
        }
        if rel < lo.0 {
            lo = (rel, v);
        }
        if rel > hi.0 {
            hi = (rel, v);
        }
    }
    let a0 = diamond_angle(lo.1[0], lo.1[1]) - PAD;
    let a1 = diamond_angle(hi.1[0], hi.1[1]) + PAD;
    let a0 = if a0 < 0.0 { a0 + 4.0 } else { a0 };
    let a1 = if a1 >= 4.0 { a1 - 4.0 } else { a1 };
    let (b0, b1) = (bucket_of(a0), bucket_of(a1));
    let count = if b1 >= b0 {
        b1 - b0 + 1
    } else {
        BUCKETS - b0 + b1 + 1
    };
    (b0, count.min(BUCKETS))
}
