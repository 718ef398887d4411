//! A rectangular prism with a yaw: the one obstacle shape, and its exact ray and distance tests.

use crate::error::WorldError;

/// A box of full side lengths `size` (x, y, z in its own frame, metres) centred at `center`
/// (world frame, metres) and turned by `yaw` (radians, about +z, counter-clockwise seen from
/// above). Boxes are always upright: the worlds are forests of vertical prisms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prism {
    pub center: [f32; 3],
    pub size: [f32; 3],
    pub yaw: f32,
}

impl Prism {
    /// The (cx, cy, cz, sx, sy, sz, yaw) row of the Python layout.
    pub fn to_row(&self) -> [f32; 7] {
        let [cx, cy, cz] = self.center;
        let [sx, sy, sz] = self.size;
        [cx, cy, cz, sx, sy, sz, self.yaw]
    }

    /// Read a (cx, cy, cz, sx, sy, sz, yaw) row; `index` names the row in errors.
    pub fn from_row(row: [f32; 7], index: usize) -> Result<Self, WorldError> {
        let p = Self {
            center: [row[0], row[1], row[2]],
            size: [row[3], row[4], row[5]],
            yaw: row[6],
        };
        p.validate(index)?;
        Ok(p)
    }

    /// Finite centre and yaw, finite sides > 0.
    pub fn validate(&self, index: usize) -> Result<(), WorldError> {
        if !self.center.iter().chain([&self.yaw]).all(|v| v.is_finite()) {
            return Err(WorldError::BadBox {
                index,
                reason: format!(
                    "centre and yaw must be finite, got {:?} and {}",
                    self.center, self.yaw
                ),
            });
        }
        if !self.size.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(WorldError::BadBox {
                index,
                reason: format!("sides must be finite and > 0, got {:?}", self.size),
            });
        }
        Ok(())
    }

    /// Lowest and highest z of the box.
    pub fn z_span(&self) -> (f32, f32) {
        let h = 0.5 * self.size[2];
        (self.center[2] - h, self.center[2] + h)
    }

    /// The world-frame xy corners of the footprint, counter-clockwise.
    pub fn footprint_corners(&self) -> [[f32; 2]; 4] {
        let (s, c) = self.yaw.sin_cos();
        let (hx, hy) = (0.5 * self.size[0], 0.5 * self.size[1]);
        [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)].map(|(u, v)| {
            [
                self.center[0] + c * u - s * v,
                self.center[1] + s * u + c * v,
            ]
        })
    }

    /// Axis-aligned xy bounds of the footprint: (xmin, ymin, xmax, ymax).
    pub fn footprint_aabb(&self) -> [f32; 4] {
        let (s, c) = self.yaw.sin_cos();
        let (hx, hy) = (0.5 * self.size[0], 0.5 * self.size[1]);
        let ex = c.abs() * hx + s.abs() * hy;
        let ey = s.abs() * hx + c.abs() * hy;
        [
            self.center[0] - ex,
            self.center[1] - ey,
            self.center[0] + ex,
            self.center[1] + ey,
        ]
    }

    /// The prism moved by `offset` (metres).
    pub fn translated(&self, offset: [f32; 3]) -> Self {
        let mut p = *self;
        for (c, o) in p.center.iter_mut().zip(offset) {
            *c += o;
        }
        p
    }
}

/// A prism laid out for the kernels: centre, cos/sin of the yaw and half sides (32 bytes).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PrismKernel {
    pub cx: f32,
    pub cy: f32,
    pub cz: f32,
    pub cos: f32,
    pub sin: f32,
    pub hx: f32,
    pub hy: f32,
    pub hz: f32,
}

impl From<&Prism> for PrismKernel {
    fn from(p: &Prism) -> Self {
        let (sin, cos) = p.yaw.sin_cos();
        Self {
            cx: p.center[0],
            cy: p.center[1],
            cz: p.center[2],
            cos,
            sin,
            hx: 0.5 * p.size[0],
            hy: 0.5 * p.size[1],
            hz: 0.5 * p.size[2],
        }
    }
}

impl PrismKernel {
    /// A world point in the box frame (yaw removed, origin at the centre).
    #[inline(always)]
    pub fn local_point(&self, p: [f32; 3]) -> [f32; 3] {
        let (x, y) = (p[0] - self.cx, p[1] - self.cy);
        [
            self.cos * x + self.sin * y,
            -self.sin * x + self.cos * y,
            p[2] - self.cz,
        ]
    }

