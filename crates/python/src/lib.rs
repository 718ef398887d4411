//! Python bindings: the module `asyncnav._core`. Converts, validates and calls one core function.
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod lidar;
mod world;

/// set_num_threads(n): size of the worker pool every batched kernel runs on (n >= 1).
#[pyfunction]
fn set_num_threads(n: usize) -> PyResult<()> {
    asyncnav_core::set_num_threads(n).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// get_num_threads() -> int: size of the worker pool.
#[pyfunction]
fn get_num_threads() -> usize {
    asyncnav_core::num_threads()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    world::register(m)?;
    lidar::register(m)?;
    Ok(())
}
