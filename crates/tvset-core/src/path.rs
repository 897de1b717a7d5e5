//! The leader's nominal path: position, velocity and acceleration at every time.
//!
//! The leader is virtual (SPEC §1): a reference trajectory, not a dynamical system. Three
//! families are provided, behind the object-safe [`Path`] trait and the closed enum
//! [`LeaderPath`] (static dispatch in the simulator):
//!
//! * [`Sinusoid`]: `x = x0 + speed·t`, `y = y0 + amplitude·sin(frequency·t)` — the paper's
//!   `x_L = t`, `y_L = 2 sin(0.3 t)` (Section IV) with `speed = 1`, `amplitude = 2`,
//!   `frequency = 0.3`.
//! * [`Line`]: `p = start + velocity·t`.
//! * [`Waypoints`]: the natural cubic spline through timed points, C² everywhere; before the
//!   first and after the last time it continues along the end tangent (the natural spline has
//!   zero acceleration at its ends, so the extension stays C²).

use nalgebra::Vector2;

use crate::error::{finite, Error, Result};
use crate::kinematics::Kinematics;

/// A nominal path: kinematics at any time.
pub trait Path: Send + Sync {
    /// Position, velocity and acceleration at time `t`.
    fn sample(&self, t: f64) -> Kinematics;
}

/// `x = x0 + speed·t`, `y = y0 + amplitude·sin(frequency·t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sinusoid {
    origin: Vector2<f64>,
    speed: f64,
    amplitude: f64,
    frequency: f64,
}

impl Sinusoid {
    /// The paper's path: `x_L = t`, `y_L = 2 sin(0.3 t)`.
    pub fn paper() -> Self {
        Sinusoid { origin: Vector2::zeros(), speed: 1.0, amplitude: 2.0, frequency: 0.3 }
    }
    /// A sinusoid from `origin` moving at `speed` along x.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for any non-finite number.
    pub fn new(origin: Vector2<f64>, speed: f64, amplitude: f64, frequency: f64) -> Result<Self> {
        finite("origin[0]", origin.x)?;
        finite("origin[1]", origin.y)?;
        finite("speed", speed)?;
        finite("amplitude", amplitude)?;
        finite("frequency", frequency)?;
        Ok(Sinusoid { origin, speed, amplitude, frequency })
    }
}

impl Path for Sinusoid {
    #[inline]
    fn sample(&self, t: f64) -> Kinematics {
        let (s, c) = (self.frequency * t).sin_cos();
        let w = self.frequency;
        Kinematics {
            pos: self.origin + Vector2::new(self.speed * t, self.amplitude * s),
            vel: Vector2::new(self.speed, self.amplitude * w * c),
            acc: Vector2::new(0.0, -self.amplitude * w * w * s),
        }
    }
}

/// `p = start + velocity·t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    start: Vector2<f64>,
    velocity: Vector2<f64>,
}

impl Line {
    /// A straight line at constant velocity.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for any non-finite number.
    pub fn new(start: Vector2<f64>, velocity: Vector2<f64>) -> Result<Self> {
        finite("start[0]", start.x)?;
        finite("start[1]", start.y)?;
        finite("velocity[0]", velocity.x)?;
        finite("velocity[1]", velocity.y)?;
        Ok(Line { start, velocity })
    }
}

impl Path for Line {
    #[inline]
    fn sample(&self, t: f64) -> Kinematics {
        Kinematics { pos: self.start + self.velocity * t, vel: self.velocity, acc: Vector2::zeros() }
    }
}

/// The natural cubic spline through timed waypoints (C²); before the first time and after the
/// last, the straight line at the spline's velocity there (constant speed, no acceleration).
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    times: Vec<f64>,
    points: Vec<Vector2<f64>>,
    /// Second derivatives at the knots.
    m: Vec<Vector2<f64>>,
}

impl Waypoints {
    /// Builds the spline.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for fewer than two points, a length mismatch, or times that
    /// are not strictly increasing; [`Error::NonFinite`] for non-finite numbers.
    pub fn new(times: Vec<f64>, points: Vec<Vector2<f64>>) -> Result<Self> {
        if times.len() != points.len() {
            return Err(Error::invalid(
                "times",
                format!("{} entries", times.len()),
                format!("as many times as points ({})", points.len()),
            ));
        }
        if times.len() < 2 {
            return Err(Error::invalid("points", format!("{} points", points.len()), "at least 2 waypoints"));
        }
        for (i, &t) in times.iter().enumerate() {
            finite(&format!("times[{i}]"), t)?;
        }
        for (i, p) in points.iter().enumerate() {
            finite(&format!("points[{i}][0]"), p.x)?;
            finite(&format!("points[{i}][1]"), p.y)?;
        }
        for i in 1..times.len() {
            if times[i] <= times[i - 1] {
                return Err(Error::invalid(
                    format!("times[{i}]"),
                    times[i],
                    format!("strictly increasing times (> times[{}] = {})", i - 1, times[i - 1]),
                ));
            }
        }
        let m = natural_second_derivatives(&times, &points);
        Ok(Waypoints { times, points, m })
    }

