//! The batched asynchronous navigation environment (paper Sections III and V).
//!
//! One [`NavBatch`] holds N independent envs: each its own forest, perception schedule, random
//! stream and episode clock, and one [`QuadrotorBatch`] for all vehicles. A call to
//! [`NavBatch::step`] advances every env by one decision: one control tick in `Ideal` and
//! `Async` timing, one perception period of ticks (action held) in `Sync` timing.
//!
//! Autoreset follows gymnasium 1.x's `NEXT_STEP` mode: the step after an env's episode ended
//! resets that env, ignores its action and returns the first observation of the new episode
//! with reward 0 and neither flag set.

mod snapshot;

use asyncnav_core::{EnvRng, geometry};
use asyncnav_dynamics::{QuadrotorBatch, StateField};
use asyncnav_lidar::{Lidar, Pose};
use asyncnav_world::{Backend, Origins, World};
use rayon::prelude::*;

use crate::config::EpisodeStreams;
pub use crate::config::{NavConfig, grid_pattern_for};
use crate::error::{SimError, invalid};
pub use crate::reward::REWARD_TERMS;
use crate::reward::{self, Outcome, RewardTerms};
use crate::schedule::{PerceptionSchedule, Timing};
pub use crate::state::STATE_DIM;
use crate::state::{
    ANGULAR_VELOCITY, DESIRED_SPEED, GOAL_OFFSET, PREVIOUS_ACTION, QUATERNION, VELOCITY,
};
use crate::task::Episode;

/// Running statistics of one episode.
#[derive(Debug, Clone, Copy, Default)]
struct EpisodeStats {
    path_length: f32,
    speed_sum: f64,
    aoi_sum: f64,
    ticks: u64,
    episode_return: f64,
}

/// What an env reports when its episode ends.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpisodeSummary {
    pub outcome_code: u8,
    pub path_length: f32,
    pub mean_speed: f32,
    pub mean_aoi: f32,
    pub duration: f32,
    pub episode_return: f32,
    pub v_des: f32,
}

/// One env's state.
struct EnvSlot {
    index: usize,
    /// The current episode's stream (see [`NavBatch::begin_episode`]).
    rng: EnvRng,
    /// Key of the current episode's LiDAR noise, from its stream (see [`EpisodeStreams`]).
    noise_key: u64,
    /// The current episode's number: its trial with trial streams, else the env's episode
    /// count before it.
    episode_id: u64,
    episode: Episode,
    episode_number: u64,
    schedule: PerceptionSchedule,
    /// `slots` images of the grid's length: frames usable or in flight.
    images: Vec<f32>,
    t: f64,
    a_prev: [f32; 3],
    prev_position: [f32; 3],
    stats: EpisodeStats,
    outcome: Outcome,
    /// The previous step ended the episode: this step resets the env.
    needs_reset: bool,
    /// A frame became usable during this step (or the episode began).
    new_frame: bool,
    // Per-step results, copied into the batch's buffers after the parallel section.
    step_reward: f32,
    step_terms: RewardTerms,
    summary: Option<EpisodeSummary>,
    error: Option<SimError>,
    // Scratch of the LiDAR frame and of the safety beams: nothing is allocated per tick.
    scan_scratch: Vec<f32>,
    beam_dirs: Vec<[f32; 3]>,
    beam_ranges: Vec<f32>,
}

impl EnvSlot {
    /// The LiDAR noise stream of this env's current episode.
    fn noise_key(&self) -> u64 {
        self.noise_key
    }
}

/// Observation and step outputs of all envs, row-major; owned by the batch and overwritten by
/// every call (the Python layer copies them).
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// (N, n_phi, n_theta) pseudo-images, metres.
    pub image: Vec<f32>,
    /// (N, [`STATE_DIM`]) states, laid out as [`crate::STATE_LAYOUT`] says.
    pub state: Vec<f32>,
    /// (N,) age of information of the image, seconds.
    pub aoi: Vec<f32>,
    /// (N,) the image is a frame the env has not shown before (always at a reset and in ideal
    /// timing): a learner runs its CNN on these only and reuses the feature otherwise.
    pub new_frame: Vec<bool>,
    /// (N,) reward of the step (summed over its ticks).
    pub reward: Vec<f32>,
    /// (N, [`REWARD_TERMS`]) reward terms of the step, named by [`crate::REWARD_TERM_NAMES`].
    pub reward_terms: Vec<f32>,
    /// (N,) episode ended by goal, collision or a limit / by the time limit.
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// (N,) [`Outcome::code`] of an episode that ended in the step, 0 where it runs on.
    pub outcome: Vec<u8>,
    /// (N,) episode statistics, valid where `outcome` != 0.
    pub path_length: Vec<f32>,
    pub mean_speed: Vec<f32>,
    pub mean_aoi: Vec<f32>,
    pub duration: Vec<f32>,
    pub episode_return: Vec<f32>,
    /// (N,) desired speed of the current episode, m/s.
    pub v_des: Vec<f32>,
    /// (N, 3) world position, m (for rendering and analysis).
    pub position: Vec<f32>,
    /// (N,) the current episode's number: with trial streams the trial it flies
    /// ([`crate::EpisodeStreams::Trials`]), else how many episodes the env flew before it.
    pub episode_id: Vec<u64>,
}

