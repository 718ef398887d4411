//! Obstacles of any shape, answered by parry3d: cuboids at any orientation, cylinders, balls,
//! capsules and triangle meshes.
//!
//! Primitives are solid (a ray starting inside one has range 0, a point inside is at distance
//! 0), held in one parry3d `Compound` and its BVH. Meshes are surfaces: a mesh is a map of
//! walls (a room, a cave) that the vehicle flies inside as often as outside, so neither side is
//! solid. All the meshes of a scene are merged into one: parry3d's `TriMesh` answers its
//! distances, obvhs's wide BVH (`mesh_bvh.rs`) its ray casts. The upright prisms of the
//! forests do not live here: their kernels (`grid.rs`, `sector.rs`) are several times faster
//! and stay the path for them.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::{Compound, SharedShape, TriMesh};

use crate::cylinders::UprightCylinder;
use crate::error::WorldError;
use crate::mesh_bvh::MeshBvh;

/// What a primitive is, in its own frame (metres). Axial shapes have their axis along their
/// own z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// A box of full side lengths `size` along its own x, y, z.
    Cuboid { size: [f32; 3] },
    /// A cylinder of full `height` along its own z.
    Cylinder { radius: f32, height: f32 },
    /// A sphere.
    Ball { radius: f32 },
    /// A capsule whose segment, of length `height` along its own z, joins its caps' centres.
    Capsule { radius: f32, height: f32 },
}

impl ShapeKind {
    /// The name of a kind in the Python layer and world files.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Cuboid { .. } => "box",
            Self::Cylinder { .. } => "cylinder",
            Self::Ball { .. } => "sphere",
            Self::Capsule { .. } => "capsule",
        }
    }

    /// The sizes that must be finite and > 0, with their names.
    fn sizes(&self) -> Vec<(&'static str, f32)> {
        match *self {
            Self::Cuboid { size } => vec![
                ("size[0]", size[0]),
                ("size[1]", size[1]),
                ("size[2]", size[2]),
            ],
            Self::Cylinder { radius, height } => vec![("radius", radius), ("height", height)],
            Self::Ball { radius } => vec![("radius", radius)],
            Self::Capsule { radius, height } => vec![("radius", radius), ("height", height)],
        }
    }
}

/// A primitive placed in the world: `center` (m, world frame) and `rotation`, a unit
/// quaternion (w, x, y, z) that turns the shape's own axes into the world's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape {
    pub kind: ShapeKind,
    pub center: [f32; 3],
    pub rotation: [f32; 4],
}

/// The identity rotation (w, x, y, z).
pub const IDENTITY: [f32; 4] = [1.0, 0.0, 0.0, 0.0];

impl Shape {
    /// An upright shape (no rotation) at `center`.
    pub fn upright(kind: ShapeKind, center: [f32; 3]) -> Self {
        Self {
            kind,
            center,
            rotation: IDENTITY,
        }
    }

    /// Finite centre, a rotation of norm 1 within 1e-3, sizes finite and > 0 (a capsule's
    /// height may be 0: a sphere). `index` names the shape in the error.
    pub fn validate(&self, index: usize) -> Result<(), WorldError> {
        let bad = |reason: String| {
            Err(WorldError::BadShape {
                index,
                kind: self.kind.name(),
                reason,
            })
        };
        if !self.center.iter().all(|v| v.is_finite()) {
            return bad(format!("centre must be finite, got {:?}", self.center));
        }
        let n2: f32 = self.rotation.iter().map(|v| v * v).sum();
        if !(n2.is_finite() && (n2.sqrt() - 1.0).abs() <= 1e-3) {
            return bad(format!(
                "rotation must be a unit quaternion (w, x, y, z), got {:?}",
                self.rotation
            ));
        }
        for (name, v) in self.kind.sizes() {
            let zero_ok = name == "height" && matches!(self.kind, ShapeKind::Capsule { .. });
            if !(v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0))) {
                return bad(format!("{name} must be finite and > 0, got {v}"));
            }
        }
        Ok(())
    }

    /// The parry3d pose: the centre, and the rotation normalised.
    pub(crate) fn pose(&self) -> Pose {
        let [w, x, y, z] = self.rotation;
        Pose::from_parts(
            Vector::from(self.center),
            Rotation::from_xyzw(x, y, z, w).normalize(),
        )
    }

    /// The parry3d shape and its pose. parry's cylinders lie along their own y: they are
    /// turned by +90 deg about x (y onto z) first.
    pub(crate) fn to_parry(self) -> (Pose, SharedShape) {
        let pose = self.pose();
        match self.kind {
            ShapeKind::Cuboid { size } => (
                pose,
                SharedShape::cuboid(0.5 * size[0], 0.5 * size[1], 0.5 * size[2]),
            ),
            ShapeKind::Cylinder { radius, height } => {
                let y_to_z = Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2);
                (
                    Pose::from_parts(pose.translation, pose.rotation * y_to_z),
                    SharedShape::cylinder(0.5 * height, radius),
                )
            }
            ShapeKind::Ball { radius } => (pose, SharedShape::ball(radius)),
            ShapeKind::Capsule { radius, height } => {
                (pose, SharedShape::capsule_z(0.5 * height, radius))
            }
        }
    }
}

/// A triangle mesh in the world frame (metres): `vertices` and `triangles`, rows of three
/// indices into them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Finite vertices, at least one triangle, every index in range. `index` names the mesh.
    pub fn validate(&self, index: usize) -> Result<(), WorldError> {
        let bad = |reason: String| Err(WorldError::BadMesh { index, reason });
        if let Some(k) = self
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return bad(format!(
                "vertices[{k}] must be finite, got {:?}",
                self.vertices[k]
            ));
        }
        if self.triangles.is_empty() {
            return bad("it has no triangle".into());
        }
        let n = self.vertices.len();
        if let Some(k) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= n))
        {
            return bad(format!(
                "triangles[{k}] = {:?} indexes past the {n} vertices",
                self.triangles[k]
            ));
        }
        Ok(())
    }
}

