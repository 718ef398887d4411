//! Binding of `asyncnav.World`: converts and validates, then calls asyncnav-world.

use asyncnav_world::{
    Backend, ForestParams, Mesh, Motion, Mover, Origins, Prism, Shape, ShapeKind, Trunk,
    World as CoreWorld, WorldError,
};
use numpy::{
    PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A shape as Python passes it: (kind, centre, rotation (w, x, y, z), dims).
type ShapeTuple = (String, [f32; 3], [f32; 4], Vec<f32>);
/// A shape as Python reads it back.
type ShapeRow = (&'static str, [f32; 3], [f32; 4], Vec<f32>);
/// A mover as Python reads it back: its shape now, then (motion, its values).
type MoverRow = (ShapeRow, &'static str, Vec<f32>);
/// A mesh as Python reads it back: vertices (V, 3) and triangles (T, 3).
type MeshArrays<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<u32>>);

/// Map a world error to the Python exception: every one is a bad argument.
pub(crate) fn world_err(e: WorldError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// `obj` as a C-contiguous float32 numpy array (lists and other dtypes are converted).
pub(crate) fn f32_array<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float32"))
        .map_err(|e| PyValueError::new_err(format!("{what} must be a float array: {e}")))?;
    arr.cast_into::<PyArrayDyn<f32>>()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a float array")))
}

/// A borrowed (N, C) float32 array, or (C,) when the caller allows a single row.
pub(crate) struct Rows<'py, const C: usize> {
    arr: PyReadonlyArrayDyn<'py, f32>,
    /// True when the array was a single (C,) row.
    pub single: bool,
}

impl<const C: usize> Rows<'_, C> {
    /// The rows, without copying.
    pub fn get(&self) -> PyResult<&[[f32; C]]> {
        let flat = self.arr.as_slice()?;
        bytemuck::try_cast_slice(flat)
            .map_err(|e| PyValueError::new_err(format!("cannot view the array as rows: {e}")))
    }
}

/// View `obj` as rows of C floats: (N, C), or (C,) when `allow_single`.
pub(crate) fn rows_view<'py, const C: usize>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    allow_single: bool,
) -> PyResult<Rows<'py, C>> {
    let arr = f32_array(obj, what)?;
    let shape = arr.shape().to_vec();
    let single = allow_single && shape == [C];
    if !(single || (shape.len() == 2 && shape[1] == C)) {
        let want = if allow_single {
            format!("(N, {C}) or ({C},)")
        } else {
            format!("(N, {C})")
        };
        return Err(PyValueError::new_err(format!(
            "{what} must be {want}, got {shape:?}"
        )));
    }
    Ok(Rows {
        arr: arr.readonly(),
        single,
    })
}

/// Rows of a (N, C) array, or the single row of a (C,) one when `allow_single`; the bool says
/// which it was. Copies (for small arguments such as poses).
pub(crate) fn rows<const C: usize>(
    obj: &Bound<'_, PyAny>,
    what: &str,
    allow_single: bool,
) -> PyResult<(Vec<[f32; C]>, bool)> {
    let v = rows_view::<C>(obj, what, allow_single)?;
    Ok((v.get()?.to_vec(), v.single))
}

/// A seed: any Python int in [0, 2^64).
pub(crate) fn seed_of(seed: i128) -> PyResult<u64> {
    u64::try_from(seed)
        .map_err(|_| PyValueError::new_err(format!("seed must lie in [0, 2**64), got {seed}")))
}

fn backend_of(name: &str) -> PyResult<Backend> {
    match name {
        "kernel" => Ok(Backend::Kernel),
        "parry" => Ok(Backend::Parry),
        _ => Err(PyValueError::new_err(format!(
            "backend must be 'kernel' or 'parry', got {name:?}"
        ))),
    }
}

fn pair(v: (f32, f32), what: &str) -> PyResult<(f32, f32)> {
    if v.0.is_nan() || v.1.is_nan() {
        return Err(PyValueError::new_err(format!("{what} must not be NaN")));
    }
    Ok(v)
}

