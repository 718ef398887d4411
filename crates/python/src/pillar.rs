//! Bindings of the pillar kernel: `PillarGrid`, `pillarize`, `RayPillarizer`.

use asyncnav_pillar::{CloudView, PillarError, PillarGrid as CoreGrid, RayPillarizer as CoreRays};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert::{as_f32_rows, as_f32_vector};

/// Every pillar error is a bad argument.
fn to_py(e: PillarError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

const POINTS_SHAPE: &str = "(N, C) with C >= 3 (x, y, z first)";

/// Spherical pillar grid of the pseudo-image (paper Eq. 1-2); angles in radians, ranges in m.
///
/// Rows index the polar angle phi (from +Z) ascending from `phi_min`, columns the azimuth
/// theta = atan2(y, x) ascending from `theta_min`; n = floor((max - min) / step + 1e-9) bins per
/// axis, so the default grid is (13, 60). The default polar range 35..100 deg covers the Livox
/// Mid-360's zenith 38..97 deg (elevation -7..+52 deg).
#[pyclass(name = "PillarGrid", module = "asyncnav", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyPillarGrid {
    pub grid: CoreGrid,
}

#[pymethods]
impl PyPillarGrid {
    /// Every bound left out (or None) is the default grid's (`PillarGrid()`, the paper's).
    #[new]
    #[pyo3(signature = (
        *, theta_min = None, theta_max = None, dtheta = None, phi_min = None, phi_max = None,
        dphi = None, r_min = None, r_max = None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        theta_min: Option<f64>,
        theta_max: Option<f64>,
        dtheta: Option<f64>,
        phi_min: Option<f64>,
        phi_max: Option<f64>,
        dphi: Option<f64>,
        r_min: Option<f64>,
        r_max: Option<f64>,
    ) -> PyResult<Self> {
        let d = CoreGrid::default();
        CoreGrid::new(
            theta_min.unwrap_or(d.theta_min),
            theta_max.unwrap_or(d.theta_max),
            dtheta.unwrap_or(d.dtheta),
            phi_min.unwrap_or(d.phi_min),
            phi_max.unwrap_or(d.phi_max),
            dphi.unwrap_or(d.dphi),
            r_min.unwrap_or(d.r_min),
            r_max.unwrap_or(d.r_max),
        )
        .map(|grid| Self { grid })
        .map_err(to_py)
    }

    #[getter]
    fn theta_min(&self) -> f64 {
        self.grid.theta_min
    }
    #[getter]
    fn theta_max(&self) -> f64 {
        self.grid.theta_max
    }
    #[getter]
    fn dtheta(&self) -> f64 {
        self.grid.dtheta
    }
    #[getter]
    fn phi_min(&self) -> f64 {
        self.grid.phi_min
    }
    #[getter]
    fn phi_max(&self) -> f64 {
        self.grid.phi_max
    }
    #[getter]
    fn dphi(&self) -> f64 {
        self.grid.dphi
    }
    #[getter]
    fn r_min(&self) -> f64 {
        self.grid.r_min
    }
    #[getter]
    fn r_max(&self) -> f64 {
        self.grid.r_max
    }
    /// Number of polar bins (rows).
    #[getter]
    fn n_phi(&self) -> usize {
        self.grid.n_phi()
    }
    /// Number of azimuth bins (columns).
    #[getter]
    fn n_theta(&self) -> usize {
        self.grid.n_theta()
    }
    /// Image shape (n_phi, n_theta).
    #[getter]
    fn shape(&self) -> (usize, usize) {
        self.grid.shape()
    }

    /// Pseudo-image of one cloud.
    ///
    /// points: (N, C) array-like, C >= 3, columns x, y, z in the body frame (m); further columns
    /// are ignored. Returns float32 (n_phi, n_theta): the smallest range r = |p| of the points
    /// in each bin, capped at r_max; r_max where the bin is empty. Points with a non-finite
    /// coordinate, r < r_min, or outside the grid are ignored. The GIL is released meanwhile.
    fn pillarize<'py>(&self, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        pillarize_with(&self.grid, points)
    }

    /// Pseudo-images of B clouds, computed in parallel on the asyncnav worker pool.
    ///
    /// clouds: a sequence of B array-likes (N_b, C) (N_b may differ), or one (B, N, C) array.
    /// Returns float32 (B, n_phi, n_theta).
    fn pillarize_batch<'py>(
        &self,
        clouds: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let py = clouds.py();
        let mut arrays = Vec::new();
        for (b, cloud) in clouds.try_iter()?.enumerate() {
            let what = format!("clouds[{b}]");
            arrays.push(as_f32_rows(&cloud?, &what, POINTS_SHAPE, |c| c >= 3)?);
        }
        let views = arrays
            .iter()
            .map(|a| CloudView::new(a.as_slice()?, a.shape()[1]).map_err(to_py))
            .collect::<PyResult<Vec<_>>>()?;
        let (rows, cols) = self.grid.shape();
        let mut out = vec![0f32; views.len() * rows * cols];
        py.detach(|| self.grid.pillarize_batch_into(&views, &mut out))
            .map_err(to_py)?;
        let out = Array3::from_shape_vec((views.len(), rows, cols), out)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(out.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        let g = &self.grid;
        format!(
            "PillarGrid(theta_min={}, theta_max={}, dtheta={}, phi_min={}, phi_max={}, dphi={}, \
             r_min={}, r_max={}) with shape {:?}",
            g.theta_min,
            g.theta_max,
            g.dtheta,
            g.phi_min,
            g.phi_max,
            g.dphi,
            g.r_min,
            g.r_max,
            g.shape()
        )
    }

    /// Pickle support: the keyword arguments that rebuild this grid.
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        let g = &self.grid;
        let kwargs = PyDict::new(py);
        for (k, v) in [
            ("theta_min", g.theta_min),
            ("theta_max", g.theta_max),
            ("dtheta", g.dtheta),
            ("phi_min", g.phi_min),
            ("phi_max", g.phi_max),
            ("dphi", g.dphi),
            ("r_min", g.r_min),
            ("r_max", g.r_max),
        ] {
            kwargs.set_item(k, v)?;
        }
        Ok((PyTuple::empty(py), kwargs))
    }
}

