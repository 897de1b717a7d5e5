//! Ellipses by their level function (eq 14) and the segment–interior test (SPEC §5).
//!
//! With `x̃ = x − x_c`, `ỹ = y − y_c` (eq 13) the level function is
//!
//! ```text
//! l(x̃, ỹ) = ((x̃ cos φ + ỹ sin φ)/a)² + ((−x̃ sin φ + ỹ cos φ)/b)² − 1        (eq 14)
//! ```
//!
//! `l < 0` inside, `l = 0` on the ellipse (eq 15), `l > 0` outside. The semi-axis `a` lies along
//! the direction `φ`; the paper calls `a` semi-major, but its own example has `a < b`, so any
//! `a, b > 0` is accepted. In matrix form `l = x̃ᵀ Rᵀ D R x̃ − 1` with
//! `R = [[cos φ, sin φ], [−sin φ, cos φ]]` and `D = diag(1/a², 1/b²)`, so `∇l = 2 Rᵀ D R x̃`.

use nalgebra::{Matrix2, Vector2};

use crate::error::{finite, positive, Result};

/// An ellipse with centre `(x_c, y_c)`, semi-axes `a` (along `φ`) and `b`, orientation `φ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    center: Vector2<f64>,
    a: f64,
    b: f64,
    phi: f64,
    cos: f64,
    sin: f64,
    /// `Q = Rᵀ D R`, so that `l = x̃ᵀ Q x̃ − 1` and `∇l = 2 Q x̃`.
    q: Matrix2<f64>,
}

