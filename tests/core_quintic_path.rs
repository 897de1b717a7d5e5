//! Property tests of the quintic transitions (eq 35, SPEC §4) and the leader's nominal paths.
//!
//! Every property states its tolerance next to the assertion.

use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::kinematics::Kinematics;
use tvset::path::{LeaderPath, Line, Path, Sinusoid, Waypoints};
use tvset::quintic::Quintic;

/// Failures are persisted in `proptest-regressions/<file>.txt` at the package root.
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/core_quintic_path.txt",
        ))),
        ..ProptestConfig::default()
    }
}

fn vec2(r: f64) -> impl Strategy<Value = Vector2<f64>> {
    (-r..r, -r..r).prop_map(|(x, y)| Vector2::new(x, y))
}

fn kinematics() -> impl Strategy<Value = Kinematics> {
    (vec2(100.0), vec2(20.0), vec2(10.0)).prop_map(|(p, v, a)| Kinematics::new(p, v, a))
}

/// The derivative of `f` at `t` by the five-point stencil (exact for polynomials of degree ≤ 4).
fn d5<F: Fn(f64) -> Vector2<f64>>(f: F, t: f64, h: f64) -> Vector2<f64> {
    (8.0 * (f(t + h) - f(t - h)) - (f(t + 2.0 * h) - f(t - 2.0 * h))) / (12.0 * h)
}

/// `Σ |b_k|`, the sizes of the normalised-time terms of one transition: `|p0| + |p1| + |v0|T +
/// |v1|T + |a0|T² + |a1|T²`.
fn size(s: &Kinematics, e: &Kinematics, t: f64) -> f64 {
    s.pos.norm() + e.pos.norm() + (s.vel.norm() + e.vel.norm()) * t + (s.acc.norm() + e.acc.norm()) * t * t
}

proptest! {
    #![proptest_config(config(2000))]

    /// Boundary conditions of eq 35 at both ends: position, velocity and acceleration to 1e-12
    /// relative, where "relative" is to the size `S` of the terms of the polynomial in the
    /// derivative's units: `S/T^d` for derivative order `d`.
    #[test]
    fn quintic_boundary_conditions(t0 in -100.0..100.0f64, texp in -2.0..2.0f64, s in kinematics(), e in kinematics()) {
        let dur = 10f64.powf(texp);
        let t1 = t0 + dur;
        let q = Quintic::new(t0, t1, &s, &e).unwrap();
        let dur = t1 - t0;
        let sz = size(&s, &e, dur);
        let tol = [1e-12 * sz, 1e-12 * sz / dur, 1e-12 * sz / (dur * dur)];
        for (at, want) in [(t0, &s), (t1, &e)] {
            let k = q.eval(at);
            prop_assert!((k.pos - want.pos).norm() <= tol[0], "pos at {at}: {} vs {}", k.pos, want.pos);
            prop_assert!((k.vel - want.vel).norm() <= tol[1], "vel at {at}: {} vs {}", k.vel, want.vel);
            prop_assert!((k.acc - want.acc).norm() <= tol[2], "acc at {at}: {} vs {}", k.acc, want.acc);
        }
        prop_assert_eq!(q.t0(), t0);
        prop_assert!((q.t1() - t1).abs() <= 2.0 * f64::EPSILON * t1.abs().max(t0.abs()));
    }

    /// Inside the transition: the paper's coefficients `a_k` reproduce `eval` (1e-12 of `S`);
    /// velocity is the derivative of position (five-point stencil, step `h ≤ T/200`, a power of two: truncation
    /// `h⁴|x⁽⁵⁾|/30 ≤ 4(1/200)⁴|b5|/T ≤ 3e-8·S/T` since `|b5| ≤ 10 S`, rounding ~ε·S/h: tolerance
    /// 1e-7·S/T); acceleration and jerk are the derivatives of the velocity (a quartic) and the
    /// acceleration (a cubic), on which the stencil is exact: tolerance 1e-10·S/T^d, rounding only.
    #[test]
    fn quintic_derivatives(t0 in -100.0..100.0f64, texp in -2.0..2.0f64, frac in 0.0..1.0f64, s in kinematics(), e in kinematics()) {
        let dur = 10f64.powf(texp);
        let t1 = t0 + dur;
        let q = Quintic::new(t0, t1, &s, &e).unwrap();
        let dur = t1 - t0;
        let sz = size(&s, &e, dur);
        // Step a power of two and `t` a multiple of it, so that the stencil's times are exact.
        let h = 2f64.powi((dur / 200.0).log2().floor() as i32);
        let t = ((t0 + frac * dur) / h).round() * h;
        let k = q.eval(t);

        let a = q.coefficients();
        let dt = t - t0;
        let poly = a.iter().rev().fold(Vector2::zeros(), |acc, c| acc * dt + c);
        prop_assert!((poly - k.pos).norm() <= 1e-12 * sz, "coefficients {poly} vs eval {}", k.pos);

        let vel = d5(|x| q.eval(x).pos, t, h);
        let acc = d5(|x| q.eval(x).vel, t, h);
        let jerk = d5(|x| q.eval(x).acc, t, h);
        prop_assert!((k.vel - vel).norm() <= 1e-7 * sz / dur, "vel {} vs fd {vel}", k.vel);
        prop_assert!((k.acc - acc).norm() <= 1e-10 * sz / dur.powi(2), "acc {} vs fd {acc}", k.acc);
        let j = q.jerk(t);
        prop_assert!((j - jerk).norm() <= 1e-10 * sz / dur.powi(3), "jerk {j} vs fd {jerk}");
    }

    /// Invalid durations and data are errors (SPEC §4).
    #[test]
    fn quintic_rejects_bad_input(t0 in -100.0..100.0f64, back in 0.0..10.0f64, s in kinematics(), e in kinematics()) {
        prop_assert!(Quintic::new(t0, t0 - back, &s, &e).is_err());
        let bad = Kinematics { acc: Vector2::new(f64::NAN, 0.0), ..s };
        prop_assert!(Quintic::new(t0, t0 + 1.0, &bad, &e).is_err());
        prop_assert!(Quintic::new(t0, f64::INFINITY, &s, &e).is_err());
    }
}

