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

/// The true (possibly randomised) plant of each lane, with the reciprocals the step needs.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct PlantBlock {
    pub mass: Lane,
    pub inv_mass: Lane,
    pub inertia: [Lane; 3],
    pub inv_inertia: [Lane; 3],
    pub thrust_coefficient: Lane,
    pub moment_coefficient: Lane,
    pub motor_time_constant: Lane,
    pub inv_motor_time_constant: Lane,
    /// 1 - exp(-h / tau_m) for the substep h of the last semi-implicit step (exact motor lag).
    pub motor_lag_factor: Lane,
    pub drag_linear: [Lane; 3],
    pub drag_quadratic: Lane,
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

    /// Write this draw into lane `l` of a plant block and a gain block.
    pub(crate) fn store(&self, l: usize, plant: &mut PlantBlock, gains: &mut GainBlock) {
        plant.mass[l] = self.mass;
        plant.inv_mass[l] = 1.0 / self.mass;
        for k in 0..3 {
            plant.inertia[k][l] = self.inertia[k];
            plant.inv_inertia[k][l] = 1.0 / self.inertia[k];
            plant.drag_linear[k][l] = self.drag_linear[k];
            gains.velocity[k][l] = self.velocity_gain[k];
            gains.integral[k][l] = self.integral_gain[k];
            gains.attitude[k][l] = self.attitude_gain[k];
            gains.rate[k][l] = self.rate_gain[k];
            gains.attitude_over_rate[k][l] = self.attitude_gain[k] / self.rate_gain[k];
        }
        plant.thrust_coefficient[l] = self.thrust_coefficient;
        plant.moment_coefficient[l] = self.moment_coefficient;
        plant.motor_time_constant[l] = self.motor_time_constant;
        plant.inv_motor_time_constant[l] = 1.0 / self.motor_time_constant;
        plant.drag_quadratic[l] = self.drag_quadratic;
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
