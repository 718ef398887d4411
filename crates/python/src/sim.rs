//! Binding of the batched navigation simulator: `asyncnav._core.NavBatch`.
//!
//! Used by `asyncnav.envs` (the gymnasium environments); not meant to be called directly.

use std::sync::Arc;

use asyncnav_dynamics::Randomization;
use asyncnav_sim::{
    EpisodeStreams, GivenWorld, LatencyDistribution, NavBatch as CoreBatch, NavConfig, Outcome,
    REWARD_TERM_NAMES, REWARD_TERMS, STATE_DIM, STATE_LAYOUT, SensorKind, SimError, Timing,
};
use asyncnav_world::Trunk;
use numpy::ndarray::{Array1, Array2, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray4, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use crate::convert::{as_f32_rows, decimal};
use crate::dynamics::PyQuadrotorParams;
use crate::world::{PyWorld, world_err};

/// (image, state, aoi) arrays of an observation.
type Observation<'py> = (
    Bound<'py, PyArray4<f32>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray2<f32>>,
);
/// (reward, terminated, truncated) arrays of a step.
type Transition<'py> = (
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);
type Point = (f32, f32, f32);

fn to_py(e: SimError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn shape_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// N navigation envs stepped together in Rust (see asyncnav.envs for the gymnasium API).
#[pyclass(name = "NavBatch", module = "asyncnav._core")]
pub struct PyNavBatch {
    inner: CoreBatch,
}

impl PyNavBatch {
    fn copy1<'py>(&self, py: Python<'py>, v: &[f32]) -> Bound<'py, PyArray1<f32>> {
        Array1::from(v.to_vec()).into_pyarray(py)
    }
}

/// `field = v` where a keyword was given.
fn set<T>(field: &mut T, v: Option<T>) {
    if let Some(v) = v {
        *field = v;
    }
}

fn decimals<const N: usize>(v: [f32; N]) -> [f64; N] {
    v.map(decimal)
}

/// A keyword that takes one value or a range (lo, hi) drawn per episode.
#[derive(FromPyObject)]
enum OneOrRange {
    One(f32),
    Range((f32, f32)),
}

impl OneOrRange {
    fn range(self) -> (f32, f32) {
        match self {
            Self::One(v) => (v, v),
            Self::Range(r) => r,
        }
    }
}

/// The vehicle of a `vehicle` keyword: a `QuadrotorParams`, or a dict of its keywords (what
/// `nav_defaults()["vehicle"]` and a JSON config hold).
fn vehicle_of(v: &Bound<'_, PyAny>) -> PyResult<asyncnav_dynamics::QuadrotorParams> {
    if let Ok(p) = v.cast::<PyQuadrotorParams>() {
        return p.borrow().to_core();
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let built = v.py().get_type::<PyQuadrotorParams>().call((), Some(d))?;
        return built.cast::<PyQuadrotorParams>()?.borrow().to_core();
    }
    Err(pyo3::exceptions::PyTypeError::new_err(
        "vehicle must be a QuadrotorParams or a dict of its keywords",
    ))
}

