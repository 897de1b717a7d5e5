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
        let msg = message(&e.0);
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

/// The message of a core error as Python shows it: on one line ([`one_line`]) with long
/// numbers shortened ([`shorten_numbers`]).
pub fn message(e: &tvset_core::Error) -> String {
    one_line(&shorten_numbers(&e.to_string()))
}

/// `msg` with every run of more than 24 digits that reads as a float rewritten in Rust's
/// shortest round-trip form: the core formats values with `Display`, which writes `1e300` as
/// 301 digits and `1e-320` as 322 characters.
pub fn shorten_numbers(msg: &str) -> String {
    let is_num = |c: char| c.is_ascii_digit() || c == '.';
    let mut out = String::with_capacity(msg.len());
    let mut rest = msg;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        out.push_str(&rest[..start]);
        let tail = &rest[start..];
        let len = tail.find(|c: char| !is_num(c)).unwrap_or(tail.len());
        let token = &tail[..len];
        match token.parse::<f64>() {
            Ok(v) if len > 24 => out.push_str(&format!("{v:?}")),
            _ => out.push_str(token),
        }
        rest = &tail[len..];
    }
    out.push_str(rest);
    out
}

/// `msg` on one line: the source excerpt of a TOML parse error (the `  |`, `1 | ...` and
/// caret lines, which repeat a whole, possibly huge, input line) is dropped and the remaining
/// lines are joined with `: `.
pub fn one_line(msg: &str) -> String {
    let is_excerpt = |line: &str| {
        let t = line.trim_start();
        t.starts_with('|')
            || t.split_once(" |").is_some_and(|(n, _)| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()))
    };
    let parts: Vec<&str> = msg.lines().filter(|l| !is_excerpt(l)).map(str::trim).filter(|l| !l.is_empty()).collect();
    parts.join(": ")
}

/// Converts a core result for a `#[pymethods]` return.
pub fn core<T>(r: tvset_core::Result<T>) -> PyResult<T> {
    r.map_err(|e| PyTvsetError(e).into())
}

#[cfg(test)]
mod tests {
    use super::shorten_numbers;

    #[test]
    fn long_numbers_are_shortened_and_others_kept() {
        let huge = format!("`a` = {}: x", 1e300);
        assert_eq!(shorten_numbers(&huge), "`a` = 1e300: x");
        let tiny = format!("`a` = -{}: x", 1e-320);
        assert_eq!(shorten_numbers(&tiny), "`a` = -1e-320: x");
        assert_eq!(shorten_numbers("line 1 column 310, 0.25 and 12"), "line 1 column 310, 0.25 and 12");
    }

    #[test]
    fn toml_excerpts_are_dropped() {
        let msg = "scenario error at `<root>`: TOML parse error at line 1, column 8\n  |\n1 | a = [1,\n  |        ^\nunclosed array, expected `]`";
        assert_eq!(
            super::one_line(msg),
            "scenario error at `<root>`: TOML parse error at line 1, column 8: unclosed array, expected `]`"
        );
        assert_eq!(super::one_line("plain"), "plain");
    }
}
