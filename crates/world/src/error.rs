//! The one error type of the world crate.

/// Why a world could not be built or queried. Every message names what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A box whose centre, sides or yaw are not finite, or whose sides are not > 0.
    #[error("box {index} is invalid: {reason}")]
    BadBox { index: usize, reason: String },
    /// A shape whose centre, rotation or sizes are out of their domain.
    #[error("shape {index} ({kind}) is invalid: {reason}")]
    BadShape {
        index: usize,
        kind: &'static str,
        reason: String,
    },
    /// A mesh with non-finite vertices, no triangle or an index out of range.
    #[error("mesh {index} is invalid: {reason}")]
    BadMesh { index: usize, reason: String },
    /// A mover whose motion's values are out of their domain.
    #[error("mover {index} ({motion}) is invalid: {reason}")]
    BadMover {
        index: usize,
        motion: &'static str,
        reason: String,
    },
    /// A forest parameter out of its domain.
    #[error("invalid forest parameter: {0}")]
    BadForest(String),
    /// The forest generator could not place the requested prisms outside the keep-clear discs.
    #[error("could only place {placed} of {requested} prisms outside the keep-clear discs")]
    ForestFull { placed: usize, requested: usize },
    /// A query argument (origin, direction, range, point, radius, time) out of its domain.
    #[error("{0}")]
    BadQuery(String),
    /// Buffers of inconsistent lengths.
    #[error("{what} must have length {expected}, got {got}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}
