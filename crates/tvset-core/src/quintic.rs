//! Quintic transition curves (eq 35).
//!
//! Per axis `x(t) = Σ_{k=0..5} a_k Δt^k`, `Δt = t − t0`, fixed by position, velocity and
//! acceleration at `t0` and `t1` (eq 35). The coefficients are kept in the normalised time
//! `τ = Δt/T ∈ [0, 1]`, `T = t1 − t0`, where the problem is well conditioned:
//!
//! ```text
//! x(τ) = b0 + b1 τ + b2 τ² + b3 τ³ + b4 τ⁴ + b5 τ⁵,
//! b0 = p0,  b1 = v0 T,  b2 = a0 T²/2,
//! P = p1 − (b0 + b1 + b2),  V = (v1 − v0 − a0 T) T,  A = (a1 − a0) T²,
//! b3 = 10P − 4V + A/2,  b4 = −15P + 7V − A,  b5 = 6P − 3V + A/2.
//! ```
//!
//! In the paper's form, `a_k = b_k / T^k`.

use nalgebra::Vector2;

use crate::error::{finite, Error, Result};
pub use crate::kinematics::Kinematics;

/// The planar quintic of eq 35 joining two [`Kinematics`] over `[t0, t1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    t0: f64,
    duration: f64,
    inv_t: f64,
    /// Coefficients in normalised time `τ`.
    b: [Vector2<f64>; 6],
}

impl Quintic {
    /// Solves the boundary-value problem of eq 35 (closed form).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `t1 <= t0`; [`Error::NonFinite`] for non-finite data.
    pub fn new(t0: f64, t1: f64, start: &Kinematics, end: &Kinematics) -> Result<Self> {
        finite("t0", t0)?;
        finite("t1", t1)?;
        start.check("start")?;
        end.check("end")?;
        let t = t1 - t0;
        if t.is_nan() || t <= 0.0 || !t.is_finite() {
            return Err(Error::invalid("t1 - t0", t, "a transition duration T > 0"));
        }
        let b0 = start.pos;
        let b1 = start.vel * t;
        let b2 = start.acc * (0.5 * t * t);
        let p = end.pos - (b0 + b1 + b2);
        let v = (end.vel - start.vel - start.acc * t) * t;
        let a = (end.acc - start.acc) * (t * t);
        let b3 = 10.0 * p - 4.0 * v + 0.5 * a;
        let b4 = -15.0 * p + 7.0 * v - a;
        let b5 = 6.0 * p - 3.0 * v + 0.5 * a;
        let b = [b0, b1, b2, b3, b4, b5];
        if !b.iter().all(|c| c.iter().all(|x| x.is_finite())) {
            return Err(Error::invalid("t1 - t0", t, "a duration for which the coefficients stay finite"));
        }
        Ok(Quintic { t0, duration: t, inv_t: 1.0 / t, b })
    }

    /// Start time `t0`.
    pub fn t0(&self) -> f64 {
        self.t0
    }
    /// End time `t1 = t0 + T`.
    pub fn t1(&self) -> f64 {
        self.t0 + self.duration
    }
    /// Duration `T`.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The coefficients `a_k` of eq 35 (`x = Σ a_k Δt^k`), per axis.
    pub fn coefficients(&self) -> [Vector2<f64>; 6] {
        let mut out = self.b;
        let mut s = 1.0;
        for c in out.iter_mut() {
            *c *= s;
            s *= self.inv_t;
        }
        out
    }

    /// Position, velocity and acceleration at time `t` (the polynomial is extrapolated outside
    /// `[t0, t1]`).
    #[inline]
    pub fn eval(&self, t: f64) -> Kinematics {
        let s = (t - self.t0) * self.inv_t;
        let b = &self.b;
        let pos = b[0] + s * (b[1] + s * (b[2] + s * (b[3] + s * (b[4] + s * b[5]))));
        let dv = b[1] + s * (2.0 * b[2] + s * (3.0 * b[3] + s * (4.0 * b[4] + s * 5.0 * b[5])));
        let da = 2.0 * b[2] + s * (6.0 * b[3] + s * (12.0 * b[4] + s * 20.0 * b[5]));
        Kinematics { pos, vel: dv * self.inv_t, acc: da * (self.inv_t * self.inv_t) }
    }

    /// The jerk (third derivative) at time `t`.
    #[inline]
    pub fn jerk(&self, t: f64) -> Vector2<f64> {
        let s = (t - self.t0) * self.inv_t;
        let b = &self.b;
        (6.0 * b[3] + s * (24.0 * b[4] + s * 60.0 * b[5])) * self.inv_t.powi(3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_non_positive_duration() {
        let k = Kinematics::default();
        let err = Quintic::new(1.0, 1.0, &k, &k).unwrap_err().to_string();
        assert!(err.contains("t1 - t0"), "{err}");
        assert!(Quintic::new(1.0, 0.5, &k, &k).is_err());
        let bad = Kinematics { pos: Vector2::new(f64::NAN, 0.0), ..k };
        assert!(Quintic::new(0.0, 1.0, &bad, &k).unwrap_err().to_string().contains("start.pos[0]"));
    }

    #[test]
    fn boundary_conditions() {
        let s = Kinematics::new(Vector2::new(1.0, 2.0), Vector2::new(-1.0, 0.5), Vector2::new(0.3, -0.2));
        let e = Kinematics::new(Vector2::new(4.0, -1.0), Vector2::new(0.0, 2.0), Vector2::new(1.0, 1.0));
        let q = Quintic::new(2.0, 4.5, &s, &e).unwrap();
        let a = q.eval(2.0);
        let b = q.eval(4.5);
        for (x, y) in [(a.pos, s.pos), (a.vel, s.vel), (a.acc, s.acc), (b.pos, e.pos), (b.vel, e.vel), (b.acc, e.acc)] {
            assert!((x - y).norm() < 1e-12, "{x} vs {y}");
        }
    }
}
