//! The one error type of the dynamics crate.

/// Why a batch could not be built, reset or stepped. Every variant is a bad argument.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// A vehicle, controller or randomisation parameter out of its domain; the message names the
    /// parameter and the rule.
    #[error("invalid quadrotor parameter: {0}")]
    InvalidParams(String),
    /// A buffer of the wrong length for `num_envs` rows of `cols` columns.
    #[error("{what} must be ({rows}, {cols}) (length {expected}), got length {got}")]
    Shape {
        what: &'static str,
        rows: usize,
        cols: usize,
        expected: usize,
        got: usize,
    },
    /// A NaN or infinite value in a command or a reset state.
    #[error("{what} must be finite, got {value} at flat index {index}")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f32,
    },
    /// A time step that is not finite and > 0, or an env count of zero.
    #[error("{what} must be {rule}, got {got}")]
    BadScalar {
        what: &'static str,
        rule: &'static str,
        got: f64,
    },
}
