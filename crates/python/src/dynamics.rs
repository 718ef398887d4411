//! Bindings of the dynamics crate: `QuadrotorParams` and `QuadrotorBatch`.
//!
//! Converts and validates only: array arguments are checked for shape here (errors name the
//! expected and the received shape), finiteness and everything else by the core, which runs with
//! the GIL released.

use asyncnav_dynamics::{
    ControllerParams, DEFAULT_CONTROL_DT, DEFAULT_PHYSICS_DT, DEFAULT_SEED, DynamicsError,
    Integrator, QuadrotorBatch as CoreBatch, QuadrotorParams as CoreParams, Randomization,
    ResetState, SampledParam, StateField,
};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert::{as_f32_shaped, decimal};

/// Every dynamics error is a bad argument.
fn to_py(e: DynamicsError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn slice<'a>(a: &'a PyReadonlyArrayDyn<'_, f32>) -> PyResult<&'a [f32]> {
    a.as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

type V3 = (f32, f32, f32);

fn arr3(v: V3) -> [f32; 3] {
    [v.0, v.1, v.2]
}

fn tup3(v: [f32; 3]) -> V3 {
    (v[0], v[1], v[2])
}

/// Vehicle, controller and domain-randomisation parameters of a quadrotor batch (SI units).
///
/// Defaults: the "Hummingbird" of NavRL/OmniDrones (0.716 kg, inertia diag(0.007, 0.007, 0.012)
/// kg m^2, 0.17 m arms, + layout, 6.0 N per rotor, 33 ms motor lag) with its Lee gains. Rotors:
/// 0 front (+x), 1 left (+y), 2 back (-x), 3 right (-y); 0 and 2 spin clockwise seen from above.
/// Randomisation is off unless ``randomize=True``: then each env draws every randomised quantity as
/// nominal * (1 + r * u), u uniform in [-1, 1), from its own stream seeded by (seed, env index);
/// ``r`` is the ``*_range`` given or its default (mass 0.2, inertia 0.2, motor constants 0.1,
/// motor time constant 0.3, drag 0.5, gains 0.1). The controller always assumes the nominal
/// vehicle.
#[pyclass(name = "QuadrotorParams", module = "asyncnav", eq)]
#[derive(Clone, PartialEq)]
pub struct PyQuadrotorParams {
    /// Mass, kg.
    #[pyo3(get, set)]
    mass: f32,
    /// Principal moments of inertia (x, y, z), kg m^2.
    #[pyo3(get, set)]
    inertia: V3,
    /// Centre of mass to rotor, m.
    #[pyo3(get, set)]
    arm_length: f32,
    /// Rotor thrust per squared rotor speed, N/(rad/s)^2.
    #[pyo3(get, set)]
    thrust_coefficient: f32,
    /// Rotor drag torque per squared rotor speed, N m/(rad/s)^2.
    #[pyo3(get, set)]
    moment_coefficient: f32,
    /// Top rotor speed, rad/s.
    #[pyo3(get, set)]
    max_rotor_speed: f32,
    /// First-order rotor speed lag, s.
    #[pyo3(get, set)]
    motor_time_constant: f32,
    /// Linear drag per body axis, N s/m (force -diag(d) v_body).
    #[pyo3(get, set)]
    drag_linear: V3,
    /// Quadratic drag, N s^2/m^2 (force -c |v| v).
    #[pyo3(get, set)]
    drag_quadratic: f32,
    /// Gravity along world -z, m/s^2.
    #[pyo3(get, set)]
    gravity: f32,
    /// Velocity gain per world axis, 1/s.
    #[pyo3(get, set)]
    velocity_gain: V3,
    /// Integral gain per world axis (on the deviation from the reference model), 1/s^2.
    #[pyo3(get, set)]
    integral_gain: V3,
    /// Bound on the integral term per axis, m/s^2.
    #[pyo3(get, set)]
    integral_limit: f32,
    /// Attitude torque gain per body axis, N m/rad.
    #[pyo3(get, set)]
    attitude_gain: V3,
    /// Body-rate torque gain per body axis, N m s/rad.
    #[pyo3(get, set)]
    rate_gain: V3,
    /// Tilt limit of the commanded thrust, rad.
    #[pyo3(get, set)]
    max_tilt: f32,
    /// Body-rate limits (roll, pitch, yaw), rad/s; the yaw one also bounds the yaw-rate input.
    #[pyo3(get, set)]
    max_rate: V3,
    /// Smallest commanded vertical acceleration (with gravity) as a fraction of g.
    #[pyo3(get, set)]
    min_vertical_accel_fraction: f32,
    /// Relative half-width of the mass randomisation (0 = off).
    #[pyo3(get, set)]
    mass_range: f32,
    /// Relative half-width of each moment of inertia.
    #[pyo3(get, set)]
    inertia_range: f32,
    /// Relative half-width of the thrust and moment coefficients.
    #[pyo3(get, set)]
    motor_constants_range: f32,
    /// Relative half-width of the motor time constant.
    #[pyo3(get, set)]
    motor_time_constant_range: f32,
    /// Relative half-width of the drag coefficients.
    #[pyo3(get, set)]
    drag_range: f32,
    /// Relative half-width of every controller gain.
    #[pyo3(get, set)]
    gains_range: f32,
}

impl PyQuadrotorParams {
    /// The core parameters, validated.
    pub fn to_core(&self) -> PyResult<CoreParams> {
        let p = CoreParams {
            mass: self.mass,
            inertia: arr3(self.inertia),
            arm_length: self.arm_length,
            thrust_coefficient: self.thrust_coefficient,
            moment_coefficient: self.moment_coefficient,
            max_rotor_speed: self.max_rotor_speed,
            motor_time_constant: self.motor_time_constant,
            drag_linear: arr3(self.drag_linear),
            drag_quadratic: self.drag_quadratic,
            gravity: self.gravity,
            controller: ControllerParams {
                velocity_gain: arr3(self.velocity_gain),
                integral_gain: arr3(self.integral_gain),
                integral_limit: self.integral_limit,
                attitude_gain: arr3(self.attitude_gain),
                rate_gain: arr3(self.rate_gain),
                max_tilt: self.max_tilt,
                max_rate: arr3(self.max_rate),
                min_vertical_accel_fraction: self.min_vertical_accel_fraction,
            },
            randomization: Randomization {
                mass: self.mass_range,
                inertia: self.inertia_range,
                motor_constants: self.motor_constants_range,
                motor_time_constant: self.motor_time_constant_range,
                drag: self.drag_range,
                gains: self.gains_range,
            },
        };
        p.validate().map_err(to_py)?;
        Ok(p)
    }

    /// The Python object of core parameters.
    pub fn from_core(p: &CoreParams) -> Self {
        let c = &p.controller;
        let r = &p.randomization;
        Self {
            mass: p.mass,
            inertia: tup3(p.inertia),
            arm_length: p.arm_length,
            thrust_coefficient: p.thrust_coefficient,
            moment_coefficient: p.moment_coefficient,
            max_rotor_speed: p.max_rotor_speed,
            motor_time_constant: p.motor_time_constant,
            drag_linear: tup3(p.drag_linear),
            drag_quadratic: p.drag_quadratic,
            gravity: p.gravity,
            velocity_gain: tup3(c.velocity_gain),
            integral_gain: tup3(c.integral_gain),
            integral_limit: c.integral_limit,
            attitude_gain: tup3(c.attitude_gain),
            rate_gain: tup3(c.rate_gain),
            max_tilt: c.max_tilt,
            max_rate: tup3(c.max_rate),
            min_vertical_accel_fraction: c.min_vertical_accel_fraction,
            mass_range: r.mass,
            inertia_range: r.inertia,
            motor_constants_range: r.motor_constants,
            motor_time_constant_range: r.motor_time_constant,
            drag_range: r.drag,
            gains_range: r.gains,
        }
    }
}

fn range(given: Option<f32>, default: f32, randomize: bool, name: &str) -> PyResult<f32> {
    match (randomize, given) {
        (true, g) => Ok(g.unwrap_or(default)),
        (false, None) => Ok(0.0),
        (false, Some(_)) => Err(PyValueError::new_err(format!(
            "{name} needs randomize=True (randomisation is off by default)"
        ))),
    }
}

#[pymethods]
impl PyQuadrotorParams {
    #[new]
    #[pyo3(signature = (
        *,
        mass = None,
        inertia = None,
        arm_length = None,
        thrust_coefficient = None,
        moment_coefficient = None,
        max_rotor_speed = None,
        motor_time_constant = None,
        drag_linear = None,
        drag_quadratic = None,
        gravity = None,
        velocity_gain = None,
        integral_gain = None,
        integral_limit = None,
        attitude_gain = None,
        rate_gain = None,
        max_tilt = None,
        max_rate = None,
        min_vertical_accel_fraction = None,
        randomize = false,
        mass_range = None,
        inertia_range = None,
        motor_constants_range = None,
        motor_time_constant_range = None,
        drag_range = None,
        gains_range = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        mass: Option<f32>,
        inertia: Option<V3>,
        arm_length: Option<f32>,
        thrust_coefficient: Option<f32>,
        moment_coefficient: Option<f32>,
        max_rotor_speed: Option<f32>,
        motor_time_constant: Option<f32>,
        drag_linear: Option<V3>,
        drag_quadratic: Option<f32>,
        gravity: Option<f32>,
        velocity_gain: Option<V3>,
        integral_gain: Option<V3>,
        integral_limit: Option<f32>,
        attitude_gain: Option<V3>,
        rate_gain: Option<V3>,
        max_tilt: Option<f32>,
        max_rate: Option<V3>,
        min_vertical_accel_fraction: Option<f32>,
        randomize: bool,
        mass_range: Option<f32>,
        inertia_range: Option<f32>,
        motor_constants_range: Option<f32>,
        motor_time_constant_range: Option<f32>,
        drag_range: Option<f32>,
        gains_range: Option<f32>,
    ) -> PyResult<Self> {
        let d = Self::from_core(&CoreParams::default());
        let r = Randomization::default_ranges();
        let p = Self {
            mass: mass.unwrap_or(d.mass),
            inertia: inertia.unwrap_or(d.inertia),
            arm_length: arm_length.unwrap_or(d.arm_length),
            thrust_coefficient: thrust_coefficient.unwrap_or(d.thrust_coefficient),
            moment_coefficient: moment_coefficient.unwrap_or(d.moment_coefficient),
            max_rotor_speed: max_rotor_speed.unwrap_or(d.max_rotor_speed),
            motor_time_constant: motor_time_constant.unwrap_or(d.motor_time_constant),
            drag_linear: drag_linear.unwrap_or(d.drag_linear),
            drag_quadratic: drag_quadratic.unwrap_or(d.drag_quadratic),
            gravity: gravity.unwrap_or(d.gravity),
            velocity_gain: velocity_gain.unwrap_or(d.velocity_gain),
            integral_gain: integral_gain.unwrap_or(d.integral_gain),
            integral_limit: integral_limit.unwrap_or(d.integral_limit),
            attitude_gain: attitude_gain.unwrap_or(d.attitude_gain),
            rate_gain: rate_gain.unwrap_or(d.rate_gain),
            max_tilt: max_tilt.unwrap_or(d.max_tilt),
            max_rate: max_rate.unwrap_or(d.max_rate),
            min_vertical_accel_fraction: min_vertical_accel_fraction
                .unwrap_or(d.min_vertical_accel_fraction),
            mass_range: range(mass_range, r.mass, randomize, "mass_range")?,
            inertia_range: range(inertia_range, r.inertia, randomize, "inertia_range")?,
            motor_constants_range: range(
                motor_constants_range,
                r.motor_constants,
                randomize,
                "motor_constants_range",
            )?,
            motor_time_constant_range: range(
                motor_time_constant_range,
                r.motor_time_constant,
                randomize,
                "motor_time_constant_range",
            )?,
            drag_range: range(drag_range, r.drag, randomize, "drag_range")?,
            gains_range: range(gains_range, r.gains, randomize, "gains_range")?,
        };
        p.to_core()?;
        Ok(p)
    }

    /// The keywords that rebuild these parameters: ``QuadrotorParams(**p.to_dict()) == p``.
    /// Floats are the shortest decimals that read back as the same float32 (tuples for the
    /// three-axis ones); ``randomize`` and the ``*_range`` widths appear only when a width
    /// is non-zero. Suits a JSON record of the vehicle (policy files, results).
    pub fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let three = |v: V3| (decimal(v.0), decimal(v.1), decimal(v.2));
        d.set_item("mass", decimal(self.mass))?;
        d.set_item("inertia", three(self.inertia))?;
        d.set_item("arm_length", decimal(self.arm_length))?;
        d.set_item("thrust_coefficient", decimal(self.thrust_coefficient))?;
        d.set_item("moment_coefficient", decimal(self.moment_coefficient))?;
        d.set_item("max_rotor_speed", decimal(self.max_rotor_speed))?;
        d.set_item("motor_time_constant", decimal(self.motor_time_constant))?;
        d.set_item("drag_linear", three(self.drag_linear))?;
        d.set_item("drag_quadratic", decimal(self.drag_quadratic))?;
        d.set_item("gravity", decimal(self.gravity))?;
        d.set_item("velocity_gain", three(self.velocity_gain))?;
        d.set_item("integral_gain", three(self.integral_gain))?;
        d.set_item("integral_limit", decimal(self.integral_limit))?;
        d.set_item("attitude_gain", three(self.attitude_gain))?;
        d.set_item("rate_gain", three(self.rate_gain))?;
        d.set_item("max_tilt", decimal(self.max_tilt))?;
        d.set_item("max_rate", three(self.max_rate))?;
        d.set_item(
            "min_vertical_accel_fraction",
            decimal(self.min_vertical_accel_fraction),
        )?;
        if self.randomize()? {
            d.set_item("randomize", true)?;
            d.set_item("mass_range", decimal(self.mass_range))?;
            d.set_item("inertia_range", decimal(self.inertia_range))?;
            d.set_item("motor_constants_range", decimal(self.motor_constants_range))?;
            d.set_item(
                "motor_time_constant_range",
                decimal(self.motor_time_constant_range),
            )?;
            d.set_item("drag_range", decimal(self.drag_range))?;
            d.set_item("gains_range", decimal(self.gains_range))?;
        }
        Ok(d)
    }

    /// Pickling rebuilds the parameters from their keywords (:meth:`to_dict`), so that a
    /// vehicle travels to worker processes with the env keywords that name it.
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        Ok((PyTuple::empty(py), self.to_dict(py)?))
    }

    /// Whether any randomisation width is non-zero.
    #[getter]
    fn randomize(&self) -> PyResult<bool> {
        Ok(self.to_core()?.randomization.is_enabled())
    }

    /// Largest thrust of one rotor, N.
    #[getter]
    fn max_rotor_thrust(&self) -> PyResult<f32> {
        Ok(self.to_core()?.max_rotor_thrust())
    }

    fn __repr__(&self) -> String {
        format!(
            "QuadrotorParams(mass={}, inertia={:?}, arm_length={}, thrust_coefficient={}, \
             moment_coefficient={}, max_rotor_speed={}, motor_time_constant={}, \
             drag_linear={:?}, drag_quadratic={}, randomize={})",
            self.mass,
            self.inertia,
            self.arm_length,
            self.thrust_coefficient,
            self.moment_coefficient,
            self.max_rotor_speed,
            self.motor_time_constant,
            self.drag_linear,
            self.drag_quadratic,
            self.randomize().unwrap_or(false)
        )
    }
}

