//! Structure-of-arrays storage in blocks of [`LANES`] envs ("AoSoA").
//!
//! Every quantity of a block is a `[f32; LANES]` lane array, so the kernels' operations over the
//! lanes of a block compile to SIMD code, and blocks are independent units handed to workers.
//! A batch whose size is not a multiple of `LANES` pads its last block with inert envs (nominal
//! vehicle hovering at the origin, zero commands) whose results are never read.

use crate::params::QuadrotorParams;
use asyncnav_core::EnvRng;

/// Envs per block: one AVX-512 register of f32 (two AVX2 registers).
pub const LANES: usize = 16;

/// One f32 per lane.
pub(crate) type Lane = [f32; LANES];

pub(crate) const ZERO: Lane = [0.0; LANES];

/// The rigid body and its rotors, per lane. World frame for position/velocity, body frame for the
/// angular velocity, (w, x, y, z) world-from-body for the attitude.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct StateBlock {
    pub position: [Lane; 3],
    pub velocity: [Lane; 3],
    pub quaternion: [Lane; 4],
    pub angular_velocity: [Lane; 3],
    /// rad/s, rotor order of [`QuadrotorParams`].
    pub rotor_speed: [Lane; 4],
}

/// The controller's memory, per lane.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct ControlBlock {
    /// Integral term as an acceleration (k_i times the integrated velocity error), m/s^2, world.
    pub integral: [Lane; 3],
    /// Desired heading as a unit vector (cos yaw_d, sin yaw_d) in the world xy plane.
    pub heading: [Lane; 2],
    /// Velocity of the reference model the integral acts against, m/s, world.
    pub reference_velocity: [Lane; 3],
}

/// The true (possibly randomised) plant of each lane, and the per-lane constants of the
/// right-hand side folded from it once (see `crate::model`).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct PlantBlock {
    pub mass: Lane,
    pub inertia: [Lane; 3],
    pub thrust_coefficient: Lane,
    pub moment_coefficient: Lane,
    pub motor_time_constant: Lane,
    pub drag_linear: [Lane; 3],
    pub drag_quadratic: Lane,
    /// k_f / m.
    pub thrust_over_mass: Lane,
    /// (l k_f / J_x, l k_f / J_y, k_m / J_z): angular acceleration per (rad/s)^2 of the rotor
    /// speed differentials.
    pub rotor_accel: [Lane; 3],
    /// ((J_y - J_z) / J_x, (J_z - J_x) / J_y, (J_x - J_y) / J_z): Euler's equations.
    pub euler: [Lane; 3],
    /// D / m per body axis.
    pub drag_over_mass: [Lane; 3],
    /// c_q / m.
    pub quadratic_over_mass: Lane,
    /// Exact motor lag over the substep h of the last step: exp(-h / (2 tau_m)), exp(-h / tau_m)
    /// and 1 - exp(-h / tau_m) (see [`PlantBlock::set_substep`]).
    pub motor_decay_half: Lane,
    pub motor_decay: Lane,
    pub motor_lag_gain: Lane,
}

impl PlantBlock {
    pub(crate) fn zeroed() -> Self {
        Self {
            mass: ZERO,
            inertia: [ZERO; 3],
            thrust_coefficient: ZERO,
            moment_coefficient: ZERO,
            motor_time_constant: ZERO,
            drag_linear: [ZERO; 3],
            drag_quadratic: ZERO,
            thrust_over_mass: ZERO,
            rotor_accel: [ZERO; 3],
            euler: [ZERO; 3],
            drag_over_mass: [ZERO; 3],
            quadratic_over_mass: ZERO,
            motor_decay_half: ZERO,
            motor_decay: ZERO,
            motor_lag_gain: ZERO,
        }
    }

    /// The motor-lag factors for substeps of `h` seconds (in f64, rounded once).
    pub(crate) fn set_substep(&mut self, h: f32) {
        for l in 0..LANES {
            let r = -f64::from(h) / f64::from(self.motor_time_constant[l]);
            self.motor_decay_half[l] = (0.5 * r).exp() as f32;
            self.motor_decay[l] = r.exp() as f32;
            self.motor_lag_gain[l] = -r.exp_m1() as f32;
        }
    }
}

/// The controller gains of each lane (possibly randomised).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct GainBlock {
    pub velocity: [Lane; 3],
    pub integral: [Lane; 3],
    pub attitude: [Lane; 3],
    pub rate: [Lane; 3],
    /// attitude / rate, 1/s (the rate reference per rad of attitude error).
    pub attitude_over_rate: [Lane; 3],
}

