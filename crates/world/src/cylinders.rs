//! Upright cylinders (the trunks of `Trunk::Cylinder` forests, any cylinder whose axis is
//! vertical) in a LiDAR frame's per-scan index: binned by the azimuth interval they cover from
//! the frame's origin and sorted by horizontal distance, as the prisms are (`sector.rs`), and
//! tested with the analytic ray-cylinder intersection. parry3d's cylinder cast, a GJK
//! iteration through the compound's BVH, cast a cylinder forest's frames 25x slower than the
//! prism kernels.

use crate::sector::{BUCKETS, INSIDE, bucket_of, bucketed, diamond_angle, interval_buckets};
use crate::shapes::{Shape, ShapeKind};

/// A solid cylinder with a vertical axis: centre (m), radius (m), half height (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct UprightCylinder {
    pub center: [f32; 3],
    pub radius: f32,
    pub half_height: f32,
}

impl UprightCylinder {
    /// The shape as an upright cylinder: a cylinder turned about z only (its rotation's x and
    /// y parts are 0), which leaves its axis vertical.
    pub(crate) fn of(shape: &Shape) -> Option<Self> {
        match shape.kind {
            ShapeKind::Cylinder { radius, height }
                if shape.rotation[1] == 0.0 && shape.rotation[2] == 0.0 =>
            {
                Some(Self {
                    center: shape.center,
                    radius,
                    half_height: 0.5 * height,
                })
            }
            _ => None,
        }
    }
}

/// A cylinder seen from the scan origin.
#[derive(Debug, Clone, Copy)]
struct Entry {
    /// Centre minus origin, horizontal (m).
    rel: [f32; 2],
    /// |rel|^2 - r^2: <= 0 when the origin lies within the circle.
    c: f32,
    /// Bottom and top minus the origin's z (m).
    z: [f32; 2],
    /// Squared horizontal distance from the origin to the circle.
    near_sq: f32,
}

/// The upright cylinders around one origin, bucketed by azimuth, nearest first per bucket.
#[derive(Debug, Clone)]
pub(crate) struct CylinderIndex {
    offsets: Vec<u32>,
    entries: Vec<Entry>,
}

impl CylinderIndex {
    /// Index `cylinders` as seen from `origin` for rays up to `max_range` metres.
    pub(crate) fn new(origin: [f32; 3], cylinders: &[UprightCylinder], max_range: f32) -> Self {
        let mut kept = Vec::with_capacity(cylinders.len());
        for cyl in cylinders {
            let rel = [cyl.center[0] - origin[0], cyl.center[1] - origin[1]];
            let dist = (rel[0] * rel[0] + rel[1] * rel[1]).sqrt();
            let near = (dist - cyl.radius).max(0.0);
            if near > max_range {
                continue;
            }
            let (first, count) = if near <= INSIDE {
                (0, BUCKETS)
            } else {
                // The bounding square's corners: its azimuth interval holds the circle's.
                let [cx, cy, _] = cyl.center;
                let r = cyl.radius;
                let corners = [
                    [cx - r, cy - r],
                    [cx + r, cy - r],
                    [cx + r, cy + r],
                    [cx - r, cy + r],
                ];
                interval_buckets(origin, &corners)
            };
            let dz = cyl.center[2] - origin[2];
            let entry = Entry {
                rel,
                c: rel[0] * rel[0] + rel[1] * rel[1] - cyl.radius * cyl.radius,
                z: [dz - cyl.half_height, dz + cyl.half_height],
                near_sq: near * near,
            };
            kept.push((entry, first, count));
        }
        let (offsets, entries) = bucketed(kept, |e| e.near_sq);
        Self { offsets, entries }
    }

    /// `best` lowered to the entry time of the unit ray along `d` into the nearest cylinder
    /// (0 from inside one).
    #[inline]
    pub(crate) fn cast(&self, d: [f32; 3], best: f32) -> f32 {
        let horizontal_sq = d[0] * d[0] + d[1] * d[1];
        let b = bucket_of(diamond_angle(d[0], d[1]));
        let list = &self.entries[self.offsets[b] as usize..self.offsets[b + 1] as usize];
        let mut best = best;
        let mut reach_sq = best * best * horizontal_sq;
        for e in list {
            if e.near_sq > reach_sq {
                break;
            }
            let t = hit(e, d, horizontal_sq);
            if t < best {
                best = t;
                reach_sq = best * best * horizontal_sq;
            }
        }
        best
    }
}

/// Entry time of the unit ray from the origin along `d` into the cylinder, +inf for a miss;
/// `a` = dx^2 + dy^2. The side solves a t^2 - 2 s t + c = 0 with s the centre's projection on
/// the ray's horizontal part; a cap is crossed where its plane lies between the side's entry
/// and exit.
#[inline(always)]
fn hit(e: &Entry, d: [f32; 3], a: f32) -> f32 {
    let [z0, z1] = e.z;
    let s = e.rel[0] * d[0] + e.rel[1] * d[1];
    let (t_in, t_out) = if e.c <= 0.0 {
        // The origin lies within the circle: inside, or under or over the cylinder.
        if z0 <= 0.0 && 0.0 <= z1 {
            return 0.0;
        }
        let out = if a > 0.0 {
            (s + (s * s - a * e.c).sqrt()) / a
        } else {
            f32::INFINITY
        };
        (0.0, out)
    } else {
        let disc = s * s - a * e.c;
        if s <= 0.0 || disc < 0.0 {
            return f32::INFINITY;
        }
        let root = disc.sqrt();
        let t_in = (s - root) / a;
        let z = t_in * d[2];
        if z0 <= z && z <= z1 {
            return t_in;
        }
        (t_in, (s + root) / a)
    };
    // Through a cap: the bottom one from below, the top one from above.
    let plane = if d[2] > 0.0 { z0 } else { z1 };
    let t = plane / d[2];
    if t >= t_in && t <= t_out && t >= 0.0 {
        t
    } else {
        f32::INFINITY
    }
}
