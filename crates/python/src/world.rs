//! Binding of `asyncnav.World`: converts and validates, then calls asyncnav-world.

use asyncnav_world::{Backend, ForestParams, Origins, Prism, World as CoreWorld, WorldError};
use numpy::{
    PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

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

/// A world of upright rectangular prisms (boxes with a yaw), moving prisms and the ground
/// plane z = 0. Units SI, world frame x forward, y left, z up; arrays returned are float32.
///
/// Boxes are rows (cx, cy, cz, sx, sy, sz, yaw): centre (m), full side lengths (m), yaw about
/// +z (rad). Held as parry3d cuboids and in the specialised ray kernels (see the
/// asyncnav-world crate docs).
#[pyclass(name = "World", module = "asyncnav")]
pub struct PyWorld {
    pub(crate) inner: CoreWorld,
}

#[pymethods]
impl PyWorld {
    /// World(boxes=None): static boxes (M, 7) or none (only the ground).
    #[new]
    #[pyo3(signature = (boxes=None))]
    fn new(boxes: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let prisms = match boxes {
            None => Vec::new(),
            Some(b) => boxes_of(b)?,
        };
        Ok(Self {
            inner: CoreWorld::from_prisms(prisms).map_err(world_err)?,
        })
    }

    /// World.from_boxes(boxes): static boxes (M, 7) = (cx, cy, cz, sx, sy, sz, yaw).
    #[staticmethod]
    fn from_boxes(boxes: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::new(Some(boxes))
    }

    /// World.forest(*, length=20.0, width=10.0, density=0.2, side=(0.4, 0.6),
    /// height=(3.0, 6.0), keep_clear=(), seed=0): round(density * length * width) prisms
    /// standing on the ground with centres over x in [0, length], y in [-width/2, width/2],
    /// horizontal sides uniform in `side`, heights uniform in `height` (m), yaw uniform; no
    /// footprint touches a keep-clear disc (x, y, radius). The same seed gives the same forest.
    /// A keyword left out or None takes the world crate's default (the values shown).
    #[staticmethod]
    #[pyo3(signature = (*, length=None, width=None, density=None, side=None, height=None,
        keep_clear=None, seed=None))]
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

    /// distance(points, *, backend="kernel") -> (P,) float32: distance (m) from each point
    /// (P, 3) or (3,) to the nearest surface, the ground z = 0 included; 0 inside a box or
    /// below the ground.
    #[pyo3(signature = (points, *, backend="kernel"))]
    fn distance<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        backend: &str,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let backend = backend_of(backend)?;
        let points = rows_view::<3>(points, "points", true)?;
        let p = points.get()?;
        let mut out = vec![0.0f32; p.len()];
        py.detach(|| self.inner.distance(p, backend, &mut out))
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

    fn __len__(&self) -> usize {
        self.inner.static_prisms().len() + self.inner.moving_obstacles().len()
    }

    fn __repr__(&self) -> String {
        format!(
            "World({} static boxes, {} moving, t={} s)",
            self.inner.static_prisms().len(),
            self.inner.moving_obstacles().len(),
            self.inner.time()
        )
    }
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