impl Ellipse {
    /// Builds the ellipse of eq 14.
    ///
    /// # Errors
    /// [`Error::NonFinite`](crate::Error::NonFinite) for a non-finite centre or angle,
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) for `a <= 0` or `b <= 0`, or a
    /// semi-axis so small or large that its inverse square is not a finite non-zero number.
    pub fn new(center: Vector2<f64>, a: f64, b: f64, phi: f64) -> Result<Self> {
        finite("center[0]", center.x)?;
        finite("center[1]", center.y)?;
        positive("a", a)?;
        positive("b", b)?;
        finite("phi", phi)?;
        let (sin, cos) = phi.sin_cos();
        let (ia2, ib2) = (1.0 / (a * a), 1.0 / (b * b));
        for (name, x, inv2) in [("a", a, ia2), ("b", b, ib2)] {
            if !(inv2.is_finite() && inv2 > 0.0) {
                return Err(crate::Error::invalid(
                    name,
                    crate::error::num(x),
                    "a semi-axis whose inverse square is finite and non-zero (about 1e-154 to 1e154)",
                ));
            }
        }
        let q = Matrix2::new(
            cos * cos * ia2 + sin * sin * ib2,
            sin * cos * (ia2 - ib2),
            sin * cos * (ia2 - ib2),
            sin * sin * ia2 + cos * cos * ib2,
        );
        Ok(Ellipse { center, a, b, phi, cos, sin, q })
    }

    /// The centre `(x_c, y_c)`.
    pub fn center(&self) -> Vector2<f64> {
        self.center
    }
    /// The semi-axis along the direction `φ`.
    pub fn a(&self) -> f64 {
        self.a
    }
    /// The semi-axis perpendicular to `φ`.
    pub fn b(&self) -> f64 {
        self.b
    }
    /// The orientation `φ` (radians) of the `a` axis against the horizontal.
    pub fn phi(&self) -> f64 {
        self.phi
    }
    /// `(cos φ, sin φ)`.
    pub fn cos_sin(&self) -> (f64, f64) {
        (self.cos, self.sin)
    }
    /// The shape matrix `Q = Rᵀ D R` with `l = x̃ᵀ Q x̃ − 1`.
    pub fn shape_matrix(&self) -> Matrix2<f64> {
        self.q
    }
    /// Area `π a b`.
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.a * self.b
    }
    /// Perimeter `4a E(e)` (complete elliptic integral of the second kind), by the
    /// arithmetic–geometric mean: with `a₀ = a`, `b₀ = b`, `c₀² = a² − b²`,
    /// `a_{n+1} = (a_n + b_n)/2`, `b_{n+1} = √(a_n b_n)`, `c_{n+1} = (a_n − b_n)/2`,
    /// `C = (2π / M(a, b)) (a² − Σ_{n≥0} 2^{n−1} c_n²)`, `M` the common limit. Quadratic
    /// convergence: to rounding in at most a few iterations.
    pub fn perimeter(&self) -> f64 {
        let (mut an, mut bn) = (self.a.max(self.b), self.a.min(self.b));
        let a2 = an * an;
        let mut sum = 0.5 * (an - bn) * (an + bn);
        let mut weight = 0.5;
        for _ in 0..64 {
            let c = 0.5 * (an - bn);
            if c <= f64::EPSILON * an {
                break;
            }
            let next = 0.5 * (an + bn);
            bn = (an * bn).sqrt();
            an = next;
            weight *= 2.0;
            sum += weight * c * c;
        }
        2.0 * std::f64::consts::PI / an * (a2 - sum)
    }
    /// Largest semi-axis, `max(a, b)`: every point of the ellipse lies within this distance of
    /// the centre.
    pub fn bounding_radius(&self) -> f64 {
        self.a.max(self.b)
    }

    /// Axis-aligned half-extents `(w, h)`: the ellipse lies in `[x_c ± w] × [y_c ± h]`.
    pub fn half_extents(&self) -> Vector2<f64> {
        let (c, s) = (self.cos, self.sin);
        Vector2::new(
            ((self.a * c).powi(2) + (self.b * s).powi(2)).sqrt(),
            ((self.a * s).powi(2) + (self.b * c).powi(2)).sqrt(),
        )
    }

    /// The point `p` in the ellipse's unit-circle frame: `(u, v)` with `u² + v² = l + 1`.
    #[inline]
    pub fn to_unit(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (u, v) = to_unit_of(&self.unit_frame(), p.x, p.y);
        Vector2::new(u, v)
    }

    /// The numbers of the unit-circle frame as plain `f64`s: centre `x, y`, `cos φ`, `sin φ`,
    /// `a`, `b` ([`to_unit_of`], [`level_of`]).
    #[inline(always)]
    pub(crate) fn unit_frame(&self) -> [f64; 6] {
        [self.center.x, self.center.y, self.cos, self.sin, self.a, self.b]
    }

    /// The point of the unit-circle frame `u` back in absolute coordinates.
    #[inline]
    pub fn from_unit(&self, u: &Vector2<f64>) -> Vector2<f64> {
        let (xa, yb) = (u.x * self.a, u.y * self.b);
        self.center + Vector2::new(xa * self.cos - yb * self.sin, xa * self.sin + yb * self.cos)
    }

    /// The level function `l` of eq 14 at the absolute position `p`.
    #[inline]
    pub fn level(&self, p: &Vector2<f64>) -> f64 {
        level_of(&self.unit_frame(), p.x, p.y)
    }

    /// The gradient `∇l = 2 Rᵀ D R x̃` at the absolute position `p`.
    #[inline]
    pub fn gradient(&self, p: &Vector2<f64>) -> Vector2<f64> {
        2.0 * self.q * (p - self.center)
    }

    /// `l` and `∇l` together.
    #[inline]
    pub fn level_and_gradient(&self, p: &Vector2<f64>) -> (f64, Vector2<f64>) {
        (self.level(p), self.gradient(p))
    }

    /// Whether `p` lies strictly inside (`l < 0`).
    #[inline]
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        self.level(p) < 0.0
    }

    /// The interval `(s_lo, s_hi)` of the segment parameter `s ∈ ℝ` on which
    /// `p0 + s (p1 − p0)` lies strictly inside the ellipse, or `None` when the line misses the
    /// interior (or only touches it). `p0 = p1` gives `None`.
    ///
    /// In the unit-circle frame the condition is `A s² + 2 B s + C < 0` with `A = |d|²`,
    /// `B = u0·d`, `C = |u0|² − 1`; the discriminant as `B² − A C = A − (d × u0)²` and the
    /// roots in the cancellation-free form
    /// `q = −(B + sign(B) √(B² − A C))`, `s = q/A` and `s = C/q`.
    #[inline]
    pub fn line_interior_interval(&self, p0: &Vector2<f64>, p1: &Vector2<f64>) -> Option<(f64, f64)> {
        let u0 = self.to_unit(p0);
        let u1 = self.to_unit(p1);
        let d = u1 - u0;
        let a = d.norm_squared();
        if a == 0.0 {
            return None;
        }
        let b = u0.dot(&d);
        let c = u0.norm_squared() - 1.0;
        // `B² − A C = |d|² − (d × u0)²` (Lagrange's identity): no cancellation between two
        // huge squares when the line starts many radii away.
        let cross = d.x * u0.y - d.y * u0.x;
        let disc = a - cross * cross;
        // Overflowing `B` or `C` (ends ~1e154 semi-axes away) would turn the roots into NaN.
        if disc <= 0.0 || !disc.is_finite() || !b.is_finite() || !c.is_finite() {
            return None;
        }
        let q = -(b + b.signum() * disc.sqrt());
        if q == 0.0 {
            return None;
        }
        let (s1, s2) = (q / a, c / q);
        Some(if s1 <= s2 { (s1, s2) } else { (s2, s1) })
    }

    /// The minimum of the level `l` (eq 14) over the closed segment from `p0` to `p1`: in the
    /// unit-circle frame `l(s) = |u0 + s d|² − 1` is a quadratic in `s`, least at
    /// `s* = −u0·d / |d|²` clamped to `[0, 1]`. A degenerate segment gives `l(p0)`.
    #[inline]
    pub fn segment_min_level(&self, p0: &Vector2<f64>, p1: &Vector2<f64>) -> f64 {
        let u0 = self.to_unit(p0);
        let d = self.to_unit(p1) - u0;
        let dd = d.norm_squared();
        if dd.is_nan() || dd == 0.0 {
            return u0.norm_squared() - 1.0;
        }
        let s = (-u0.dot(&d) / dd).clamp(0.0, 1.0);
        (u0 + s * d).norm_squared() - 1.0
    }

    /// Whether the closed segment from `p0` to `p1` passes through the interior `{l < 0}`
    /// (SPEC §5, the paper's "line-drawing" exit test).
    ///
    /// The answer is yes when the interval of [`line_interior_interval`](Self::line_interior_interval)
    /// overlaps `(0, 1)` with positive length. A segment that only touches the ellipse (tangent,
    /// or an end point on it) does not pass through. A degenerate segment (`p0 = p1`) is answered
    /// by the point test [`contains`](Self::contains).
    #[inline]
    pub fn segment_hits_interior(&self, p0: &Vector2<f64>, p1: &Vector2<f64>) -> bool {
        if p0 == p1 || (self.to_unit(p1) - self.to_unit(p0)).norm_squared() == 0.0 {
            // Degenerate (or so short that its length underflows): the point test.
            return self.contains(p0);
        }
        match self.line_interior_interval(p0, p1) {
            Some((lo, hi)) => lo.max(0.0) < hi.min(1.0),
            None => false,
        }
    }

    /// The same ellipse with both semi-axes scaled so that it is the level set `l = k` of `self`
    /// (`k > −1`): semi-axes `a √(1+k)`, `b √(1+k)`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) for `k <= −1` or non-finite `k`.
    pub fn level_set(&self, k: f64) -> Result<Self> {
        finite("k", k)?;
        if k <= -1.0 {
            return Err(crate::Error::invalid("k", k, "a level > -1"));
        }
        let s = (1.0 + k).sqrt();
        Ellipse::new(self.center, self.a * s, self.b * s, self.phi)
    }

    /// Whether the interiors of two ellipses intersect (or one contains the other), decided by
    /// minimising the level of `other` over the boundary of `self` (dense sampling followed by
    /// golden-section refinement; exact to about 1e-12 in the level).
    pub fn overlaps(&self, other: &Ellipse) -> bool {
        if (self.center - other.center).norm() > self.bounding_radius() + other.bounding_radius() {
            return false;
        }
        if other.contains(&self.center) || self.contains(&other.center) {
            return true;
        }
        let n = 720;
        let boundary = |t: f64| self.from_unit(&Vector2::new(t.cos(), t.sin()));
        let mut best = (f64::INFINITY, 0.0);
        for i in 0..n {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            let l = other.level(&boundary(t));
            if l < best.0 {
                best = (l, t);
            }
        }
        let h = std::f64::consts::TAU / n as f64;
        let (mut lo, mut hi) = (best.1 - h, best.1 + h);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..80 {
            let m1 = hi - g * (hi - lo);
            let m2 = lo + g * (hi - lo);
            if other.level(&boundary(m1)) < other.level(&boundary(m2)) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        other.level(&boundary(0.5 * (lo + hi))).min(best.0) < 0.0
    }
}

