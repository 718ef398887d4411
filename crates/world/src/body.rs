//! The vehicle's body as a box at its attitude (arms and guards), tested against every
//! obstacle of a world: a distance query first rules out everything farther than the box's
//! half-diagonal, then parry3d's exact box tests decide among the rest.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::query::intersection_test;
use parry3d::shape::Cuboid;

use crate::error::WorldError;
use crate::parry_backend::{cuboid_of, pose_of};
use crate::prism::{Prism, PrismKernel};
use crate::world::{Backend, World};

impl World {
    /// Whether a box of half side lengths `half` (m, >= 0, in the body frame), centred at
    /// `center` and turned by the unit quaternion `rotation` (w, x, y, z; body to world),
    /// touches an obstacle or the ground z = 0.
    pub fn box_collides(
        &self,
        center: [f32; 3],
        rotation: [f32; 4],
        half: [f32; 3],
    ) -> Result<bool, WorldError> {
        if !center.iter().chain(&rotation).all(|v| v.is_finite()) {
            return Err(WorldError::BadQuery(format!(
                "the body's centre and rotation must be finite, got {center:?} and {rotation:?}"
            )));
        }
        if !half.iter().all(|h| h.is_finite() && *h >= 0.0) {
            return Err(WorldError::BadQuery(format!(
                "the body's half sides must be finite and >= 0, got {half:?}"
            )));
        }
        let norm = rotation.iter().map(|c| c * c).sum::<f32>().sqrt();
        if norm < 1e-6 {
            return Err(WorldError::BadQuery(format!(
                "the body's rotation must be a non-zero quaternion (w, x, y, z), got {rotation:?}"
            )));
        }
        let [w, x, y, z] = rotation;
        let q = Rotation::from_xyzw(x, y, z, w).normalize();
        // The ground: the lowest corner, from the world-z row of the rotation.
        let up = q.inverse() * Vector::Z;
        let reach_down = up.x.abs() * half[0] + up.y.abs() * half[1] + up.z.abs() * half[2];
        if center[2] - reach_down <= 0.0 {
            return Ok(true);
        }
        let bound = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt();
        let mut nearest = [0.0f32];
        self.distance_to(&[center], Backend::Kernel, false, &mut nearest)?;
        if nearest[0] > bound {
            return Ok(false);
        }
        let pose = Pose::from_parts(Vector::from(center), q);
        let body = Cuboid::new(Vector::from(half));
        let hits_prism = |p: &Prism| {
            PrismKernel::from(p).distance(center) <= bound
                && intersection_test(&pose, &body, &pose_of(p), &cuboid_of(p))
                    .is_ok_and(|i| i.intersecting)
        };
        Ok(self.static_prisms().iter().any(hits_prism)
            || self
                .moving_obstacles()
                .iter()
                .any(|m| hits_prism(&m.at(self.time())))
            || self.shape_scene().intersects(&pose, &body)
            || self
                .moving_scene()
                .is_some_and(|m| m.intersects(&pose, &body)))
    }
}