/// Vehicle state of every env, read from the dynamics batch once per tick.
#[derive(Default)]
struct VehicleState {
    position: Vec<f32>,
    velocity: Vec<f32>,
    quaternion: Vec<f32>,
    angular_velocity: Vec<f32>,
}

impl VehicleState {
    fn read(&mut self, quads: &QuadrotorBatch) -> Result<(), SimError> {
        let n = quads.num_envs();
        let dyn_err = |e: asyncnav_dynamics::DynamicsError| SimError::component("vehicle", e);
        for (field, buf, cols) in [
            (StateField::Position, &mut self.position, 3),
            (StateField::Velocity, &mut self.velocity, 3),
            (StateField::Quaternion, &mut self.quaternion, 4),
            (StateField::AngularVelocity, &mut self.angular_velocity, 3),
        ] {
            buf.resize(n * cols, 0.0);
            quads.write_state(field, buf).map_err(dyn_err)?;
        }
        Ok(())
    }

    fn pose(&self, env: usize) -> ([f32; 3], [f32; 4], [f32; 3], [f32; 3]) {
        let p = |b: &[f32], k: usize| -> [f32; 3] { [b[3 * k], b[3 * k + 1], b[3 * k + 2]] };
        let q = &self.quaternion[4 * env..4 * env + 4];
        (
            p(&self.position, env),
            [q[0], q[1], q[2], q[3]],
            p(&self.velocity, env),
            p(&self.angular_velocity, env),
        )
    }
}

/// N navigation envs stepped together.
pub struct NavBatch {
    config: NavConfig,
    lidar: Lidar,
    quads: QuadrotorBatch,
    envs: Vec<EnvSlot>,
    vehicles: VehicleState,
    commands: Vec<f32>,
    beams: Vec<[f32; 3]>,
    outputs: Outputs,
    /// How many episodes have begun since the streams last restarted (trial streams' count).
    episodes_begun: u64,
}

impl NavBatch {
    /// Build and reset every env (each episode draws from the stream [`EpisodeStreams`]
    /// names). The
    /// sensor is `config.lidar` fitted to the config ([`NavConfig::fitted_lidar`]: frame rate,
    /// noise seed, pattern and range follow the timing, the seed and the image grid), and
    /// [`NavBatch::config`] shows it fitted.
    pub fn new(mut config: NavConfig) -> Result<Self, SimError> {
        config.lidar = config.fitted_lidar();
        config.validate()?;
        let lidar =
            Lidar::new(config.lidar.clone()).map_err(|e| SimError::component("lidar", e))?;
        let quads = QuadrotorBatch::new(
            config.num_envs,
            config.vehicle,
            config.physics_dt,
            config.seed,
        )
        .map_err(|e| SimError::component("vehicle", e))?;
        let beams = config.safety_beams();
        let pix = lidar.image_len();
        let slots = config.timing.slots();
        let mut envs = Vec::with_capacity(config.num_envs);
        for index in 0..config.num_envs {
            // A placeholder draw: reset_all below draws every env's first episode.
            let mut rng = EnvRng::for_episode(config.seed, index as u64, 0);
            let episode = Episode::draw(&config.task, &mut rng)?;
            let schedule = PerceptionSchedule::new(config.timing, 0.0, &mut rng)?;
            envs.push(EnvSlot {
                index,
                rng,
                noise_key: 0,
                episode_id: 0,
                episode,
                episode_number: 0,
                schedule,
                images: vec![0.0; slots * pix],
                t: 0.0,
                a_prev: [0.0; 3],
                prev_position: [0.0; 3],
                stats: EpisodeStats::default(),
                outcome: Outcome::Running,
                needs_reset: false,
                new_frame: true,
                step_reward: 0.0,
                step_terms: RewardTerms::default(),
                summary: None,
                error: None,
                scan_scratch: Vec::new(),
                beam_dirs: vec![[0.0; 3]; beams.len()],
                beam_ranges: vec![0.0; beams.len()],
            });
        }
        let mut batch = Self {
            commands: vec![0.0; 3 * config.num_envs],
            config,
            lidar,
            quads,
            envs,
            vehicles: VehicleState::default(),
            beams,
            outputs: Outputs::default(),
            episodes_begun: 0,
        };
        let seed = batch.config.seed;
        batch.reset_all(Some(seed))?;
        Ok(batch)
    }

