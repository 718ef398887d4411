//! Obstacles that move, as rapier3d bodies: kinematic ones on scripted paths and dynamic ones
//! that fall or swing under gravity and a joint, stepped by rapier's pipeline on the world's
//! clock.
//!
//! Rapier integrates the dynamic bodies and moves the kinematic ones to where their path puts
//! them at the end of each step; the world's queries read every mover's collider at its pose.
//! A LiDAR frame sees each mover where it was when each ray fired: the scene keeps the poses
//! of its last steps, and a frame's caster interpolates them over the frame's time span
//! ([`MovingScene::frame_movers`]). Dynamic movers collide with the ground and each other,
//! not with the world's static obstacles: a branch swings clear of the trunks it hangs from.

use std::collections::VecDeque;

use parry3d::math::{Pose, Vector};
use parry3d::query::Ray;
use parry3d::shape::SharedShape;
use rapier3d::prelude::{
    BroadPhaseBvh, CCDSolver, ColliderBuilder, ColliderHandle, ColliderSet, ImpulseJointSet,
    IntegrationParameters, IslandManager, MultibodyJointSet, NarrowPhase, PhysicsPipeline,
    RigidBodyBuilder, RigidBodyHandle, RigidBodySet, SoftBodySet, SphericalJointBuilder,
};

use crate::error::WorldError;
use crate::shapes::Shape;

/// Standard gravity, m/s^2, along -z.
pub const GRAVITY: f32 = 9.81;

/// Steps of pose history kept: more than a 10 Hz frame at the 100 Hz control rate.
const HISTORY: usize = 16;

/// How a mover moves. Kinematic paths start at the mover's shape pose at time 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Kinematic: at `velocity` (m/s, world) for ever.
    Straight { velocity: [f32; 3] },
    /// Kinematic: from the shape's centre to `to` (m, world) and back at `speed` m/s, for
    /// ever.
    BackAndForth { to: [f32; 3], speed: f32 },
    /// Dynamic: hangs from `anchor` (m, world) by a rigid link to its centre through a ball
    /// joint, released from rest where the shape is: a branch that swings.
    Hanging { anchor: [f32; 3] },
    /// Dynamic: falls from rest under gravity onto the ground.
    Falling,
}

impl Motion {
    /// "straight", "back_and_forth", "hanging" or "falling".
    pub const fn name(&self) -> &'static str {
        match self {
            Motion::Straight { .. } => "straight",
            Motion::BackAndForth { .. } => "back_and_forth",
            Motion::Hanging { .. } => "hanging",
            Motion::Falling => "falling",
        }
    }

    fn is_kinematic(&self) -> bool {
        matches!(self, Motion::Straight { .. } | Motion::BackAndForth { .. })
    }
}

/// A moving obstacle: a solid shape (its pose at time 0) and how it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mover {
    pub shape: Shape,
    pub motion: Motion,
}