/// A world of upright rectangular prisms (boxes with a yaw), shapes of any kind, triangle
/// meshes, moving prisms and the ground plane z = 0. Units SI, world frame x forward, y left,
/// z up; arrays returned are float32.
///
/// Boxes are rows (cx, cy, cz, sx, sy, sz, yaw): centre (m), full side lengths (m), yaw about
/// +z (rad), held in the specialised ray kernels. Shapes (boxes at any orientation, cylinders,
/// spheres, capsules) are solid and meshes are surfaces, held in BVHs (parry3d's; obvhs's for
/// the meshes' ray casts; see the asyncnav-world crate docs); `World.from_shapes`,
/// `World.from_mesh` and `asyncnav.worlds` build them from dicts, mesh files and world files.
#[pyclass(name = "World", module = "asyncnav")]
pub struct PyWorld {
    pub(crate) inner: CoreWorld,
}

impl PyWorld {
    /// Add `movers` (shape, motion, values) after the world's own, placed at time 0, with one
    /// rebuild of the rapier scene; errors name a mover by its index among all of them.
    fn add_movers(&mut self, movers: Vec<(ShapeTuple, String, Vec<f32>)>) -> PyResult<()> {
        let mut all: Vec<Mover> = self
            .inner
            .moving_scene()
            .map_or_else(Vec::new, |m| m.movers().to_vec());
        for ((kind, center, rotation, dims), motion, values) in movers {
            let index = all.len();
            all.push(Mover {
                shape: Shape {
                    kind: shape_kind(index, &kind, &dims)?,
                    center,
                    rotation,
                },
                motion: motion_of(index, &motion, &values)?,
            });
        }
        self.inner = self.inner.clone().with_movers(all).map_err(world_err)?;
        Ok(())
    }
}

#[pymethods]
impl PyWorld {
    /// World(boxes=None, *, shapes=None, meshes=None): static boxes (M, 7) or none (only the
    /// ground); shapes, a sequence of (kind, centre (3,), rotation (4,) quaternion (w, x, y,
    /// z), dims) with kind "box" (dims: full sides (3,)), "cylinder" or "capsule" (radius,
    /// height; axis along the shape's z, a capsule's height between its caps' centres) or
    /// "sphere" (radius,); meshes, a sequence of (vertices (V, 3) m, triangles (T, 3) int).
    /// `asyncnav.worlds.shape_from_dict` turns the dicts of a world file into shape tuples.
    #[new]
    #[pyo3(signature = (boxes=None, *, shapes=None, meshes=None))]
    fn new(
        py: Python<'_>,
        boxes: Option<&Bound<'_, PyAny>>,
        shapes: Option<Vec<ShapeTuple>>,
        meshes: Option<Vec<(Bound<'_, PyAny>, Bound<'_, PyAny>)>>,
    ) -> PyResult<Self> {
        let prisms = match boxes {
            None => Vec::new(),
            Some(b) => boxes_of(b)?,
        };
        let shapes = shapes
            .unwrap_or_default()
            .into_iter()
            .enumerate()
            .map(|(k, (kind, center, rotation, dims))| {
                Ok(Shape {
                    kind: shape_kind(k, &kind, &dims)?,
                    center,
                    rotation,
                })
            })
            .collect::<PyResult<Vec<_>>>()?;
        let meshes = meshes
            .unwrap_or_default()
            .iter()
            .enumerate()
            .map(|(k, (v, t))| mesh_of(k, v, t))
            .collect::<PyResult<Vec<_>>>()?;
        let inner = py
            .detach(|| CoreWorld::new(prisms, shapes, meshes))
            .map_err(world_err)?;
        Ok(Self { inner })
    }

    /// World.from_shapes(shapes, *, boxes=None): a world of shapes given as dicts (see
    /// `asyncnav.worlds.shape_from_dict`: {"type": "cylinder", "center": [x, y, z],
    /// "radius": r, "height": h}, ...) beside static boxes (M, 7). Upright boxes and meshes
    /// among the dicts go to the prism kernels and the mesh BVH.
    #[staticmethod]
    #[pyo3(signature = (shapes, *, boxes=None))]
    fn from_shapes(
        py: Python<'_>,
        shapes: &Bound<'_, PyAny>,
        boxes: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let worlds = py.import("asyncnav.worlds")?;
        Ok(worlds
            .call_method1("world_from_shapes", (shapes, boxes))?
            .unbind())
    }