impl StateBlock {
    /// Every lane array of the block, in field order (what a snapshot holds).
    pub(crate) fn lanes_mut(&mut self) -> impl Iterator<Item = &mut Lane> {
        self.position
            .iter_mut()
            .chain(&mut self.velocity)
            .chain(&mut self.quaternion)
            .chain(&mut self.angular_velocity)
            .chain(&mut self.rotor_speed)
    }

    pub(crate) fn zeroed() -> Self {
        Self {
            position: [ZERO; 3],
            velocity: [ZERO; 3],
            quaternion: [[1.0; LANES], ZERO, ZERO, ZERO],
            angular_velocity: [ZERO; 3],
            rotor_speed: [ZERO; 4],
        }
    }
}

impl ControlBlock {
    /// Every lane array of the block, in field order (what a snapshot holds).
    pub(crate) fn lanes_mut(&mut self) -> impl Iterator<Item = &mut Lane> {
        self.integral
            .iter_mut()
            .chain(&mut self.heading)
            .chain(&mut self.reference_velocity)
    }

    pub(crate) fn zeroed() -> Self {
        Self {
            integral: [ZERO; 3],
            heading: [[1.0; LANES], ZERO],
            reference_velocity: [ZERO; 3],
        }
    }
}

/// The randomised values of one env, in the order of [`SampledParam`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct EnvDraw {
    pub mass: f32,
    pub inertia: [f32; 3],
    pub thrust_coefficient: f32,
    pub moment_coefficient: f32,
    pub motor_time_constant: f32,
    pub drag_linear: [f32; 3],
    pub drag_quadratic: f32,
    pub velocity_gain: [f32; 3],
    pub integral_gain: [f32; 3],
    pub attitude_gain: [f32; 3],
    pub rate_gain: [f32; 3],
}

fn scale(rng: &mut EnvRng, nominal: f32, width: f32) -> f32 {
    // Always draw, so that the stream position of every quantity does not depend on which
    // widths are zero: turning one on leaves the others' draws unchanged.
    let u = rng.symmetric();
    nominal * (1.0 + width * u)
}

fn scale3(rng: &mut EnvRng, nominal: [f32; 3], width: f32) -> [f32; 3] {
    nominal.map(|n| scale(rng, n, width))
}

impl EnvDraw {
    /// The vehicle of env `env_index`: the nominal one when randomisation is off.
    pub(crate) fn sample(params: &QuadrotorParams, seed: u64, env_index: u64) -> Self {
        let r = &params.randomization;
        let c = &params.controller;
        let mut rng = EnvRng::for_env(seed, env_index);
        Self {
            mass: scale(&mut rng, params.mass, r.mass),
            inertia: scale3(&mut rng, params.inertia, r.inertia),
            thrust_coefficient: scale(&mut rng, params.thrust_coefficient, r.motor_constants),
            moment_coefficient: scale(&mut rng, params.moment_coefficient, r.motor_constants),
            motor_time_constant: scale(&mut rng, params.motor_time_constant, r.motor_time_constant),
            // One factor for the three axes keeps the drag's shape (and isotropic drag
            // isotropic, which the step exploits).
            drag_linear: {
                let f = scale(&mut rng, 1.0, r.drag);
                params.drag_linear.map(|d| d * f)
            },
            drag_quadratic: scale(&mut rng, params.drag_quadratic, r.drag),
            velocity_gain: scale3(&mut rng, c.velocity_gain, r.gains),
            integral_gain: scale3(&mut rng, c.integral_gain, r.gains),
            attitude_gain: scale3(&mut rng, c.attitude_gain, r.gains),
            rate_gain: scale3(&mut rng, c.rate_gain, r.gains),
        }
    }

