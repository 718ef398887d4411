//! The general representation of a world's prisms: parry3d cuboids in a `Compound`, whose
//! bounding-volume hierarchy answers ray casts and distance queries for any shape parry knows.
//!
//! The forests are upright prisms only, and for them the specialised kernels of
//! `grid.rs` and `sector.rs` are several times faster (BENCHMARKS.md, "parry3d BVH" rows), so
//! this path serves as the cross-check the tests compare against and as the fallback a caller
//! can pick with [`crate::Backend::Parry`].

use parry3d::math::{Pose, Vector};
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::{Compound, Cuboid, SharedShape};

use crate::prism::Prism;

/// The pose of a prism: its centre and its yaw about +z.
pub(crate) fn pose_of(p: &Prism) -> Pose {
    Pose::new(
        Vector::new(p.center[0], p.center[1], p.center[2]),
        Vector::new(0.0, 0.0, p.yaw),
    )
}

pub(crate) fn cuboid_of(p: &Prism) -> Cuboid {
    Cuboid::new(Vector::new(
        0.5 * p.size[0],
        0.5 * p.size[1],
        0.5 * p.size[2],
    ))
}

/// Static prisms as one parry3d compound (none when the world has no static prism).
#[derive(Clone)]
pub(crate) struct ParryPrisms {
    compound: Option<Compound>,
}

impl std::fmt::Debug for ParryPrisms {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParryPrisms")
            .field(
                "parts",
                &self.compound.as_ref().map_or(0, |c| c.shapes().len()),
            )
            .finish()
    }
}

impl ParryPrisms {
    /// No prism: every query answers its bound.
    pub fn empty() -> Self {
        Self { compound: None }
    }

    pub fn new(prisms: &[Prism]) -> Self {
        let compound = (!prisms.is_empty()).then(|| {
            Compound::new(
                prisms
                    .iter()
                    .map(|p| {
                        let h = cuboid_of(p).half_extents;
                        (pose_of(p), SharedShape::cuboid(h.x, h.y, h.z))
                    })
                    .collect(),
            )
        });
        Self { compound }
    }

    /// Entry time of the unit ray into the nearest static prism if below `t_best` (solid: 0
    /// from inside), else `t_best`.
    pub fn cast(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        let Some(c) = &self.compound else {
            return t_best;
        };
        let ray = Ray::new(Vector::new(o[0], o[1], o[2]), Vector::new(d[0], d[1], d[2]));
        c.cast_local_ray(&ray, t_best, true).unwrap_or(t_best)
    }

    /// Distance from `p` to the nearest static prism (0 inside) if below `best`, else `best`.
    pub fn distance(&self, p: [f32; 3], best: f32) -> f32 {
        let Some(c) = &self.compound else {
            return best;
        };
        c.distance_to_local_point(Vector::new(p[0], p[1], p[2]), true)
            .min(best)
    }
}

/// Ray cast against one prism with parry3d (used for moving obstacles on the parry path).
pub(crate) fn cast_one(p: &Prism, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
    let ray = Ray::new(Vector::new(o[0], o[1], o[2]), Vector::new(d[0], d[1], d[2]));
    cuboid_of(p)
        .cast_ray(&pose_of(p), &ray, t_best, true)
        .unwrap_or(t_best)
}

/// Distance from a point to one prism with parry3d.
pub(crate) fn distance_one(p: &Prism, q: [f32; 3]) -> f32 {
    cuboid_of(p).distance_to_point(&pose_of(p), Vector::new(q[0], q[1], q[2]), true)
}