impl Mover {
    /// The shape valid; the motion's values finite, a back-and-forth speed > 0 between two
    /// distinct points, a hanging shape away from its anchor.
    pub fn validate(&self, index: usize) -> Result<(), WorldError> {
        self.shape.validate(index)?;
        let bad = |reason: String| {
            Err(WorldError::BadMover {
                index,
                motion: self.motion.name(),
                reason,
            })
        };
        let finite = |v: [f32; 3]| v.iter().all(|c| c.is_finite());
        match self.motion {
            Motion::Straight { velocity } if !finite(velocity) => {
                bad(format!("velocity must be finite, got {velocity:?}"))
            }
            Motion::BackAndForth { to, speed } => {
                if !finite(to) {
                    bad(format!("to must be finite, got {to:?}"))
                } else if !(speed.is_finite() && speed > 0.0) {
                    bad(format!("speed must be finite and > 0, got {speed}"))
                } else if distance(to, self.shape.center) < 1e-6 {
                    bad(format!("to must differ from the centre, got {to:?}"))
                } else {
                    Ok(())
                }
            }
            Motion::Hanging { anchor } => {
                if !finite(anchor) {
                    bad(format!("anchor must be finite, got {anchor:?}"))
                } else if distance(anchor, self.shape.center) < 1e-3 {
                    bad(format!(
                        "anchor must lie away from the centre, got {anchor:?}"
                    ))
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    /// Where a kinematic mover's centre is at time `t` (s): its path, analytic.
    fn kinematic_center(&self, t: f64) -> [f32; 3] {
        let c = self.shape.center;
        match self.motion {
            Motion::Straight { velocity } => {
                [0, 1, 2].map(|k| (f64::from(c[k]) + f64::from(velocity[k]) * t) as f32)
            }
            Motion::BackAndForth { to, speed } => {
                let length = f64::from(distance(to, c));
                let period = 2.0 * length / f64::from(speed);
                let phase = (t.rem_euclid(period)) * f64::from(speed);
                let s = if phase <= length {
                    phase
                } else {
                    2.0 * length - phase
                } / length;
                [0, 1, 2].map(|k| (f64::from(c[k]) + s * f64::from(to[k] - c[k])) as f32)
            }
            _ => c,
        }
    }
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// The pose at fraction `s` in [0, 1] of the way from `a` to `b` (the rotation slerped only
/// when it turns: a walker's never does).
#[inline]
fn between(a: &Pose, b: &Pose, s: f32) -> Pose {
    if a.rotation == b.rotation {
        Pose::from_parts(a.translation.lerp(b.translation, s), a.rotation)
    } else {
        a.lerp(b, s)
    }
}

/// Rapier's state: the sets and the pipeline's workspace.
struct Physics {
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
}

impl Clone for Physics {
    /// The sets cloned; the pipeline, workspace only, made afresh.
    fn clone(&self) -> Self {
        Self {
            params: self.params,
            pipeline: PhysicsPipeline::new(),
            islands: self.islands.clone(),
            broad_phase: self.broad_phase.clone(),
            narrow_phase: self.narrow_phase.clone(),
            bodies: self.bodies.clone(),
            colliders: self.colliders.clone(),
            impulse_joints: self.impulse_joints.clone(),
            multibody_joints: self.multibody_joints.clone(),
            soft_bodies: self.soft_bodies.clone(),
            ccd: self.ccd.clone(),
        }
    }
}

/// A mover's collider shape and its pose over one frame, for the frame's caster.
#[derive(Clone)]
pub(crate) struct FrameMover {
    shape: SharedShape,
    start: Pose,
    end: Pose,
    /// A sphere holding the shape all frame long, relative to the frame's origin.
    center: [f32; 3],
    center_sq: f32,
    radius: f32,
}

impl FrameMover {
    /// The sphere (centre relative to the frame's origin, radius) holding the shape all frame.
    pub(crate) fn bounds(&self) -> ([f32; 3], f32) {
        (self.center, self.radius)
    }

    /// Entry time of the unit ray from `o` along `d`, fired at fraction `s` of the frame, if
    /// below `best`, else `best`.
    #[inline]
    pub(crate) fn cast(&self, o: [f32; 3], d: [f32; 3], s: f32, best: f32) -> f32 {
        let c = self.center;
        let along = c[0] * d[0] + c[1] * d[1] + c[2] * d[2];
        let (c2, r2) = (self.center_sq, self.radius * self.radius);
        // The bounding sphere: behind the origin, beside the ray or beyond `best`.
        if (along < 0.0 && c2 > r2) || c2 - along * along > r2 || along - self.radius > best {
            return best;
        }
        let ray = Ray::new(Vector::from(o), Vector::from(d));
        self.shape
            .cast_ray(&between(&self.start, &self.end, s), &ray, best, true)
            .unwrap_or(best)
    }
}

/// The movers of a world with their rapier bodies, on the world's clock.
#[derive(Clone)]
pub struct MovingScene {
    movers: Vec<Mover>,
    physics: Physics,
    bodies: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    /// Whether any mover is dynamic: without one, the pipeline has nothing to integrate.
    any_dynamic: bool,
    time: f64,
    /// (time, every mover's pose) of the latest steps, newest last.
    history: VecDeque<(f64, Vec<Pose>)>,
}

impl std::fmt::Debug for MovingScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MovingScene")
            .field("movers", &self.movers)
            .field("time", &self.time)
            .finish()
    }
}

impl MovingScene {
    /// The movers (each validated, errors name the first bad one) at time 0, with the ground
    /// as a fixed rapier collider for the dynamic ones to land on.
    pub fn new(movers: Vec<Mover>) -> Result<Self, WorldError> {
        for (k, m) in movers.iter().enumerate() {
            m.validate(k)?;
        }
        let mut physics = Physics {
            params: IntegrationParameters::default(),
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::default(),
            ccd: CCDSolver::new(),
        };
        let ground = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.5)));
        let ground_collider = ColliderBuilder::cuboid(1.0e4, 1.0e4, 0.5);
        physics
            .colliders
            .insert_with_parent(ground_collider, ground, &mut physics.bodies);
        let mut bodies = Vec::with_capacity(movers.len());
        let mut colliders = Vec::with_capacity(movers.len());
        for m in &movers {
            let (pose, shape) = m.shape.to_parry();
            let builder = if m.motion.is_kinematic() {
                RigidBodyBuilder::kinematic_position_based()
            } else {
                RigidBodyBuilder::dynamic()
            };
            // The body sits at the shape's centre; the collider carries the shape's own
            // turn (a cylinder's y-to-z) relative to the body.
            let body_pose = Pose::from_parts(pose.translation, m.shape.pose().rotation);
            let body = physics.bodies.insert(builder.pose(body_pose));
            let local = body_pose.inverse() * pose;
            let collider = ColliderBuilder::new(shape).position(local).density(500.0);
            colliders.push(physics.colliders.insert_with_parent(
                collider,
                body,
                &mut physics.bodies,
            ));
            if let Motion::Hanging { anchor } = m.motion {
                // The anchor as a fixed body; the joint holds the mover's centre at the
                // link's length from it.
                let anchor_body = physics
                    .bodies
                    .insert(RigidBodyBuilder::fixed().translation(Vector::from(anchor)));
                let offset = Vector::from(anchor) - pose.translation;
                let joint = SphericalJointBuilder::new()
                    .local_anchor1(Vector::ZERO)
                    .local_anchor2(body_pose.rotation.inverse() * offset);
                physics
                    .impulse_joints
                    .insert(anchor_body, body, joint, true);
            }
            bodies.push(body);
        }
        let mut scene = Self {
            any_dynamic: movers.iter().any(|m| !m.motion.is_kinematic()),
            movers,
            physics,
            bodies,
            colliders,
            time: 0.0,
            history: VecDeque::with_capacity(HISTORY + 1),
        };
        scene.record();
        Ok(scene)
    }