    /// Write this draw into lane `l` of a plant block and a gain block (`arm_length`: the shared
    /// rotor arm, m).
    pub(crate) fn store(
        &self,
        l: usize,
        arm_length: f32,
        plant: &mut PlantBlock,
        gains: &mut GainBlock,
    ) {
        let j = self.inertia;
        plant.mass[l] = self.mass;
        for k in 0..3 {
            plant.inertia[k][l] = j[k];
            plant.drag_linear[k][l] = self.drag_linear[k];
            plant.drag_over_mass[k][l] = self.drag_linear[k] / self.mass;
            gains.velocity[k][l] = self.velocity_gain[k];
            gains.integral[k][l] = self.integral_gain[k];
            gains.attitude[k][l] = self.attitude_gain[k];
            gains.rate[k][l] = self.rate_gain[k];
            gains.attitude_over_rate[k][l] = self.attitude_gain[k] / self.rate_gain[k];
        }
        plant.thrust_coefficient[l] = self.thrust_coefficient;
        plant.moment_coefficient[l] = self.moment_coefficient;
        plant.motor_time_constant[l] = self.motor_time_constant;
        plant.drag_quadratic[l] = self.drag_quadratic;
        plant.thrust_over_mass[l] = self.thrust_coefficient / self.mass;
        plant.quadratic_over_mass[l] = self.drag_quadratic / self.mass;
        let arm_kf = arm_length * self.thrust_coefficient;
        plant.rotor_accel[0][l] = arm_kf / j[0];
        plant.rotor_accel[1][l] = arm_kf / j[1];
        plant.rotor_accel[2][l] = self.moment_coefficient / j[2];
        plant.euler[0][l] = (j[1] - j[2]) / j[0];
        plant.euler[1][l] = (j[2] - j[0]) / j[1];
        plant.euler[2][l] = (j[0] - j[1]) / j[2];
    }
}

/// A per-env randomised quantity that [`crate::QuadrotorBatch::write_sampled`] can report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampledParam {
    /// kg, 1 column.
    Mass,
    /// kg m^2, 3 columns (x, y, z).
    Inertia,
    /// N/(rad/s)^2, 1 column.
    ThrustCoefficient,
    /// N m/(rad/s)^2, 1 column.
    MomentCoefficient,
    /// s, 1 column.
    MotorTimeConstant,
    /// N s/m, 3 columns (body x, y, z).
    DragLinear,
    /// N s^2/m^2, 1 column.
    DragQuadratic,
    /// 1/s, 3 columns.
    VelocityGain,
    /// 1/s^2, 3 columns.
    IntegralGain,
    /// N m/rad, 3 columns.
    AttitudeGain,
    /// N m s/rad, 3 columns.
    RateGain,
}

impl SampledParam {
    /// Every quantity, in a fixed order.
    pub const ALL: [SampledParam; 11] = [
        Self::Mass,
        Self::Inertia,
        Self::ThrustCoefficient,
        Self::MomentCoefficient,
        Self::MotorTimeConstant,
        Self::DragLinear,
        Self::DragQuadratic,
        Self::VelocityGain,
        Self::IntegralGain,
        Self::AttitudeGain,
        Self::RateGain,
    ];

    /// The name used in Python (`QuadrotorBatch.sampled_params()` keys, `QuadrotorParams` fields).
    pub fn name(self) -> &'static str {
        match self {
            Self::Mass => "mass",
            Self::Inertia => "inertia",
            Self::ThrustCoefficient => "thrust_coefficient",
            Self::MomentCoefficient => "moment_coefficient",
            Self::MotorTimeConstant => "motor_time_constant",
            Self::DragLinear => "drag_linear",
            Self::DragQuadratic => "drag_quadratic",
            Self::VelocityGain => "velocity_gain",
            Self::IntegralGain => "integral_gain",
            Self::AttitudeGain => "attitude_gain",
            Self::RateGain => "rate_gain",
        }
    }

    /// Columns per env.
    pub fn columns(self) -> usize {
        match self {
            Self::Mass
            | Self::ThrustCoefficient
            | Self::MomentCoefficient
            | Self::MotorTimeConstant
            | Self::DragQuadratic => 1,
            _ => 3,
        }
    }

    pub(crate) fn read(self, plant: &PlantBlock, gains: &GainBlock, l: usize, out: &mut [f32]) {
        let three = |a: &[Lane; 3], out: &mut [f32]| {
            for k in 0..3 {
                out[k] = a[k][l];
            }
        };
        match self {
            Self::Mass => out[0] = plant.mass[l],
            Self::Inertia => three(&plant.inertia, out),
            Self::ThrustCoefficient => out[0] = plant.thrust_coefficient[l],
            Self::MomentCoefficient => out[0] = plant.moment_coefficient[l],
            Self::MotorTimeConstant => out[0] = plant.motor_time_constant[l],
            Self::DragLinear => three(&plant.drag_linear, out),
            Self::DragQuadratic => out[0] = plant.drag_quadratic[l],
            Self::VelocityGain => three(&gains.velocity, out),
            Self::IntegralGain => three(&gains.integral, out),
            Self::AttitudeGain => three(&gains.attitude, out),
            Self::RateGain => three(&gains.rate, out),
        }
    }
}
