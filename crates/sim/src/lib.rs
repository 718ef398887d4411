//! The asynchronous navigation simulator (paper Sections III-B, III-C, V): perception timing,
//! rewards and episodes, batched over environments.

mod error;
pub mod reward;
pub mod schedule;

pub use error::SimError;
pub use reward::{Outcome, RewardConfig, RewardTerms};
pub use schedule::{PerceptionSchedule, Tick, Timing, TimingConfig};
