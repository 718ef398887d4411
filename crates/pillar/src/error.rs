//! The one error type of the pillar crate.

/// Why a grid could not be built or a cloud could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PillarError {
    /// A grid parameter is out of its domain; the message names the parameter and the rule.
    #[error("invalid pillar grid: {0}")]
    InvalidGrid(String),
    /// A point buffer whose layout is not (N, C) with C >= 3.
    #[error("points must be (N, C) with C >= 3 columns x, y, z, {0}")]
    BadCloud(String),
    /// An output buffer or a range vector of the wrong length.
    #[error("{what} must have length {expected}, got {got}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}
