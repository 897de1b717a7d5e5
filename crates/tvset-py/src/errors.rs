//! Errors crossing into Python.
//!
//! The exception hierarchy is defined in plain Python (`tvset/_errors.py`), where multiple
//! inheritance is natural (`InvalidParameterError` is both a `TvsetError` and a `ValueError`);
//! this module imports those classes with [`pyo3::import_exception!`] and maps every
//! [`tvset_core::Error`] variant onto one of them through the newtype [`PyTvsetError`].
//!
//! | core variant                                                 | Python exception        |
//! |--------------------------------------------------------------|-------------------------|
//! | `InvalidParameter`, `NonFinite`                              | `InvalidParameterError` |
//! | `Scenario`, `OverlappingObstacles`, `StartsInsideObstacle`   | `ScenarioError`         |
//! | `Diverged`                                                   | `SimulationError`       |
//! | `Io`                                                         | `TvsetIOError`          |
//! | anything added later                                         | `TvsetError`            |

use pyo3::prelude::*;

pyo3::import_exception!(tvset._errors, TvsetError);
pyo3::import_exception!(tvset._errors, InvalidParameterError);
pyo3::import_exception!(tvset._errors, ScenarioError);
pyo3::import_exception!(tvset._errors, SimulationError);
pyo3::import_exception!(tvset._errors, TvsetIOError);

/// The Python module holding the exception classes; imported when `_tvset` initialises so
/// that raising can never fail to find them.
pub const ERRORS_MODULE: &str = "tvset._errors";

/// A [`tvset_core::Error`] on its way to Python.
#[derive(Debug, Clone, PartialEq)]
pub struct PyTvsetError(pub tvset_core::Error);

impl From<tvset_core::Error> for PyTvsetError {
    fn from(e: tvset_core::Error) -> Self {
        PyTvsetError(e)
    }
}

impl From<PyTvsetError> for PyErr {
    fn from(e: PyTvsetError) -> PyErr {
        use tvset_core::Error as E;
        let msg = e.0.to_string();
        match e.0 {
            E::InvalidParameter { .. } | E::NonFinite { .. } => InvalidParameterError::new_err(msg),
            E::Scenario { .. } | E::OverlappingObstacles { .. } | E::StartsInsideObstacle { .. } => {
                ScenarioError::new_err(msg)
            }
            E::Diverged { .. } => SimulationError::new_err(msg),
            E::Io { .. } => TvsetIOError::new_err(msg),
            _ => TvsetError::new_err(msg),
        }
    }
}

/// Converts a core result for a `#[pymethods]` return.
pub fn core<T>(r: tvset_core::Result<T>) -> PyResult<T> {
    r.map_err(|e| PyTvsetError(e).into())
}