#[pymethods]
impl PyNavBatch {
    /// Every keyword left out (or None) takes its default from `nav_defaults()`, which reads
    /// the simulator's own defaults (`NavConfig::default()`).
    #[new]
    #[pyo3(signature = (
        num_envs, *, seed = None, timing = None, control_hz = None, perception_hz = None,
        latency = None, latency_distribution = None, drop_prob = None, path_length = None,
        width = None, density = None, side = None, height = None, v_des = None, lidar = None,
        range_noise_std = None, dropout = None, physics_dt = None, v_max = None,
        goal_radius = None, vehicle_radius = None, vehicle_body = None, lateral = None,
        flight_half_width = None, reward_weights = None, terminal_rewards = None,
        randomize_vehicle = None, trial_streams = None, vehicle = None, lidar_offset = None,
        trunk = None, world = None, start = None, goal = None, dynamic_obstacles = None,
        dynamic_speed = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        seed: Option<u64>,
        timing: Option<&str>,
        control_hz: Option<f64>,
        perception_hz: Option<f64>,
        latency: Option<(f64, f64)>,
        latency_distribution: Option<&str>,
        drop_prob: Option<f64>,
        path_length: Option<f32>,
        width: Option<f32>,
        density: Option<OneOrRange>,
        side: Option<(f32, f32)>,
        height: Option<(f32, f32)>,
        v_des: Option<(f32, f32)>,
        lidar: Option<&str>,
        range_noise_std: Option<f32>,
        dropout: Option<f32>,
        physics_dt: Option<f32>,
        v_max: Option<[f32; 3]>,
        goal_radius: Option<f32>,
        vehicle_radius: Option<f32>,
        vehicle_body: Option<[f32; 3]>,
        lateral: Option<f32>,
        flight_half_width: Option<f32>,
        reward_weights: Option<[f32; 4]>,
        terminal_rewards: Option<(f32, f32, f32)>,
        randomize_vehicle: Option<bool>,
        trial_streams: Option<(u64, u64)>,
        vehicle: Option<Bound<'_, PyAny>>,
        lidar_offset: Option<[f32; 3]>,
        trunk: Option<&str>,
        world: Option<PyRef<'_, PyWorld>>,
        start: Option<[f32; 3]>,
        goal: Option<[f32; 3]>,
        dynamic_obstacles: Option<usize>,
        dynamic_speed: Option<(f32, f32)>,
        py: Python<'_>,
    ) -> PyResult<Self> {
        let mut cfg = NavConfig {
            num_envs,
            ..NavConfig::default()
        };
        set(&mut cfg.seed, seed);
        if let Some((first, stride)) = trial_streams {
            cfg.streams = EpisodeStreams::Trials { first, stride };
        }
        set(&mut cfg.physics_dt, physics_dt);
        set(&mut cfg.v_max, v_max);
        let tc = &mut cfg.timing;
        set(
            &mut tc.timing,
            timing.map(Timing::from_name).transpose().map_err(to_py)?,
        );
        set(&mut tc.control_hz, control_hz);
        set(&mut tc.perception_hz, perception_hz);
        if let Some((lo, hi)) = latency {
            (tc.latency_min_s, tc.latency_max_s) = (lo, hi);
        }
        set(
            &mut tc.latency_distribution,
            latency_distribution
                .map(LatencyDistribution::from_name)
                .transpose()
                .map_err(to_py)?,
        );
        set(&mut tc.drop_prob, drop_prob);
        let t = &mut cfg.task;
        set(&mut t.path_length, path_length);
        set(&mut t.width, width);
        set(&mut t.density, density.map(OneOrRange::range));
        set(&mut t.side, side);
        set(&mut t.height, height);
        set(&mut t.v_des, v_des);
        set(&mut t.goal_radius, goal_radius);
        set(&mut t.lateral, lateral);
        set(&mut t.flight_half_width, flight_half_width);
        set(&mut t.dynamic_obstacles, dynamic_obstacles);
        set(&mut t.dynamic_speed, dynamic_speed);
        if let Some(name) = trunk {
            t.trunk = Trunk::from_name(name).map_err(world_err)?;
        }
        t.world = match (world, start, goal) {
            (Some(w), Some(start), Some(goal)) => Some(GivenWorld {
                world: Arc::new(w.inner.clone()),
                start,
                goal,
            }),
            (None, None, None) => None,
            _ => {
                return Err(PyValueError::new_err(
                    "world, start and goal go together: give all three or none",
                ));
            }
        };
        match (vehicle_radius, vehicle_body) {
            (Some(_), Some(_)) => {
                return Err(PyValueError::new_err(
                    "vehicle_radius and vehicle_body both set the collision shape: give one \
                     (vehicle_body's sphere is its half-diagonal)",
                ));
            }
            (Some(r), None) => t.set_vehicle_radius(r),
            (None, Some(b)) => t.set_vehicle_body(b),
            (None, None) => {}
        }
        let r = &mut cfg.reward;
        set(&mut r.weights, reward_weights);
        if let Some(terminal) = terminal_rewards {
            (r.goal, r.collision, r.limit) = terminal;
        }
        if let Some(v) = vehicle {
            cfg.vehicle = vehicle_of(&v)?;
        }
        match randomize_vehicle {
            // The vehicle's own widths where it has them, else the default ones.
            Some(true) if !cfg.vehicle.randomization.is_enabled() => {
                cfg.vehicle.randomization = Randomization::default_ranges();
            }
            Some(false) if cfg.vehicle.randomization.is_enabled() => {
                return Err(PyValueError::new_err(
                    "randomize_vehicle must be left out or True when the vehicle given \
                     randomizes (QuadrotorParams(randomize=True)), got False",
                ));
            }
            _ => {}
        }
        let kind = match lidar {
            Some(name) => SensorKind::from_name(name).map_err(to_py)?,
            None => SensorKind::of(&cfg.lidar.pattern),
        };
        let mut noise = cfg.lidar.noise;
        set(&mut noise.range_std, range_noise_std);
        set(&mut noise.dropout, dropout);
        set(&mut cfg.lidar.mount.translation, lidar_offset);
        cfg.set_sensor(kind, noise);
        let inner = py.detach(|| CoreBatch::new(cfg)).map_err(to_py)?;
        Ok(Self { inner })
    }

    /// Number of envs N.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    /// Image shape (1, n_phi, n_theta).
    #[getter]
    fn image_shape(&self) -> (usize, usize, usize) {
        let (h, w) = self.inner.image_shape();
        (1, h, w)
    }

    /// Control step, seconds.
    #[getter]
    fn control_dt(&self) -> f64 {
        self.inner.config().timing.control_dt()
    }

    /// Width of the forest across y, m (centred on y = 0).
    #[getter]
    fn forest_width(&self) -> f32 {
        self.inner.config().task.width
    }

    /// The vehicle's collision radius, m: the sphere's, or with a body box the half-diagonal
    /// of the box (the sphere that holds it).
    #[getter]
    fn vehicle_radius(&self) -> f32 {
        self.inner.config().task.vehicle_radius
    }

    /// Half-width of the flight area, m: |y - y_goal| beyond it is a limit violation.
    #[getter]
    fn flight_half_width(&self) -> f32 {
        self.inner.config().task.flight_half_width
    }

    /// Velocity scale of the actions, m/s (x, y, z of the heading frame).
    #[getter]
    fn v_max(&self) -> (f32, f32, f32) {
        let v = self.inner.config().v_max;
        (v[0], v[1], v[2])
    }

    /// The vehicle the envs fly (its nominal parameters, controller limits and randomization
    /// widths), as the ``vehicle`` keyword gave it or the default.
    #[getter]
    fn vehicle(&self) -> PyQuadrotorParams {
        PyQuadrotorParams::from_core(&self.inner.config().vehicle)
    }

    /// Reset every env; with a seed the per-env streams restart from (seed, env index).
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        py.detach(|| self.inner.reset_all(seed)).map_err(to_py)
    }

    /// The whole changing state of the envs (episodes, clocks, frames, random streams,
    /// vehicles) as bytes for :meth:`restore`.
    fn snapshot<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.snapshot())
    }

    /// Continue from a :meth:`snapshot` of a batch built with the same keywords (the same
    /// seed); ValueError, changing nothing, for anything else.
    fn restore(&mut self, py: Python<'_>, snapshot: &[u8]) -> PyResult<()> {
        py.detach(|| self.inner.restore(snapshot)).map_err(to_py)
    }

    /// One decision for every env: actions (N, 3) in [-1, 1] (clipped); NaN or inf raises
    /// ValueError and changes nothing.
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.inner.num_envs();
        let a = as_f32_rows(actions, "actions", &format!("({n}, 3)"), |c| c == 3)?;
        if a.shape()[0] != n {
            return Err(PyValueError::new_err(format!(
                "actions must be ({n}, 3), got ({}, 3)",
                a.shape()[0]
            )));
        }
        let a = a.as_slice()?;
        py.detach(|| self.inner.step(a)).map_err(to_py)
    }

    /// (image (N, 1, n_phi, n_theta), state (N, STATE_DIM), aoi (N, 1)) of the last reset or step,
    /// new float32 arrays.
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Observation<'py>> {
        let o = self.inner.outputs();
        let n = self.inner.num_envs();
        let (h, w) = self.inner.image_shape();
        let image = py.detach(|| asyncnav_core::parallel_copy(&o.image));
        let image = Array4::from_shape_vec((n, 1, h, w), image).map_err(shape_err)?;
        let state = Array2::from_shape_vec((n, STATE_DIM), o.state.clone()).map_err(shape_err)?;
        let aoi = Array2::from_shape_vec((n, 1), o.aoi.clone()).map_err(shape_err)?;
        Ok((
            image.into_pyarray(py),
            state.into_pyarray(py),
            aoi.into_pyarray(py),
        ))
    }

    /// (reward (N,) float32, terminated (N,) bool, truncated (N,) bool) of the last step.
    fn transition<'py>(&self, py: Python<'py>) -> Transition<'py> {
        let o = self.inner.outputs();
        (
            self.copy1(py, &o.reward),
            Array1::from(o.terminated.clone()).into_pyarray(py),
            Array1::from(o.truncated.clone()).into_pyarray(py),
        )
    }

    /// Per-env details of the last step as a dict of new arrays: reward terms
    /// (N, len(REWARD_TERMS)) and their names, outcome codes, episode statistics (valid where an
    /// episode ended), v_des, position.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = self.inner.outputs();
        let n = self.inner.num_envs();
        let d = PyDict::new(py);
        let terms =
            Array2::from_shape_vec((n, REWARD_TERMS), o.reward_terms.clone()).map_err(shape_err)?;
        d.set_item("reward_terms", terms.into_pyarray(py))?;
        d.set_item("outcome", Array1::from(o.outcome.clone()).into_pyarray(py))?;
        d.set_item(
            "new_frame",
            Array1::from(o.new_frame.clone()).into_pyarray(py),
        )?;
        for (k, v) in [
            ("path_length", &o.path_length),
            ("mean_speed", &o.mean_speed),
            ("mean_aoi", &o.mean_aoi),
            ("duration", &o.duration),
            ("episode_return", &o.episode_return),
            ("v_des", &o.v_des),
        ] {
            d.set_item(k, self.copy1(py, v))?;
        }
        let pos = Array2::from_shape_vec((n, 3), o.position.clone()).map_err(shape_err)?;
        d.set_item("position", pos.into_pyarray(py))?;
        d.set_item(
            "episode_id",
            Array1::from(o.episode_id.clone()).into_pyarray(py),
        )?;
        Ok(d)
    }

    /// A copy of env `env`'s current world (its shapes' BVHs shared, not copied).
    fn world(&self, env: usize) -> PyResult<PyWorld> {
        let w = self.inner.world(env).ok_or_else(|| {
            PyValueError::new_err(format!(
                "env must be < {}, got {env}",
                self.inner.num_envs()
            ))
        })?;
        Ok(PyWorld { inner: w.clone() })
    }

    /// Prisms of env `env`'s current world, (M, 7) = (cx, cy, cz, sx, sy, sz, yaw).
    fn boxes<'py>(&self, py: Python<'py>, env: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let rows = self.inner.boxes(env).ok_or_else(|| {
            PyValueError::new_err(format!(
                "env must be < {}, got {env}",
                self.inner.num_envs()
            ))
        })?;
        let flat: Vec<f32> = rows.iter().flatten().copied().collect();
        Ok(Array2::from_shape_vec((rows.len(), 7), flat)
            .map_err(shape_err)?
            .into_pyarray(py))
    }

    /// (start (3,), goal (3,)) of env `env`'s current episode, world frame, m.
    fn start_goal(&self, env: usize) -> PyResult<(Point, Point)> {
        let (s, g) = self.inner.start_goal(env).ok_or_else(|| {
            PyValueError::new_err(format!(
                "env must be < {}, got {env}",
                self.inner.num_envs()
            ))
        })?;
        Ok(((s[0], s[1], s[2]), (g[0], g[1], g[2])))
    }
}

