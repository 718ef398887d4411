//! The asynchronous navigation simulator (paper Sections III-B, III-C, V): perception timing,
//! rewards and episodes, batched over environments.

pub mod env;
mod error;
pub mod reward;
pub mod schedule;
pub mod task;

pub use env::{NavBatch, NavConfig, Outputs, REWARD_TERMS, STATE_DIM};
pub use error::SimError;
pub use reward::{Outcome, RewardConfig, RewardTerms};
pub use schedule::{LatencyDistribution, PerceptionSchedule, Tick, Timing, TimingConfig};
pub use task::{Episode, TaskConfig};
