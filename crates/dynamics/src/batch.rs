//! [`QuadrotorBatch`]: the vehicles of many envs, stepped together on the worker pool.

use rayon::prelude::*;

use crate::blocks::{
    ControlBlock, EnvDraw, GainBlock, LANES, PlantBlock, SampledParam, StateBlock, ZERO,
};
use crate::controller::ControllerModel;
use crate::error::DynamicsError;
use crate::kernel::{Drive, Path, StepContext, run_task};
use crate::math::{clamp, yaw_quaternion};
use crate::mixer::MixerGeometry;
use crate::model::{Integrator, PlantShared};
use crate::params::QuadrotorParams;

/// Blocks per task of a parallel step (BLOCKS_PER_TASK * LANES envs: 256, about 5 us of RK4).
const BLOCKS_PER_TASK: usize = 16;
/// Most physics substeps one control step may take.
pub const MAX_SUBSTEPS: usize = 1000;
/// Default longest physics substep of a standalone [`QuadrotorBatch`], s (100 Hz physics).
pub const DEFAULT_PHYSICS_DT: f32 = 0.01;
/// Default control step of a standalone [`QuadrotorBatch`], s (100 Hz control): the `dt` of
/// [`QuadrotorBatch::step`], [`QuadrotorBatch::step_rotors`] and [`QuadrotorBatch::substeps`]
/// where the caller names none.
pub const DEFAULT_CONTROL_DT: f32 = 0.01;
/// Default seed of the per-env vehicle randomisation of a standalone [`QuadrotorBatch`].
pub const DEFAULT_SEED: u64 = 0;

/// A state array that [`QuadrotorBatch::write_state`] can copy out, row-major (num_envs, columns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateField {
    /// World position, m, 3 columns.
    Position,
    /// World velocity, m/s, 3 columns.
    Velocity,
    /// Attitude (w, x, y, z) world-from-body, 4 columns.
    Quaternion,
    /// Body angular velocity, rad/s, 3 columns.
    AngularVelocity,
    /// Rotor thrusts k_f Omega_i^2 of the true (possibly randomised) rotors, N, 4 columns.
    RotorThrust,
    /// Rotor speeds, rad/s, 4 columns.
    RotorSpeed,
}

impl StateField {
    /// Columns per env.
    pub fn columns(self) -> usize {
        match self {
            Self::Position | Self::Velocity | Self::AngularVelocity => 3,
            Self::Quaternion | Self::RotorThrust | Self::RotorSpeed => 4,
        }
    }
}

/// Initial conditions for [`QuadrotorBatch::reset`]; row-major flat slices of num_envs rows.
#[derive(Debug, Clone, Copy)]
pub struct ResetState<'a> {
    /// (N, 3) world positions, m.
    pub positions: &'a [f32],
    /// (N,) yaw angles about world z, rad (the vehicles start level).
    pub yaws: &'a [f32],
    /// (N, 3) world velocities, m/s; `None` for zero.
    pub velocities: Option<&'a [f32]>,
    /// (N, 3) body angular velocities, rad/s; `None` for zero.
    pub angular_velocities: Option<&'a [f32]>,
    /// (N, 4) rotor thrusts, N, clamped to [0, max]; `None` for each env's own hover thrust.
    pub rotor_thrusts: Option<&'a [f32]>,
}

/// How a step with more than one worker thread shares the blocks out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Schedule {
    /// Tasks claimed by the calling thread and asyncnav's spinning team (default).
    Team,
    /// Rayon parallel iterator over tasks of `BLOCKS_PER_TASK` blocks inside
    /// `asyncnav_core::install`.
    Pool,
}

/// The vehicles of `num_envs` envs in structure-of-arrays blocks, with their controllers.
#[derive(Debug, Clone)]
pub struct QuadrotorBatch {
    num_envs: usize,
    params: QuadrotorParams,
    physics_dt: f32,
    seed: u64,
    integrator: Integrator,
    schedule: Schedule,
    /// The SIMD build the kernels run (`Path::Auto` except in tests comparing builds).
    path: Path,
    /// The substep for which the motor-lag factors of the `PlantBlock`s hold (NaN: none yet).
    lag_step: f32,
    state: Vec<StateBlock>,
    memory: Vec<ControlBlock>,
    plant: Vec<PlantBlock>,
    gains: Vec<GainBlock>,
}