    pub fn config(&self) -> &NavConfig {
        &self.config
    }

    pub fn num_envs(&self) -> usize {
        self.config.num_envs
    }

    /// Image shape (n_phi, n_theta).
    pub fn image_shape(&self) -> (usize, usize) {
        self.config.lidar.image_grid.shape()
    }

    /// The outputs of the last reset or step.
    pub fn outputs(&self) -> &Outputs {
        &self.outputs
    }

    /// The prisms of env `env`'s current world, (cx, cy, cz, sx, sy, sz, yaw) rows.
    pub fn boxes(&self, env: usize) -> Option<Vec<[f32; 7]>> {
        self.envs.get(env).map(|e| {
            e.episode
                .world
                .prisms()
                .iter()
                .map(|p| p.to_row())
                .collect()
        })
    }

    /// Env `env`'s current world.
    pub fn world(&self, env: usize) -> Option<&World> {
        self.envs.get(env).map(|e| &e.episode.world)
    }

    /// Start and goal of env `env`'s current episode.
    pub fn start_goal(&self, env: usize) -> Option<([f32; 3], [f32; 3])> {
        self.envs
            .get(env)
            .map(|e| (e.episode.start, e.episode.goal))
    }

    /// Reset every env; with `seed`, the streams restart from (seed, env index).
    pub fn reset_all(&mut self, seed: Option<u64>) -> Result<(), SimError> {
        if let Some(s) = seed {
            self.config.seed = s;
            self.episodes_begun = 0;
        }
        for i in 0..self.envs.len() {
            if seed.is_some() {
                self.envs[i].episode_number = 0;
            }
            self.begin_episode(i)?;
        }
        self.vehicles.read(&self.quads)?;
        self.render_initial_frames()?;
        self.resize_outputs();
        for i in 0..self.envs.len() {
            self.envs[i].step_reward = 0.0;
            self.envs[i].step_terms = RewardTerms::default();
            self.envs[i].summary = None;
        }
        self.write_outputs(&vec![false; self.envs.len()], &vec![false; self.envs.len()]);
        Ok(())
    }

    /// Draw env `i`'s next episode and put its vehicle at the start, at rest, facing the goal.
    /// Episode k of env i draws from its stream ([`EpisodeStreams`]) alone, so its world does
    /// not depend on what any policy did in earlier episodes; the same stream then drives the
    /// episode's perception timing and keys its LiDAR noise.
    fn begin_episode(&mut self, i: usize) -> Result<(), SimError> {
        let cfg = &self.config;
        let env = &mut self.envs[i];
        let (stream, episode) = match cfg.streams {
            EpisodeStreams::PerEnv => (i as u64, env.episode_number),
            EpisodeStreams::Trials { first, stride } => (
                first.wrapping_add(self.episodes_begun.wrapping_mul(stride)),
                0,
            ),
        };
        self.episodes_begun += 1;
        env.episode_id = match cfg.streams {
            EpisodeStreams::PerEnv => env.episode_number,
            EpisodeStreams::Trials { .. } => stream,
        };
        env.rng = EnvRng::for_episode(cfg.seed, stream, episode);
        env.episode = Episode::draw(&cfg.task, &mut env.rng)?;
        env.episode_number += 1;
        env.noise_key = stream << 32 | (episode + 1);
        env.schedule = PerceptionSchedule::new(cfg.timing, 0.0, &mut env.rng)?;
        env.t = 0.0;
        env.a_prev = [0.0; 3];
        env.prev_position = env.episode.start;
        env.stats = EpisodeStats::default();
        env.outcome = Outcome::Running;
        env.needs_reset = false;
        // The episode's first image is a frame no pilot has seen: a pilot that re-encodes only
        // new frames must not fly it on the previous episode's feature.
        env.new_frame = true;
        env.episode
            .world
            .set_time(0.0)
            .map_err(|e| SimError::component("world", e))?;
        let (s, g) = (env.episode.start, env.episode.goal);
        let yaw = (g[1] - s[1]).atan2(g[0] - s[0]);
        self.quads
            .reset_env(i, s, yaw)
            .map_err(|e| SimError::component("vehicle", e))
    }

