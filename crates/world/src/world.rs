//! The world: static prisms, shapes and meshes, moving prisms on a clock, the ground z = 0,
//! and its queries.

use std::sync::Arc;

use asyncnav_core::chunked;

use crate::cylinders::CylinderIndex;
use crate::error::WorldError;
use crate::forest::{ForestParams, Trunk, forest};
use crate::grid::{BLOCK, UniformGrid};
use crate::movers::{FrameMover, Mover, MovingScene};
use crate::parry_backend::{self, ParryPrisms};
use crate::prism::{Prism, PrismGeometry, PrismKernel};
use crate::sector::{SectorIndex, diamond_angle};
use crate::shapes::{Mesh, Shape, ShapeScene};

/// Rays per parallel task: large enough that a task costs far more than its scheduling.
const RAYS_PER_TASK: usize = 1024;

/// The longest step (s) rapier takes when the clock advances: the control period.
pub const MAX_MOVER_STEP: f64 = 0.01;
/// Most mover physics steps one [`World::advance`] takes (about 17 us each: some 17 s), so
/// that a huge dt is refused rather than run for hours with the caller waiting.
const MAX_MOVER_STEPS_AT_ONCE: f64 = 1e6;

/// Which implementation answers a query. Both give the same answers up to float32 rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The specialised kernels: per-origin azimuth buckets for rays from one origin, the 2-D
    /// grid walk for rays from many, analytic ground.
    #[default]
    Kernel,
    /// parry3d's compound of cuboids and its BVH, analytic ground.
    Parry,
}

/// A prism moving at constant velocity: where it is at world time t is
/// `prism_at_zero` translated by `velocity * t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingObstacle {
    pub prism_at_zero: Prism,
    /// Metres per second, world frame.
    pub velocity: [f32; 3],
}

impl MovingObstacle {
    /// The prism at world time `t` (seconds).
    pub fn at(&self, t: f64) -> Prism {
        let v = self.velocity;
        self.prism_at_zero
            .translated([0, 1, 2].map(|k| (f64::from(v[k]) * t) as f32))
    }
}

/// Where rays start: one origin shared by all, or one per ray.
#[derive(Debug, Clone, Copy)]
pub enum Origins<'a> {
    Shared([f32; 3]),
    PerRay(&'a [[f32; 3]]),
}

/// Static prisms held in the ray kernels' grid, shapes and meshes in parry3d's BVHs, moving
/// prisms, the ground. A [`Backend::Parry`] query builds its own parry3d compound of the
/// static prisms. Cloning shares the shapes' BVHs.
#[derive(Debug, Clone)]
pub struct World {
    statics: Vec<Prism>,
    /// Every obstacle that is not an upright prism; empty for the forests.
    shapes: Arc<ShapeScene>,
    /// Obstacles that move as rapier bodies (None without any).
    movers: Option<Box<MovingScene>>,
    /// The static prisms with their trigonometry done, for the per-scan index.
    static_geometry: Vec<PrismGeometry>,
    moving: Vec<MovingObstacle>,
    time: f64,
    grid: UniformGrid,
}

/// Entry time of a unit ray into the ground half-space z <= 0: 0 from below it.
#[inline(always)]
fn ground_hit(o: [f32; 3], d: [f32; 3]) -> f32 {
    if o[2] <= 0.0 {
        0.0
    } else if d[2] < 0.0 {
        -o[2] / d[2]
    } else {
        f32::INFINITY
    }
}

fn check_finite3(what: &str, k: usize, v: [f32; 3]) -> Result<(), WorldError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(WorldError::BadQuery(format!(
            "{what} must be finite, {what}[{k}] is {v:?}"
        )))
    }
}