fn pillarize_with<'py>(
    grid: &CoreGrid,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let py = points.py();
    let arr = as_f32_rows(points, "points", POINTS_SHAPE, |c| c >= 3)?;
    let cloud = CloudView::new(arr.as_slice()?, arr.shape()[1]).map_err(to_py)?;
    let image = py.detach(|| grid.pillarize(cloud));
    let image = Array2::from_shape_vec(grid.shape(), image)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(image.into_pyarray(py))
}

/// Pseudo-image of one cloud on `grid` (default: `PillarGrid()`, the paper's 13 x 60 grid).
///
/// points: (N, C) array-like, C >= 3, x, y, z in the body frame (m). Returns float32
/// (n_phi, n_theta); see `PillarGrid.pillarize`.
#[pyfunction]
#[pyo3(signature = (points, grid = None))]
fn pillarize<'py>(
    points: &Bound<'py, PyAny>,
    grid: Option<PyRef<'py, PyPillarGrid>>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    match grid {
        Some(g) => pillarize_with(&g.grid, points),
        None => pillarize_with(&CoreGrid::default(), points),
    }
}

/// A pillarizer bound to fixed ray directions (a LiDAR pattern): bins are computed once, and a
/// frame of ranges along those rays becomes the image without any angle computation.
///
/// directions: (R, 3) array-like of non-zero ray directions in the sensor frame (any length).
#[pyclass(name = "RayPillarizer", module = "asyncnav", frozen)]
pub struct PyRayPillarizer {
    inner: CoreRays,
}

#[pymethods]
impl PyRayPillarizer {
    #[new]
    #[pyo3(signature = (directions, grid = None))]
    fn new(directions: &Bound<'_, PyAny>, grid: Option<PyRef<'_, PyPillarGrid>>) -> PyResult<Self> {
        let grid = grid.map(|g| g.grid).unwrap_or_default();
        let arr = as_f32_rows(directions, "directions", "(R, 3)", |c| c == 3)?;
        let dirs: Vec<[f32; 3]> = arr
            .as_slice()?
            .chunks_exact(3)
            .map(|d| [d[0], d[1], d[2]])
            .collect();
        CoreRays::new(grid, &dirs)
            .map(|inner| Self { inner })
            .map_err(to_py)
    }

    /// The grid this pillarizer fills.
    #[getter]
    fn grid(&self) -> PyPillarGrid {
        PyPillarGrid {
            grid: *self.inner.grid(),
        }
    }

    /// Number of ray directions R.
    #[getter]
    fn num_rays(&self) -> usize {
        self.inner.num_rays()
    }

    /// int64 indices of the rays whose direction lies in the grid, ascending.
    #[getter]
    fn rays_in_view<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        Array1::from_iter(self.inner.rays_in_view().map(|k| k as i64)).into_pyarray(py)
    }

    /// Image (n_phi, n_theta) float32 of `ranges` (R,) in metres along each ray; inf or NaN for
    /// no return; ranges below r_min are ignored, pixels are capped at r_max.
    fn image<'py>(&self, ranges: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let py = ranges.py();
        let r = as_f32_vector(ranges, "ranges")?;
        let r = r.as_slice()?;
        let mut out = vec![0f32; self.inner.grid().len()];
        py.detach(|| self.inner.image_into(r, &mut out))
            .map_err(to_py)?;
        let out = Array2::from_shape_vec(self.inner.grid().shape(), out)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(out.into_pyarray(py))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPillarGrid>()?;
    m.add_class::<PyRayPillarizer>()?;
    m.add_function(wrap_pyfunction!(pillarize, m)?)?;
    Ok(())
}
