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

/// How far inside its ellipse RK4's steps may hold a cycle's solutions
/// ([`LimitCycle::rk4_settles_inside`]) before a simulation refuses the step size: `1e-2` in
/// level, where a cycle is being drawn toward the centre (`l = −1`) rather than merely held a
/// little inside. Refused from `ω dt` = 0.38 at `dt = 0.002`, 0.45 at 0.005, 0.50 at 0.01, 0.57
/// at 0.02, 0.68 at 0.05 and 0.73 at 0.07 (`|ω|` from 190, 89, 50, 29, 14 and 10 rad/s).
/// Shallower levels are run, and the metrics report them: the guarded policy's guarantee
/// (`l ≥ 0` to `1e-6`) is measured by the random suite, whose `ω dt` stays below 0.02
/// (`|ω| ≤ 1`, `dt ≤ 0.02`).
pub const RK4_CYCLE_TOLERANCE: f64 = 1e-2;

/// A limit cycle's numbers as plain `f64`s: the centre `c`, the shape matrix `Q` of eq 14 and
/// `H` of eq 20, row by row. [`CycleParts::rk4_stages`] is the one implementation of the RK4
/// stages of a cycle reference (the simulator's `reference_stages`, and its gathered lanes,
/// which keep these numbers lane by lane and run it in a loop the compiler vectorizes).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct CycleParts {
    pub(crate) c: [f64; 2],
    pub(crate) q: [f64; 4],
    pub(crate) h: [f64; 4],
}

impl CycleParts {
    /// `cycle`'s numbers.
    #[inline]
    pub(crate) fn of(cycle: &LimitCycle) -> Self {
        let (c, q, h) = (cycle.ellipse.center(), cycle.ellipse.shape_matrix(), cycle.h);
        CycleParts {
            c: [c.x, c.y],
            q: [q[(0, 0)], q[(0, 1)], q[(1, 0)], q[(1, 1)]],
            h: [h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)]],
        }
    }

    /// `[x, y, f_x, f_y, (J f)_x, (J f)_y]` at `(x, y)`: [`LimitCycle::velocity_and_acceleration`]
    /// with the operations nalgebra performs for it, in its order (a 2×2 product `A·v` is
    /// `a₀₀v₀ + a₀₁v₁` row by row, a sum of two products, whichever term comes first), so the
    /// same bits.
    #[inline(always)]
    pub(crate) fn kinematics(&self, x: f64, y: f64) -> [f64; 6] {
        let ([q00, q01, q10, q11], [h00, h01, h10, h11]) = (self.q, self.h);
        let (dx, dy) = (x - self.c[0], y - self.c[1]);
        let (qd0, qd1) = (q00 * dx + q01 * dy, q10 * dx + q11 * dy);
        let l = (dx * qd0 + dy * qd1) - 1.0;
        let (g0, g1) = (2.0 * qd0, 2.0 * qd1);
        let (fx, fy) = ((h00 * dx + h01 * dy) - l * dx, (h10 * dx + h11 * dy) - l * dy);
        let (j00, j01) = ((h00 - l) - dx * g0, (h01 - 0.0) - dx * g1);
        let (j10, j11) = ((h10 - 0.0) - dy * g0, (h11 - l) - dy * g1);
        [x, y, fx, fy, j00 * fx + j01 * fy, j10 * fx + j11 * fy]
    }

    /// The kinematics ([`CycleParts::kinematics`]) at the four stages of one classical RK4 step
    /// of `dt` of the cycle ODE from `z`, and the state after it.
    #[inline(always)]
    pub(crate) fn rk4_stages(&self, z: [f64; 2], dt: f64) -> ([[f64; 6]; 4], [f64; 2]) {
        let h2 = 0.5 * dt;
        let c1 = self.kinematics(z[0], z[1]);
        let c2 = self.kinematics(z[0] + h2 * c1[2], z[1] + h2 * c1[3]);
        let c3 = self.kinematics(z[0] + h2 * c2[2], z[1] + h2 * c2[3]);
        let c4 = self.kinematics(z[0] + dt * c3[2], z[1] + dt * c3[3]);
        let sum = |i: usize| ((c1[i] + 2.0 * c2[i]) + 2.0 * c3[i]) + c4[i];
        ([c1, c2, c3, c4], [z[0] + (dt / 6.0) * sum(2), z[1] + (dt / 6.0) * sum(3)])
    }
}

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
    /// Where classical RK4 steps of `dt` of this field hold its solutions, if that is inside the
    /// ellipse by more than [`RK4_CYCLE_TOLERANCE`]: `Some(l)`, a level `l < −1e-2` at which
    /// they settle (`−1`: drawn into the centre); `None` where they stay within the tolerance
    /// of the ellipse or outside it.
    ///
    /// In the unit-circle frame of the ellipse (`x̃ = T u`, eq 17 being `u = (cos ωt, sin ωt)`)
    /// eq 16 is `u̇ = ω J u − (|u|² − 1) u` with `J` the quarter turn, the same for every
    /// `a, b, φ`: only `ω dt` and `dt` matter, and RK4's step commutes with rotations, so its
    /// invariant circle has the radius `r*` where one step from `(r, 0)` returns to radius `r`.
    /// RK4 shrinks a turn of `θ = ω dt` by about `θ⁶/144` per step while eq 16 pushes back at
    /// rate 2, so `r*² − 1 ≈ −θ⁶/(144 dt)` once the rotation dominates: measured, −1.1e-5 at
    /// `ω dt = 0.2`, −3.4e-4 at 0.3 and −9.5e-3 at 0.5 with `dt = 0.01`, and a collapse into
    /// the centre from 1.2 (a stress search's 0.06 m ellipse at 13.5 m/s, `ω dt ≈ 1.5`). At
    /// `ω dt = 0.1` the circle lies within `1.4e-6` of the ellipse (outside at `dt` = 0.01 and
    /// 0.05, inside at 0.002); at larger `dt` the radial term's error pushes it outward (+6.7e-5
    /// at `ω dt = 0.3`, `dt = 0.05`).
    pub fn rk4_settles_inside(&self, dt: f64) -> Option<f64> {
        let radius_after_step = |r: f64| {
            let f = |u: Vector2<f64>| self.omega * Vector2::new(-u.y, u.x) - (u.norm_squared() - 1.0) * u;
            let u = Vector2::new(r, 0.0);
            let k1 = f(u);
            let k2 = f(u + (0.5 * dt) * k1);
            let k3 = f(u + (0.5 * dt) * k2);
            let k4 = f(u + dt * k3);
            (u + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)).norm()
        };
        let gain = |r: f64| radius_after_step(r) - r;
        let mut hi = (1.0 - RK4_CYCLE_TOLERANCE).sqrt();
        // (A non-finite step, `gain` NaN, is left to the other checks of the simulation.)
        let g = gain(hi);
        if g.is_nan() || g >= 0.0 {
            return None;
        }
        // A step from `hi` moves inward: the solutions from the ellipse settle below it, at a
        // root of `gain` (bisection) or, if the centre does not repel, in the centre.
        let mut lo = 1e-6;
        let g = gain(lo);
        if g.is_nan() || g <= 0.0 {
            return Some(-1.0);
        }
        for _ in 0..64 {
            let mid = 0.5 * (lo + hi);
            if gain(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(lo * lo - 1.0)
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
        let (fx, fy) = field_of(&self.field_parts(), p.x, p.y);
        Vector2::new(fx, fy)
    }

    /// The numbers of [`LimitCycle::field`] as plain `f64`s: the ellipse's unit-circle frame
    /// ([`Ellipse::unit_frame`]), then `H` row by row ([`field_of`], [`rk4_step_of`]).
    #[inline(always)]
    pub(crate) fn field_parts(&self) -> [f64; 10] {
        let [cx, cy, cos, sin, a, b] = self.ellipse.unit_frame();
        let h = &self.h;
        [cx, cy, cos, sin, a, b, h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)]]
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