fn check_len(
    what: &'static str,
    data: &[f32],
    rows: usize,
    cols: usize,
) -> Result<(), DynamicsError> {
    if data.len() == rows * cols {
        Ok(())
    } else {
        Err(DynamicsError::Shape {
            what,
            rows,
            cols,
            expected: rows * cols,
            got: data.len(),
        })
    }
}

fn check_finite(what: &'static str, data: &[f32]) -> Result<(), DynamicsError> {
    // x * 0 is (+-)0 for a finite x and NaN for NaN and +-inf; sixteen independent accumulators
    // let this vectorise (an early-exit search does not). The search below runs only on failure.
    let mut acc = [0.0f32; 16];
    let mut chunks = data.chunks_exact(16);
    for c in &mut chunks {
        for i in 0..16 {
            acc[i] += c[i] * 0.0;
        }
    }
    let tail_ok = chunks.remainder().iter().all(|v| v.is_finite());
    if tail_ok && acc.iter().all(|&a| a == 0.0) {
        return Ok(());
    }
    match data.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(DynamicsError::NonFinite {
            what,
            index,
            value: data[index],
        }),
    }
}

fn check_input(
    what: &'static str,
    data: &[f32],
    rows: usize,
    cols: usize,
) -> Result<(), DynamicsError> {
    check_len(what, data, rows, cols)?;
    check_finite(what, data)
}

fn check_time(what: &'static str, v: f32) -> Result<(), DynamicsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(DynamicsError::BadScalar {
            what,
            rule: "finite and > 0 s",
            got: f64::from(v),
        })
    }
}

