//! What defines a batch ([`NavConfig`]) and the rules that fit its parts together: the sensor
//! to the image grid and the perception rate, the start's clear disc to the vehicle.

use asyncnav_dynamics::QuadrotorParams;
use asyncnav_lidar::{LidarConfig, NoiseModel, Pattern};
use asyncnav_pillar::PillarGrid;

use crate::error::{SimError, invalid};
use crate::reward::RewardConfig;
use crate::schedule::{TimingConfig, unknown_name};
use crate::task::TaskConfig;

/// Which LiDAR model the envs carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorKind {
    /// One ray through the centre of every pillar of the image grid ([`grid_pattern_for`]),
    /// cast to the grid's r_max: the cheap sensor of training.
    Grid,
    /// The Livox Mid-360-like pattern, cast to the sensor's own range
    /// ([`LidarConfig::default`]'s `max_range`).
    Mid360,
}

impl SensorKind {
    /// Every kind, with the name [`SensorKind::name`] gives it.
    pub const ALL: [SensorKind; 2] = [SensorKind::Grid, SensorKind::Mid360];

    /// "grid" or "mid360".
    pub const fn name(self) -> &'static str {
        match self {
            SensorKind::Grid => "grid",
            SensorKind::Mid360 => "mid360",
        }
    }

    /// The kind called `name` (see [`SensorKind::name`]); an unknown name is an error listing
    /// the known ones.
    pub fn from_name(name: &str) -> Result<Self, SimError> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| unknown_name("lidar", &Self::ALL.map(Self::name), name))
    }

    /// The pattern a sensor of this kind casts for the image grid `grid`: one ray through the
    /// centre of every pillar ([`grid_pattern_for`]) or the Mid-360-like pattern.
    pub fn pattern(self, grid: &PillarGrid) -> Pattern {
        match self {
            SensorKind::Grid => grid_pattern_for(grid),
            SensorKind::Mid360 => Pattern::Mid360,
        }
    }

    /// How far a sensor of this kind casts, m: the grid's r_max for the grid sensor, the
    /// sensor's own range ([`LidarConfig::default`]'s `max_range`) for the Mid-360.
    pub fn max_range(self, grid: &PillarGrid) -> f32 {
        match self {
            SensorKind::Grid => grid.r_max as f32,
            SensorKind::Mid360 => LidarConfig::default().max_range,
        }
    }

    /// The kind of a sensor casting `pattern`.
    pub fn of(pattern: &Pattern) -> Self {
        match pattern {
            Pattern::Grid { .. } => SensorKind::Grid,
            Pattern::Mid360 => SensorKind::Mid360,
        }
    }
}

/// Which random stream each episode draws its world, timing and sensor noise from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EpisodeStreams {
    /// Episode k of env i draws from the stream (seed, i, k): the training default.
    #[default]
    PerEnv,
    /// The batch's episodes are numbered trials, taken in the order they begin (env order at a
    /// reset and among the envs an autoreset restarts in one step): the n-th is trial
    /// `first + n * stride`, and trial t draws from the stream (seed, t, 0). An env that ends
    /// an episode takes the next trial, so an evaluation's worlds depend only on which trials
    /// it flies, not on how many envs fly them or in how many batches: batches with
    /// `first` = 0..stride - 1 and one `stride` share the trials between them.
    Trials { first: u64, stride: u64 },
}

impl EpisodeStreams {
    fn validate(self) -> Result<(), SimError> {
        match self {
            EpisodeStreams::Trials { stride: 0, .. } => {
                invalid("trial_streams' stride must be >= 1, got 0".into())
            }
            EpisodeStreams::Trials { first, stride } if first >= stride => invalid(format!(
                "trial_streams' first trial must be < its stride ({stride}) so that batches \
                 sharing the stride share the trials, got {first}"
            )),
            _ => Ok(()),
        }
    }
}

/// Everything that defines a batch.
#[derive(Debug, Clone)]
pub struct NavConfig {
    pub num_envs: usize,
    pub seed: u64,
    pub streams: EpisodeStreams,
    pub task: TaskConfig,
    pub timing: TimingConfig,
    pub reward: RewardConfig,
    /// The sensor; its `image_grid` is the observation's pseudo-image grid. Only its pattern's
    /// kind, noise, mount, blind zone and image grid are read: the batch derives the pattern,
    /// range, frame rate and noise seed from them and the rest of the config
    /// ([`NavConfig::fitted_lidar`]).
    pub lidar: LidarConfig,
    pub vehicle: QuadrotorParams,
    /// Longest physics substep, s.
    pub physics_dt: f32,
    /// Action scale: the heading-frame velocity command is action * v_max (m/s per axis);
    /// 5 m/s covers the 4 m/s top desired speed with room to brake and dodge, 2 m/s vertically.
    pub v_max: [f32; 3],
    /// Body-frame beams of the static safety reward: azimuth step (rad, over 360 deg) and
    /// elevations (rad). The default 36 x 3 near-horizontal beams see the prisms and not the
    /// ground within the 3 m safety range (the height penalty keeps the ground away).
    pub safety_azimuth_step: f32,
    pub safety_elevations: Vec<f32>,
}

/// The paper's grid pattern: one ray through the centre of every pillar of `grid`.
pub fn grid_pattern_for(grid: &PillarGrid) -> Pattern {
    let half_pi = std::f64::consts::FRAC_PI_2;
    Pattern::Grid {
        azimuth: (
            grid.theta_min,
            grid.theta_min + grid.n_theta() as f64 * grid.dtheta,
            grid.dtheta,
        ),
        // Elevation = 90 deg - phi: rows of the grid from phi_max down to phi_min.
        elevation: (
            half_pi - (grid.phi_min + grid.n_phi() as f64 * grid.dphi),
            half_pi - grid.phi_min,
            grid.dphi,
        ),
    }
}

