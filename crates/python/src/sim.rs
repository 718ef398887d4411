//! Binding of the batched navigation simulator: `asyncnav._core.NavBatch`.
//!
//! Used by `asyncnav.envs` (the gymnasium environments); not meant to be called directly.

use asyncnav_dynamics::Randomization;
use asyncnav_lidar::{LidarConfig, NoiseModel, Pattern};
use asyncnav_sim::{
    LatencyDistribution, NavBatch as CoreBatch, NavConfig, REWARD_TERMS, STATE_DIM, SimError,
    Timing, env::grid_pattern_for,
};
use numpy::ndarray::{Array1, Array2, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray4, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::as_f32_rows;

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

fn timing_of(name: &str) -> PyResult<Timing> {
    match name {
        "ideal" => Ok(Timing::Ideal),
        "async" => Ok(Timing::Async),
        "sync" => Ok(Timing::Sync),
        _ => Err(PyValueError::new_err(format!(
            "timing must be 'ideal', 'async' or 'sync', got {name:?}"
        ))),
    }
}

impl PyNavBatch {
    fn copy1<'py>(&self, py: Python<'py>, v: &[f32]) -> Bound<'py, PyArray1<f32>> {
        Array1::from(v.to_vec()).into_pyarray(py)
    }
}

#[pymethods]
impl PyNavBatch {
    #[new]
    #[pyo3(signature = (
        num_envs, *, seed = 0, timing = "async", control_hz = 100.0, perception_hz = 10.0,
        latency = (0.005, 0.030), latency_distribution = "uniform", drop_prob = 0.0, path_length = 20.0, width = 16.0,
        density = 0.2, side = (0.4, 0.6), height = (3.0, 6.0), v_des = (1.0, 4.0),
        lidar = "grid", range_noise_std = 0.0, dropout = 0.0, physics_dt = 0.005,
        v_max = (5.0, 5.0, 2.0), goal_radius = 1.0, vehicle_radius = 0.3, lateral = 2.0,
        flight_half_width = 5.0,
        reward_weights = (0.1, 0.1, 0.1, 0.1), terminal_rewards = (20.0, -20.0, -10.0),
        randomize_vehicle = false,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        seed: u64,
        timing: &str,
        control_hz: f64,
        perception_hz: f64,
        latency: (f64, f64),
        latency_distribution: &str,
        drop_prob: f64,
        path_length: f32,
        width: f32,
        density: f32,
        side: (f32, f32),
        height: (f32, f32),
        v_des: (f32, f32),
        lidar: &str,
        range_noise_std: f32,
        dropout: f32,
        physics_dt: f32,
        v_max: (f32, f32, f32),
        goal_radius: f32,
        vehicle_radius: f32,
        lateral: f32,
        flight_half_width: f32,
        reward_weights: (f32, f32, f32, f32),
        terminal_rewards: (f32, f32, f32),
        randomize_vehicle: bool,
        py: Python<'_>,
    ) -> PyResult<Self> {
        let mut cfg = NavConfig {
            num_envs,
            seed,
            physics_dt,
            v_max: [v_max.0, v_max.1, v_max.2],
            ..NavConfig::default()
        };
        cfg.timing.timing = timing_of(timing)?;
        cfg.timing.control_hz = control_hz;
        cfg.timing.perception_hz = perception_hz;
        (cfg.timing.latency_min_s, cfg.timing.latency_max_s) = latency;
        cfg.timing.latency_distribution = match latency_distribution {
            "uniform" => LatencyDistribution::Uniform,
            "normal" => LatencyDistribution::TruncatedNormal,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "latency_distribution must be 'uniform' or 'normal', got {latency_distribution:?}"
                )));
            }
        };
        cfg.timing.drop_prob = drop_prob;
        let t = &mut cfg.task;
        (t.path_length, t.width, t.density, t.side, t.height, t.v_des) =
            (path_length, width, density, side, height, v_des);
        (t.goal_radius, t.vehicle_radius, t.lateral) = (goal_radius, vehicle_radius, lateral);
        t.flight_half_width = flight_half_width;
        t.clear_radius = t.clear_radius.max(vehicle_radius);
        let grid = cfg.lidar.image_grid;
        cfg.lidar = LidarConfig {
            pattern: match lidar {
                "grid" => grid_pattern_for(&grid),
                "mid360" => Pattern::Mid360,
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "lidar must be 'grid' or 'mid360', got {lidar:?}"
                    )));
                }
            },
            noise: NoiseModel {
                range_std: range_noise_std,
                dropout,
            },
            rate_hz: perception_hz,
            max_range: if lidar == "grid" {
                grid.r_max as f32
            } else {
                40.0
            },
            seed,
            ..cfg.lidar
        };
        let w = reward_weights;
        cfg.reward.weights = [w.0, w.1, w.2, w.3];
        (cfg.reward.goal, cfg.reward.collision, cfg.reward.limit) = terminal_rewards;
        if randomize_vehicle {
            cfg.vehicle.randomization = Randomization::default_ranges();
        }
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

    /// Reset every env; with a seed the per-env streams restart from (seed, env index).
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        py.detach(|| self.inner.reset_all(seed)).map_err(to_py)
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

    /// (image (N, 1, n_phi, n_theta), state (N, 17), aoi (N, 1)) of the last reset or step,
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

    /// Per-env details of the last step as a dict of new arrays: reward terms (N, 5) and their
    /// names, outcome codes, episode statistics (valid where an episode ended), v_des, position.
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
        Ok(d)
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

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNavBatch>()?;
    Ok(())
}
