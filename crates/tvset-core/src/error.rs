//! The one error type of `tvset-core`.

use std::fmt;

/// Which vehicle an error or event is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleId {
    /// The (virtual) formation leader.
    Leader,
    /// Follower number `i` (0-based, in the order of the scenario's `followers`).
    Follower(usize),
}

impl fmt::Display for VehicleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VehicleId::Leader => write!(f, "leader"),
            VehicleId::Follower(i) => write!(f, "follower {i}"),
        }
    }
}

/// Every failure `tvset-core` reports. Each variant names the offending field and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is outside its domain (e.g. `a <= 0`, `gamma` outside `(0, 1]`).
    #[error("invalid parameter `{name}` = {value}: {expected}")]
    InvalidParameter {
        /// Name (or field path) of the parameter.
        name: String,
        /// The offending value, formatted.
        value: String,
        /// What was expected instead.
        expected: String,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("non-finite value in `{name}`: {value}")]
    NonFinite {
        /// Name (or field path) of the quantity.
        name: String,
        /// The offending value.
        value: f64,
    },
    /// Two avoidance ellipses intersect; the supervisor cannot keep its guarantees.
    #[error("avoidance ellipses of obstacles {first} and {second} overlap; separate them or merge them into one enclosing ellipse")]
    OverlappingObstacles {
        /// Index of the first obstacle.
        first: usize,
        /// Index of the second obstacle.
        second: usize,
    },
    /// A vehicle's initial position lies inside (or on) an avoidance ellipse.
    #[error("{vehicle} starts inside the avoidance ellipse of obstacle {obstacle} (level l = {})", num(*level))]
    StartsInsideObstacle {
        /// The vehicle.
        vehicle: VehicleId,
        /// The obstacle's index.
        obstacle: usize,
        /// The level function at the start position (negative: inside).
        level: f64,
    },
    /// The simulation produced a non-finite or exploding state.
    #[error("simulation diverged at t = {}: {vehicle} has {quantity} = {value:e}", num(*t))]
    Diverged {
        /// Simulation time of the step that failed.
        t: f64,
        /// The vehicle whose state diverged.
        vehicle: VehicleId,
        /// Which quantity (e.g. `state`, `control`).
        quantity: String,
        /// The offending value.
        value: f64,
    },
    /// A scenario file could not be parsed or validated.
    #[error("scenario error at `{path}`: {message}")]
    Scenario {
        /// Path of the field (`followers[1].offset`), or `<root>`/`line L column C`.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Input/output failure (reading or writing a file).
    #[error("i/o error on `{path}`: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
}

/// `Result` with [`enum@Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Shorthand for [`Error::InvalidParameter`]. A value that prints as a long decimal number
    /// (an `f64` of 1e300 spells out 301 digits) is shown as [`num`] shows it (`1e300`).
    pub fn invalid(name: impl Into<String>, value: impl fmt::Display, expected: impl Into<String>) -> Self {
        let mut value = value.to_string();
        if value.len() > 24 {
            if let Ok(v) = value.parse::<f64>() {
                value = num(v);
            }
        }
        Error::InvalidParameter { name: name.into(), value, expected: expected.into() }
    }
}

/// Checks that `value` is finite; the error names `name`.
pub fn finite(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::NonFinite { name: name.to_string(), value })
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn positive(name: &str, value: f64) -> Result<f64> {
    finite(name, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(name, num(value), "a finite number > 0"))
    }
}

/// A number as error messages show it: plain (`-0.5`, `80`) for moderate magnitudes, in
/// scientific notation (`1e300`, `-2.5e-12`) for very large or very small ones, so a message
/// never spells out hundreds of digits.
pub fn num(value: f64) -> String {
    let a = value.abs();
    if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}

/// Checks every component of a slice for finiteness; the error names `name[i]`.
pub fn finite_all(name: &str, values: &[f64]) -> Result<()> {
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::NonFinite { name: format!("{name}[{i}]"), value: v });
        }
    }
    Ok(())
}
