//! Planar kinematics: position, velocity and acceleration at one instant.

use nalgebra::Vector2;

use crate::error::{finite, Result};

/// Position, velocity and acceleration of a planar point: one end of a transition.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    /// Position.
    pub pos: Vector2<f64>,
    /// Velocity.
    pub vel: Vector2<f64>,
    /// Acceleration.
    pub acc: Vector2<f64>,
}

impl Kinematics {
    /// Bundles position, velocity and acceleration.
    pub fn new(pos: Vector2<f64>, vel: Vector2<f64>, acc: Vector2<f64>) -> Self {
        Kinematics { pos, vel, acc }
    }

    /// Whether all six numbers are finite.
    pub fn is_finite(&self) -> bool {
        self.pos.iter().chain(self.vel.iter()).chain(self.acc.iter()).all(|v| v.is_finite())
    }

    /// Checks finiteness; the error names `which.pos[k]` etc.
    pub fn check(&self, which: &str) -> Result<()> {
        // Fast path without formatting (and so without allocating) the field names.
        if self.is_finite() {
            return Ok(());
        }
        for (name, v) in [("pos", self.pos), ("vel", self.vel), ("acc", self.acc)] {
            for k in 0..2 {
                finite(&format!("{which}.{name}[{k}]"), v[k])?;
            }
        }
        Ok(())
    }
}
