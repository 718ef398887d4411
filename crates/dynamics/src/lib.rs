//! Batched rigid-body quadrotor dynamics and a Lee velocity controller.
//!
//! [`QuadrotorBatch`] holds the vehicles of many envs in structure-of-arrays blocks
//! ([`LANES`] envs each) and steps them on the shared worker pool: one call is one 100 Hz control
//! step (controller once, then RK4 physics substeps under a zero-order hold of the rotor
//! commands). Equations: [`model`] docs; controller and its command frame:
//! [`controller`] docs; rotor layout and defaults: [`QuadrotorParams`].
//! Conventions (those of every asyncnav crate): SI units, world x forward / y left / z up, body
//! FLU, quaternions (w, x, y, z) world-from-body, f32 everywhere; the rotation algebra is
//! [`asyncnav_core::geometry`]'s.

// The kernels index a dozen lane arrays by the same lane number; a range loop is the clearest form
// and the one LLVM vectorises.
#![allow(clippy::needless_range_loop)]

mod batch;
mod blocks;
pub mod controller;
mod error;
mod kernel;
mod math;
mod mixer;
pub mod model;
mod params;
mod simd;

pub use asyncnav_core::EnvRng;
pub use batch::{
    DEFAULT_CONTROL_DT, DEFAULT_PHYSICS_DT, DEFAULT_SEED, MAX_SUBSTEPS, QuadrotorBatch, ResetState,
    Schedule, StateField,
};
pub use blocks::{LANES, SampledParam};
pub use error::DynamicsError;
pub use model::Integrator;
pub use params::{ControllerParams, QuadrotorParams, Randomization};

#[cfg(test)]
mod tests;
