//! Binding of the safety filter: `asyncnav._core.ShieldKernel`, used by
//! `asyncnav.safety.SafetyShield` (which validates shapes and names them in its errors).

use asyncnav_shield::{ACTION_DIM, STATE_DIM, ShieldParams, filter_batch};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::convert::as_f32_shaped;

/// (safe actions (N, 3), overridden (N,)) of a filter call.
type Filtered<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<bool>>);

fn to_py(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The safety filter with fixed, validated parameters (m, s, rad).
#[pyclass(name = "ShieldKernel", module = "asyncnav._core", frozen)]
pub struct PyShieldKernel {
    params: ShieldParams,
}

#[pymethods]
impl PyShieldKernel {
    #[new]
    #[pyo3(signature = (*, radius, horizon, dt, delay, tau, a_max, n_dirs, speed_fractions,
        half_width, theta_min, dtheta, r_max, v_max))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        radius: f64,
        horizon: f64,
        dt: f64,
        delay: f64,
        tau: f64,
        a_max: f64,
        n_dirs: usize,
        speed_fractions: Vec<f64>,
        half_width: Option<f64>,
        theta_min: f64,
        dtheta: f64,
        r_max: f64,
        v_max: [f64; 3],
    ) -> PyResult<Self> {
        let params = ShieldParams {
            radius,
            horizon,
            dt,
            delay,
            tau,
            a_max,
            n_dirs,
            speed_fractions,
            half_width,
            theta_min,
            dtheta,
            r_max,
            v_max,
        };
        params.validate().map_err(to_py)?;
        Ok(Self { params })
    }

    /// (safe actions float32 (N, 3), overridden bool (N,)) for actions (N, 3), images
    /// (N, 1, n_phi, n_theta) ranges in m, states (N, STATE_DIM) and aois (N,) s.
    fn filter<'py>(
        &self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        images: &Bound<'py, PyAny>,
        states: &Bound<'py, PyAny>,
        aois: &Bound<'py, PyAny>,
    ) -> PyResult<Filtered<'py>> {
        let image_shape: Vec<usize> = images.getattr("shape")?.extract()?;
        let [n, 1, n_phi, n_theta] = image_shape[..] else {
            return Err(PyValueError::new_err(format!(
                "images must be (N, 1, n_phi, n_theta), got {image_shape:?}"
            )));
        };
        let images = as_f32_shaped(images, "images", &image_shape)?;
        let actions = as_f32_shaped(actions, "actions", &[n, ACTION_DIM])?;
        let states = as_f32_shaped(states, "states", &[n, STATE_DIM])?;
        let aois = as_f32_shaped(aois, "aois", &[n])?;
        let (a, i, s, t) = (
            actions.as_slice()?,
            images.as_slice()?,
            states.as_slice()?,
            aois.as_slice()?,
        );
        let mut out = vec![0.0f32; n * ACTION_DIM];
        let mut overridden = vec![false; n];
        py.detach(|| {
            filter_batch(
                &self.params,
                a,
                i,
                (n_phi, n_theta),
                s,
                t,
                &mut out,
                &mut overridden,
            )
        })
        .map_err(to_py)?;
        let out = Array2::from_shape_vec((n, ACTION_DIM), out).map_err(to_py)?;
        Ok((
            out.into_pyarray(py),
            Array1::from_vec(overridden).into_pyarray(py),
        ))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyShieldKernel>()?;
    Ok(())
}
