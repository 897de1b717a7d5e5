//! Python bindings for `tvset-core` (the `tvset._tvset` extension module).
//!
//! A thin layer: each wrapper extracts and checks its arguments ([`arrays`]), calls the core
//! with the GIL released for array work, and converts the result; core errors become the
//! Python exceptions of `tvset._errors` ([`errors`]). Nothing here panics on any input.

mod arrays;
mod control;
mod errors;
mod geometry;
mod onboard;
mod recycle;
mod sim;
mod stack;
mod trajectory;

use pyo3::prelude::*;

/// The compiled core of the :mod:`tvset` package; import from :mod:`tvset` instead.
#[pymodule]
fn _tvset(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // Import the exception classes now, so that raising one later can never fail.
    m.py().import(errors::ERRORS_MODULE)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<geometry::Ellipse>()?;
    m.add_class::<geometry::LimitCycle>()?;
    m.add_class::<trajectory::Quintic>()?;
    m.add_class::<control::FormationController>()?;
    m.add_class::<onboard::Onboard>()?;
    sim::register(m)?;
    m.add_function(wrap_pyfunction!(instruction_set, m)?)?;
    m.add_function(wrap_pyfunction!(recycle::recycled_buffers, m)?)?;
    Ok(())
}

/// The instruction set of the simulator's vector loop in this process: ``"avx512"``,
/// ``"avx2"`` or ``"baseline"`` (the portable path).
///
/// The widest the processor runs, chosen once at the first use; the environment variable
/// ``TVSET_SIMD`` (set before the first simulation) narrows the choice. Results are the same
/// bit for bit on every instruction set; only the speed differs.
///
/// Returns
/// -------
/// str
///
/// Examples
/// --------
/// >>> import tvset
/// >>> tvset.instruction_set() in ("avx512", "avx2", "baseline")
/// True
#[pyfunction]
fn instruction_set() -> &'static str {
    tvset_core::lanes::isa().as_str()
}
