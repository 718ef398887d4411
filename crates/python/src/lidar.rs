//! Binding of `asyncnav.Lidar`: converts and validates, then calls asyncnav-lidar.

use asyncnav_lidar::{
    DEFAULT_GRID_AZIMUTH, DEFAULT_GRID_ELEVATION, Lidar, LidarConfig, LidarError, Mount,
    NoiseModel, Pattern, Pose,
};
use asyncnav_pillar::PillarGrid;
use asyncnav_world::World as CoreWorld;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::world::{PyWorld, rows, seed_of};

/// Map a lidar error to the Python exception: every one is a bad argument.
fn lidar_err(e: LidarError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A simulated LiDAR (units SI, body frame FLU, quaternions (w, x, y, z) world-from-body).
///
/// Lidar(pattern="mid360", *, rate_hz=10.0, points_per_second=200_000, min_range=0.1,
/// max_range=40.0, range_noise_std=0.0, dropout=0.0, mount=None, seed=0,
/// azimuth=(-pi/2, pi/2, pi/60), elevation=(-10 deg, 55 deg, 5 deg), image_grid=None);
/// a keyword left out or None takes the sensor crate's default (the values shown).
///
/// pattern "mid360": the Livox Mid-360-like non-repetitive pattern (360 deg x -7..+52 deg,
/// points_per_second / rate_hz rays per frame in bundles of 4; the asyncnav-lidar crate docs
/// say how it approximates the vendor's and where it differs). pattern "grid": rays at the
/// bin centres of `azimuth` and `elevation` (min, max, step) in radians, elevation from the
/// xy-plane; the defaults give one ray per pillar of the paper's 13 x 60 image grid.
/// mount: None or (translation (3,) m, quaternion (4,)) body-from-sensor. Returns closer than
/// min_range or farther than max_range are lost; range noise is Gaussian (std in m), dropout a
/// probability, both drawn from (seed, env, frame, ray). image_grid: None (the paper's grid) or
/// (theta_min, theta_max, dtheta, phi_min, phi_max, dphi, r_min, r_max) in rad and m.
#[pyclass(name = "Lidar", module = "asyncnav", frozen)]
pub struct PyLidar {
    inner: Lidar,
}

type Triple = (f64, f64, f64);
type GridTuple = (f64, f64, f64, f64, f64, f64, f64, f64);

fn pose_of(position: &Bound<'_, PyAny>, quaternion: &Bound<'_, PyAny>) -> PyResult<Pose> {
    let (p, single) = rows::<3>(position, "position", true)?;
    let (q, qsingle) = rows::<4>(quaternion, "quaternion", true)?;
    if !single || !qsingle {
        return Err(PyValueError::new_err(
            "position must be (3,) and quaternion (4,) (w, x, y, z)",
        ));
    }
    Ok(Pose {
        position: p[0],
        quaternion: q[0],
    })
}

/// Poses of a batch: positions (E, 3) and quaternions (E, 4).
fn poses_of(positions: &Bound<'_, PyAny>, quaternions: &Bound<'_, PyAny>) -> PyResult<Vec<Pose>> {
    let (p, _) = rows::<3>(positions, "positions", false)?;
    let (q, _) = rows::<4>(quaternions, "quaternions", false)?;
    if p.len() != q.len() {
        return Err(PyValueError::new_err(format!(
            "positions (E, 3) and quaternions (E, 4) must have the same E, got {} and {}",
            p.len(),
            q.len()
        )));
    }
    Ok(p.into_iter()
        .zip(q)
        .map(|(position, quaternion)| Pose {
            position,
            quaternion,
        })
        .collect())
}

/// Times of a batch: a scalar or (E,).
fn times_of(t: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    if let Ok(v) = t.extract::<f64>() {
        return Ok(vec![v]);
    }
    t.extract::<Vec<f64>>()
        .map_err(|_| PyValueError::new_err("t must be a float or a sequence of E floats"))
}

/// Borrow one World or a sequence of Worlds.
fn worlds_of<'py>(worlds: &Bound<'py, PyAny>) -> PyResult<Vec<PyRef<'py, PyWorld>>> {
    if let Ok(w) = worlds.extract::<PyRef<'py, PyWorld>>() {
        return Ok(vec![w]);
    }
    worlds
        .try_iter()
        .map_err(|_| PyValueError::new_err("worlds must be a World or a sequence of Worlds"))?
        .map(|w| {
            w?.extract::<PyRef<'py, PyWorld>>().map_err(|_| {
                PyValueError::new_err("worlds must be a World or a sequence of Worlds")
            })
        })
        .collect()
}

