//! The simulated sensor: a pattern, its timing, range limits, noise and mount, and the scans.

use std::sync::OnceLock;

use asyncnav_core::chunked;
use asyncnav_pillar::{PillarGrid, RayPillarizer};
use asyncnav_world::{FrameCast, FrameCaster, World};

use crate::error::LidarError;
use crate::noise::{NoiseModel, frame_key};
use crate::pattern::{Pattern, pattern_frames};
use crate::rotation::{Mat3, Mount, Pose, apply, compose, quat_to_matrix};

/// Rays per parallel task of a single scan.
const RAYS_PER_TASK: usize = 4096;

/// Everything that defines a sensor. Lengths in metres, rates in Hz.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarConfig {
    pub pattern: Pattern,
    /// Frames per second; frame j covers [j / rate_hz, (j + 1) / rate_hz).
    pub rate_hz: f64,
    /// Points per second of the Mid-360-like pattern (ignored by the grid pattern).
    pub points_per_second: f64,
    /// Returns closer than this are lost (the blind zone).
    pub min_range: f32,
    /// Rays are cast this far; nothing farther returns.
    pub max_range: f32,
    pub noise: NoiseModel,
    /// Pose of the sensor on the body (body-from-sensor).
    pub mount: Mount,
    /// Seed of the noise: draws derive from (seed, env index, frame, ray).
    pub seed: u64,
    /// The grid of the fused scan -> pseudo-image path (sensor frame).
    pub image_grid: PillarGrid,
}

impl Default for LidarConfig {
    /// The Livox Mid-360-like sensor (10 Hz, 200,000 points/s, 0.1-40 m), noiseless, at the
    /// body origin, with the paper's image grid.
    fn default() -> Self {
        Self {
            pattern: Pattern::Mid360,
            rate_hz: 10.0,
            points_per_second: 200_000.0,
            min_range: 0.1,
            max_range: 40.0,
            noise: NoiseModel {
                range_std: 0.0,
                dropout: 0.0,
            },
            mount: Mount::default(),
            seed: 0,
            image_grid: PillarGrid::default(),
        }
    }
}

/// One frame's rays that land in the image grid, with the pillarizer bound to the frame.
#[derive(Debug)]
struct ImageFrame {
    pillarizer: RayPillarizer,
    /// Indices (into the frame) and sensor-frame directions of the rays in view.
    ids: Vec<u32>,
    dirs: Vec<[f32; 3]>,
}

/// A simulated LiDAR. Immutable once built; scans take `&self` and may run in parallel.
#[derive(Debug)]
pub struct Lidar {
    config: LidarConfig,
    mount_rotation: Mat3,
    rays_per_frame: usize,
    /// Sensor-frame unit directions of each frame of the pattern's cycle.
    frames: Vec<Vec<[f32; 3]>>,
    images: Vec<OnceLock<Result<ImageFrame, LidarError>>>,
}

/// The pose of the sensor in the world for a body pose: (origin, world-from-sensor rotation).
struct SensorPose {
    origin: [f32; 3],
    rotation: Mat3,
}

/// The rays one cast call takes: sensor-frame directions with their noise ids (`ids`, or
/// `first_id` onwards) and the frame's noise `key`, cast from `sp` to `limit` m.
struct FrameRays<'a> {
    sp: &'a SensorPose,
    key: u64,
    dirs: &'a [[f32; 3]],
    ids: Option<&'a [u32]>,
    first_id: usize,
    limit: f32,
}

