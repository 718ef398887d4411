//! A run-time safety filter between a navigation policy and the low-level velocity controller.
//!
//! It reads only what the policy reads: the latest pillar pseudo-image (the nearest return per
//! azimuth column becomes one horizontal obstacle point, moved by `-v * aoi` for the flight
//! since the frame), and the state (velocity, goal offset, attitude). A forward model of the
//! velocity tracking (dead time, then a first-order approach to the command with the
//! acceleration norm capped) predicts the horizontal path a command would fly over the
//! horizon. A command whose path keeps `radius` from every point, and inside the flight band
//! when one is given, passes unchanged. Otherwise the filter takes the safe candidate nearest
//! the command (directions across the field of view at fractions of the commanded speed); it
//! stops only when no moving candidate is safe, and takes the roomiest candidate when none is.
//!
//! Frames: the image, velocity and goal offset are body-frame, the action heading-frame; the
//! filter neglects the tilt between the two. The state rows are the simulator's, laid out as
//! [`asyncnav_sim::STATE_LAYOUT`] says.

mod error;
mod filter;
#[cfg(test)]
mod tests;

pub use error::ShieldError;
pub use filter::{ACTION_DIM, STATE_DIM, ShieldParams, filter_batch};
