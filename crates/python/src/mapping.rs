//! Bindings of the planners' grid kernels: `asyncnav._core.fuse_frame` and
//! `asyncnav._core.grid_cost_to_go` (used by `asyncnav.pilots.mapping` and `.planner`), and
//! `asyncnav._core.smooth_path` (used by `asyncnav.pilots.trajectory`).

use asyncnav_mapping::{
    ClearanceField, FuseParams, Grid2, cost_to_go, fuse_frame as fuse, smooth_path as smooth,
};
use numpy::{
    IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::convert::shape_str;

fn to_py(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Fuse one frame into a log-odds grid, in place.
///
/// log_odds: (H, W) float64, C-contiguous, row i, column j centred at origin + cell (j, i);
/// ends: (K, 3) float64 world end points of the frame's pixels seen from position (3,);
/// returns, level: (K,) bool, the pixels that saw something and the rays that clear cells.
#[pyfunction]
#[pyo3(signature = (log_odds, ends, returns, level, position, *, origin, cell, ground_cut,
    hit_depth, carve_dz, carve_margin, hit, miss, bounds))]
#[allow(clippy::too_many_arguments)]
fn fuse_frame(
    py: Python<'_>,
    mut log_odds: PyReadwriteArray2<'_, f64>,
    ends: PyReadonlyArray2<'_, f64>,
    returns: PyReadonlyArray1<'_, bool>,
    level: PyReadonlyArray1<'_, bool>,
    position: [f64; 3],
    origin: [f64; 2],
    cell: f64,
    ground_cut: f64,
    hit_depth: f64,
    carve_dz: f64,
    carve_margin: f64,
    hit: f64,
    miss: f64,
    bounds: (f64, f64),
) -> PyResult<()> {
    let (height, width) = (log_odds.shape()[0], log_odds.shape()[1]);
    let grid = Grid2::new(origin, cell, height, width).map_err(to_py)?;
    if ends.shape()[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "ends must be (K, 3), got {}",
            shape_str(ends.shape())
        )));
    }
    let ends = ends
        .as_slice()
        .map_err(|_| PyValueError::new_err("ends must be C-contiguous"))?;
    let ends: &[[f64; 3]] = bytemuck::cast_slice(ends);
    let returns = returns
        .as_slice()
        .map_err(|_| PyValueError::new_err("returns must be contiguous"))?;
    let level = level
        .as_slice()
        .map_err(|_| PyValueError::new_err("level must be contiguous"))?;
    let grid_cells = log_odds
        .as_slice_mut()
        .map_err(|_| PyValueError::new_err("log_odds must be a C-contiguous float64 array"))?;
    let params = FuseParams {
        ground_cut,
        hit_depth,
        carve_dz,
        carve_margin,
        hit,
        miss,
        bounds,
    };
    py.detach(|| fuse(grid_cells, &grid, position, ends, returns, level, &params))
        .map_err(to_py)
}

/// The next cell (H * W,) int64 towards the goal's flat index `goal` of every cell of a cost
/// grid (H, W) float64 (per metre, >= 0) of square cells of `cell` m; -9999 at the goal and
/// where it cannot be reached.
#[pyfunction]
fn grid_cost_to_go<'py>(
    py: Python<'py>,
    cost: PyReadonlyArray2<'py, f64>,
    cell: f64,
    goal: usize,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let (height, width) = (cost.shape()[0], cost.shape()[1]);
    let values = cost
        .as_slice()
        .map_err(|_| PyValueError::new_err("cost must be a C-contiguous float64 array"))?;
    let next = py
        .detach(|| cost_to_go(values, height, width, cell, goal))
        .map_err(to_py)?;
    Ok(next.into_pyarray(py))
}

/// Most smoothing passes one call takes: the planner runs 500; many more would hold the GIL for
/// minutes.
const MAX_SMOOTHING_ITERATIONS: usize = 100_000;

/// The elastic band of the kinodynamic planner: the path (P, 2) float64 world m, its ends
/// fixed, smoothed for `iterations` inside the clearance grid (H, W) float64 m (cell (0, 0)
/// centred on `origin` (x, y), square cells of `cell` m): each inner point pulled `smoothing`
/// of the way to its neighbours' mean wherever that keeps it `floor` m from every prism or no
/// closer than it was, then pushed up the clearance gradient by its shortfall below
/// `clearance` where that takes it farther. Returns the smoothed path (P, 2).
#[pyfunction]
#[pyo3(signature = (points, grid, origin, cell, *, clearance, floor, iterations, smoothing))]
#[allow(clippy::too_many_arguments)]
fn smooth_path<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    grid: PyReadonlyArray2<'py, f64>,
    origin: (f64, f64),
    cell: f64,
    clearance: f64,
    floor: f64,
    iterations: usize,
    smoothing: f64,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    if points.shape()[1] != 2 {
        return Err(PyValueError::new_err(format!(
            "points must be (P, 2), got {}",
            shape_str(points.shape())
        )));
    }
    if iterations > MAX_SMOOTHING_ITERATIONS {
        return Err(PyValueError::new_err(format!(
            "iterations must be <= {MAX_SMOOTHING_ITERATIONS}, got {iterations}"
        )));
    }
    let (height, width) = (grid.shape()[0], grid.shape()[1]);
    let values = grid
        .as_slice()
        .map_err(|_| PyValueError::new_err("grid must be a C-contiguous float64 array"))?;
    let mut path: Vec<[f64; 2]> = points
        .as_array()
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1]])
        .collect();
    py.detach(|| {
        let field = ClearanceField::new(values, height, width, [origin.0, origin.1], cell)?;
        smooth(&mut path, &field, clearance, floor, iterations, smoothing)
    })
    .map_err(to_py)?;
    let flat: Vec<f64> = path.into_iter().flatten().collect();
    let n = flat.len() / 2;
    Ok(numpy::ndarray::Array2::from_shape_vec((n, 2), flat)
        .map_err(to_py)?
        .into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(fuse_frame, m)?)?;
    m.add_function(wrap_pyfunction!(grid_cost_to_go, m)?)?;
    m.add_function(wrap_pyfunction!(smooth_path, m)?)?;
    Ok(())
}
