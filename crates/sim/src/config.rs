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

    /// The kind of a sensor casting `pattern`.
    pub fn of(pattern: &Pattern) -> Self {
        match pattern {
            Pattern::Grid { .. } => SensorKind::Grid,
            Pattern::Mid360 => SensorKind::Mid360,
        }
    }
}

/// Everything that defines a batch.
#[derive(Debug, Clone)]
pub struct NavConfig {
    pub num_envs: usize,
    pub seed: u64,
    pub task: TaskConfig,
    pub timing: TimingConfig,
    pub reward: RewardConfig,
    /// The sensor; its `image_grid` is the observation's pseudo-image grid.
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
    /// perception with 5-30 ms latency, 100 Hz control, and (for cheap training) a grid LiDAR
    /// with one ray per pillar of the 13 x 60 image, 10 m range.
    fn default() -> Self {
        let mut config = Self {
            num_envs: 1,
            seed: 0,
            task: TaskConfig::default(),
            timing: TimingConfig::default(),
            reward: RewardConfig::default(),
            lidar: LidarConfig {
                image_grid: PillarGrid::default(),
                ..LidarConfig::default()
            },
            vehicle: QuadrotorParams::default(),
            physics_dt: 0.005,
            v_max: [5.0, 5.0, 2.0],
            safety_azimuth_step: 10f32.to_radians(),
            safety_elevations: vec![-5f32.to_radians(), 0.0, 5f32.to_radians()],
        };
        config.fit_sensor(SensorKind::Grid, config.lidar.noise);
        config
    }
}

impl NavConfig {
    /// Give the envs a sensor of `kind` with `noise`, fitted to the rest of the config: the
    /// grid sensor casts one ray per pillar of `lidar.image_grid` to its r_max, the Mid-360
    /// its own pattern to its own range; the frame rate is `timing.perception_hz` and the noise
    /// stream's seed is `seed`. The other sensor settings (mount, blind zone, image grid) are
    /// kept. Call it after setting the timing and the seed, which it reads.
    pub fn fit_sensor(&mut self, kind: SensorKind, noise: NoiseModel) {
        let grid = self.lidar.image_grid;
        let (pattern, max_range) = match kind {
            SensorKind::Grid => (grid_pattern_for(&grid), grid.r_max as f32),
            SensorKind::Mid360 => (Pattern::Mid360, LidarConfig::default().max_range),
        };
        self.lidar = LidarConfig {
            pattern,
            noise,
            rate_hz: self.timing.perception_hz,
            max_range,
            seed: self.seed,
            ..self.lidar.clone()
        };
    }

    /// Check every field; the error names the field and the rule.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.num_envs == 0 {
            return invalid("num_envs must be >= 1".into());
        }
        self.task.validate()?;
        self.timing.validate()?;
        self.reward.validate()?;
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