/// The unit vector along `d`, or `None` for a zero or non-finite one. Directions whose squared
/// norm over- or underflows float32 (components beyond about 1e19 or below 1e-19) are scaled
/// by their largest component first.
#[inline(always)]
fn normalized(d: [f32; 3]) -> Option<[f32; 3]> {
    let n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if n2.is_finite() && n2 >= f32::MIN_POSITIVE {
        let inv = 1.0 / n2.sqrt();
        return Some([d[0] * inv, d[1] * inv, d[2] * inv]);
    }
    let m = d[0].abs().max(d[1].abs()).max(d[2].abs());
    if !(m.is_finite() && m > 0.0 && d.iter().all(|v| v.is_finite())) {
        return None;
    }
    let s = [d[0] / m, d[1] / m, d[2] / m];
    let inv = 1.0 / (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    Some([s[0] * inv, s[1] * inv, s[2] * inv])
}

/// The error naming ray `k` for a direction that [`normalized`] refuses.
fn bad_direction(d: [f32; 3], k: usize) -> WorldError {
    WorldError::BadQuery(format!(
        "directions must be finite and non-zero, directions[{k}] is {d:?}"
    ))
}

/// Cast every ray of a chunk with `cast(k, unit direction)`; false if a direction is zero or
/// not finite (its slot is left as it was).
#[inline(always)]
fn cast_chunk(
    out: &mut [f32],
    dirs: &[[f32; 3]],
    mut cast: impl FnMut(usize, [f32; 3]) -> f32,
) -> bool {
    let mut valid = true;
    for (k, (r, d)) in out.iter_mut().zip(dirs).enumerate() {
        match normalized(*d) {
            Some(u) => *r = cast(k, u),
            None => valid = false,
        }
    }
    valid
}

/// Unit vectors of a block of at most [`BLOCK`] directions into `unit`, the same as
/// [`normalized`] gives; false if one is zero or not finite (its lane gets +x). The common
/// case (no squared norm out of float32's normal range) is straight-line code that vectorises.
#[inline(always)]
fn normalize_block(dirs: &[[f32; 3]], unit: &mut [[f32; 3]]) -> bool {
    let mut plain = true;
    for (u, d) in unit.iter_mut().zip(dirs) {
        let n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let inv = 1.0 / n2.sqrt();
        *u = [d[0] * inv, d[1] * inv, d[2] * inv];
        plain &= n2.is_finite() & (n2 >= f32::MIN_POSITIVE);
    }
    if plain {
        return true;
    }
    let mut valid = true;
    for (u, d) in unit.iter_mut().zip(dirs) {
        match normalized(*d) {
            Some(v) => *u = v,
            None => {
                *u = [1.0, 0.0, 0.0];
                valid = false;
            }
        }
    }
    valid
}

/// Rays of a chunk from the caster's origin, normalised a block at a time.
#[inline(always)]
fn cast_index_chunk(
    out: &mut [f32],
    dirs: &[[f32; 3]],
    caster: &impl FrameCast,
    max_range: f32,
) -> bool {
    let mut valid = true;
    let mut unit = [[0.0f32; 3]; BLOCK];
    for (out, ds) in out.chunks_mut(BLOCK).zip(dirs.chunks(BLOCK)) {
        let unit = &mut unit[..out.len()];
        valid &= normalize_block(ds, unit);
        for (r, d) in out.iter_mut().zip(unit.iter()) {
            *r = caster.cast(*d, max_range, 1.0);
        }
    }
    valid
}

/// Casts the unit rays of one LiDAR frame from one origin: the range of `d`, fired at
/// fraction `fired` in [0, 1] of the frame's span, to the first surface below `max_range` (no
/// farther than the range the caster was built for), ground included, else +inf.
pub trait FrameCast {
    fn cast(&self, d: [f32; 3], max_range: f32, fired: f32) -> f32;
}

impl FrameCast for SectorIndex {
    #[inline(always)]
    fn cast(&self, d: [f32; 3], max_range: f32, _fired: f32) -> f32 {
        SectorIndex::cast(self, d, max_range)
    }
}

/// The per-scan index of the prisms, the world's shapes and its movers over the frame, from
/// one origin.
pub struct ShapedCaster<'w> {
    index: SectorIndex,
    /// The upright cylinders among the shapes (None without any).
    cylinders: Option<CylinderIndex>,
    origin: [f32; 3],
    shapes: Option<&'w ShapeScene>,
    movers: Vec<FrameMover>,
    /// None for a frame with more movers than a mask has bits: every ray tests them all.
    bins: Option<MoverBins>,
}

impl std::fmt::Debug for ShapedCaster<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShapedCaster")
            .field("origin", &self.origin)
            .field("shapes", &self.shapes)
            .field("movers", &self.movers.len())
            .finish()
    }
}

