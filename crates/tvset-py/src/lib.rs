//! Python bindings for `tvset-core` (the `tvset._tvset` extension module).
use pyo3::prelude::*;

/// The compiled core of the `tvset` Python package.
#[pymodule]
fn _tvset(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
