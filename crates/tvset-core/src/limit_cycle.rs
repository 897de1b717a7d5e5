//! The planar ODE with a stable elliptic limit cycle (eqs 16–20).
//!
//! In coordinates relative to the centre, `x̃ = x − x_c` (eq 13),
//!
//! ```text
//! dx̃/dt = f(x̃) = H x̃ − l(x̃) x̃,                                  (eqs 16, 20)
//! H = (ω/ab) [[h11, −h12], [h21, −h11]],
//! h11 = (a² − b²) sin φ cos φ,  h12 = a² cos² φ + b² sin² φ,  h21 = b² cos² φ + a² sin² φ.
//! ```
//!
//! `ω > 0` turns counter-clockwise, `ω < 0` clockwise. `H x̃` is tangent to every level set of
//! `l`, and `l + 1` is homogeneous of degree 2, so along every solution
//! `l̇ = −2 l (l + 1)`: the approach to the cycle runs at rate 2 whatever `a, b, φ, ω`
//! (Lemma 3.1, in a stronger, exact form), and a solution never crosses the ellipse.
//!
//! The Jacobian is `J = H − l I − x̃ ∇lᵀ` and the acceleration along a solution is `J f`.
//!
//! On the ellipse the motion is eq 17,
//! `x̃ = a cos φ cos ωt − b sin φ sin ωt`, `ỹ = a sin φ cos ωt + b cos φ sin ωt`; **eq 18 as
//! printed has a sign error** in its first line: the derivative of eq 17 is
//! `dx̃/dt = −ω (a cos φ sin ωt + b sin φ cos ωt)`, which [`LimitCycle::on_cycle`] returns.

use nalgebra::{Matrix2, Vector2};

use crate::ellipse::Ellipse;
use crate::error::{finite, Error, Result};

/// The field of eqs 16/20 around one ellipse, with angular rate `ω`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitCycle {
    ellipse: Ellipse,
    omega: f64,
    h: Matrix2<f64>,
}

impl LimitCycle {
    /// Builds the field around `ellipse` turning at `omega` rad/s (`> 0` counter-clockwise).
    ///
    /// # Errors
    /// [`Error::NonFinite`] or [`Error::InvalidParameter`] for a non-finite or zero `omega`.
    pub fn new(ellipse: Ellipse, omega: f64) -> Result<Self> {
        finite("omega", omega)?;
        if omega == 0.0 {
            return Err(Error::invalid(
                "omega",
                omega,
                "a non-zero angular rate (> 0 counter-clockwise, < 0 clockwise)",
            ));
        }
        let (a, b) = (ellipse.a(), ellipse.b());
        let (c, s) = ellipse.cos_sin();
        let h11 = (a * a - b * b) * s * c;
        let h12 = a * a * c * c + b * b * s * s;
        let h21 = b * b * c * c + a * a * s * s;
        let k = omega / (a * b);
        let h = Matrix2::new(k * h11, -k * h12, k * h21, -k * h11);
        if !h.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid("omega", omega, "a rate for which ω/(ab)·(a², b²) stays finite"));
        }
        Ok(LimitCycle { ellipse, omega, h })
    }

    /// The ellipse (the limit cycle, eq 15).
    pub fn ellipse(&self) -> &Ellipse {
        &self.ellipse
    }
    /// The angular rate `ω` (rad/s).
    pub fn omega(&self) -> f64 {
        self.omega
    }
    /// The matrix `H` of eq 20 (the motion on the cycle is `dx̃/dt = H x̃`, eq 19).
    pub fn h_matrix(&self) -> Matrix2<f64> {
        self.h
    }
    /// The period `2π/|ω|` of one revolution on the cycle.
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega.abs()
    }

    /// The velocity `f` of eqs 16/20 at the absolute position `p`.
    #[inline]
    pub fn field(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let d = p - self.ellipse.center();
        let l = self.ellipse.level(p);
        self.h * d - l * d
    }

    /// The Jacobian `J = H − l I − x̃ ∇lᵀ` of the field at `p`.
    #[inline]
    pub fn jacobian(&self, p: &Vector2<f64>) -> Matrix2<f64> {
        self.field_and_jacobian(p).1
    }

    /// The field and its Jacobian together (sharing `l` and `∇l`).
    #[inline]
    pub fn field_and_jacobian(&self, p: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let d = p - self.ellipse.center();
        let q = self.ellipse.shape_matrix();
        let qd = q * d;
        let l = d.dot(&qd) - 1.0;
        let grad = 2.0 * qd;
        let f = self.h * d - l * d;
        let j = self.h - Matrix2::from_diagonal_element(l) - d * grad.transpose();
        (f, j)
    }

    /// Velocity and acceleration `(f, J f)` of the solution through `p`.
    #[inline]
    pub fn velocity_and_acceleration(&self, p: &Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
        let (f, j) = self.field_and_jacobian(p);
        (f, j * f)
    }

    /// The closed-form motion on the ellipse (eq 17) at time `t` from phase 0, with its exact
    /// velocity (the corrected eq 18): `(position, velocity)`, absolute coordinates.
    pub fn on_cycle(&self, t: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (a, b, w) = (self.ellipse.a(), self.ellipse.b(), self.omega);
        let (c, s) = self.ellipse.cos_sin();
        let (sw, cw) = (w * t).sin_cos();
        let pos = Vector2::new(a * c * cw - b * s * sw, a * s * cw + b * c * sw);
        let vel = Vector2::new(-w * (a * c * sw + b * s * cw), w * (-a * s * sw + b * c * cw));
        (self.ellipse.center() + pos, vel)
    }

    /// The exact level along the solution that starts at level `l0 > −1`, after time `t`:
    /// `l(t) = K e^{−2t} / (1 − K e^{−2t})`, `K = l0/(1 + l0)` (from `l̇ = −2 l (l + 1)`).
    pub fn level_after(l0: f64, t: f64) -> f64 {
        let k = l0 / (1.0 + l0);
        let e = (-2.0 * t).exp();
        k * e / (1.0 - k * e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_zero_omega() {
        let e = Ellipse::new(Vector2::zeros(), 1.0, 2.0, 0.3).unwrap();
        let err = LimitCycle::new(e, 0.0).unwrap_err().to_string();
        assert!(err.contains("omega"), "{err}");
        assert!(LimitCycle::new(e, f64::NAN).is_err());
    }

    #[test]
    fn field_matches_eq17_derivative() {
        let e = Ellipse::new(Vector2::new(26.0, 1.5), 2.0, 4.0, -0.8).unwrap();
        let lc = LimitCycle::new(e, -0.22).unwrap();
        for i in 0..50 {
            let t = i as f64 * 0.7;
            let (p, v) = lc.on_cycle(t);
            assert!(e.level(&p).abs() < 1e-13);
            assert!((lc.field(&p) - v).norm() < 1e-12, "t = {t}");
        }
    }
}