#[pymethods]
impl PyLidar {
    #[new]
    #[pyo3(signature = (pattern="mid360", *, rate_hz=None, points_per_second=None,
        min_range=None, max_range=None, range_noise_std=None, dropout=None, mount=None,
        seed=None, azimuth=None, elevation=None, image_grid=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        pattern: &str,
        rate_hz: Option<f64>,
        points_per_second: Option<f64>,
        min_range: Option<f32>,
        max_range: Option<f32>,
        range_noise_std: Option<f32>,
        dropout: Option<f32>,
        mount: Option<(Bound<'_, PyAny>, Bound<'_, PyAny>)>,
        seed: Option<i128>,
        azimuth: Option<Triple>,
        elevation: Option<Triple>,
        image_grid: Option<GridTuple>,
    ) -> PyResult<Self> {
        let defaults = LidarConfig::default();
        let pattern = match pattern {
            "mid360" if azimuth.is_some() || elevation.is_some() => {
                return Err(PyValueError::new_err(
                    "azimuth and elevation set the 'grid' pattern's rays; the 'mid360' pattern \
                     is the vendor's and takes neither",
                ));
            }
            "mid360" => Pattern::Mid360,
            "grid" => Pattern::Grid {
                azimuth: azimuth.unwrap_or(DEFAULT_GRID_AZIMUTH),
                elevation: elevation.unwrap_or(DEFAULT_GRID_ELEVATION),
            },
            _ => {
                return Err(PyValueError::new_err(format!(
                    "pattern must be 'mid360' or 'grid', got {pattern:?}"
                )));
            }
        };
        let mount = match mount {
            None => defaults.mount,
            Some((t, q)) => {
                let pose = pose_of(&t, &q)?;
                Mount {
                    translation: pose.position,
                    rotation: pose.quaternion,
                }
            }
        };
        let image_grid = match image_grid {
            None => defaults.image_grid,
            Some((a, b, c, d, e, f, g, h)) => PillarGrid::new(a, b, c, d, e, f, g, h)
                .map_err(|e| PyValueError::new_err(e.to_string()))?,
        };
        let config = LidarConfig {
            pattern,
            rate_hz: rate_hz.unwrap_or(defaults.rate_hz),
            points_per_second: points_per_second.unwrap_or(defaults.points_per_second),
            min_range: min_range.unwrap_or(defaults.min_range),
            max_range: max_range.unwrap_or(defaults.max_range),
            noise: NoiseModel {
                range_std: range_noise_std.unwrap_or(defaults.noise.range_std),
                dropout: dropout.unwrap_or(defaults.noise.dropout),
            },
            mount,
            seed: seed.map_or(Ok(defaults.seed), seed_of)?,
            image_grid,
        };
        Ok(Self {
            inner: Lidar::new(config).map_err(lidar_err)?,
        })
    }

    /// Rays cast per frame.
    #[getter]
    fn rays_per_frame(&self) -> usize {
        self.inner.rays_per_frame()
    }

    /// Frames after which the pattern repeats (1 for "grid").
    #[getter]
    fn cycle_frames(&self) -> usize {
        self.inner.cycle_frames()
    }

    /// (n_phi, n_theta) of the pseudo-image of scan_image.
    #[getter]
    fn image_shape(&self) -> (usize, usize) {
        self.inner.config().image_grid.shape()
    }

    /// frame_index(t) -> int: the frame that time t (s) falls in, floor(t * rate_hz).
    fn frame_index(&self, t: f64) -> PyResult<i64> {
        self.inner.frame_index(t).map_err(lidar_err)
    }

    /// directions(t, *, frame="sensor") -> (R, 3) float32 unit ray directions of the frame at
    /// time t, in the sensor frame (what scan_ranges' ranges are measured along) or, with
    /// frame="body", with the mount rotation applied.
    #[pyo3(signature = (t, *, frame="sensor"))]
    fn directions<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let dirs = match frame {
            "sensor" => self.inner.directions(t).map_err(lidar_err)?.to_vec(),
            "body" => self.inner.body_directions(t).map_err(lidar_err)?,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "frame must be 'sensor' or 'body', got {frame:?}"
                )));
            }
        };
        let n = dirs.len();
        PyArray1::from_vec(py, dirs.into_iter().flatten().collect()).reshape([n, 3])
    }

    /// scan(world, position, quaternion, t, *, env=0) -> (N, 3) float32: the returns of the
    /// frame at time t (s) as points in the body frame (m), rays without a return left out,
    /// for a body at position (3,) m with attitude quaternion (4,) (w, x, y, z). env selects
    /// the noise stream.
    #[pyo3(signature = (world, position, quaternion, t, *, env=0))]
    fn scan<'py>(
        &self,
        py: Python<'py>,
        world: PyRef<'py, PyWorld>,
        position: &Bound<'py, PyAny>,
        quaternion: &Bound<'py, PyAny>,
        t: f64,
        env: u64,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let pose = pose_of(position, quaternion)?;
        let w: &CoreWorld = &world.inner;
        let pts = py
            .detach(|| self.inner.scan_points(w, &pose, t, env))
            .map_err(lidar_err)?;
        let n = pts.len();
        PyArray1::from_vec(py, pts.into_iter().flatten().collect()).reshape([n, 3])
    }

    /// scan_ranges(world, position, quaternion, t, *, env=0) -> (R,) float32: range (m) along
    /// each of directions(t) from the sensor, inf where there is no return.
    #[pyo3(signature = (world, position, quaternion, t, *, env=0))]
    fn scan_ranges<'py>(
        &self,
        py: Python<'py>,
        world: PyRef<'py, PyWorld>,
        position: &Bound<'py, PyAny>,
        quaternion: &Bound<'py, PyAny>,
        t: f64,
        env: u64,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let pose = pose_of(position, quaternion)?;
        let w: &CoreWorld = &world.inner;
        let mut out = vec![0.0f32; self.inner.rays_per_frame()];
        py.detach(|| self.inner.scan_ranges_into(w, &pose, t, env, &mut out))
            .map_err(lidar_err)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// scan_image(world, position, quaternion, t, *, env=0) -> (n_phi, n_theta) float32: the
    /// min-range pseudo-image (sensor frame) of the frame at time t, computed without leaving
    /// Rust and casting only the rays that land in the image grid.
    #[pyo3(signature = (world, position, quaternion, t, *, env=0))]
    fn scan_image<'py>(
        &self,
        py: Python<'py>,
        world: PyRef<'py, PyWorld>,
        position: &Bound<'py, PyAny>,
        quaternion: &Bound<'py, PyAny>,
        t: f64,
        env: u64,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let pose = pose_of(position, quaternion)?;
        let w: &CoreWorld = &world.inner;
        let mut out = vec![0.0f32; self.inner.image_len()];
        py.detach(|| self.inner.scan_image_into(w, &pose, t, env, &mut out))
            .map_err(lidar_err)?;
        let (a, b) = self.inner.config().image_grid.shape();
        PyArray1::from_vec(py, out).reshape([a, b])
    }

    /// scan_ranges_batch(worlds, positions, quaternions, t) -> (E, R) float32: scan_ranges for
    /// E envs in parallel (GIL released). worlds: one World or E of them; positions (E, 3),
    /// quaternions (E, 4); t a float or (E,); env e uses noise stream e.
    fn scan_ranges_batch<'py>(
        &self,
        py: Python<'py>,
        worlds: &Bound<'py, PyAny>,
        positions: &Bound<'py, PyAny>,
        quaternions: &Bound<'py, PyAny>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let held = worlds_of(worlds)?;
        let refs: Vec<&CoreWorld> = held.iter().map(|w| &w.inner).collect();
        let poses = poses_of(positions, quaternions)?;
        let times = times_of(t)?;
        let r = self.inner.rays_per_frame();
        let mut out = vec![0.0f32; poses.len() * r];
        py.detach(|| {
            self.inner
                .scan_ranges_batch(&refs, &poses, &times, &mut out)
        })
        .map_err(lidar_err)?;
        PyArray1::from_vec(py, out).reshape([poses.len(), r])
    }

    /// scan_batch(worlds, positions, quaternions, t) -> (E, R, 3) float32: body-frame points
    /// of E envs scanned in parallel, NaN rows for rays without a return (a fixed shape,
    /// unlike scan). Arguments as scan_ranges_batch.
    fn scan_batch<'py>(
        &self,
        py: Python<'py>,
        worlds: &Bound<'py, PyAny>,
        positions: &Bound<'py, PyAny>,
        quaternions: &Bound<'py, PyAny>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let held = worlds_of(worlds)?;
        let refs: Vec<&CoreWorld> = held.iter().map(|w| &w.inner).collect();
        let poses = poses_of(positions, quaternions)?;
        let times = times_of(t)?;
        let r = self.inner.rays_per_frame();
        let mut out = vec![0.0f32; poses.len() * r * 3];
        py.detach(|| {
            self.inner
                .scan_points_batch(&refs, &poses, &times, &mut out)
        })
        .map_err(lidar_err)?;
        PyArray1::from_vec(py, out).reshape([poses.len(), r, 3])
    }

    /// scan_image_batch(worlds, positions, quaternions, t) -> (E, n_phi, n_theta) float32:
    /// scan_image for E envs in parallel. Arguments as scan_ranges_batch.
    fn scan_image_batch<'py>(
        &self,
        py: Python<'py>,
        worlds: &Bound<'py, PyAny>,
        positions: &Bound<'py, PyAny>,
        quaternions: &Bound<'py, PyAny>,
        t: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let held = worlds_of(worlds)?;
        let refs: Vec<&CoreWorld> = held.iter().map(|w| &w.inner).collect();
        let poses = poses_of(positions, quaternions)?;
        let times = times_of(t)?;
        let (a, b) = self.inner.config().image_grid.shape();
        let mut out = vec![0.0f32; poses.len() * a * b];
        py.detach(|| self.inner.scan_image_batch(&refs, &poses, &times, &mut out))
            .map_err(lidar_err)?;
        PyArray1::from_vec(py, out).reshape([poses.len(), a, b])
    }

    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "Lidar({:?}, rate_hz={}, rays_per_frame={}, range={}..{} m)",
            c.pattern,
            c.rate_hz,
            self.inner.rays_per_frame(),
            c.min_range,
            c.max_range
        )
    }
}

/// Add `Lidar` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLidar>()
}
