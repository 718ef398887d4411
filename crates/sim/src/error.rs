//! The one error type of the simulator crate.

/// Why a batch could not be built, reset or stepped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A configuration or argument out of its domain; the message names the field and the rule.
    #[error("invalid simulator configuration: {0}")]
    InvalidConfig(String),
    /// A component (world, LiDAR, vehicle) refused a call the simulator made; the message is
    /// the component's own.
    #[error("{component}: {message}")]
    Component {
        component: &'static str,
        message: String,
    },
}

impl SimError {
    /// Wrap a component's error, naming the component.
    pub(crate) fn component(component: &'static str, e: impl std::fmt::Display) -> Self {
        Self::Component {
            component,
            message: e.to_string(),
        }
    }
}

pub(crate) fn invalid<T>(msg: String) -> Result<T, SimError> {
    Err(SimError::InvalidConfig(msg))
}