/// `num_envs` quadrotors with their Lee velocity controllers, stepped together in Rust.
///
/// One ``step`` is one control step: the controller runs once, then the rigid body (rotor
/// thrust and drag torque ~ rotor speed^2, first-order motor lag, linear and quadratic drag,
/// gravity) is integrated by max(1, round(dt / physics_dt)) substeps (RK4, or semi-implicit
/// Euler), the quaternion renormalised after each. Velocity commands are in the vehicle's
/// heading frame: x forward (the body x axis projected on the ground), y left, z up, i.e. the
/// world frame rotated by the current yaw only. Yaw is held unless a yaw rate is given. All state
/// arrays are float32 copies: ``position`` (N, 3) m world, ``velocity`` (N, 3) m/s world,
/// ``quaternion`` (N, 4) (w, x, y, z) world-from-body, ``angular_velocity`` (N, 3) rad/s body,
/// ``rotor_thrust`` (N, 4) N, ``rotor_speed`` (N, 4) rad/s. Array arguments of the wrong shape or
/// with NaN/inf raise ValueError. The GIL is released while stepping.
#[pyclass(name = "QuadrotorBatch", module = "asyncnav")]
pub struct PyQuadrotorBatch {
    inner: CoreBatch,
    params: PyQuadrotorParams,
}