impl FrameCast for ShapedCaster<'_> {
    #[inline(always)]
    fn cast(&self, d: [f32; 3], max_range: f32, fired: f32) -> f32 {
        let mut t = self.index.cast(d, max_range).min(max_range);
        if let Some(c) = &self.cylinders {
            t = c.cast(d, t);
        }
        if let Some(s) = self.shapes {
            t = s.cast_frame(self.origin, d, t);
        }
        match &self.bins {
            Some(bins) => {
                let mut ahead = bins.movers_ahead(d);
                while ahead != 0 {
                    let k = ahead.trailing_zeros() as usize;
                    ahead &= ahead - 1;
                    t = self.movers[k].cast(self.origin, d, fired, t);
                }
            }
            None => {
                for m in &self.movers {
                    t = m.cast(self.origin, d, fired, t);
                }
            }
        }
        if t < max_range { t } else { f32::INFINITY }
    }
}

/// Azimuth bins of a frame's movers: a bit per mover in every bin its bounding sphere covers
/// as seen from the origin, so that a ray tests only the movers ahead of it.
#[derive(Debug, Clone)]
struct MoverBins {
    masks: Box<[u64; MOVER_BINS]>,
    /// Every mover's bit.
    all: u64,
}

/// Bins over the diamond angle [0, 4): 1.4 deg each.
const MOVER_BINS: usize = 256;

impl MoverBins {
    /// The bins of at most 64 movers (None for more).
    fn new(movers: &[FrameMover]) -> Option<Self> {
        if movers.len() > 64 {
            return None;
        }
        let all = match movers.len() {
            64 => u64::MAX,
            n => (1u64 << n) - 1,
        };
        let mut masks = Box::new([0u64; MOVER_BINS]);
        let bin = |a: f32| ((a * (MOVER_BINS as f32 / 4.0)) as usize).min(MOVER_BINS - 1);
        for (k, m) in movers.iter().enumerate() {
            let (c, r) = m.bounds();
            let h = c[0].hypot(c[1]);
            if h <= r * 1.01 + 1e-3 {
                masks.iter_mut().for_each(|b| *b |= 1 << k);
                continue;
            }
            // The azimuths of the two tangents, widened by a bin for rounding.
            let half = (r / h).asin();
            let az = c[1].atan2(c[0]);
            let (lo, hi) = (az - half, az + half);
            let (b0, b1) = (
                bin(diamond_angle(lo.cos(), lo.sin())),
                bin(diamond_angle(hi.cos(), hi.sin())),
            );
            let count = (b1 + MOVER_BINS - b0) % MOVER_BINS + 1;
            for j in 0..count + 2 {
                masks[(b0 + MOVER_BINS - 1 + j) % MOVER_BINS] |= 1 << k;
            }
        }
        Some(Self { masks, all })
    }

    /// The movers whose bin the unit ray `d` falls in (all of them for a vertical ray).
    #[inline(always)]
    fn movers_ahead(&self, d: [f32; 3]) -> u64 {
        let a = diamond_angle(d[0], d[1]);
        if a.is_nan() {
            return self.all;
        }
        self.masks[((a * (MOVER_BINS as f32 / 4.0)) as usize).min(MOVER_BINS - 1)]
    }
}

/// The caster of one frame: the per-scan index alone for a world of prisms, with the shapes
/// and movers otherwise. A caller matches once and runs its loop on the variant's
/// [`FrameCast`], so a prism-only world's loop holds no test for shapes or movers.
#[derive(Debug)]
pub enum FrameCaster<'w> {
    Prisms(SectorIndex),
    Shaped(ShapedCaster<'w>),
}

fn check_range(max_range: f32) -> Result<(), WorldError> {
    if max_range.is_nan() || max_range < 0.0 {
        return Err(WorldError::BadQuery(format!(
            "max_range must be >= 0 (inf allowed), got {max_range}"
        )));
    }
    Ok(())
}

impl World {
    /// A world of static prisms (each validated, errors name the row) and the ground.
    pub fn from_prisms(prisms: Vec<Prism>) -> Result<Self, WorldError> {
        Self::new(prisms, Vec::new(), Vec::new())
    }

