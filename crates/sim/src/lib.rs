//! The asynchronous navigation simulator (paper Sections III-B, III-C, V): perception timing,
//! rewards and episodes, batched over environments.

mod bytes;
mod config;
pub mod env;
mod error;
pub mod reward;
pub mod schedule;
pub mod state;
pub mod task;

pub use config::{EpisodeStreams, NavConfig, SensorKind, grid_pattern_for};
pub use env::{NavBatch, Outputs};
pub use error::SimError;
pub use reward::{Outcome, REWARD_TERM_NAMES, REWARD_TERMS, RewardConfig, RewardTerms};
pub use schedule::{LatencyDistribution, PerceptionSchedule, Tick, Timing, TimingConfig};
pub use state::{STATE_DIM, STATE_LAYOUT, StateSpan};
pub use task::{Episode, GivenWorld, TaskConfig, Walker};
