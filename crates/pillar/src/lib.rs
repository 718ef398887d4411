//! Spherical pillar pseudo-image of a LiDAR point cloud (paper Section III-A, Eq. 1-2).
//!
//! A point (x, y, z) in the body frame has r = |p|, theta = atan2(y, x) and phi = arccos(z / r)
//! (from +Z). The grid bins theta and phi; each pixel holds the smallest r of its points, capped
//! at r_max, and r_max when empty. [`PillarGrid::pillarize`] bins arbitrary clouds;
//! [`RayPillarizer`] bins ranges along fixed directions (a simulated LiDAR) without any angle.

mod classify;
mod error;
mod fast_angle;
mod grid;
mod kernel;
mod rays;

pub use error::PillarError;
pub use fast_angle::{ANGLE_MARGIN, ATAN2_MAX_ERROR, atan2_approx};
pub use grid::PillarGrid;
pub use kernel::CloudView;
pub use rays::RayPillarizer;

#[cfg(test)]
mod tests;