    /// A world of static prisms, shapes and meshes (each validated, errors name the first bad
    /// one) and the ground. The prisms go to the ray kernels, the rest to parry3d's BVHs.
    pub fn new(
        prisms: Vec<Prism>,
        shapes: Vec<Shape>,
        meshes: Vec<Mesh>,
    ) -> Result<Self, WorldError> {
        for (k, p) in prisms.iter().enumerate() {
            p.validate(k)?;
        }
        Ok(Self {
            grid: UniformGrid::new(&prisms),
            static_geometry: prisms.iter().map(PrismGeometry::from).collect(),
            statics: prisms,
            shapes: Arc::new(ShapeScene::new(shapes, meshes)?),
            movers: None,
            moving: Vec::new(),
            time: 0.0,
        })
    }

    /// This world with `movers` (each validated), placed at time 0 and stepped by rapier from
    /// there; replaces any movers it had. The world's clock must be at 0.
    pub fn with_movers(mut self, movers: Vec<Mover>) -> Result<Self, WorldError> {
        if self.time != 0.0 {
            return Err(WorldError::BadQuery(format!(
                "movers are placed at time 0; the world's clock is at {} s",
                self.time
            )));
        }
        self.movers = if movers.is_empty() {
            None
        } else {
            Some(Box::new(MovingScene::new(movers)?))
        };
        Ok(self)
    }

    /// A copy without the movers, at the same time.
    pub fn without_movers(&self) -> Self {
        Self {
            movers: None,
            ..self.clone()
        }
    }

    /// The movers and their rapier bodies (None without any).
    pub fn moving_scene(&self) -> Option<&MovingScene> {
        self.movers.as_deref()
    }

    /// The compound a query on `backend` reads, made once before its loop: a parry3d compound
    /// of the static prisms for [`Backend::Parry`], an empty one (never read) for the kernels.
    /// Built per query rather than held by the world: the simulator draws a world per episode
    /// and queries the kernels only, and holding the compound would be most of the cost of
    /// drawing one.
    fn parry_for(&self, backend: Backend) -> ParryPrisms {
        match backend {
            Backend::Parry => ParryPrisms::new(&self.statics),
            Backend::Kernel => ParryPrisms::empty(),
        }
    }

    /// The forest of `params` (see [`crate::forest()`]): prisms, or cylinders inscribed in
    /// their footprints when `params.trunk` says so.
    pub fn forest(params: &ForestParams) -> Result<Self, WorldError> {
        let prisms = forest(params)?;
        match params.trunk {
            Trunk::Prism => Self::from_prisms(prisms),
            Trunk::Cylinder => Self::new(
                Vec::new(),
                prisms.iter().map(Trunk::cylinder_in).collect(),
                Vec::new(),
            ),
        }
    }

    /// Add a prism that is `prism` at the current world time and moves at `velocity` (m/s).
    /// Returns its index among the moving obstacles.
    pub fn add_moving(&mut self, prism: Prism, velocity: [f32; 3]) -> Result<usize, WorldError> {
        prism.validate(self.moving.len())?;
        if !velocity.iter().all(|v| v.is_finite()) {
            return Err(WorldError::BadQuery(format!(
                "velocity must be finite, got {velocity:?}"
            )));
        }
        let back = [0, 1, 2].map(|k| (-f64::from(velocity[k]) * self.time) as f32);
        self.moving.push(MovingObstacle {
            prism_at_zero: prism.translated(back),
            velocity,
        });
        Ok(self.moving.len() - 1)
    }

    /// World time in seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Set the world time (seconds, finite); moving prisms follow. With movers the clock only
    /// runs forward ([`Self::advance`] to `t`).
    pub fn set_time(&mut self, t: f64) -> Result<(), WorldError> {
        if !t.is_finite() {
            return Err(WorldError::BadQuery(format!(
                "time must be finite, got {t}"
            )));
        }
        if self.movers.is_some() {
            return self.advance(t - self.time);
        }
        self.time = t;
        Ok(())
    }

