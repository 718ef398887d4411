//! The observation's state vector: which quantity each entry holds, in one table.
//!
//! [`crate::NavBatch`] writes the vector through these spans, the safety shield reads it
//! through them, and the Python binding exports [`STATE_LAYOUT`] so that Python code names
//! slices instead of typing indices.

use std::ops::Range;

/// One quantity of the state vector: its name and the entries [start, stop) it occupies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateSpan {
    pub name: &'static str,
    pub start: usize,
    pub stop: usize,
}

impl StateSpan {
    /// The entries of the quantity, for indexing a state row.
    pub const fn range(self) -> Range<usize> {
        self.start..self.stop
    }

    /// Number of entries.
    pub const fn len(self) -> usize {
        self.stop - self.start
    }

    /// Whether the span holds no entry (never, for the spans of [`STATE_LAYOUT`]).
    pub const fn is_empty(self) -> bool {
        self.stop == self.start
    }
}

/// Goal minus position in the body frame, m.
pub const GOAL_OFFSET: StateSpan = StateSpan {
    name: "goal_offset",
    start: 0,
    stop: 3,
};
/// Attitude quaternion (w, x, y, z), world-from-body.
pub const QUATERNION: StateSpan = StateSpan {
    name: "quaternion",
    start: 3,
    stop: 7,
};
/// Velocity in the body frame, m/s.
pub const VELOCITY: StateSpan = StateSpan {
    name: "velocity",
    start: 7,
    stop: 10,
};
/// Angular velocity in the body frame, rad/s.
pub const ANGULAR_VELOCITY: StateSpan = StateSpan {
    name: "angular_velocity",
    start: 10,
    stop: 13,
};
/// The previous step's action, clipped to [-1, 1].
pub const PREVIOUS_ACTION: StateSpan = StateSpan {
    name: "previous_action",
    start: 13,
    stop: 16,
};
/// The episode's desired speed, m/s.
pub const DESIRED_SPEED: StateSpan = StateSpan {
    name: "desired_speed",
    start: 16,
    stop: 17,
};

/// Every quantity of the state vector, in the order they lie in it.
pub const STATE_LAYOUT: [StateSpan; 6] = [
    GOAL_OFFSET,
    QUATERNION,
    VELOCITY,
    ANGULAR_VELOCITY,
    PREVIOUS_ACTION,
    DESIRED_SPEED,
];

/// Width of the state vector.
pub const STATE_DIM: usize = STATE_LAYOUT[STATE_LAYOUT.len() - 1].stop;

// The spans tile 0..STATE_DIM in order, without gaps or overlaps.
const _: () = {
    let mut end = 0;
    let mut i = 0;
    while i < STATE_LAYOUT.len() {
        assert!(STATE_LAYOUT[i].start == end && STATE_LAYOUT[i].stop > end);
        end = STATE_LAYOUT[i].stop;
        i += 1;
    }
    assert!(end == STATE_DIM);
};