impl QuadrotorBatch {
    /// `num_envs` vehicles drawn from `params` (per-env randomisation from (seed, env index) when
    /// enabled), integrated with substeps of at most about `physics_dt` seconds, all at rest,
    /// level, at the origin with yaw 0 and rotors at hover speed until [`Self::reset`].
    pub fn new(
        num_envs: usize,
        params: QuadrotorParams,
        physics_dt: f32,
        seed: u64,
    ) -> Result<Self, DynamicsError> {
        if num_envs == 0 || num_envs > asyncnav_core::MAX_ENVS {
            return Err(DynamicsError::BadScalar {
                what: "num_envs",
                rule: "in [1, 1048576] (asyncnav_core::MAX_ENVS)",
                got: num_envs as f64,
            });
        }
        params.validate()?;
        check_time("physics_dt", physics_dt)?;
        let blocks = num_envs.div_ceil(LANES);
        let nominal = EnvDraw::sample(
            &QuadrotorParams {
                randomization: Default::default(),
                ..params
            },
            0,
            0,
        );
        let mut plant = Vec::with_capacity(blocks);
        let mut gains = Vec::with_capacity(blocks);
        for b in 0..blocks {
            let mut pb = PlantBlock::zeroed();
            let mut gb = GainBlock {
                velocity: [ZERO; 3],
                integral: [ZERO; 3],
                attitude: [ZERO; 3],
                rate: [ZERO; 3],
                attitude_over_rate: [ZERO; 3],
            };
            for l in 0..LANES {
                let env = b * LANES + l;
                let draw = if env < num_envs {
                    EnvDraw::sample(&params, seed, env as u64)
                } else {
                    nominal
                };
                draw.store(l, params.arm_length, &mut pb, &mut gb);
            }
            plant.push(pb);
            gains.push(gb);
        }
        let mut batch = Self {
            num_envs,
            params,
            physics_dt,
            seed,
            integrator: Integrator::default(),
            schedule: Schedule::Team,
            path: Path::Auto,
            lag_step: f32::NAN,
            state: vec![StateBlock::zeroed(); blocks],
            memory: vec![ControlBlock::zeroed(); blocks],
            plant,
            gains,
        };
        let zeros3 = vec![0.0; num_envs * 3];
        let zeros1 = vec![0.0; num_envs];
        batch.reset(&ResetState {
            positions: &zeros3,
            yaws: &zeros1,
            velocities: None,
            angular_velocities: None,
            rotor_thrusts: None,
        })?;
        Ok(batch)
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// The parameters the batch was built from.
    pub fn params(&self) -> &QuadrotorParams {
        &self.params
    }

    /// The requested physics step, s.
    pub fn physics_dt(&self) -> f32 {
        self.physics_dt
    }

    /// The seed of the per-env randomisation.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The integrator of each physics substep.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Choose the integrator of each physics substep (default RK4).
    pub fn set_integrator(&mut self, integrator: Integrator) {
        self.integrator = integrator;
    }

    /// Choose how multi-threaded steps share the blocks out (for benchmarks).
    pub fn set_schedule(&mut self, schedule: Schedule) {
        self.schedule = schedule;
    }

    /// Run the kernels' baseline or AVX2 build instead of the widest one (tests).
    #[cfg(test)]
    pub(crate) fn set_path(&mut self, path: Path) {
        self.path = path;
    }

    /// Substeps per control step of `dt` seconds: max(1, round(dt / physics_dt)); each is dt / n.
    pub fn substeps(&self, dt: f32) -> usize {
        // `as usize` sends NaN to 0 and saturates: a bad dt reads as 1 or as too many.
        if dt.is_nan() {
            return usize::MAX;
        }
        ((dt / self.physics_dt).round() as usize).max(1)
    }

    /// Put every env at `init` (level at the given yaw), clear the controllers' integral terms and
    /// set their desired headings to the initial yaws. The per-env vehicles are kept.
    pub fn reset(&mut self, init: &ResetState<'_>) -> Result<(), DynamicsError> {
        let n = self.num_envs;
        check_input("positions", init.positions, n, 3)?;
        check_input("yaws", init.yaws, n, 1)?;
        if let Some(v) = init.velocities {
            check_input("velocities", v, n, 3)?;
        }
        if let Some(w) = init.angular_velocities {
            check_input("angular_velocities", w, n, 3)?;
        }
        if let Some(t) = init.rotor_thrusts {
            check_input("rotor_thrusts", t, n, 4)?;
        }
        let max_speed = self.params.max_rotor_speed;
        let gravity = self.params.gravity;
        for (b, ((s, m), p)) in self
            .state
            .iter_mut()
            .zip(self.memory.iter_mut())
            .zip(self.plant.iter())
            .enumerate()
        {
            *s = StateBlock::zeroed();
            *m = ControlBlock::zeroed();
            for l in 0..LANES {
                let env = b * LANES + l;
                let kf = p.thrust_coefficient[l];
                let hover = (p.mass[l] * gravity / (4.0 * kf)).sqrt().min(max_speed);
                s.rotor_speed.iter_mut().for_each(|r| r[l] = hover);
                if env >= n {
                    continue;
                }
                let q = yaw_quaternion(init.yaws[env]);
                for (c, v) in s.quaternion.iter_mut().zip(q) {
                    c[l] = v;
                }
                m.heading[0][l] = init.yaws[env].cos();
                m.heading[1][l] = init.yaws[env].sin();
                for k in 0..3 {
                    s.position[k][l] = init.positions[env * 3 + k];
                    s.velocity[k][l] = init.velocities.map_or(0.0, |v| v[env * 3 + k]);
                    m.reference_velocity[k][l] = s.velocity[k][l];
                    s.angular_velocity[k][l] =
                        init.angular_velocities.map_or(0.0, |w| w[env * 3 + k]);
                }
                if let Some(t) = init.rotor_thrusts {
                    for i in 0..4 {
                        let thrust = clamp(t[env * 4 + i], 0.0, kf * max_speed * max_speed);
                        s.rotor_speed[i][l] = (thrust / kf).sqrt();
                    }
                }
            }
        }
        Ok(())
    }

    /// The vehicles' changing state (rigid body, rotors, controller memory) as f32 words:
    /// [`QuadrotorBatch::restore_state`] on a batch of the same envs and parameters continues
    /// exactly where this one is. The plant and gains are not included: they follow from the
    /// parameters and the seed.
    pub fn state_words(&self) -> Vec<f32> {
        let mut words = Vec::with_capacity(self.state_word_count());
        for (state, memory) in self.state.iter().zip(&self.memory) {
            let (mut state, mut memory) = (*state, *memory);
            for lane in state.lanes_mut().chain(memory.lanes_mut()) {
                words.extend_from_slice(lane);
            }
        }
        words
    }

    /// Length of [`QuadrotorBatch::state_words`].
    pub fn state_word_count(&self) -> usize {
        let (mut state, mut memory) = (StateBlock::zeroed(), ControlBlock::zeroed());
        let lanes = state.lanes_mut().count() + memory.lanes_mut().count();
        self.state.len() * lanes * LANES
    }

    /// Put back a state that [`QuadrotorBatch::state_words`] took.
    pub fn restore_state(&mut self, words: &[f32]) -> Result<(), DynamicsError> {
        let expected = self.state_word_count();
        if words.len() != expected {
            return Err(DynamicsError::Shape {
                what: "vehicle state words",
                rows: 1,
                cols: expected,
                expected,
                got: words.len(),
            });
        }
        // Checked whole before any is copied: a damaged state is refused, not half applied.
        if let Some(index) = words.iter().position(|w| !w.is_finite()) {
            return Err(DynamicsError::NonFinite {
                what: "vehicle state words",
                index,
                value: words[index],
            });
        }
        let mut chunks = words.chunks_exact(LANES);
        for (state, memory) in self.state.iter_mut().zip(self.memory.iter_mut()) {
            for lane in state.lanes_mut().chain(memory.lanes_mut()) {
                lane.copy_from_slice(chunks.next().expect("length checked above"));
            }
        }
        Ok(())
    }

    /// Put env `env` alone at `position` (m, world), level at `yaw` (rad), at rest on its hover
    /// thrust, with its controller's memory cleared; every other env is untouched. This is the
    /// autoreset of one env in a running batch.
    pub fn reset_env(
        &mut self,
        env: usize,
        position: [f32; 3],
        yaw: f32,
    ) -> Result<(), DynamicsError> {
        if env >= self.num_envs {
            return Err(DynamicsError::BadScalar {
                what: "env",
                rule: "< num_envs",
                got: env as f64,
            });
        }
        check_input("position", &position, 1, 3)?;
        check_input("yaw", &[yaw], 1, 1)?;
        let (b, l) = (env / LANES, env % LANES);
        let p = &self.plant[b];
        let hover = (p.mass[l] * self.params.gravity / (4.0 * p.thrust_coefficient[l]))
            .sqrt()
            .min(self.params.max_rotor_speed);
        let (s, m) = (&mut self.state[b], &mut self.memory[b]);
        for k in 0..3 {
            s.position[k][l] = position[k];
            s.velocity[k][l] = 0.0;
            s.angular_velocity[k][l] = 0.0;
            m.integral[k][l] = 0.0;
            m.reference_velocity[k][l] = 0.0;
        }
        for (c, v) in s.quaternion.iter_mut().zip(yaw_quaternion(yaw)) {
            c[l] = v;
        }
        s.rotor_speed.iter_mut().for_each(|r| r[l] = hover);
        m.heading[0][l] = yaw.cos();
        m.heading[1][l] = yaw.sin();
        Ok(())
    }

    /// One control step of `dt` seconds: the Lee controller tracks `velocity_cmd` ((N, 3), m/s,
    /// heading frame, see [`crate::controller`]) with yaw hold, or the yaw rates `yaw_rate`
    /// ((N,), rad/s) when given; then the plant is integrated over [`Self::substeps`] RK4 steps.
    pub fn step(
        &mut self,
        velocity_cmd: &[f32],
        yaw_rate: Option<&[f32]>,
        dt: f32,
    ) -> Result<(), DynamicsError> {
        check_input("velocity_cmd", velocity_cmd, self.num_envs, 3)?;
        if let Some(y) = yaw_rate {
            check_input("yaw_rate", y, self.num_envs, 1)?;
        }
        self.advance(Drive::Velocity(velocity_cmd, yaw_rate), dt)
    }

    /// One open-loop step of `dt` seconds: each rotor's speed command is the speed whose nominal
    /// thrust is the requested one (`thrusts` (N, 4), N, clamped to [0, max rotor thrust]); the
    /// rotors follow with their lag. The controller's memory is left untouched.
    pub fn step_rotors(&mut self, thrusts: &[f32], dt: f32) -> Result<(), DynamicsError> {
        check_input("thrusts", thrusts, self.num_envs, 4)?;
        self.advance(Drive::Rotors(thrusts), dt)
    }

    fn context(&self, dt: f32) -> Result<StepContext, DynamicsError> {
        check_time("dt", dt)?;
        let substeps = self.substeps(dt);
        if substeps > MAX_SUBSTEPS {
            return Err(DynamicsError::BadScalar {
                what: "dt / physics_dt",
                rule: "<= 1000 substeps",
                got: f64::from(dt / self.physics_dt),
            });
        }
        let p = &self.params;
        let c = &p.controller;
        let max_thrust = p.max_rotor_thrust();
        Ok(StepContext {
            shared: PlantShared { gravity: p.gravity },
            model: ControllerModel {
                mass: p.mass,
                inertia: p.inertia,
                inv_thrust_coefficient: 1.0 / p.thrust_coefficient,
                gravity: p.gravity,
                tan_max_tilt: c.max_tilt.tan(),
                min_vertical_accel: c.min_vertical_accel_fraction * p.gravity,
                max_vertical_accel: 0.9 * 4.0 * max_thrust / p.mass,
                integral_limit: c.integral_limit,
                max_rate: c.max_rate,
                drag_linear: p.drag_linear,
                drag_quadratic: p.drag_quadratic,
                mixer: MixerGeometry {
                    arm_length: p.arm_length,
                    yaw_ratio: p.moment_coefficient / p.thrust_coefficient,
                    max_thrust,
                },
            },
            dt,
            h: dt / substeps as f32,
            substeps,
            num_envs: self.num_envs,
            integrator: self.integrator,
            path: self.path,
        })
    }

    fn advance(&mut self, drive: Drive<'_>, dt: f32) -> Result<(), DynamicsError> {
        let ctx = self.context(dt)?;
        if ctx.h != self.lag_step {
            for p in &mut self.plant {
                p.set_substep(ctx.h);
            }
            self.lag_step = ctx.h;
        }
        let (state, memory, plant, gains) =
            (&mut self.state, &mut self.memory, &self.plant, &self.gains);
        let threads = asyncnav_core::num_threads();
        if threads == 1 {
            // One worker: run on the calling thread and save the hand-off to the pool and back
            // (two thread wake-ups, measured at about a quarter of a 4096-env step here).
            run_task(state, memory, plant, gains, 0, drive, &ctx);
            return Ok(());
        }
        match self.schedule {
            Schedule::Team => {
                // Tasks of BLOCKS_PER_TASK blocks claimed by the caller and the team's spinning
                // workers: a step is about 80 us, so a worker must be awake to help at all.
                let claims = asyncnav_core::Claims::new(
                    state
                        .chunks_mut(BLOCKS_PER_TASK)
                        .zip(memory.chunks_mut(BLOCKS_PER_TASK))
                        .zip(plant.chunks(BLOCKS_PER_TASK))
                        .zip(gains.chunks(BLOCKS_PER_TASK)),
                );
                asyncnav_core::team().run(claims.len(), &|task| {
                    let (((s, m), p), g) = claims.take(task);
                    run_task(s, m, p, g, task * BLOCKS_PER_TASK, drive, &ctx);
                });
            }
            Schedule::Pool => asyncnav_core::install(|| {
                state
                    .par_chunks_mut(BLOCKS_PER_TASK)
                    .zip(memory.par_chunks_mut(BLOCKS_PER_TASK))
                    .zip(plant.par_chunks(BLOCKS_PER_TASK))
                    .zip(gains.par_chunks(BLOCKS_PER_TASK))
                    .enumerate()
                    .for_each(|(task, (((s, m), p), g))| {
                        let first = task * BLOCKS_PER_TASK;
                        run_task(s, m, p, g, first, drive, &ctx);
                    });
            }),
        }
        Ok(())
    }

    /// Copy a state array into `out` (row-major (N, columns)).
    pub fn write_state(&self, field: StateField, out: &mut [f32]) -> Result<(), DynamicsError> {
        let cols = field.columns();
        check_len("out", out, self.num_envs, cols)?;
        for (env, row) in out.chunks_exact_mut(cols).enumerate() {
            let (s, p, l) = (
                &self.state[env / LANES],
                &self.plant[env / LANES],
                env % LANES,
            );
            for (k, o) in row.iter_mut().enumerate() {
                *o = match field {
                    StateField::Position => s.position[k][l],
                    StateField::Velocity => s.velocity[k][l],
                    StateField::Quaternion => s.quaternion[k][l],
                    StateField::AngularVelocity => s.angular_velocity[k][l],
                    StateField::RotorSpeed => s.rotor_speed[k][l],
                    StateField::RotorThrust => {
                        p.thrust_coefficient[l] * s.rotor_speed[k][l] * s.rotor_speed[k][l]
                    }
                };
            }
        }
        Ok(())
    }

    /// Copy one per-env (possibly randomised) parameter into `out` (row-major (N, columns)).
    pub fn write_sampled(&self, param: SampledParam, out: &mut [f32]) -> Result<(), DynamicsError> {
        let cols = param.columns();
        check_len("out", out, self.num_envs, cols)?;
        for (env, row) in out.chunks_exact_mut(cols).enumerate() {
            let b = env / LANES;
            param.read(&self.plant[b], &self.gains[b], env % LANES, row);
        }
        Ok(())
    }
}