    /// Advance the clock by `dt` seconds (finite; >= 0 with movers, which rapier steps at
    /// most [`MAX_MOVER_STEP`] s at a time).
    pub fn advance(&mut self, dt: f64) -> Result<(), WorldError> {
        if !dt.is_finite() {
            return Err(WorldError::BadQuery(format!("dt must be finite, got {dt}")));
        }
        if let Some(m) = &mut self.movers {
            if dt < 0.0 {
                return Err(WorldError::BadQuery(format!(
                    "the movers' physics runs forward only: dt must be >= 0, got {dt}"
                )));
            }
            // A clock summed from control steps overshoots one step by rounding: no extra step.
            let steps = (dt / MAX_MOVER_STEP - 1e-6).ceil().max(1.0);
            if steps > MAX_MOVER_STEPS_AT_ONCE {
                return Err(WorldError::BadQuery(format!(
                    "dt = {dt} s is {steps:.0} steps of the movers' physics; at most \
                     {MAX_MOVER_STEPS_AT_ONCE:.0} ({:.0} s) at once",
                    MAX_MOVER_STEPS_AT_ONCE * MAX_MOVER_STEP
                )));
            }
            let steps = steps as usize;
            for _ in 0..steps {
                m.step(dt / steps as f64)?;
            }
        }
        self.time += dt;
        Ok(())
    }

    /// Cells of the any-origin grid along x and y and the cell side (metres): diagnostics.
    pub fn grid_dims(&self) -> (usize, usize, f32) {
        self.grid.dims()
    }

    /// The static prisms.
    pub fn static_prisms(&self) -> &[Prism] {
        &self.statics
    }

    /// The shapes and meshes (everything that is neither an upright prism nor moving).
    pub fn shape_scene(&self) -> &ShapeScene {
        &self.shapes
    }

    /// The moving obstacles (their pose at time 0 and velocity).
    pub fn moving_obstacles(&self) -> &[MovingObstacle] {
        &self.moving
    }

    /// Every prism at the current time: the static ones, then the moving ones.
    pub fn prisms(&self) -> Vec<Prism> {
        let mut all = self.statics.clone();
        all.extend(self.moving.iter().map(|m| m.at(self.time)));
        all
    }

    /// The per-scan index of every prism as seen from `origin` at the current time.
    pub fn sector_index(&self, origin: [f32; 3], max_range: f32) -> SectorIndex {
        let moving: Vec<PrismGeometry> = self
            .moving
            .iter()
            .map(|m| PrismGeometry::from(&m.at(self.time)))
            .collect();
        SectorIndex::new(
            origin,
            self.static_geometry.iter().chain(&moving),
            max_range,
        )
    }