/// `(x, y)` in the unit-circle frame `f` ([`Ellipse::unit_frame`]): the one implementation of
/// [`Ellipse::to_unit`], on plain `f64`s so that loops over many ellipses vectorize it
/// (`((dx cos φ + dy sin φ)/a, (−dx sin φ + dy cos φ)/b)`).
#[inline(always)]
pub(crate) fn to_unit_of(f: &[f64; 6], x: f64, y: f64) -> (f64, f64) {
    let [cx, cy, cos, sin, a, b] = *f;
    let (dx, dy) = (x - cx, y - cy);
    ((dx * cos + dy * sin) / a, (-dx * sin + dy * cos) / b)
}

/// The level `l = u² + v² − 1` of eq 14 at `(x, y)`, through the unit-circle frame `f`: the one
/// implementation of [`Ellipse::level`].
#[inline(always)]
pub(crate) fn level_of(f: &[f64; 6], x: f64, y: f64) -> f64 {
    let (u, v) = to_unit_of(f, x, y);
    u * u + v * v - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e() -> Ellipse {
        Ellipse::new(Vector2::new(1.0, -2.0), 2.0, 4.0, -0.8).unwrap()
    }

    #[test]
    fn rejects_bad_axes() {
        assert!(Ellipse::new(Vector2::zeros(), 0.0, 1.0, 0.0).is_err());
        assert!(Ellipse::new(Vector2::zeros(), 1.0, -1.0, 0.0).is_err());
        assert!(Ellipse::new(Vector2::zeros(), f64::NAN, 1.0, 0.0).is_err());
        assert!(Ellipse::new(Vector2::new(f64::INFINITY, 0.0), 1.0, 1.0, 0.0).is_err());
        let msg = Ellipse::new(Vector2::zeros(), -3.0, 1.0, 0.0).unwrap_err().to_string();
        assert!(msg.contains("`a`") && msg.contains("-3"), "{msg}");
    }

    #[test]
    fn level_on_axes() {
        let el = e();
        let (c, s) = el.cos_sin();
        let on_a = el.center() + 2.0 * Vector2::new(c, s);
        let on_b = el.center() + 4.0 * Vector2::new(-s, c);
        assert!(el.level(&on_a).abs() < 1e-14);
        assert!(el.level(&on_b).abs() < 1e-14);
        assert_eq!(el.level(&el.center()), -1.0);
    }

    #[test]
    fn tangent_and_endpoint_segments_do_not_pass() {
        let el = Ellipse::new(Vector2::zeros(), 2.0, 1.0, 0.0).unwrap();
        // Tangent at (0, 1).
        assert!(!el.segment_hits_interior(&Vector2::new(-3.0, 1.0), &Vector2::new(3.0, 1.0)));
        // End point on the ellipse, pointing outwards.
        assert!(!el.segment_hits_interior(&Vector2::new(2.0, 0.0), &Vector2::new(5.0, 0.0)));
        // End point on the ellipse, pointing inwards: passes through.
        assert!(el.segment_hits_interior(&Vector2::new(2.0, 0.0), &Vector2::new(1.0, 0.0)));
        // Crossing.
        assert!(el.segment_hits_interior(&Vector2::new(-3.0, 0.5), &Vector2::new(3.0, 0.5)));
        // Degenerate segment inside.
        assert!(el.segment_hits_interior(&Vector2::new(0.1, 0.1), &Vector2::new(0.1, 0.1)));
    }

    #[test]
    fn overlap_detection() {
        let a = Ellipse::new(Vector2::zeros(), 2.0, 1.0, 0.0).unwrap();
        let b = Ellipse::new(Vector2::new(3.9, 0.0), 2.0, 1.0, 0.0).unwrap();
        let c = Ellipse::new(Vector2::new(4.1, 0.0), 2.0, 1.0, 0.0).unwrap();
        assert!(a.overlaps(&b) && b.overlaps(&a));
        assert!(!a.overlaps(&c) && !c.overlaps(&a));
    }
}