    /// Render the first frame of every env whose episode has just begun (t = 0).
    fn render_initial_frames(&mut self) -> Result<(), SimError> {
        let pix = self.lidar.image_len();
        let (lidar, vehicles) = (&self.lidar, &self.vehicles);
        asyncnav_core::install(|| {
            self.envs
                .par_iter_mut()
                .filter(|e| e.t == 0.0 && e.stats.ticks == 0)
                .try_for_each(|env| {
                    let (p, q, _, _) = vehicles.pose(env.index);
                    let slot = env.schedule.latest_slot();
                    let key = env.noise_key();
                    lidar
                        .scan_image_with(
                            &env.episode.world,
                            &Pose {
                                position: p,
                                quaternion: q,
                            },
                            0.0,
                            key,
                            &mut env.scan_scratch,
                            &mut env.images[slot * pix..(slot + 1) * pix],
                        )
                        .map_err(|e| SimError::component("lidar", e))
                })
        })
    }

    fn resize_outputs(&mut self) {
        let n = self.envs.len();
        let pix = self.lidar.image_len();
        let o = &mut self.outputs;
        o.image.resize(n * pix, 0.0);
        o.state.resize(n * STATE_DIM, 0.0);
        o.reward_terms.resize(n * REWARD_TERMS, 0.0);
        o.position.resize(n * 3, 0.0);
        for v in [
            &mut o.aoi,
            &mut o.reward,
            &mut o.path_length,
            &mut o.mean_speed,
            &mut o.mean_aoi,
            &mut o.duration,
            &mut o.episode_return,
            &mut o.v_des,
        ] {
            v.resize(n, 0.0);
        }
        o.terminated.resize(n, false);
        o.new_frame.resize(n, false);
        o.truncated.resize(n, false);
        o.outcome.resize(n, 0);
        o.episode_id.resize(n, 0);
    }