    pub fn is_empty(&self) -> bool {
        self.movers.is_empty()
    }

    pub fn movers(&self) -> &[Mover] {
        &self.movers
    }

    /// Seconds since the movers were placed.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Every mover's pose now (its collider's: centre and rotation of the shape): the newest
    /// recorded step, which every step records.
    pub fn poses(&self) -> &[Pose] {
        &self.newest().1
    }

    fn newest(&self) -> &(f64, Vec<Pose>) {
        self.history
            .back()
            .expect("the history holds the first pose")
    }

    /// The centre (m) and rotation (w, x, y, z) of every mover's shape now.
    pub fn placements(&self) -> Vec<([f32; 3], [f32; 4])> {
        self.bodies
            .iter()
            .map(|h| {
                let b = &self.physics.bodies[*h];
                let t = b.translation();
                let q = b.rotation();
                ([t.x, t.y, t.z], [q.w, q.x, q.y, q.z])
            })
            .collect()
    }

    /// Push the poses now onto the history, reusing the oldest entry's buffer once it is full.
    fn record(&mut self) {
        let mut poses = if self.history.len() == HISTORY {
            self.history.pop_front().map(|(_, p)| p).unwrap_or_default()
        } else {
            Vec::with_capacity(self.colliders.len())
        };
        poses.clear();
        poses.extend(
            self.colliders
                .iter()
                .map(|h| *self.physics.colliders[*h].position()),
        );
        self.history.push_back((self.time, poses));
    }

