//! Rigid poses and the checked rotation matrices of their quaternions (w, x, y, z); the
//! algebra is [`asyncnav_core::geometry`]'s.

use asyncnav_core::geometry;

use crate::error::LidarError;

/// A rotation matrix, rows first.
pub type Mat3 = [[f32; 3]; 3];

/// The rotation of the quaternion (w, x, y, z), normalised here in f64; a zero or non-finite one
/// is an error naming `what`.
pub fn quat_to_matrix(q: [f32; 4], what: &str) -> Result<Mat3, LidarError> {
    let n2: f64 = q.iter().map(|&v| f64::from(v).powi(2)).sum();
    if !(n2.is_finite() && n2 > 1e-12) {
        return Err(LidarError::BadScan(format!(
            "{what} must be a finite non-zero quaternion (w, x, y, z), got {q:?}"
        )));
    }
    let n = n2.sqrt();
    let m = geometry::rotation(q.map(|v| f64::from(v) / n));
    Ok(m.map(|r| r.map(|v| v as f32)))
}

/// m v.
#[inline(always)]
pub fn apply(m: &Mat3, v: [f32; 3]) -> [f32; 3] {
    geometry::mul(m, v)
}

/// The product a b (apply b, then a).
pub fn compose(a: &Mat3, b: &Mat3) -> Mat3 {
    geometry::compose(a, b)
}

/// A body pose in the world: position (metres) and attitude (w, x, y, z), world-from-body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: [f32; 3],
    pub quaternion: [f32; 4],
}

impl Pose {
    /// Checked rotation matrix of the pose.
    pub fn rotation(&self) -> Result<Mat3, LidarError> {
        if !self.position.iter().all(|v| v.is_finite()) {
            return Err(LidarError::BadScan(format!(
                "position must be finite, got {:?}",
                self.position
            )));
        }
        quat_to_matrix(self.quaternion, "quaternion")
    }
}

/// Where the sensor sits on the body: translation (metres, body frame) and rotation
/// (w, x, y, z), body-from-sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    pub translation: [f32; 3],
    pub rotation: [f32; 4],
}

impl Default for Mount {
    /// At the body origin, axes aligned.
    fn default() -> Self {
        Self {
            translation: [0.0; 3],
            rotation: [1.0, 0.0, 0.0, 0.0],
        }
    }
}