/// The field `H x̃ − l(x̃) x̃` of eqs 16/20 at `(x, y)` for the cycle `c`
/// ([`LimitCycle::field_parts`]), the level through the unit-circle frame
/// ([`crate::ellipse::level_of`]): the one implementation of [`LimitCycle::field`], on plain
/// `f64`s so that loops over many cycles vectorize it (the products `H·x̃` as nalgebra forms
/// them, `h₀₀x̃ + h₀₁ỹ` row by row).
#[inline(always)]
pub(crate) fn field_of(c: &[f64; 10], x: f64, y: f64) -> (f64, f64) {
    let [cx, cy, cos, sin, a, b, h00, h01, h10, h11] = *c;
    let l = crate::ellipse::level_of(&[cx, cy, cos, sin, a, b], x, y);
    let (dx, dy) = (x - cx, y - cy);
    ((h00 * dx + h01 * dy) - l * dx, (h10 * dx + h11 * dy) - l * dy)
}

/// One classical RK4 step of `dt` of the cycle ODE (eq 34) from `(x, y)` ([`field_of`]): the one
/// implementation of [`crate::supervisor::rk4_cycle_step`] (`z + (dt/6)(k₁ + 2k₂ + 2k₃ + k₄)`,
/// summed left to right).
#[inline(always)]
pub(crate) fn rk4_step_of(c: &[f64; 10], x: f64, y: f64, dt: f64) -> (f64, f64) {
    let h2 = 0.5 * dt;
    let k1 = field_of(c, x, y);
    let k2 = field_of(c, x + h2 * k1.0, y + h2 * k1.1);
    let k3 = field_of(c, x + h2 * k2.0, y + h2 * k2.1);
    let k4 = field_of(c, x + dt * k3.0, y + dt * k3.1);
    let sum = |a: f64, b: f64, c: f64, d: f64| a + 2.0 * b + 2.0 * c + d;
    (x + (dt / 6.0) * sum(k1.0, k2.0, k3.0, k4.0), y + (dt / 6.0) * sum(k1.1, k2.1, k3.1, k4.1))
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