    /// World.from_mesh(path, *, scale=1.0, translation=(0, 0, 0), rotation=(1, 0, 0, 0)): a
    /// world of the triangle mesh in an OBJ, PLY, STL (or any format trimesh reads) file,
    /// scaled, then turned by the quaternion (w, x, y, z), then moved, and the ground.
    #[staticmethod]
    #[pyo3(signature = (path, **transform))]
    fn from_mesh(
        py: Python<'_>,
        path: &Bound<'_, PyAny>,
        transform: Option<&Bound<'_, pyo3::types::PyDict>>,
    ) -> PyResult<Py<PyAny>> {
        let worlds = py.import("asyncnav.worlds")?;
        Ok(worlds
            .call_method("world_from_mesh", (path,), transform)?
            .unbind())
    }

    /// World.from_boxes(boxes): static boxes (M, 7) = (cx, cy, cz, sx, sy, sz, yaw).
    #[staticmethod]
    fn from_boxes(py: Python<'_>, boxes: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::new(py, Some(boxes), None, None)
    }

    /// World.forest(*, length=20.0, width=10.0, density=0.2, side=(0.4, 0.6),
    /// height=(3.0, 6.0), keep_clear=(), seed=0): round(density * length * width) prisms
    /// standing on the ground with centres over x in [0, length], y in [-width/2, width/2],
    /// horizontal sides uniform in `side`, heights uniform in `height` (m), yaw uniform; no
    /// footprint touches a keep-clear disc (x, y, radius). The same seed gives the same forest.
    /// trunk="cylinder" stands an upright cylinder inscribed in each prism's footprint instead
    /// (diameter: the shorter side), cast through parry3d.
    /// A keyword left out or None takes the world crate's default (the values shown).
    #[staticmethod]
    #[pyo3(signature = (*, length=None, width=None, density=None, side=None, height=None,
        keep_clear=None, seed=None, trunk=None))]
    #[allow(clippy::too_many_arguments)]
    fn forest(
        py: Python<'_>,
        length: Option<f32>,
        width: Option<f32>,
        density: Option<f32>,
        side: Option<(f32, f32)>,
        height: Option<(f32, f32)>,
        keep_clear: Option<Vec<(f32, f32, f32)>>,
        seed: Option<i128>,
        trunk: Option<&str>,
    ) -> PyResult<Self> {
        let d = ForestParams::default();
        let params = ForestParams {
            length: length.unwrap_or(d.length),
            width: width.unwrap_or(d.width),
            density: density.unwrap_or(d.density),
            side: side.map_or(Ok(d.side), |s| pair(s, "side"))?,
            height: height.map_or(Ok(d.height), |h| pair(h, "height"))?,
            keep_clear: match keep_clear {
                Some(discs) => discs.into_iter().map(|(x, y, r)| [x, y, r]).collect(),
                None => d.keep_clear,
            },
            seed: seed.map_or(Ok(d.seed), seed_of)?,
            trunk: trunk
                .map_or(Ok(d.trunk), Trunk::from_name)
                .map_err(world_err)?,
        };
        let inner = py
            .detach(|| CoreWorld::forest(&params))
            .map_err(world_err)?;
        Ok(Self { inner })
    }

    /// Every box at the current time, (M, 7) float32: the static boxes first, then the moving
    /// ones where their velocity has taken them (see `num_static`, `velocities`).
    #[getter]
    fn boxes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let all = self.inner.prisms();
        let flat: Vec<f32> = all.iter().flat_map(|p| p.to_row()).collect();
        PyArray1::from_vec(py, flat).reshape([all.len(), 7])
    }

    /// The shapes, as the tuples `World(shapes=...)` takes: (kind, centre, rotation, dims).
    #[getter]
    fn shapes(&self) -> Vec<ShapeRow> {
        self.inner
            .shape_scene()
            .shapes()
            .iter()
            .map(|s| (s.kind.name(), s.center, s.rotation, dims_of(&s.kind)))
            .collect()
    }

    /// The meshes: (vertices (V, 3) float32, triangles (T, 3) uint32) pairs.
    #[getter]
    fn meshes<'py>(&self, py: Python<'py>) -> PyResult<Vec<MeshArrays<'py>>> {
        self.inner
            .shape_scene()
            .meshes()
            .iter()
            .map(|m| {
                let v: Vec<f32> = m.vertices.iter().flatten().copied().collect();
                let t: Vec<u32> = m.triangles.iter().flatten().copied().collect();
                Ok((
                    PyArray1::from_vec(py, v).reshape([m.vertices.len(), 3])?,
                    PyArray1::from_vec(py, t).reshape([m.triangles.len(), 3])?,
                ))
            })
            .collect()
    }

    /// add_mover(shape, motion, values=()): a mover placed at time 0 (the world's clock must
    /// be at 0): shape as in World(shapes=...), motion "straight" (values: velocity (3,) m/s),
    /// "back_and_forth" (the far end (3,) m, then the speed m/s), "hanging" (the anchor (3,)
    /// m) or "falling" (none). Rapier steps it as the clock advances (`step`).
    #[pyo3(signature = (shape, motion, values=Vec::new()))]
    fn add_mover(&mut self, shape: ShapeTuple, motion: &str, values: Vec<f32>) -> PyResult<()> {
        self.add_movers(vec![(shape, motion.to_owned(), values)])
    }

    /// A copy of this world without its movers: what a planner that knows only the static
    /// world reads.
    fn without_movers(&self) -> Self {
        Self {
            inner: self.inner.without_movers(),
        }
    }

    /// The movers now: ((kind, centre, rotation, dims), motion, values) each, the shape where
    /// rapier has put it.
    #[getter]
    fn movers(&self) -> Vec<MoverRow> {
        let Some(scene) = self.inner.moving_scene() else {
            return Vec::new();
        };
        scene
            .movers()
            .iter()
            .zip(scene.placements())
            .map(|(m, (center, rotation))| {
                (
                    (
                        m.shape.kind.name(),
                        center,
                        rotation,
                        dims_of(&m.shape.kind),
                    ),
                    m.motion.name(),
                    motion_values(&m.motion),
                )
            })
            .collect()
    }

    /// Number of triangles over all meshes.
    #[getter]
    fn num_triangles(&self) -> usize {
        self.inner.shape_scene().num_triangles()
    }

    /// Number of static boxes (the first rows of `boxes`).
    #[getter]
    fn num_static(&self) -> usize {
        self.inner.static_prisms().len()
    }

    /// Number of moving boxes (the last rows of `boxes`).
    #[getter]
    fn num_moving(&self) -> usize {
        self.inner.moving_obstacles().len()
    }

    /// Velocity (m/s) of every row of `boxes`, (M, 3) float32, zero for static boxes.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut flat = vec![0.0f32; 3 * self.inner.static_prisms().len()];
        for m in self.inner.moving_obstacles() {
            flat.extend(m.velocity);
        }
        let n = flat.len() / 3;
        PyArray1::from_vec(py, flat).reshape([n, 3])
    }

    /// World time in seconds (settable, finite).
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    #[setter]
    fn set_time(&mut self, t: f64) -> PyResult<()> {
        self.inner.set_time(t).map_err(world_err)
    }

    /// step(dt): advance the clock by dt seconds; moving boxes follow.
    fn step(&mut self, dt: f64) -> PyResult<()> {
        self.inner.advance(dt).map_err(world_err)
    }

    /// add_moving(box, velocity) -> index: a box (7,) that is where `box` says at the current
    /// time and moves at `velocity` (3,) m/s. Returns its index among the moving boxes.
    fn add_moving(
        &mut self,
        r#box: &Bound<'_, PyAny>,
        velocity: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let (b, single) = rows::<7>(r#box, "box", true)?;
        let (v, vsingle) = rows::<3>(velocity, "velocity", true)?;
        if !single || !vsingle {
            return Err(PyValueError::new_err("box must be (7,) and velocity (3,)"));
        }
        let p = Prism::from_row(b[0], self.inner.moving_obstacles().len()).map_err(world_err)?;
        self.inner.add_moving(p, v[0]).map_err(world_err)
    }

    /// cast_rays(origins, directions, max_range, *, backend="kernel") -> (R,) float32:
    /// distance (m) along each ray to the first surface (box or ground) within max_range, inf
    /// where none, 0 for a ray starting inside. origins (R, 3) or (3,) shared by all rays
    /// (the fast per-scan path), directions (R, 3), normalised here. backend "parry" uses
    /// parry3d's BVH instead of the specialised kernels.
    #[pyo3(signature = (origins, directions, max_range, *, backend="kernel"))]
    fn cast_rays<'py>(
        &self,
        py: Python<'py>,
        origins: &Bound<'py, PyAny>,
        directions: &Bound<'py, PyAny>,
        max_range: f32,
        backend: &str,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let backend = backend_of(backend)?;
        let origins = rows_view::<3>(origins, "origins", true)?;
        let directions = rows_view::<3>(directions, "directions", false)?;
        let (o, shared, d) = (origins.get()?, origins.single, directions.get()?);
        if !shared && o.len() != d.len() {
            return Err(PyValueError::new_err(format!(
                "origins must be (R, 3) with R = {} like directions, or (3,); got ({}, 3)",
                d.len(),
                o.len()
            )));
        }
        let mut out = vec![0.0f32; d.len()];
        py.detach(|| {
            let origins = if shared {
                Origins::Shared(o[0])
            } else {
                Origins::PerRay(o)
            };
            self.inner
                .cast_rays(origins, d, max_range, backend, &mut out)
        })
        .map_err(world_err)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// distance(points, *, backend="kernel", ground=True) -> (P,) float32: distance (m) from
    /// each point (P, 3) or (3,) to the nearest surface, the ground z = 0 included unless
    /// ground=False (then +inf where there is no obstacle); 0 inside a box or primitive shape
    /// or below the ground (a mesh is a surface: no inside).
    #[pyo3(signature = (points, *, backend="kernel", ground=true))]
    fn distance<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        backend: &str,
        ground: bool,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let backend = backend_of(backend)?;
        let points = rows_view::<3>(points, "points", true)?;
        let p = points.get()?;
        let mut out = vec![0.0f32; p.len()];
        py.detach(|| self.inner.distance_to(p, backend, ground, &mut out))
            .map_err(world_err)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// collides(points, radius) -> (P,) bool: whether a sphere of `radius` m at each point
    /// (P, 3) or (3,) touches a box or the ground (distance <= radius).
    fn collides<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        radius: f32,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let points = rows_view::<3>(points, "points", true)?;
        let p = points.get()?;
        let mut out = vec![false; p.len()];
        py.detach(|| self.inner.collides(p, radius, &mut out))
            .map_err(world_err)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// box_collides(center, rotation, sides) -> bool: whether a box of full `sides` (x, y, z,
    /// m, its own frame) centred at `center` (m) and turned by the unit quaternion `rotation`
    /// (w, x, y, z) touches an obstacle or the ground: the vehicle's body at its attitude.
    fn box_collides(
        &self,
        center: [f32; 3],
        rotation: [f32; 4],
        sides: [f32; 3],
    ) -> PyResult<bool> {
        self.inner
            .box_collides(center, rotation, sides.map(|s| 0.5 * s))
            .map_err(world_err)
    }

    /// Pickling (and copying): the world is rebuilt from what made it, the static boxes,
    /// shapes, meshes, the movers and moving boxes as placed at time 0, and its clock set
    /// again. Movers are restepped from time 0: kinematic ones land where they were, dynamic
    /// ones within the integrator's rounding where the clock is not a whole number of steps.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let this = slf.borrow();
        let w = &this.inner;
        let flat: Vec<f32> = w.static_prisms().iter().flat_map(|p| p.to_row()).collect();
        let boxes = PyArray1::from_vec(py, flat).reshape([w.static_prisms().len(), 7])?;
        let movers: Vec<MoverRow> = w.moving_scene().map_or_else(Vec::new, |scene| {
            scene
                .movers()
                .iter()
                .map(|m| {
                    let s = &m.shape;
                    (
                        (s.kind.name(), s.center, s.rotation, dims_of(&s.kind)),
                        m.motion.name(),
                        motion_values(&m.motion),
                    )
                })
                .collect()
        });
        let moving: Vec<([f32; 7], [f32; 3])> = w
            .moving_obstacles()
            .iter()
            .map(|m| (m.prism_at_zero.to_row(), m.velocity))
            .collect();
        let state = (
            boxes,
            this.shapes(),
            this.meshes(py)?,
            movers,
            moving,
            w.time(),
        );
        Ok((
            slf.get_type().getattr("_rebuild")?,
            state.into_pyobject(py)?.into_any(),
        ))
    }

    /// The world `__reduce__` describes.
    #[staticmethod]
    #[allow(clippy::type_complexity)]
    fn _rebuild(
        py: Python<'_>,
        boxes: &Bound<'_, PyAny>,
        shapes: Vec<ShapeTuple>,
        meshes: Vec<(Bound<'_, PyAny>, Bound<'_, PyAny>)>,
        movers: Vec<(ShapeTuple, String, Vec<f32>)>,
        moving: Vec<([f32; 7], [f32; 3])>,
        time: f64,
    ) -> PyResult<Self> {
        let mut world = Self::new(py, Some(boxes), Some(shapes), Some(meshes))?;
        world.add_movers(movers)?;
        for (k, (row, velocity)) in moving.into_iter().enumerate() {
            let p = Prism::from_row(row, k).map_err(world_err)?;
            world.inner.add_moving(p, velocity).map_err(world_err)?;
        }
        world.inner.set_time(time).map_err(world_err)?;
        Ok(world)
    }

    /// Boxes, moving boxes, shapes, meshes and movers.
    fn __len__(&self) -> usize {
        let scene = self.inner.shape_scene();
        self.inner.static_prisms().len()
            + self.inner.moving_obstacles().len()
            + scene.shapes().len()
            + scene.meshes().len()
            + self.inner.moving_scene().map_or(0, |m| m.movers().len())
    }

    fn __repr__(&self) -> String {
        let scene = self.inner.shape_scene();
        format!(
            "World({} static boxes, {} moving, {} shapes, {} meshes of {} triangles, {} movers, \
             t={} s)",
            self.inner.static_prisms().len(),
            self.inner.moving_obstacles().len(),
            scene.shapes().len(),
            scene.meshes().len(),
            scene.num_triangles(),
            self.inner.moving_scene().map_or(0, |m| m.movers().len()),
            self.inner.time()
        )
    }
}