impl PyQuadrotorBatch {
    fn state<'py>(&self, py: Python<'py>, field: StateField) -> PyResult<Bound<'py, PyAny>> {
        let mut out = vec![0f32; self.inner.num_envs() * field.columns()];
        self.inner.write_state(field, &mut out).map_err(to_py)?;
        let arr = PyArray1::from_vec(py, out);
        Ok(arr
            .reshape([self.inner.num_envs(), field.columns()])?
            .into_any())
    }
}

/// Every integrator, by the name [`integrator_name`] gives it.
const INTEGRATORS: [Integrator; 2] = [Integrator::Rk4, Integrator::SemiImplicitEuler];

/// The Python name of an integrator: "rk4" or "semi_implicit_euler".
fn integrator_name(i: Integrator) -> &'static str {
    match i {
        Integrator::Rk4 => "rk4",
        Integrator::SemiImplicitEuler => "semi_implicit_euler",
    }
}

#[pymethods]
impl PyQuadrotorBatch {
    /// num_envs vehicles (>= 1) from ``params`` (default ``QuadrotorParams()``), physics
    /// substeps of about ``physics_dt`` s, per-env randomisation seeded by (``seed``, env index);
    /// None takes the dynamics crate's ``DEFAULT_PHYSICS_DT`` and ``DEFAULT_SEED``.
    /// ``integrator`` is ``"rk4"`` (classical RK4 per substep) or ``"semi_implicit_euler"``
    /// (symplectic Euler with an exact motor lag; first order, about 3x cheaper per substep).
    /// All start at the origin, level, yaw 0, rotors at hover speed.
    #[new]
    #[pyo3(signature = (num_envs, *, params = None, physics_dt = None, seed = None,
                        integrator = None))]
    fn new(
        num_envs: usize,
        params: Option<PyRef<'_, PyQuadrotorParams>>,
        physics_dt: Option<f32>,
        seed: Option<u64>,
        integrator: Option<&str>,
    ) -> PyResult<Self> {
        let integrator = match integrator {
            None => Integrator::default(),
            Some(name) => INTEGRATORS
                .into_iter()
                .find(|&i| integrator_name(i) == name)
                .ok_or_else(|| {
                    PyValueError::new_err(format!(
                        "integrator must be \"rk4\" or \"semi_implicit_euler\", got {name:?}"
                    ))
                })?,
        };
        let params = match params {
            Some(p) => p.clone(),
            None => PyQuadrotorParams::from_core(&CoreParams::default()),
        };
        let core = params.to_core()?;
        let physics_dt = physics_dt.unwrap_or(DEFAULT_PHYSICS_DT);
        let seed = seed.unwrap_or(DEFAULT_SEED);
        let mut inner = CoreBatch::new(num_envs, core, physics_dt, seed).map_err(to_py)?;
        inner.set_integrator(integrator);
        Ok(Self { inner, params })
    }

    /// Put every env at rest (or at the given velocities and body rates), level at ``yaws``
    /// (N,) rad, at ``positions`` (N, 3) m; clear the controllers' integral terms and hold the
    /// new yaws. ``rotor_thrusts`` (N, 4) N sets the rotors (default: each env's hover thrust).
    /// The per-env vehicles are kept.
    #[pyo3(signature = (positions, yaws, *, velocities = None, angular_velocities = None,
                        rotor_thrusts = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        yaws: &Bound<'_, PyAny>,
        velocities: Option<&Bound<'_, PyAny>>,
        angular_velocities: Option<&Bound<'_, PyAny>>,
        rotor_thrusts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let n = self.inner.num_envs();
        let p = as_f32_shaped(positions, "positions", &[n, 3])?;
        let y = as_f32_shaped(yaws, "yaws", &[n])?;
        let v = velocities
            .map(|a| as_f32_shaped(a, "velocities", &[n, 3]))
            .transpose()?;
        let w = angular_velocities
            .map(|a| as_f32_shaped(a, "angular_velocities", &[n, 3]))
            .transpose()?;
        let t = rotor_thrusts
            .map(|a| as_f32_shaped(a, "rotor_thrusts", &[n, 4]))
            .transpose()?;
        let init = ResetState {
            positions: slice(&p)?,
            yaws: slice(&y)?,
            velocities: v.as_ref().map(slice).transpose()?,
            angular_velocities: w.as_ref().map(slice).transpose()?,
            rotor_thrusts: t.as_ref().map(slice).transpose()?,
        };
        let inner = &mut self.inner;
        py.detach(|| inner.reset(&init)).map_err(to_py)
    }

    /// One control step of ``dt`` s (None: ``DEFAULT_CONTROL_DT``): track ``velocity_cmd`` (N, 3) m/s in each vehicle's heading
    /// frame, holding yaw, or turning it at ``yaw_rate`` (N,) rad/s (about world z) when given.
    #[pyo3(signature = (velocity_cmd, dt = None, *, yaw_rate = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        velocity_cmd: &Bound<'_, PyAny>,
        dt: Option<f32>,
        yaw_rate: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let n = self.inner.num_envs();
        let cmd = as_f32_shaped(velocity_cmd, "velocity_cmd", &[n, 3])?;
        let yaw = yaw_rate
            .map(|a| as_f32_shaped(a, "yaw_rate", &[n]))
            .transpose()?;
        let cmd = slice(&cmd)?;
        let yaw = yaw.as_ref().map(slice).transpose()?;
        let inner = &mut self.inner;
        let dt = dt.unwrap_or(DEFAULT_CONTROL_DT);
        py.detach(|| inner.step(cmd, yaw, dt)).map_err(to_py)
    }

    /// One open-loop step of ``dt`` s (None: ``DEFAULT_CONTROL_DT``): rotor speed commands whose nominal thrusts are
    /// ``thrusts`` (N, 4) N (clamped to [0, max_rotor_thrust]); the rotors follow with their lag.
    #[pyo3(signature = (thrusts, dt = None))]
    fn step_rotors(
        &mut self,
        py: Python<'_>,
        thrusts: &Bound<'_, PyAny>,
        dt: Option<f32>,
    ) -> PyResult<()> {
        let dt = dt.unwrap_or(DEFAULT_CONTROL_DT);
        let n = self.inner.num_envs();
        let t = as_f32_shaped(thrusts, "thrusts", &[n, 4])?;
        let t = slice(&t)?;
        let inner = &mut self.inner;
        py.detach(|| inner.step_rotors(t, dt)).map_err(to_py)
    }

    /// Physics substeps one control step of ``dt`` s (None: ``DEFAULT_CONTROL_DT``) takes.
    #[pyo3(signature = (dt = None))]
    fn substeps(&self, dt: Option<f32>) -> usize {
        self.inner.substeps(dt.unwrap_or(DEFAULT_CONTROL_DT))
    }

    /// The per-env (possibly randomised) vehicles and gains: a dict of float32 arrays, (N,) for
    /// scalars (mass, thrust_coefficient, moment_coefficient, motor_time_constant,
    /// drag_quadratic) and (N, 3) for the rest (inertia, drag_linear, velocity_gain,
    /// integral_gain, attitude_gain, rate_gain).
    fn sampled_params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        let n = self.inner.num_envs();
        for p in SampledParam::ALL {
            let mut buf = vec![0f32; n * p.columns()];
            self.inner.write_sampled(p, &mut buf).map_err(to_py)?;
            let arr = PyArray1::from_vec(py, buf);
            if p.columns() == 1 {
                out.set_item(p.name(), arr)?;
            } else {
                out.set_item(p.name(), arr.reshape([n, p.columns()])?)?;
            }
        }
        Ok(out)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }
    #[getter]
    fn physics_dt(&self) -> f32 {
        self.inner.physics_dt()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed()
    }
    /// ``"rk4"`` or ``"semi_implicit_euler"``.
    #[getter]
    fn integrator(&self) -> &'static str {
        integrator_name(self.inner.integrator())
    }
    /// A copy of the parameters the batch was built from.
    #[getter]
    fn params(&self) -> PyQuadrotorParams {
        self.params.clone()
    }
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state(py, StateField::Position)
    }
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state(py, StateField::Velocity)
    }
    #[getter]
    fn quaternion<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state(py, StateField::Quaternion)
    }
    #[getter]
    fn angular_velocity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state(py, StateField::AngularVelocity)
    }
    #[getter]
    fn rotor_thrust<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state(py, StateField::RotorThrust)
    }
    #[getter]
    fn rotor_speed<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state(py, StateField::RotorSpeed)
    }

    fn __repr__(&self) -> String {
        format!(
            "QuadrotorBatch(num_envs={}, physics_dt={}, seed={}, integrator={:?})",
            self.inner.num_envs(),
            self.inner.physics_dt(),
            self.inner.seed(),
            self.integrator()
        )
    }
}

/// Add `QuadrotorParams` and `QuadrotorBatch` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyQuadrotorParams>()?;
    m.add_class::<PyQuadrotorBatch>()?;
    Ok(())
}