impl Default for NavConfig {
    /// The paper's training setup: 20 m forests at 0.2 /m^2, v_des in [1, 4] m/s, async 10 Hz
    /// perception with 5-30 ms latency, 100 Hz control, and the sensor it flies: the
    /// Mid-360-like LiDAR (noise-free, at the body origin) seen through the 13 x 60 image.
    /// The grid LiDAR ([`SensorKind::Grid`]) is the cheap idealised option.
    fn default() -> Self {
        let config = Self {
            num_envs: 1,
            seed: 0,
            streams: EpisodeStreams::PerEnv,
            task: TaskConfig::default(),
            timing: TimingConfig::default(),
            reward: RewardConfig::default(),
            lidar: LidarConfig {
                pattern: SensorKind::Mid360.pattern(&PillarGrid::default()),
                image_grid: PillarGrid::default(),
                ..LidarConfig::default()
            },
            vehicle: QuadrotorParams::default(),
            physics_dt: 0.005,
            v_max: [5.0, 5.0, 2.0],
            safety_azimuth_step: 10f32.to_radians(),
            safety_elevations: vec![-5f32.to_radians(), 0.0, 5f32.to_radians()],
        };
        Self {
            lidar: config.fitted_lidar(),
            ..config
        }
    }
}

impl NavConfig {
    /// The sensor the envs carry: `lidar` fitted to the rest of the config. The pattern's
    /// kind, the noise, the mount, the blind zone and the image grid are kept from `lidar`;
    /// the rest follows from them and the config: the pattern and range are the kind's
    /// ([`SensorKind::pattern`], [`SensorKind::max_range`]) for `lidar.image_grid`, the frame
    /// rate is `timing.perception_hz` (Hz) and the noise stream's seed is `seed`. A frame
    /// keeps the points of one of the sensor's native frames (`lidar`'s points_per_second /
    /// rate_hz: 20,000 for the Mid-360-like sensor) at every perception rate, so that the
    /// ideal 100 Hz case sees full frames, fresher, and not a tenth of one.
    /// [`NavBatch::new`](crate::NavBatch::new) builds its sensor from this, so a config made
    /// with struct-update syntax gets a sensor that matches its seed and timing. Fitting a
    /// fitted config changes nothing.
    pub fn fitted_lidar(&self) -> LidarConfig {
        let kind = SensorKind::of(&self.lidar.pattern);
        let grid = &self.lidar.image_grid;
        LidarConfig {
            pattern: kind.pattern(grid),
            rate_hz: self.timing.perception_hz,
            points_per_second: self.lidar.points_per_second / self.lidar.rate_hz
                * self.timing.perception_hz,
            max_range: kind.max_range(grid),
            seed: self.seed,
            ..self.lidar.clone()
        }
    }

    /// Give the envs a sensor of `kind` with `noise`; the rest of the sensor follows from the
    /// config when the batch is built ([`NavConfig::fitted_lidar`]), so the order in which
    /// the seed, the timing and the sensor are set does not matter.
    pub fn set_sensor(&mut self, kind: SensorKind, noise: NoiseModel) {
        self.lidar.pattern = kind.pattern(&self.lidar.image_grid);
        self.lidar.noise = noise;
        self.lidar = self.fitted_lidar();
    }

    /// Check every field; the error names the field and the rule.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.num_envs == 0 || self.num_envs > asyncnav_core::MAX_ENVS {
            return invalid(format!(
                "num_envs must be in [1, {}], got {}",
                asyncnav_core::MAX_ENVS,
                self.num_envs
            ));
        }
        self.streams.validate()?;
        self.task.validate()?;
        self.timing.validate()?;
        self.reward.validate()?;
        // Checked here, not at the first step: the dynamics refuse more substeps a step.
        let substeps = (self.timing.control_dt() / f64::from(self.physics_dt)).round();
        // A physics_dt that is not finite and > 0 is the dynamics' to refuse, in its words.
        let stepped = self.physics_dt.is_finite() && self.physics_dt > 0.0;
        if stepped && substeps > asyncnav_dynamics::MAX_SUBSTEPS as f64 {
            return invalid(format!(
                "physics_dt must be >= control step / {} = {} s, got {}",
                asyncnav_dynamics::MAX_SUBSTEPS,
                self.timing.control_dt() / asyncnav_dynamics::MAX_SUBSTEPS as f64,
                self.physics_dt
            ));
        }
        if !self.v_max.iter().all(|v| v.is_finite() && *v > 0.0) {
            return invalid(format!(
                "v_max must be finite and > 0, got {:?}",
                self.v_max
            ));
        }
        if !(self.safety_azimuth_step.is_finite() && self.safety_azimuth_step > 0.0) {
            return invalid(format!(
                "safety_azimuth_step must be > 0, got {}",
                self.safety_azimuth_step
            ));
        }
        if self.safety_elevations.is_empty()
            || !self.safety_elevations.iter().all(|e| e.abs() < 1.5)
        {
            return invalid(
                "safety_elevations must be a non-empty list within (-1.5, 1.5) rad".into(),
            );
        }
        Ok(())
    }

    pub(crate) fn safety_beams(&self) -> Vec<[f32; 3]> {
        let n_az = (std::f32::consts::TAU / self.safety_azimuth_step)
            .round()
            .max(1.0) as usize;
        let mut beams = Vec::with_capacity(n_az * self.safety_elevations.len());
        for &el in &self.safety_elevations {
            for k in 0..n_az {
                let az = k as f32 * std::f32::consts::TAU / n_az as f32;
                beams.push([el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]);
            }
        }
        beams
    }
}
