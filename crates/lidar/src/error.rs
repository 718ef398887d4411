//! The one error type of the lidar crate.

use asyncnav_pillar::PillarError;
use asyncnav_world::WorldError;

/// Why a sensor could not be built or a scan not taken. Every message names what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LidarError {
    /// A constructor argument out of its domain.
    #[error("invalid lidar parameter: {0}")]
    BadConfig(String),
    /// A pose, time or batch argument out of its domain.
    #[error("{0}")]
    BadScan(String),
    /// Buffers of inconsistent lengths.
    #[error("{what} must have length {expected}, got {got}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Pillar(#[from] PillarError),
}