/// Every NavBatch keyword's default, as a dict with the keywords' names: the simulator's own
/// defaults (`NavConfig::default()` and its task, timing, reward, sensor and vehicle parts).
#[pyfunction]
fn nav_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let c = NavConfig::default();
    let (t, tc, r) = (&c.task, &c.timing, &c.reward);
    let d = PyDict::new(py);
    d.set_item("seed", c.seed)?;
    // None: episode k of env i draws from (seed, i, k) (`EpisodeStreams::PerEnv`).
    d.set_item("trial_streams", py.None())?;
    d.set_item("timing", tc.timing.name())?;
    d.set_item("control_hz", tc.control_hz)?;
    d.set_item("perception_hz", tc.perception_hz)?;
    d.set_item("latency", (tc.latency_min_s, tc.latency_max_s))?;
    d.set_item("latency_distribution", tc.latency_distribution.name())?;
    d.set_item("drop_prob", tc.drop_prob)?;
    d.set_item("path_length", decimal(t.path_length))?;
    d.set_item("width", decimal(t.width))?;
    // One density as a number (the default), a range as (lo, hi).
    if t.density.0 == t.density.1 {
        d.set_item("density", decimal(t.density.0))?;
    } else {
        d.set_item("density", (decimal(t.density.0), decimal(t.density.1)))?;
    }
    d.set_item("side", (decimal(t.side.0), decimal(t.side.1)))?;
    d.set_item("height", (decimal(t.height.0), decimal(t.height.1)))?;
    d.set_item("v_des", (decimal(t.v_des.0), decimal(t.v_des.1)))?;
    d.set_item("lidar", SensorKind::of(&c.lidar.pattern).name())?;
    d.set_item("range_noise_std", decimal(c.lidar.noise.range_std))?;
    d.set_item("dropout", decimal(c.lidar.noise.dropout))?;
    let [ox, oy, oz] = decimals(c.lidar.mount.translation);
    d.set_item("lidar_offset", (ox, oy, oz))?;
    d.set_item("physics_dt", decimal(c.physics_dt))?;
    let [vx, vy, vz] = decimals(c.v_max);
    d.set_item("v_max", (vx, vy, vz))?;
    d.set_item("goal_radius", decimal(t.goal_radius))?;
    d.set_item("vehicle_radius", decimal(t.vehicle_radius))?;
    d.set_item("vehicle_body", t.vehicle_body.map(decimals))?;
    d.set_item("lateral", decimal(t.lateral))?;
    d.set_item("flight_half_width", decimal(t.flight_half_width))?;
    let [w0, w1, w2, w3] = decimals(r.weights);
    d.set_item("reward_weights", (w0, w1, w2, w3))?;
    let [goal, collision, limit] = decimals([r.goal, r.collision, r.limit]);
    d.set_item("terminal_rewards", (goal, collision, limit))?;
    d.set_item("randomize_vehicle", c.vehicle.randomization.is_enabled())?;
    d.set_item("trunk", t.trunk.name())?;
    d.set_item("dynamic_obstacles", t.dynamic_obstacles)?;
    d.set_item(
        "dynamic_speed",
        (decimal(t.dynamic_speed.0), decimal(t.dynamic_speed.1)),
    )?;
    // A given world and its route: none by default (each episode draws a forest).
    for key in ["world", "start", "goal"] {
        d.set_item(key, py.None())?;
    }
    d.set_item(
        "vehicle",
        PyQuadrotorParams::from_core(&c.vehicle).to_dict(py)?,
    )?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNavBatch>()?;
    m.add_function(wrap_pyfunction!(nav_defaults, m)?)?;
    m.add("STATE_DIM", STATE_DIM)?;
    let layout = PyDict::new(m.py());
    for span in STATE_LAYOUT {
        layout.set_item(span.name, (span.start, span.stop))?;
    }
    m.add("STATE_LAYOUT", layout)?;
    let outcomes = PyDict::new(m.py());
    for o in Outcome::ENDINGS {
        outcomes.set_item(o.code(), o.name())?;
    }
    m.add("OUTCOMES", outcomes)?;
    m.add("REWARD_TERMS", PyTuple::new(m.py(), REWARD_TERM_NAMES)?)?;
    Ok(())
}
