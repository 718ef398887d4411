//! The one error type of the mapping crate.

/// Why a mapping kernel could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MappingError {
    /// A parameter is out of its domain; the message names the rule.
    #[error("invalid mapping parameters: {0}")]
    InvalidParams(String),
    /// Buffers whose lengths do not fit one another.
    #[error("{what} must have length {expected}, got {got}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A NaN or an infinity where only finite values make sense.
    #[error("{what} holds non-finite values")]
    NonFinite { what: &'static str },
    /// A negative cost: Dijkstra needs costs >= 0.
    #[error("cell costs must be >= 0, got {value} at cell {cell}")]
    NegativeCost { cell: usize, value: f64 },
}