/// Ok if `values` holds `n` numbers, else the error `rule()`, with what was given.
fn count_is(values: &[f32], n: usize, rule: impl Fn() -> String) -> PyResult<()> {
    if values.len() == n {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!("{}, got {values:?}", rule())))
    }
}

/// The kind called `kind` with its `dims` (see `World(shapes=...)`); `index` names the shape.
fn shape_kind(index: usize, kind: &str, dims: &[f32]) -> PyResult<ShapeKind> {
    let want = |n, what| {
        count_is(dims, n, || {
            format!("shape {index} ({kind}): dims must be {what}")
        })
    };
    match kind {
        "box" => {
            want(3, "the full sides (sx, sy, sz)")?;
            Ok(ShapeKind::Cuboid {
                size: [dims[0], dims[1], dims[2]],
            })
        }
        "cylinder" | "capsule" => {
            want(2, "(radius, height)")?;
            let (radius, height) = (dims[0], dims[1]);
            Ok(if kind == "cylinder" {
                ShapeKind::Cylinder { radius, height }
            } else {
                ShapeKind::Capsule { radius, height }
            })
        }
        "sphere" => {
            want(1, "(radius,)")?;
            Ok(ShapeKind::Ball { radius: dims[0] })
        }
        _ => Err(PyValueError::new_err(format!(
            "shape {index}: kind must be 'box', 'cylinder', 'sphere' or 'capsule', got {kind:?}"
        ))),
    }
}