    /// The caster of a frame from `origin` whose rays fired over the `span` seconds that end
    /// now (see [`FrameCaster`]): the per-scan index, and the shapes and the movers (where
    /// each was when each ray fired) where the world has any.
    pub fn frame_caster(&self, origin: [f32; 3], max_range: f32, span: f64) -> FrameCaster<'_> {
        let index = self.sector_index(origin, max_range);
        let shapes = self.shapes_if_any();
        if shapes.is_none() && self.movers.is_none() {
            return FrameCaster::Prisms(index);
        }
        let movers = self
            .movers
            .as_ref()
            .map_or_else(Vec::new, |m| m.frame_movers(origin, span));
        let cylinders = shapes
            .map(ShapeScene::upright_cylinders)
            .filter(|c| !c.is_empty())
            .map(|c| CylinderIndex::new(origin, c, max_range));
        FrameCaster::Shaped(ShapedCaster {
            index,
            cylinders,
            origin,
            shapes,
            bins: MoverBins::new(&movers),
            movers,
        })
    }

    /// The shapes, or None for a world without any: the loops test this once, not per ray.
    fn shapes_if_any(&self) -> Option<&ShapeScene> {
        (!self.shapes.is_empty()).then_some(&*self.shapes)
    }

    /// Ranges of unit rays from the index's origin: the prism kernel alone. Serial, no
    /// checks: `dirs` must be unit and finite. `out[k]` is the distance to the first hit
    /// below `max_range`, ground included, else +inf.
    pub fn cast_unit_from_index(
        index: &SectorIndex,
        dirs: &[[f32; 3]],
        max_range: f32,
        out: &mut [f32],
    ) {
        for (d, r) in dirs.iter().zip(out.iter_mut()) {
            *r = index.cast(*d, max_range);
        }
    }

    /// One ray through parry3d's BVHs (`parry`, this world's compound of prisms, and the
    /// shapes) and the moving prisms (`backend="parry"`).
    #[inline(always)]
    fn cast_parry(
        &self,
        parry: &ParryPrisms,
        movp: &[Prism],
        o: [f32; 3],
        d: [f32; 3],
        max_range: f32,
    ) -> f32 {
        let mut best = parry.cast(o, d, ground_hit(o, d).min(max_range));
        if let Some(s) = self.shapes_if_any() {
            best = s.cast(o, d, best);
        }
        if let Some(m) = &self.movers {
            best = m.cast(o, d, best);
        }
        for m in movp {
            best = parry_backend::cast_one(m, o, d, best);
        }
        if best < max_range {
            best
        } else {
            f32::INFINITY
        }
    }

    /// Rays of many origins through the grid, a block of [`BLOCK`] at a time: the directions
    /// are normalised and the walks set up for the whole block (vectorised), then walked.
    /// False if a direction is zero or not finite.
    fn cast_grid_chunk(
        &self,
        out: &mut [f32],
        origins: &[[f32; 3]],
        dirs: &[[f32; 3]],
        moving: &[PrismKernel],
        max_range: f32,
    ) -> bool {
        let mut valid = true;
        let shapes = self.shapes_if_any();
        let mut unit = [[0.0f32; 3]; BLOCK];
        let mut inv = [[0.0f32; 3]; BLOCK];
        let mut best = [0.0f32; BLOCK];
        for ((out, os), ds) in out
            .chunks_mut(BLOCK)
            .zip(origins.chunks(BLOCK))
            .zip(dirs.chunks(BLOCK))
        {
            let n = out.len();
            valid &= normalize_block(ds, &mut unit[..n]);
            for k in 0..n {
                let (o, d) = (os[k], unit[k]);
                let iv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
                let ground = if o[2] <= 0.0 {
                    0.0
                } else if d[2] < 0.0 {
                    -o[2] * iv[2]
                } else {
                    f32::INFINITY
                };
                inv[k] = iv;
                best[k] = ground.min(max_range);
            }
            self.grid
                .cast_block(os, &unit[..n], &inv[..n], &mut best[..n]);
            if let Some(s) = shapes {
                for k in 0..n {
                    best[k] = s.cast(os[k], unit[k], best[k]);
                }
            }
            if let Some(m) = &self.movers {
                for k in 0..n {
                    best[k] = m.cast(os[k], unit[k], best[k]);
                }
            }
            for k in 0..n {
                let mut b = best[k];
                for m in moving {
                    b = b.min(m.hit(os[k], unit[k]));
                }
                out[k] = if b < max_range { b } else { f32::INFINITY };
            }
        }
        valid
    }

    /// Distance along each ray to the first surface (prism or ground) below `max_range`
    /// metres, +inf where none; 0 for a ray starting inside. `directions` need not be unit;
    /// a zero or non-finite one, a non-finite origin or a negative or NaN range is an error.
    /// `origins` is one origin or one per ray. Runs on the asyncnav worker pool.
    pub fn cast_rays(
        &self,
        origins: Origins<'_>,
        directions: &[[f32; 3]],
        max_range: f32,
        backend: Backend,
        out: &mut [f32],
    ) -> Result<(), WorldError> {
        check_range(max_range)?;
        if out.len() != directions.len() {
            return Err(WorldError::LengthMismatch {
                what: "the output",
                expected: directions.len(),
                got: out.len(),
            });
        }
        match origins {
            Origins::Shared(o) => check_finite3("origin", 0, o)?,
            Origins::PerRay(os) => {
                if os.len() != directions.len() {
                    return Err(WorldError::LengthMismatch {
                        what: "origins",
                        expected: directions.len(),
                        got: os.len(),
                    });
                }
            }
        }
        let movk: Vec<PrismKernel> = self
            .moving
            .iter()
            .map(|m| PrismKernel::from(&m.at(self.time)))
            .collect();
        let movp: Vec<Prism> = self.moving.iter().map(|m| m.at(self.time)).collect();
        let parry = &self.parry_for(backend);
        let index = match (origins, backend) {
            (Origins::Shared(o), Backend::Kernel) => Some(self.frame_caster(o, max_range, 0.0)),
            _ => None,
        };
        // Directions and per-ray origins are checked inside the parallel loop (a separate
        // pass would be serial work); on a bad one the first offender is found afterwards.
        let all_valid = chunked(
            out,
            RAYS_PER_TASK,
            directions,
            RAYS_PER_TASK,
            |task, out, dirs| {
                let first = task * RAYS_PER_TASK;
                match (&index, origins, backend) {
                    (Some(FrameCaster::Prisms(c)), _, _) => {
                        cast_index_chunk(out, dirs, c, max_range)
                    }
                    (Some(FrameCaster::Shaped(c)), _, _) => {
                        cast_index_chunk(out, dirs, c, max_range)
                    }
                    (None, Origins::Shared(o), _) => cast_chunk(out, dirs, |_, d| {
                        self.cast_parry(parry, &movp, o, d, max_range)
                    }),
                    (None, Origins::PerRay(os), backend) => {
                        let os = &os[first..first + dirs.len()];
                        let finite = os.iter().all(|o| o.iter().all(|v| v.is_finite()));
                        finite
                            && match backend {
                                Backend::Kernel => {
                                    self.cast_grid_chunk(out, os, dirs, &movk, max_range)
                                }
                                Backend::Parry => cast_chunk(out, dirs, |k, d| {
                                    self.cast_parry(parry, &movp, os[k], d, max_range)
                                }),
                            }
                    }
                }
            },
        );
        if !all_valid {
            if let Origins::PerRay(os) = origins {
                for (k, o) in os.iter().enumerate() {
                    check_finite3("origins", k, *o)?;
                }
            }
            if let Some(k) = directions.iter().position(|d| normalized(*d).is_none()) {
                return Err(bad_direction(directions[k], k));
            }
        }
        Ok(())
    }

    /// Distance from each point to the nearest surface, the ground z = 0 included; 0 inside a
    /// prism or primitive shape or below the ground (a mesh is a surface: no inside).
    pub fn distance(
        &self,
        points: &[[f32; 3]],
        backend: Backend,
        out: &mut [f32],
    ) -> Result<(), WorldError> {
        self.distance_to(points, backend, true, out)
    }

    /// [`Self::distance`], the ground counted only if `ground` (else +inf where nothing else
    /// is): a planner in the plane of its route asks for the obstacles alone.
    pub fn distance_to(
        &self,
        points: &[[f32; 3]],
        backend: Backend,
        ground: bool,
        out: &mut [f32],
    ) -> Result<(), WorldError> {
        if out.len() != points.len() {
            return Err(WorldError::LengthMismatch {
                what: "the output",
                expected: points.len(),
                got: out.len(),
            });
        }
        for (k, p) in points.iter().enumerate() {
            check_finite3("points", k, *p)?;
        }
        let movp: Vec<Prism> = self.moving.iter().map(|m| m.at(self.time)).collect();
        let movk: Vec<PrismKernel> = movp.iter().map(PrismKernel::from).collect();
        let parry = &self.parry_for(backend);
        let shapes = self.shapes_if_any();
        chunked(out, RAYS_PER_TASK, points, RAYS_PER_TASK, |_, out, pts| {
            for (r, p) in out.iter_mut().zip(pts) {
                let floor = if ground { p[2].max(0.0) } else { f32::INFINITY };
                let mut best = shapes.map_or(floor, |s| s.distance(*p, floor));
                if let Some(m) = &self.movers {
                    best = m.distance(*p, best);
                }
                match backend {
                    Backend::Kernel => {
                        best = self.grid.distance(*p, best);
                        for m in &movk {
                            best = best.min(m.distance(*p));
                        }
                    }
                    Backend::Parry => {
                        best = parry.distance(*p, best);
                        for m in &movp {
                            best = best.min(parry_backend::distance_one(m, *p));
                        }
                    }
                }
                *r = best;
            }
            true
        });
        Ok(())
    }

    /// Whether a sphere of `radius` metres (finite, >= 0) at each point touches a surface:
    /// distance <= radius, the ground included.
    pub fn collides(
        &self,
        points: &[[f32; 3]],
        radius: f32,
        out: &mut [bool],
    ) -> Result<(), WorldError> {
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(WorldError::BadQuery(format!(
                "radius must be finite and >= 0, got {radius}"
            )));
        }
        if out.len() != points.len() {
            return Err(WorldError::LengthMismatch {
                what: "the output",
                expected: points.len(),
                got: out.len(),
            });
        }
        let mut dist = vec![0.0f32; points.len()];
        self.distance(points, Backend::Kernel, &mut dist)?;
        for (c, d) in out.iter_mut().zip(&dist) {
            *c = *d <= radius;
        }
        Ok(())
    }
}