    /// Advance every env by one decision with `actions` (N, 3) in [-1, 1] (clipped), the
    /// heading-frame velocity command divided by `v_max`. Non-finite actions are an error and
    /// change nothing.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), SimError> {
        let n = self.envs.len();
        if actions.len() != 3 * n {
            return invalid(format!(
                "actions must be ({n}, 3), got {} values",
                actions.len()
            ));
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return invalid(format!(
                "actions must be finite, got {} at env {}",
                actions[k],
                k / 3
            ));
        }
        let ticks = match self.config.timing.timing {
            Timing::Sync => self.config.timing.period_ticks(),
            _ => 1,
        };
        let dt = self.config.timing.control_dt();
        for (i, env) in self.envs.iter_mut().enumerate() {
            let a: [f32; 3] = [0, 1, 2].map(|k| actions[3 * i + k].clamp(-1.0, 1.0));
            let command = &mut self.commands[3 * i..3 * i + 3];
            for ((c, a), v_max) in command.iter_mut().zip(a).zip(self.config.v_max) {
                // An env about to be reset hovers; its state is overwritten after the ticks.
                *c = if env.needs_reset { 0.0 } else { a * v_max };
            }
            env.step_reward = 0.0;
            env.step_terms = RewardTerms::default();
            env.summary = None;
            env.new_frame = false;
        }
        for _ in 0..ticks {
            self.quads
                .step(&self.commands, None, dt as f32)
                .map_err(|e| SimError::component("vehicle", e))?;
            self.vehicles.read(&self.quads)?;
            self.tick_all(dt);
        }
        if let Some(e) = self.envs.iter_mut().find_map(|e| e.error.take()) {
            return Err(e);
        }
        // Autoreset (NEXT_STEP): the envs that ended in the previous step start over now.
        let resetting: Vec<bool> = self.envs.iter().map(|e| e.needs_reset).collect();
        for (i, _) in resetting.iter().enumerate().filter(|(_, r)| **r) {
            self.begin_episode(i)?;
        }
        if resetting.iter().any(|&r| r) {
            self.vehicles.read(&self.quads)?;
            self.render_initial_frames()?;
        }
        let mut terminated = vec![false; n];
        let mut truncated = vec![false; n];
        for (i, env) in self.envs.iter_mut().enumerate() {
            if resetting[i] {
                env.step_reward = 0.0;
                env.step_terms = RewardTerms::default();
                continue;
            }
            env.a_prev = [0, 1, 2].map(|k| actions[3 * i + k].clamp(-1.0, 1.0));
            if env.outcome != Outcome::Running {
                env.needs_reset = true;
                terminated[i] = env.outcome != Outcome::Timeout;
                truncated[i] = env.outcome == Outcome::Timeout;
            }
        }
        self.write_outputs(&terminated, &truncated);
        Ok(())
    }

    /// One control tick of every running env: clock, moving obstacles, perception, outcome,
    /// reward. Envs whose episode ended earlier in this step (sync timing) or that are about to
    /// be reset are skipped.
    fn tick_all(&mut self, dt: f64) {
        let pix = self.lidar.image_len();
        let (cfg, lidar, vehicles, beams) =
            (&self.config, &self.lidar, &self.vehicles, &self.beams);
        asyncnav_core::install(|| {
            self.envs.par_iter_mut().for_each(|env| {
                if env.needs_reset || env.outcome != Outcome::Running || env.error.is_some() {
                    return;
                }
                if let Err(e) = tick_env(env, cfg, lidar, vehicles, beams, dt, pix) {
                    env.error = Some(e);
                }
            })
        });
    }

    fn write_outputs(&mut self, terminated: &[bool], truncated: &[bool]) {
        let pix = self.lidar.image_len();
        let o = &mut self.outputs;
        let (envs, vehicles) = (&self.envs, &self.vehicles);
        // The images and states are most of the bytes: copied in parallel.
        asyncnav_core::install(|| {
            o.image
                .par_chunks_mut(pix)
                .zip(o.state.par_chunks_mut(STATE_DIM))
                .zip(envs.par_iter())
                .for_each(|((image, s), env)| {
                    let slot = env.schedule.latest_slot();
                    image.copy_from_slice(&env.images[slot * pix..(slot + 1) * pix]);
                    write_state(env, vehicles, s);
                })
        });
        for (i, env) in self.envs.iter().enumerate() {
            o.aoi[i] = env.schedule.aoi(env.t) as f32;
            o.new_frame[i] = env.new_frame;
            o.episode_id[i] = env.episode_id;
            o.reward[i] = env.step_reward;
            o.reward_terms[i * REWARD_TERMS..(i + 1) * REWARD_TERMS]
                .copy_from_slice(&env.step_terms.reported());
            o.terminated[i] = terminated[i];
            o.truncated[i] = truncated[i];
            let summary = env.summary.unwrap_or_default();
            o.outcome[i] = if terminated[i] || truncated[i] {
                summary.outcome_code
            } else {
                0
            };
            o.path_length[i] = summary.path_length;
            o.mean_speed[i] = summary.mean_speed;
            o.mean_aoi[i] = summary.mean_aoi;
            o.duration[i] = summary.duration;
            o.episode_return[i] = summary.episode_return;
            o.v_des[i] = env.episode.v_des;
            let (p, _, _, _) = self.vehicles.pose(i);
            o.position[3 * i..3 * i + 3].copy_from_slice(&p);
        }
    }
}

