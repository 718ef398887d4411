//! A simulated LiDAR over asyncnav worlds: the Livox Mid-360-like non-repetitive pattern
//! (see [`pattern`] for how it approximates the vendor's and where it differs) or a fixed grid,
//! frames at `rate_hz`, range limits, seeded range noise and dropout, a mount on the body.
//!
//! Scans return ranges along the frame's sensor-frame directions, points in the body frame
//! (FLU), batches over many envs in parallel, and a fused scan -> pseudo-image path that
//! casts only the rays the image grid sees ([`asyncnav_pillar::RayPillarizer`]). Rays follow
//! the full attitude of the body. All rays of a frame share the sensor's origin, so every scan
//! uses the world's per-scan azimuth index ([`asyncnav_world::SectorIndex`]).

mod error;
mod noise;
pub mod pattern;
mod rotation;
mod sensor;

#[cfg(test)]
mod tests;

pub use error::LidarError;
pub use noise::NoiseModel;
pub use pattern::{DEFAULT_GRID_AZIMUTH, DEFAULT_GRID_ELEVATION, MID360_CYCLE_FRAMES, Pattern};
pub use rotation::{Mount, Pose};
pub use sensor::{Lidar, LidarConfig};