    /// Advance the clock by `dt` s (finite, >= 0) in one rapier step: kinematic movers to
    /// where their paths are at the new time, dynamic ones integrated.
    pub fn step(&mut self, dt: f64) -> Result<(), WorldError> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(WorldError::BadQuery(format!(
                "dt must be finite and >= 0, got {dt}"
            )));
        }
        if dt == 0.0 || self.movers.is_empty() {
            self.time += dt;
            return Ok(());
        }
        let next = self.time + dt;
        if !self.any_dynamic {
            // Nothing for rapier to integrate: put each body and its collider where the path
            // is, the pose rapier's step gives them, without the pipeline's cost.
            for ((m, b), c) in self.movers.iter().zip(&self.bodies).zip(&self.colliders) {
                let body = &mut self.physics.bodies[*b];
                let pose =
                    Pose::from_parts(Vector::from(m.kinematic_center(next)), *body.rotation());
                body.set_position(pose, false);
                let collider = &mut self.physics.colliders[*c];
                let local = *collider
                    .position_wrt_parent()
                    .expect("a mover's collider is attached to its body");
                collider.set_position(pose * local);
            }
            self.time = next;
            self.record();
            return Ok(());
        }
        for (m, h) in self.movers.iter().zip(&self.bodies) {
            if m.motion.is_kinematic() {
                let body = &mut self.physics.bodies[*h];
                let pose =
                    Pose::from_parts(Vector::from(m.kinematic_center(next)), *body.rotation());
                body.set_next_kinematic_position(pose);
            }
        }
        let p = &mut self.physics;
        p.params.dt = dt as f32;
        p.pipeline.step(
            Vector::new(0.0, 0.0, -GRAVITY),
            &p.params,
            &mut p.islands,
            &mut p.broad_phase,
            &mut p.narrow_phase,
            &mut p.bodies,
            &mut p.colliders,
            &mut p.impulse_joints,
            &mut p.multibody_joints,
            &mut p.soft_bodies,
            &mut p.ccd,
            &(),
            &(),
        );
        self.time = next;
        self.record();
        Ok(())
    }

    /// Every mover's pose at time `t` (s), interpolated between the recorded steps; the
    /// oldest or the newest pose outside them.
    fn poses_at(&self, t: f64) -> Vec<Pose> {
        let newest = self.newest();
        if t >= newest.0 || self.history.len() == 1 {
            return newest.1.clone();
        }
        let oldest = self.history.front().expect("non-empty");
        if t <= oldest.0 {
            return oldest.1.clone();
        }
        let k = self
            .history
            .iter()
            .position(|(tk, _)| *tk >= t)
            .unwrap_or(0);
        let ((t0, a), (t1, b)) = (&self.history[k - 1], &self.history[k]);
        let s = ((t - t0) / (t1 - t0)) as f32;
        a.iter().zip(b).map(|(a, b)| between(a, b, s)).collect()
    }

    /// The movers as a frame from `origin` sees them, the frame's rays fired over the
    /// `span` seconds that end now: each with its poses at the frame's start and now.
    pub(crate) fn frame_movers(&self, origin: [f32; 3], span: f64) -> Vec<FrameMover> {
        let start = self.poses_at(self.time - span.max(0.0));
        self.colliders
            .iter()
            .zip(start.into_iter().zip(self.poses().iter().copied()))
            .map(|(h, (a, b))| {
                let shape = self.physics.colliders[*h].shared_shape().clone();
                let r = shape.compute_local_bounding_sphere();
                let (ca, cb) = (a.transform_point(r.center), b.transform_point(r.center));
                let mid = 0.5 * (ca + cb);
                let center = [mid.x - origin[0], mid.y - origin[1], mid.z - origin[2]];
                FrameMover {
                    shape,
                    start: a,
                    end: b,
                    center,
                    center_sq: center.iter().map(|v| v * v).sum(),
                    radius: r.radius + 0.5 * ca.distance(cb),
                }
            })
            .collect()
    }

    /// Entry time of the unit ray into the nearest mover (as it is now) if below `t_best`,
    /// else `t_best` (0 from inside).
    pub fn cast(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        let ray = Ray::new(Vector::from(o), Vector::from(d));
        self.colliders.iter().fold(t_best, |best, h| {
            let c = &self.physics.colliders[*h];
            c.shape()
                .cast_ray(c.position(), &ray, best, true)
                .unwrap_or(best)
        })
    }

    /// Whether `shape` at `pose` overlaps a mover as it is now.
    pub(crate) fn intersects(&self, pose: &Pose, shape: &dyn parry3d::shape::Shape) -> bool {
        self.colliders.iter().any(|h| {
            let c = &self.physics.colliders[*h];
            parry3d::query::intersection_test(pose, shape, c.position(), c.shape())
                .is_ok_and(|i| i.intersecting)
        })
    }

    /// Distance from `p` to the nearest mover now (0 inside), if below `best`, else `best`.
    pub fn distance(&self, p: [f32; 3], best: f32) -> f32 {
        let q = Vector::from(p);
        self.colliders.iter().fold(best, |best, h| {
            let c = &self.physics.colliders[*h];
            best.min(c.shape().distance_to_point(c.position(), q, true))
        })
    }
}