impl Lidar {
    /// Validate `config` and compute the pattern's frames.
    pub fn new(config: LidarConfig) -> Result<Self, LidarError> {
        let bad = |m: String| Err(LidarError::BadConfig(m));
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0) {
            return bad(format!(
                "rate_hz must be finite and > 0, got {}",
                config.rate_hz
            ));
        }
        if !(config.points_per_second.is_finite() && config.points_per_second > 0.0) {
            return bad(format!(
                "points_per_second must be finite and > 0, got {}",
                config.points_per_second
            ));
        }
        let (lo, hi) = (config.min_range, config.max_range);
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi) {
            return bad(format!(
                "ranges must satisfy 0 <= min_range < max_range, finite; got {lo} and {hi}"
            ));
        }
        let n = config.noise;
        if !(n.range_std.is_finite() && n.range_std >= 0.0) {
            return bad(format!(
                "range_noise_std must be finite and >= 0, got {}",
                n.range_std
            ));
        }
        if !(0.0..=1.0).contains(&n.dropout) {
            return bad(format!("dropout must lie in [0, 1], got {}", n.dropout));
        }
        if !config.mount.translation.iter().all(|v| v.is_finite()) {
            return bad(format!(
                "the mount translation must be finite, got {:?}",
                config.mount.translation
            ));
        }
        let mount_rotation = quat_to_matrix(config.mount.rotation, "the mount rotation")
            .map_err(|e| LidarError::BadConfig(e.to_string()))?;
        let per_frame = (config.points_per_second / config.rate_hz).round();
        let frames = pattern_frames(&config.pattern, per_frame.min(1e9) as usize)?;
        let rays_per_frame = frames[0].len();
        let images = frames.iter().map(|_| OnceLock::new()).collect();
        Ok(Self {
            config,
            mount_rotation,
            rays_per_frame,
            frames,
            images,
        })
    }

    pub fn config(&self) -> &LidarConfig {
        &self.config
    }

    /// Rays cast per frame (every frame of a pattern has the same count).
    pub fn rays_per_frame(&self) -> usize {
        self.rays_per_frame
    }

    /// Frames before the pattern repeats (1 for the grid).
    pub fn cycle_frames(&self) -> usize {
        self.frames.len()
    }

    /// Index of the frame that time `t` (seconds, finite) falls in.
    pub fn frame_index(&self, t: f64) -> Result<i64, LidarError> {
        if !t.is_finite() {
            return Err(LidarError::BadScan(format!("t must be finite, got {t}")));
        }
        let j = (t * self.config.rate_hz + 1e-9).floor();
        if j.abs() > 9.0e15 {
            return Err(LidarError::BadScan(format!(
                "t = {t:e} s is too far from 0"
            )));
        }
        Ok(j as i64)
    }

    fn slot(&self, frame: i64) -> usize {
        frame.rem_euclid(self.frames.len() as i64) as usize
    }

    /// Seconds a frame's rays take to fire (1 / rate_hz): a frame cast at time t holds rays
    /// fired over [t - frame_period, t], ray k of n at fraction (k + 0.5) / n of it, and sees
    /// each moving obstacle where it was then.
    pub fn frame_period(&self) -> f64 {
        1.0 / self.config.rate_hz
    }

    /// Sensor-frame unit directions of the frame at time `t`.
    pub fn directions(&self, t: f64) -> Result<&[[f32; 3]], LidarError> {
        Ok(&self.frames[self.slot(self.frame_index(t)?)])
    }

    /// Body-frame unit directions of the frame at time `t` (the mount rotation applied).
    pub fn body_directions(&self, t: f64) -> Result<Vec<[f32; 3]>, LidarError> {
        Ok(self
            .directions(t)?
            .iter()
            .map(|d| apply(&self.mount_rotation, *d))
            .collect())
    }

    fn sensor_pose(&self, pose: &Pose) -> Result<SensorPose, LidarError> {
        let r = pose.rotation()?;
        let t = apply(&r, self.config.mount.translation);
        Ok(SensorPose {
            origin: [0, 1, 2].map(|k| pose.position[k] + t[k]),
            rotation: compose(&r, &self.mount_rotation),
        })
    }

    /// Cast `dirs` (sensor frame; `ids` their indices in the frame, for the noise) from `sp`.
    #[allow(clippy::too_many_arguments)]
    fn cast(
        &self,
        world: &World,
        sp: &SensorPose,
        key: u64,
        dirs: &[[f32; 3]],
        ids: Option<&[u32]>,
        first_id: usize,
        limit: f32,
        out: &mut [f32],
    ) {
        let rays = FrameRays {
            sp,
            key,
            dirs,
            ids,
            first_id,
            limit,
        };
        match world.frame_caster(sp.origin, limit, self.frame_period()) {
            FrameCaster::Prisms(c) => self.cast_with(&c, &rays, out),
            FrameCaster::Shaped(c) => self.cast_with(&c, &rays, out),
        }
    }

    /// [`Self::cast`]'s loop on one kind of caster.
    #[inline(always)]
    fn cast_with(&self, caster: &impl FrameCast, rays: &FrameRays<'_>, out: &mut [f32]) {
        let noise = self.config.noise;
        let (lo, hi) = (self.config.min_range, self.config.max_range);
        let per_ray = 1.0 / self.rays_per_frame as f32;
        for (k, (d, r)) in rays.dirs.iter().zip(out.iter_mut()).enumerate() {
            let id = rays.ids.map_or(rays.first_id + k, |ids| ids[k] as usize);
            let fired = (id as f32 + 0.5) * per_ray;
            let mut range = caster.cast(apply(&rays.sp.rotation, *d), rays.limit, fired);
            if range.is_finite() {
                if !noise.is_off() {
                    range = noise.apply(rays.key, id as u64, range);
                }
                if !(range >= lo && range <= hi) {
                    range = f32::INFINITY;
                }
            }
            *r = range;
        }
    }

    /// Ranges (metres) along the frame's directions at time `t` from the sensor on a body at
    /// `pose` in `world`: +inf where there is no return. `out` has `rays_per_frame()` slots;
    /// `env` selects the noise stream. Parallel over rays on the asyncnav pool.
    pub fn scan_ranges_into(
        &self,
        world: &World,
        pose: &Pose,
        t: f64,
        env: u64,
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        self.check_out("the ranges", out.len(), self.rays_per_frame)?;
        let sp = self.sensor_pose(pose)?;
        let frame = self.frame_index(t)?;
        let dirs = &self.frames[self.slot(frame)];
        let key = frame_key(self.config.seed, env, frame);
        chunked(
            out,
            RAYS_PER_TASK,
            dirs,
            RAYS_PER_TASK,
            |task, out, dirs| {
                let first = task * RAYS_PER_TASK;
                self.cast(
                    world,
                    &sp,
                    key,
                    dirs,
                    None,
                    first,
                    self.config.max_range,
                    out,
                );
                true
            },
        );
        Ok(())
    }

    /// The returns of one scan as points in the body frame (metres), rays without a return
    /// left out, in ray order.
    pub fn scan_points(
        &self,
        world: &World,
        pose: &Pose,
        t: f64,
        env: u64,
    ) -> Result<Vec<[f32; 3]>, LidarError> {
        let mut ranges = vec![0.0f32; self.rays_per_frame];
        self.scan_ranges_into(world, pose, t, env, &mut ranges)?;
        let dirs = self.directions(t)?;
        Ok(ranges
            .iter()
            .zip(dirs)
            .filter(|(r, _)| r.is_finite())
            .map(|(r, d)| self.to_body(*r, d))
            .collect())
    }

    #[inline]
    fn to_body(&self, r: f32, d: &[f32; 3]) -> [f32; 3] {
        let v = apply(&self.mount_rotation, d.map(|x| x * r));
        [0, 1, 2].map(|k| v[k] + self.config.mount.translation[k])
    }

    fn check_out(&self, what: &'static str, got: usize, expected: usize) -> Result<(), LidarError> {
        if got == expected {
            Ok(())
        } else {
            Err(LidarError::LengthMismatch {
                what,
                expected,
                got,
            })
        }
    }

    fn check_batch(worlds: &[&World], poses: &[Pose], times: &[f64]) -> Result<(), LidarError> {
        let e = poses.len();
        if worlds.len() != 1 && worlds.len() != e {
            return Err(LidarError::BadScan(format!(
                "worlds must be one world or one per env ({e}), got {}",
                worlds.len()
            )));
        }
        if times.len() != 1 && times.len() != e {
            return Err(LidarError::BadScan(format!(
                "t must be one time or one per env ({e}), got {}",
                times.len()
            )));
        }
        Ok(())
    }

    /// Sensor poses of a batch's bodies and the pattern frames of its times, checked.
    fn batch_poses_frames(
        &self,
        poses: &[Pose],
        times: &[f64],
    ) -> Result<(Vec<SensorPose>, Vec<i64>), LidarError> {
        let sps = poses
            .iter()
            .map(|p| self.sensor_pose(p))
            .collect::<Result<_, _>>()?;
        let frames = times
            .iter()
            .map(|&t| self.frame_index(t))
            .collect::<Result<_, _>>()?;
        Ok((sps, frames))
    }

    /// [`Self::scan_ranges_into`] for E envs in parallel: `worlds` and `times` hold one entry
    /// or one per env, env e uses noise stream e, `out` is (E, rays_per_frame) row-major.
    pub fn scan_ranges_batch(
        &self,
        worlds: &[&World],
        poses: &[Pose],
        times: &[f64],
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        Self::check_batch(worlds, poses, times)?;
        let r = self.rays_per_frame;
        self.check_out("the batch ranges", out.len(), poses.len() * r)?;
        let (sps, frames) = self.batch_poses_frames(poses, times)?;
        if r == 0 {
            return Ok(());
        }
        chunked(out, r, &sps, 1, |e, out, sp| {
            let world = *one_or_per_env(worlds, e);
            let frame = *one_or_per_env(&frames, e);
            let key = frame_key(self.config.seed, e as u64, frame);
            let dirs = &self.frames[self.slot(frame)];
            self.cast(
                world,
                &sp[0],
                key,
                dirs,
                None,
                0,
                self.config.max_range,
                out,
            );
            true
        });
        Ok(())
    }

    /// Points of a batch scan in the body frame, (E, rays_per_frame, 3) row-major, NaN rows
    /// for rays without a return (fixed shape, unlike a single scan's).
    pub fn scan_points_batch(
        &self,
        worlds: &[&World],
        poses: &[Pose],
        times: &[f64],
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        Self::check_batch(worlds, poses, times)?;
        let r = self.rays_per_frame;
        self.check_out("the batch points", out.len(), poses.len() * r * 3)?;
        let mut ranges = vec![0.0f32; poses.len() * r];
        self.scan_ranges_batch(worlds, poses, times, &mut ranges)?;
        let (_, frames) = self.batch_poses_frames(&[], times)?;
        for (e, (pts, rs)) in out.chunks_mut(3 * r).zip(ranges.chunks(r)).enumerate() {
            let dirs = &self.frames[self.slot(*one_or_per_env(&frames, e))];
            for ((p, range), d) in pts.chunks_mut(3).zip(rs).zip(dirs) {
                let v = if range.is_finite() {
                    self.to_body(*range, d)
                } else {
                    [f32::NAN; 3]
                };
                p.copy_from_slice(&v);
            }
        }
        Ok(())
    }

    fn image_frame(&self, slot: usize) -> Result<&ImageFrame, LidarError> {
        let cell = self.images[slot].get_or_init(|| {
            let dirs = &self.frames[slot];
            let pillarizer = RayPillarizer::new(self.config.image_grid, dirs)?;
            let ids: Vec<u32> = pillarizer.rays_in_view().map(|k| k as u32).collect();
            let in_view = ids.iter().map(|&k| dirs[k as usize]).collect();
            Ok(ImageFrame {
                pillarizer,
                ids,
                dirs: in_view,
            })
        });
        cell.as_ref().map_err(Clone::clone)
    }

    /// Cast limit of the image path: nothing beyond the grid's r_max (plus six noise sigmas)
    /// can lower a pixel.
    fn image_limit(&self) -> f32 {
        let g = &self.config.image_grid;
        let reach = g.r_max as f32 + 6.0 * self.config.noise.range_std;
        self.config.max_range.min(reach)
    }

    /// Length of one pseudo-image: n_phi x n_theta of the image grid.
    pub fn image_len(&self) -> usize {
        self.config.image_grid.len()
    }

    fn image_one(
        &self,
        world: &World,
        sp: &SensorPose,
        env: u64,
        frame: i64,
        ranges: &mut Vec<f32>,
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        let img = self.image_frame(self.slot(frame))?;
        ranges.resize(img.dirs.len(), 0.0);
        let key = frame_key(self.config.seed, env, frame);
        self.cast(
            world,
            sp,
            key,
            &img.dirs,
            Some(&img.ids),
            0,
            self.image_limit(),
            ranges,
        );
        img.pillarizer.image_from_in_view_into(ranges, out)?;
        Ok(())
    }

    /// The fused scan -> pseudo-image path: casts only the frame's rays that land in the image
    /// grid and writes the min-range image (sensor frame, `image_len()` values, rows phi,
    /// columns theta) into `out`. Same ranges as [`Self::scan_ranges_into`] on those rays.
    pub fn scan_image_into(
        &self,
        world: &World,
        pose: &Pose,
        t: f64,
        env: u64,
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        self.scan_image_with(world, pose, t, env, &mut Vec::new(), out)
    }

    /// [`Self::scan_image_into`] with the caller's scratch for the in-view ranges, so that a
    /// simulator scanning every env at 10 Hz allocates nothing per frame.
    pub fn scan_image_with(
        &self,
        world: &World,
        pose: &Pose,
        t: f64,
        env: u64,
        scratch: &mut Vec<f32>,
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        self.check_out("the image", out.len(), self.image_len())?;
        let sp = self.sensor_pose(pose)?;
        let frame = self.frame_index(t)?;
        self.image_one(world, &sp, env, frame, scratch, out)
    }

    /// [`Self::scan_image_into`] for E envs in parallel, `out` (E, image_len()) row-major.
    pub fn scan_image_batch(
        &self,
        worlds: &[&World],
        poses: &[Pose],
        times: &[f64],
        out: &mut [f32],
    ) -> Result<(), LidarError> {
        Self::check_batch(worlds, poses, times)?;
        let n = self.image_len();
        self.check_out("the batch images", out.len(), poses.len() * n)?;
        let (sps, frames) = self.batch_poses_frames(poses, times)?;
        // Bind every frame the batch needs before going parallel, so errors surface here.
        for &f in &frames {
            self.image_frame(self.slot(f))?;
        }
        // Every frame is bound above, so a failure here is a broken invariant, reported as such.
        let ok = chunked(out, n, &sps, 1, |e, out, sp| {
            let world = *one_or_per_env(worlds, e);
            let frame = *one_or_per_env(&frames, e);
            self.image_one(world, &sp[0], e as u64, frame, &mut Vec::new(), out)
                .is_ok()
        });
        if ok {
            Ok(())
        } else {
            Err(LidarError::BadScan(
                "an image of the batch could not be made".to_string(),
            ))
        }
    }
}

/// `items[0]` when the batch gave one shared item, else env `e`'s own.
fn one_or_per_env<T>(items: &[T], e: usize) -> &T {
    &items[if items.len() == 1 { 0 } else { e }]
}