    /// The knot times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }
    /// The knot points.
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points
    }
}

/// Solves the tridiagonal system of the natural cubic spline (Thomas algorithm).
fn natural_second_derivatives(t: &[f64], p: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let n = t.len();
    let mut m = vec![Vector2::zeros(); n];
    if n < 3 {
        return m;
    }
    // Interior equations i = 1..n-2:
    // h_{i-1} m_{i-1} + 2(h_{i-1}+h_i) m_i + h_i m_{i+1} = 6((p_{i+1}-p_i)/h_i - (p_i-p_{i-1})/h_{i-1})
    let mut cp = vec![0.0; n];
    let mut dp = vec![Vector2::zeros(); n];
    for i in 1..n - 1 {
        let h0 = t[i] - t[i - 1];
        let h1 = t[i + 1] - t[i];
        let rhs = 6.0 * ((p[i + 1] - p[i]) / h1 - (p[i] - p[i - 1]) / h0);
        let diag = 2.0 * (h0 + h1) - h0 * cp[i - 1];
        cp[i] = h1 / diag;
        dp[i] = (rhs - h0 * dp[i - 1]) / diag;
    }
    for i in (1..n - 1).rev() {
        m[i] = dp[i] - cp[i] * m[i + 1];
    }
    m
}

impl Path for Waypoints {
    fn sample(&self, t: f64) -> Kinematics {
        let n = self.times.len();
        let (t0, tn) = (self.times[0], self.times[n - 1]);
        if t <= t0 || t >= tn {
            let (tk, k) = if t <= t0 { (t0, 0) } else { (tn, n - 2) };
            let end = self.segment(k, tk);
            return Kinematics { pos: end.pos + end.vel * (t - tk), vel: end.vel, acc: Vector2::zeros() };
        }
        let i = self.times.partition_point(|&x| x <= t).saturating_sub(1).min(n - 2);
        self.segment(i, t)
    }
}

impl Waypoints {
    #[inline]
    fn segment(&self, i: usize, t: f64) -> Kinematics {
        let (ta, tb) = (self.times[i], self.times[i + 1]);
        let h = tb - ta;
        let (pa, pb) = (self.points[i], self.points[i + 1]);
        let (ma, mb) = (self.m[i], self.m[i + 1]);
        let a = tb - t;
        let b = t - ta;
        let pos =
            (ma * a.powi(3) + mb * b.powi(3)) / (6.0 * h) + (pa / h - ma * h / 6.0) * a + (pb / h - mb * h / 6.0) * b;
        let vel = (-ma * a * a + mb * b * b) / (2.0 * h) - (pa / h - ma * h / 6.0) + (pb / h - mb * h / 6.0);
        let acc = (ma * a + mb * b) / h;
        Kinematics { pos, vel, acc }
    }
}

/// The closed set of leader paths (static dispatch for the simulator).
#[derive(Debug, Clone, PartialEq)]
pub enum LeaderPath {
    /// See [`Sinusoid`].
    Sinusoid(Sinusoid),
    /// See [`Line`].
    Line(Line),
    /// See [`Waypoints`].
    Waypoints(Waypoints),
}

impl Path for LeaderPath {
    #[inline]
    fn sample(&self, t: f64) -> Kinematics {
        match self {
            LeaderPath::Sinusoid(p) => p.sample(t),
            LeaderPath::Line(p) => p.sample(t),
            LeaderPath::Waypoints(p) => p.sample(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_interpolates_and_is_c2() {
        let times = vec![0.0, 1.0, 2.5, 4.0, 6.0];
        let pts = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 2.0),
            Vector2::new(3.0, 1.0),
            Vector2::new(5.0, 3.0),
            Vector2::new(6.0, 0.0),
        ];
        let w = Waypoints::new(times.clone(), pts.clone()).unwrap();
        for (t, p) in times.iter().zip(&pts) {
            assert!((w.sample(*t).pos - p).norm() < 1e-12);
        }
        for &t in &times[1..4] {
            let (a, b) = (w.sample(t - 1e-9), w.sample(t + 1e-9));
            assert!((a.vel - b.vel).norm() < 1e-6 && (a.acc - b.acc).norm() < 1e-6, "t = {t}");
        }
        // Ends: natural (zero acceleration), and C² into the linear extension.
        assert!(w.sample(0.0).acc.norm() < 1e-12 && w.sample(6.0).acc.norm() < 1e-12);
        let (a, b) = (w.sample(6.0 - 1e-9), w.sample(6.0 + 1e-9));
        assert!((a.vel - b.vel).norm() < 1e-6);
    }

    #[test]
    fn spline_rejects_bad_times() {
        let p = vec![Vector2::zeros(), Vector2::new(1.0, 0.0)];
        let e = Waypoints::new(vec![1.0, 1.0], p.clone()).unwrap_err().to_string();
        assert!(e.contains("times[1]"), "{e}");
        assert!(Waypoints::new(vec![0.0], vec![Vector2::zeros()]).is_err());
        assert!(Waypoints::new(vec![0.0, 1.0, 2.0], p).is_err());
    }
}