/// The motion called `name` with its `values` (see `World.add_mover`); `index` names it.
fn motion_of(index: usize, name: &str, values: &[f32]) -> PyResult<Motion> {
    let want = |n, what| {
        count_is(values, n, || {
            format!("mover {index} ({name}): values must be {what}")
        })
    };
    let v3 = || [values[0], values[1], values[2]];
    match name {
        "straight" => {
            want(3, "the velocity (vx, vy, vz) m/s")?;
            Ok(Motion::Straight { velocity: v3() })
        }
        "back_and_forth" => {
            want(4, "the far end (x, y, z) m and the speed m/s")?;
            Ok(Motion::BackAndForth {
                to: v3(),
                speed: values[3],
            })
        }
        "hanging" => {
            want(3, "the anchor (x, y, z) m")?;
            Ok(Motion::Hanging { anchor: v3() })
        }
        "falling" => {
            want(0, "empty")?;
            Ok(Motion::Falling)
        }
        _ => Err(PyValueError::new_err(format!(
            "mover {index}: motion must be 'straight', 'back_and_forth', 'hanging' or \
             'falling', got {name:?}"
        ))),
    }
}

/// The dims of a kind, as `shape_kind` reads them.
fn dims_of(kind: &ShapeKind) -> Vec<f32> {
    match *kind {
        ShapeKind::Cuboid { size } => size.to_vec(),
        ShapeKind::Cylinder { radius, height } | ShapeKind::Capsule { radius, height } => {
            vec![radius, height]
        }
        ShapeKind::Ball { radius } => vec![radius],
    }
}

