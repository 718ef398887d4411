//! Python bindings: the module `asyncnav._core`.
//!
//! This crate only converts: it extracts and validates arguments under the GIL, calls one core
//! function with the GIL released, and maps the core's error to a Python exception.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod convert;
mod dynamics;
mod lidar;
mod mapping;
mod pillar;
mod shield;
mod sim;
mod world;

/// Set the number of worker threads every batched kernel uses (default: all cores, or the
/// ASYNCNAV_NUM_THREADS environment variable).
#[pyfunction]
fn set_num_threads(n: usize) -> PyResult<()> {
    asyncnav_core::set_num_threads(n).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Number of worker threads batched kernels run on.
#[pyfunction]
fn get_num_threads() -> usize {
    asyncnav_core::num_threads()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_ENVS", asyncnav_core::MAX_ENVS)?;
    m.add("SOURCE_DIGEST", env!("ASYNCNAV_SOURCE_DIGEST"))?;
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    pillar::register(m)?;
    dynamics::register(m)?;
    world::register(m)?;
    lidar::register(m)?;
    sim::register(m)?;
    shield::register(m)?;
    mapping::register(m)?;
    Ok(())
}