/// Random waypoints: 2–8 knots, time steps in [0.2, 5], points in ±50.
fn waypoints() -> impl Strategy<Value = (Vec<f64>, Vec<Vector2<f64>>)> {
    (2usize..=8).prop_flat_map(|n| {
        (-20.0..20.0f64, prop::collection::vec(0.2..5.0f64, n - 1), prop::collection::vec(vec2(50.0), n)).prop_map(
            |(t0, steps, pts)| {
                let mut times = vec![t0];
                for s in steps {
                    let last = *times.last().unwrap();
                    times.push(last + s);
                }
                (times, pts)
            },
        )
    })
}

proptest! {
    #![proptest_config(config(1000))]

    /// The natural cubic spline through timed waypoints: it interpolates the knots (1e-12 of the
    /// size `S = max|p| + max|acc|·max h²`), is C² at interior knots, has zero acceleration at
    /// both ends and continues along the end tangents. The left limits at a knot are obtained by
    /// exact polynomial extrapolation from four samples inside the left segment (the pieces are
    /// cubic: weights 4, −6, 4, −1 for position; 3, −3, 1 for velocity; 2, −1 for acceleration),
    /// and compared with the value at the knot: tolerance 1e-10·S/h^d.
    #[test]
    fn spline_interpolates_and_is_c2((times, pts) in waypoints()) {
        let w = Waypoints::new(times.clone(), pts.clone()).unwrap();
        let n = times.len();
        let hmax = times.windows(2).map(|x| x[1] - x[0]).fold(0.0, f64::max);
        let hmin = times.windows(2).map(|x| x[1] - x[0]).fold(f64::INFINITY, f64::min);
        let amax = times.iter().map(|&t| w.sample(t).acc.norm()).fold(0.0, f64::max);
        let pmax = pts.iter().map(|p| p.norm()).fold(0.0, f64::max);
        let sz = pmax + amax * hmax * hmax + 1.0;
        for (t, p) in times.iter().zip(&pts) {
            let k = w.sample(*t);
            prop_assert!((k.pos - p).norm() <= 1e-12 * sz, "knot {t}: {} vs {p}", k.pos);
        }
        let tol = |d: i32| 1e-10 * sz / hmin.powi(d);
        for i in 1..n {
            let tk = times[i];
            let dl = (tk - times[i - 1]) / 8.0;
            let left: Vec<Kinematics> = (1..=4).map(|j| w.sample(tk - j as f64 * dl)).collect();
            let pos_l = 4.0 * left[0].pos - 6.0 * left[1].pos + 4.0 * left[2].pos - left[3].pos;
            let vel_l = 3.0 * left[0].vel - 3.0 * left[1].vel + left[2].vel;
            let acc_l = 2.0 * left[0].acc - left[1].acc;
            let at = w.sample(tk);
            prop_assert!((pos_l - at.pos).norm() <= tol(0), "pos jumps at knot {i}: {pos_l} vs {}", at.pos);
            prop_assert!((vel_l - at.vel).norm() <= tol(1), "vel jumps at knot {i}: {vel_l} vs {}", at.vel);
            if i < n - 1 {
                prop_assert!((acc_l - at.acc).norm() <= tol(2), "acc jumps at knot {i}: {acc_l} vs {}", at.acc);
            } else {
                // Natural end: the left limit of the acceleration is 0 and so is the extension's.
                prop_assert!(acc_l.norm() <= tol(2), "acc at the end: {acc_l}");
                prop_assert_eq!(at.acc, Vector2::zeros());
            }
        }
        // Natural start, and the linear extensions before and after.
        let t0 = times[0];
        prop_assert!(w.sample(t0 + 1e-12).acc.norm() <= tol(2));
        let (k0, kn) = (w.sample(t0), w.sample(times[n - 1]));
        for dt in [0.5, 3.0] {
            let before = w.sample(t0 - dt);
            prop_assert!((before.pos - (k0.pos - dt * k0.vel)).norm() <= 1e-12 * (sz + dt * k0.vel.norm()));
            prop_assert_eq!(before.vel, k0.vel);
            let after = w.sample(times[n - 1] + dt);
            prop_assert!((after.pos - (kn.pos + dt * kn.vel)).norm() <= 1e-12 * (sz + dt * kn.vel.norm()));
            prop_assert_eq!(after.vel, kn.vel);
        }
    }

    /// Inside each spline segment velocity and acceleration are the derivatives of position and
    /// velocity: five-point stencil with step `h` = a quarter of the distance to the nearer knot
    /// (exact on the cubic pieces, so only rounding ~ε·S/h^d remains, `S = 1 + max|p|`):
    /// tolerance 1e-9·(S/h + |v|) for velocity and 1e-9·(|v|/h + S/h² + |a|) for acceleration.
    #[test]
    fn spline_derivatives((times, pts) in waypoints(), seg in any::<prop::sample::Index>(), frac in 0.1..0.9f64) {
        let w = Waypoints::new(times.clone(), pts.clone()).unwrap();
        let i = seg.index(times.len() - 1);
        let (ta, tb) = (times[i], times[i + 1]);
        let t = ta + frac * (tb - ta);
        let h = (t - ta).min(tb - t) / 4.0;
        let k = w.sample(t);
        let pmax = pts.iter().map(|p| p.norm()).fold(0.0, f64::max) + 1.0;
        let vel = d5(|x| w.sample(x).pos, t, h);
        let acc = d5(|x| w.sample(x).vel, t, h);
        prop_assert!((k.vel - vel).norm() <= 1e-9 * (pmax / h + k.vel.norm()), "vel {} vs fd {vel}", k.vel);
        prop_assert!((k.acc - acc).norm() <= 1e-9 * (k.vel.norm() / h + pmax / (h * h) + k.acc.norm()), "acc {} vs fd {acc}", k.acc);
    }

    /// The sinusoid `x = x0 + speed·t`, `y = y0 + amplitude·sin(frequency·t)` and the line: the
    /// formula, and velocity/acceleration against five-point differences with step 1e-3
    /// (truncation ≤ h⁴·A w⁵/30 < 1e-12, rounding ~ε·|p|/h: tolerance 1e-9·(1 + |p|)), and the
    /// `LeaderPath` enum dispatches to the same values.
    #[test]
    fn sinusoid_and_line(
        origin in vec2(50.0), speed in -3.0..3.0f64, amp in -5.0..5.0f64, freq in -2.0..2.0f64, t in -50.0..50.0f64,
        vel in vec2(5.0),
    ) {
        let sp = Sinusoid::new(origin, speed, amp, freq).unwrap();
        let k = sp.sample(t);
        let want = origin + Vector2::new(speed * t, amp * (freq * t).sin());
        prop_assert!((k.pos - want).norm() <= 1e-13 * (1.0 + want.norm() + (speed * t).abs()));
        let h = 1e-3;
        let scale = 1.0 + k.pos.norm() + (speed * t).abs();
        let v = d5(|x| sp.sample(x).pos, t, h);
        let a = d5(|x| sp.sample(x).vel, t, h);
        prop_assert!((k.vel - v).norm() <= 1e-9 * scale, "sinusoid vel {} vs fd {v}", k.vel);
        prop_assert!((k.acc - a).norm() <= 1e-9 * (1.0 + k.vel.norm()), "sinusoid acc {} vs fd {a}", k.acc);
        prop_assert_eq!(LeaderPath::Sinusoid(sp).sample(t), k);

        let line = Line::new(origin, vel).unwrap();
        let kl = line.sample(t);
        prop_assert!((kl.pos - (origin + vel * t)).norm() <= 1e-14 * (origin.norm() + vel.norm() * t.abs()));
        prop_assert_eq!(kl.vel, vel);
        prop_assert_eq!(kl.acc, Vector2::zeros());
        let v = d5(|x| line.sample(x).pos, t, h);
        prop_assert!((v - vel).norm() <= 1e-9 * (1.0 + kl.pos.norm()));
        prop_assert_eq!(LeaderPath::Line(line).sample(t), kl);
    }
}

#[test]
fn paper_sinusoid_is_the_papers_leader() {
    // x_L = t, y_L = 2 sin(0.3 t) (Section IV): exact to 1 ulp of the formula.
    let p = Sinusoid::paper();
    for i in 0..100 {
        let t = i as f64 * 0.8;
        let k = p.sample(t);
        assert!((k.pos - Vector2::new(t, 2.0 * (0.3 * t).sin())).norm() <= 1e-14 * (1.0 + t));
        assert!((k.vel - Vector2::new(1.0, 0.6 * (0.3 * t).cos())).norm() <= 1e-15);
        assert!((k.acc - Vector2::new(0.0, -0.18 * (0.3 * t).sin())).norm() <= 1e-15);
    }
}
