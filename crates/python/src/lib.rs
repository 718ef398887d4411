//! Python bindings: the module `asyncnav._core`. Converts, validates and calls one core function.
use pyo3::prelude::*;

mod dynamics;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    dynamics::register(m)?;
    Ok(())
}