    /// A world direction in the box frame.
    #[inline(always)]
    pub fn dir_into_local(&self, d: [f32; 3]) -> [f32; 3] {
        [
            self.cos * d[0] + self.sin * d[1],
            -self.sin * d[0] + self.cos * d[1],
            d[2],
        ]
    }

    /// Entry time of the ray `origin + t dir`, t >= 0, with `local_origin` the origin in the
    /// box frame: 0 when it starts inside (solid boxes), +inf when it misses.
    #[inline(always)]
    pub fn hit_local_origin(&self, local_origin: [f32; 3], dir: [f32; 3]) -> f32 {
        let d = self.dir_into_local(dir);
        slab(local_origin, d, [self.hx, self.hy, self.hz])
    }

    /// Entry time of the ray, see [`Self::hit_local_origin`].
    #[inline(always)]
    pub fn hit(&self, origin: [f32; 3], dir: [f32; 3]) -> f32 {
        self.hit_local_origin(self.local_point(origin), dir)
    }

    /// [`Self::hit`] with the ray's 1/dz given: two divisions instead of three, and plain
    /// compare-selects (a NaN from an origin exactly on a slab plane with a parallel ray decides
    /// that grazing case either way).
    #[inline(always)]
    pub fn hit_upright(&self, origin: [f32; 3], dir: [f32; 3], inv_z: f32) -> f32 {
        let o = self.local_point(origin);
        let ix = 1.0 / (self.cos * dir[0] + self.sin * dir[1]);
        let iy = 1.0 / (self.cos * dir[1] - self.sin * dir[0]);
        let (x0, x1) = ((-self.hx - o[0]) * ix, (self.hx - o[0]) * ix);
        let (y0, y1) = ((-self.hy - o[1]) * iy, (self.hy - o[1]) * iy);
        let (z0, z1) = ((-self.hz - o[2]) * inv_z, (self.hz - o[2]) * inv_z);
        let t_near = fmax(fmax(fmin(x0, x1), fmin(y0, y1)), fmax(fmin(z0, z1), 0.0));
        let t_far = fmin(fmin(fmax(x0, x1), fmax(y0, y1)), fmax(z0, z1));
        if t_near <= t_far {
            t_near
        } else {
            f32::INFINITY
        }
    }

    /// Distance from a world point to the box, 0 inside.
    #[inline(always)]
    pub fn distance(&self, p: [f32; 3]) -> f32 {
        let l = self.local_point(p);
        let qx = (l[0].abs() - self.hx).max(0.0);
        let qy = (l[1].abs() - self.hy).max(0.0);
        let qz = (l[2].abs() - self.hz).max(0.0);
        (qx * qx + qy * qy + qz * qz).sqrt()
    }

    /// Horizontal distance from a world point to the footprint, 0 over it.
    #[inline(always)]
    pub fn footprint_distance(&self, p: [f32; 3]) -> f32 {
        let l = self.local_point(p);
        let qx = (l[0].abs() - self.hx).max(0.0);
        let qy = (l[1].abs() - self.hy).max(0.0);
        (qx * qx + qy * qy).sqrt()
    }
}

/// A prism with everything the per-scan index needs precomputed (no trigonometry per scan).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PrismGeometry {
    pub k: PrismKernel,
    /// World-frame xy corners of the footprint.
    pub corners: [[f32; 2]; 4],
}

impl From<&Prism> for PrismGeometry {
    fn from(p: &Prism) -> Self {
        Self {
            k: PrismKernel::from(p),
            corners: p.footprint_corners(),
        }
    }
}

/// The slab test of a ray against the box [-h, h] in its own frame: the entry time clamped
/// at 0, or +inf for a miss. A zero direction component gives +-inf slab times (IEEE); the
/// NaN of an origin exactly on a slab plane with a parallel direction is dropped by `min`/`max`,
/// which counts that slab as passed.
#[inline(always)]
pub(crate) fn slab(o: [f32; 3], d: [f32; 3], h: [f32; 3]) -> f32 {
    let mut t_near = 0.0f32;
    let mut t_far = f32::INFINITY;
    for k in 0..3 {
        let inv = 1.0 / d[k];
        let t0 = (-h[k] - o[k]) * inv;
        let t1 = (h[k] - o[k]) * inv;
        t_near = t_near.max(t0.min(t1));
        t_far = t_far.min(t0.max(t1));
    }
    if t_near <= t_far {
        t_near
    } else {
        f32::INFINITY
    }
}

/// min by one compare-select (the second operand when either is NaN).
#[inline(always)]
pub(crate) fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// max by one compare-select (the second operand when either is NaN).
#[inline(always)]
pub(crate) fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}