/// The shapes and meshes of a world with their parry3d BVHs, built once.
#[derive(Clone, Default)]
pub struct ShapeScene {
    shapes: Vec<Shape>,
    meshes: Vec<Mesh>,
    compound: Option<Compound>,
    /// The upright cylinders, which a LiDAR frame casts through its own index
    /// (`cylinders.rs`), and the compound of the other primitives, which it casts through
    /// parry3d.
    upright: Vec<UprightCylinder>,
    frame_compound: Option<Compound>,
    /// The merged meshes, for distances, and their BVH for ray casts.
    mesh: Option<(TriMesh, MeshBvh)>,
}

impl std::fmt::Debug for ShapeScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShapeScene")
            .field("shapes", &self.shapes.len())
            .field("meshes", &self.meshes.len())
            .field("triangles", &self.num_triangles())
            .finish()
    }
}

impl ShapeScene {
    /// Validate every shape and mesh (errors name the first bad one), then build the BVHs.
    pub fn new(shapes: Vec<Shape>, meshes: Vec<Mesh>) -> Result<Self, WorldError> {
        for (k, s) in shapes.iter().enumerate() {
            s.validate(k)?;
        }
        for (k, m) in meshes.iter().enumerate() {
            m.validate(k)?;
        }
        let compound_of = |parts: Vec<&Shape>| {
            (!parts.is_empty()).then(|| Compound::new(parts.iter().map(|s| s.to_parry()).collect()))
        };
        let compound = compound_of(shapes.iter().collect());
        let upright: Vec<UprightCylinder> = shapes.iter().filter_map(UprightCylinder::of).collect();
        let frame_compound = compound_of(
            shapes
                .iter()
                .filter(|s| UprightCylinder::of(s).is_none())
                .collect(),
        );
        let mesh = if meshes.is_empty() {
            None
        } else {
            let mut vertices: Vec<[f32; 3]> = Vec::new();
            let mut triangles = Vec::new();
            for m in &meshes {
                let base = vertices.len() as u32;
                vertices.extend(&m.vertices);
                triangles.extend(m.triangles.iter().map(|t| t.map(|i| i + base)));
            }
            let bvh = MeshBvh::new(&vertices, &triangles);
            let trimesh = TriMesh::new(vertices.into_iter().map(Vector::from).collect(), triangles)
                .map_err(|e| WorldError::BadMesh {
                    index: 0,
                    reason: format!("parry3d refused the merged mesh: {e}"),
                })?;
            Some((trimesh, bvh))
        };
        Ok(Self {
            shapes,
            meshes,
            compound,
            upright,
            frame_compound,
            mesh,
        })
    }

    /// No shape and no mesh.
    pub fn is_empty(&self) -> bool {
        self.compound.is_none() && self.mesh.is_none()
    }

    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    pub fn meshes(&self) -> &[Mesh] {
        &self.meshes
    }

    /// Triangles over all meshes.
    pub fn num_triangles(&self) -> usize {
        self.meshes.iter().map(|m| m.triangles.len()).sum()
    }

    /// Entry time of the unit ray into the nearest shape or mesh if below `t_best`, else
    /// `t_best` (0 from inside a primitive).
    #[inline]
    pub fn cast(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        self.cast_through(self.compound.as_ref(), o, d, t_best)
    }

    /// The ray through `compound` and the meshes.
    #[inline(always)]
    fn cast_through(
        &self,
        compound: Option<&Compound>,
        o: [f32; 3],
        d: [f32; 3],
        t_best: f32,
    ) -> f32 {
        let ray = Ray::new(Vector::from(o), Vector::from(d));
        let mut best = t_best;
        if let Some(c) = compound {
            best = c.cast_local_ray(&ray, best, true).unwrap_or(best);
        }
        if let Some((_, bvh)) = &self.mesh {
            best = bvh.cast(o, d, best);
        }
        best
    }

    /// Whether `shape` at `pose` overlaps a primitive or crosses a mesh's surface (parry3d
    /// tests every pair of a convex shape with these; an unsupported pair would read as apart).
    pub(crate) fn intersects(&self, pose: &Pose, shape: &dyn parry3d::shape::Shape) -> bool {
        let touches = |other: &dyn parry3d::shape::Shape| {
            parry3d::query::intersection_test(pose, shape, &Pose::IDENTITY, other)
                .is_ok_and(|i| i.intersecting)
        };
        self.compound.as_ref().is_some_and(|c| touches(c))
            || self.mesh.as_ref().is_some_and(|(m, _)| touches(m))
    }

    /// The upright cylinders among the shapes.
    pub(crate) fn upright_cylinders(&self) -> &[UprightCylinder] {
        &self.upright
    }

    /// [`Self::cast`] but for the upright cylinders, which a frame's cylinder index casts.
    #[inline]
    pub(crate) fn cast_frame(&self, o: [f32; 3], d: [f32; 3], t_best: f32) -> f32 {
        self.cast_through(self.frame_compound.as_ref(), o, d, t_best)
    }

    /// Distance from `p` to the nearest shape (0 inside a primitive) or mesh surface, if below
    /// `best`, else `best`.
    #[inline]
    pub fn distance(&self, p: [f32; 3], best: f32) -> f32 {
        let q = Vector::from(p);
        let mut best = best;
        if let Some(c) = &self.compound {
            best = best.min(c.distance_to_local_point(q, true));
        }
        if let Some((m, _)) = &self.mesh {
            best = best.min(m.distance_to_local_point(q, false));
        }
        best
    }
}