/// The values `add_mover` takes for `motion`.
fn motion_values(motion: &Motion) -> Vec<f32> {
    match *motion {
        Motion::Straight { velocity } => velocity.to_vec(),
        Motion::BackAndForth { to, speed } => vec![to[0], to[1], to[2], speed],
        Motion::Hanging { anchor } => anchor.to_vec(),
        Motion::Falling => Vec::new(),
    }
}

/// Mesh `index` from its vertices (V, 3) and triangles (T, 3) of non-negative integers.
fn mesh_of(
    index: usize,
    vertices: &Bound<'_, PyAny>,
    triangles: &Bound<'_, PyAny>,
) -> PyResult<Mesh> {
    let what = format!("meshes[{index}] vertices");
    let (vertices, _) = rows::<3>(vertices, &what, false)?;
    let np = triangles.py().import("numpy")?;
    let t = np.call_method1("asarray", (triangles,))?;
    let kind: String = t.getattr("dtype")?.getattr("kind")?.extract()?;
    let shape: Vec<usize> = t.getattr("shape")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u") || shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "meshes[{index}] triangles must be (T, 3) integers, got shape {shape:?} of kind {kind:?}"
        )));
    }
    let flat: Vec<i64> = t
        .call_method1("astype", ("int64",))?
        .call_method0("ravel")?
        .extract()?;
    let triangles = flat
        .chunks(3)
        .enumerate()
        .map(|(k, c)| {
            let idx = [c[0], c[1], c[2]].map(u32::try_from);
            match idx {
                [Ok(a), Ok(b), Ok(c)] => Ok([a, b, c]),
                _ => Err(PyValueError::new_err(format!(
                    "meshes[{index}] triangles[{k}] = {c:?}: indices must lie in [0, 2**32)"
                ))),
            }
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok(Mesh {
        vertices,
        triangles,
    })
}

fn boxes_of(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Prism>> {
    let arr = f32_array(obj, "boxes")?;
    let shape = arr.shape().to_vec();
    // An empty list arrives as shape (0,): no boxes.
    if shape == [0] {
        return Ok(Vec::new());
    }
    let (rows, _) = rows::<7>(obj, "boxes", false)?;
    rows.into_iter()
        .enumerate()
        .map(|(k, r)| Prism::from_row(r, k).map_err(world_err))
        .collect()
}

/// Add `World` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyWorld>()?;
    Ok(())
}