/// The observation's state vector of `env` (laid out as [`crate::STATE_LAYOUT`] says) into `s`.
fn write_state(env: &EnvSlot, vehicles: &VehicleState, s: &mut [f32]) {
    let (p, q, v, w) = vehicles.pose(env.index);
    let m = Pose {
        position: p,
        quaternion: q,
    }
    .rotation()
    .unwrap_or([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    let g = env.episode.goal;
    let p_rel = geometry::mul_t(&m, [g[0] - p[0], g[1] - p[1], g[2] - p[2]]);
    let v_body = geometry::mul_t(&m, v);
    s[GOAL_OFFSET.range()].copy_from_slice(&p_rel);
    s[QUATERNION.range()].copy_from_slice(&q);
    s[VELOCITY.range()].copy_from_slice(&v_body);
    s[ANGULAR_VELOCITY.range()].copy_from_slice(&w);
    s[PREVIOUS_ACTION.range()].copy_from_slice(&env.a_prev);
    s[DESIRED_SPEED.range()].copy_from_slice(&[env.episode.v_des]);
}

/// One tick of one env (see [`NavBatch::tick_all`]).
fn tick_env(
    env: &mut EnvSlot,
    cfg: &NavConfig,
    lidar: &Lidar,
    vehicles: &VehicleState,
    beams: &[[f32; 3]],
    dt: f64,
    pix: usize,
) -> Result<(), SimError> {
    env.t += dt;
    env.episode
        .world
        .set_time(env.t)
        .map_err(|e| SimError::component("world", e))?;
    let (p, q, v, _) = vehicles.pose(env.index);
    let pose = Pose {
        position: p,
        quaternion: q,
    };
    let m = pose
        .rotation()
        .map_err(|e| SimError::component("vehicle state", e))?;
    let tick = env.schedule.tick(env.t, &mut env.rng);
    env.new_frame |= tick.new_frame;
    if let Some(slot) = tick.capture_slot {
        let key = env.noise_key();
        lidar
            .scan_image_with(
                &env.episode.world,
                &pose,
                env.t,
                key,
                &mut env.scan_scratch,
                &mut env.images[slot * pix..(slot + 1) * pix],
            )
            .map_err(|e| SimError::component("lidar", e))?;
    }
    let task = &cfg.task;
    let world = &env.episode.world;
    let hit = match task.vehicle_body {
        Some(size) => world.box_collides(p, q, size.map(|s| 0.5 * s)),
        None => {
            let mut hit = [false];
            world
                .collides(&[p], task.vehicle_radius, &mut hit)
                .map(|()| hit[0])
        }
    }
    .map_err(|e| SimError::component("world", e))?;
    let outcome = if hit {
        Outcome::Collision
    } else if env.episode.out_of_limits(task, p) {
        Outcome::Limit
    } else if env.episode.reached(task, p) {
        Outcome::Goal
    } else if env.t >= env.episode.time_limit - 1e-9 {
        Outcome::Timeout
    } else {
        Outcome::Running
    };
    // Dense terms at the state after the tick.
    for (d, b) in env.beam_dirs.iter_mut().zip(beams) {
        *d = geometry::mul(&m, *b);
    }
    world
        .cast_rays(
            Origins::Shared(p),
            &env.beam_dirs,
            cfg.reward.safety_range,
            Backend::Kernel,
            &mut env.beam_ranges,
        )
        .map_err(|e| SimError::component("world", e))?;
    let safety = reward::static_safety(&mut env.beam_ranges, &cfg.reward);
    let g = env.episode.goal;
    let to_goal = [g[0] - p[0], g[1] - p[1], g[2] - p[2]];
    let dist = to_goal.iter().map(|c| c * c).sum::<f32>().sqrt();
    let g_hat = if dist > 1e-6 {
        to_goal.map(|c| c / dist)
    } else {
        [0.0; 3]
    };
    let velocity = reward::velocity_reward(v, g_hat, env.episode.v_des, &cfg.reward);
    let height = reward::height_penalty(p[2], &cfg.reward);
    let (roll, pitch) = reward::roll_pitch(q);
    let attitude = reward::attitude_penalty(roll, pitch, &cfg.reward);
    let terms = reward::combine([safety, velocity, height, attitude], outcome, &cfg.reward);
    // Accumulate over the ticks of one decision (sync timing holds the action for several).
    let acc = &mut env.step_terms;
    acc.static_safety += terms.static_safety;
    acc.velocity += terms.velocity;
    acc.height += terms.height;
    acc.attitude += terms.attitude;
    acc.terminal += terms.terminal;
    acc.total += terms.total;
    env.step_reward += terms.total;
    // Episode statistics.
    let step_len = p
        .iter()
        .zip(env.prev_position)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f32>()
        .sqrt();
    env.stats.path_length += step_len;
    env.prev_position = p;
    env.stats.speed_sum += f64::from(v.iter().map(|c| c * c).sum::<f32>().sqrt());
    env.stats.aoi_sum += env.schedule.aoi(env.t);
    env.stats.ticks += 1;
    env.stats.episode_return += f64::from(terms.total);
    env.outcome = outcome;
    if outcome != Outcome::Running {
        let ticks = env.stats.ticks.max(1) as f64;
        env.summary = Some(EpisodeSummary {
            outcome_code: outcome.code(),
            path_length: env.stats.path_length,
            mean_speed: (env.stats.speed_sum / ticks) as f32,
            mean_aoi: (env.stats.aoi_sum / ticks) as f32,
            duration: env.t as f32,
            episode_return: env.stats.episode_return as f32,
            v_des: env.episode.v_des,
        });
    }
    Ok(())
}
