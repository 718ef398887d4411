//! The one error type of the simulator crate.

/// A configuration value out of its domain; the message names the field and the rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("invalid simulator configuration: {0}")]
    InvalidConfig(String),
}

pub(crate) fn invalid<T>(msg: String) -> Result<T, SimError> {
    Err(SimError::InvalidConfig(msg))
}
