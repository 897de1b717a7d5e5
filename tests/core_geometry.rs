//! Property tests of the ellipse (eq 14, SPEC §5) and the limit-cycle field (eqs 16–20,
//! Lemma 3.1, SPEC §3).
//!
//! Every property states its tolerance next to the assertion.

use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::ellipse::Ellipse;
use tvset::limit_cycle::LimitCycle;

/// Failures are persisted in `proptest-regressions/<file>.txt` at the package root.
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/core_geometry.txt"))),
        ..ProptestConfig::default()
    }
}

/// A random ellipse: centre in ±20, semi-axes in [0.3, 8] (any order), any orientation.
fn ellipse() -> impl Strategy<Value = Ellipse> {
    (-20.0..20.0f64, -20.0..20.0f64, 0.3..8.0f64, 0.3..8.0f64, -4.0..4.0f64)
        .prop_map(|(x, y, a, b, phi)| Ellipse::new(Vector2::new(x, y), a, b, phi).unwrap())
}

/// A random angular rate, either sense, |ω| ∈ [0.05, 3].
fn omega() -> impl Strategy<Value = f64> {
    (0.05..3.0f64, any::<bool>()).prop_map(|(w, neg)| if neg { -w } else { w })
}

fn cycle() -> impl Strategy<Value = LimitCycle> {
    (ellipse(), omega()).prop_map(|(e, w)| LimitCycle::new(e, w).unwrap())
}

/// The point at unit-frame radius `rho` and angle `theta`, built from eq 14's rotation by hand.
fn point_at(e: &Ellipse, rho: f64, theta: f64) -> Vector2<f64> {
    let (c, s) = (e.phi().cos(), e.phi().sin());
    let (u, v) = (rho * theta.cos() * e.a(), rho * theta.sin() * e.b());
    e.center() + Vector2::new(u * c - v * s, u * s + v * c)
}

/// Eq 14 written out independently.
fn level14(e: &Ellipse, p: &Vector2<f64>) -> f64 {
    let (xt, yt) = (p.x - e.center().x, p.y - e.center().y);
    let (c, s) = (e.phi().cos(), e.phi().sin());
    ((xt * c + yt * s) / e.a()).powi(2) + ((-xt * s + yt * c) / e.b()).powi(2) - 1.0
}

/// Norm of `H` (eq 20) bound: `|ω|(a² + b²)/(ab)`.
fn h_scale(lc: &LimitCycle) -> f64 {
    let e = lc.ellipse();
    lc.omega().abs() * (e.a() * e.a() + e.b() * e.b()) / (e.a() * e.b())
}

/// The least level of `n + 1` evenly spaced samples of the segment from `p0` to `p1`.
fn sampled_min_level(e: &Ellipse, p0: &Vector2<f64>, p1: &Vector2<f64>, n: usize) -> f64 {
    (0..=n).map(|i| e.level(&(p0 + (i as f64 / n as f64) * (p1 - p0)))).fold(f64::INFINITY, f64::min)
}

fn rk4(lc: &LimitCycle, p: Vector2<f64>, h: f64) -> Vector2<f64> {
    let k1 = lc.field(&p);
    let k2 = lc.field(&(p + 0.5 * h * k1));
    let k3 = lc.field(&(p + 0.5 * h * k2));
    let k4 = lc.field(&(p + h * k3));
    p + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

proptest! {
    #![proptest_config(config(1000))]

    /// Eq 14, its gradient and the unit-frame maps. Level: 1e-13·(l + 1) + 1e-14 absolute against
    /// the formula written out here. Gradient: central differences with step `h = 1e-5·min(a,b)`,
    /// whose error for this quadratic is pure rounding, ~ε(l+2)/h (`l = |u|² − 1` rounds to
    /// `ε max(1, |u|²)`, which is not small near the centre, where `l + 1` is): tolerance 1e-8
    /// relative to `|∇l| + (l+2)/min(a,b)`. Round trip to_unit/from_unit: 1e-13 of the magnitudes.
    #[test]
    fn level_gradient_and_frames(e in ellipse(), rho in 0.0..4.0f64, theta in -4.0..4.0f64) {
        let p = point_at(&e, rho, theta);
        let l = e.level(&p);
        prop_assert!((l - (rho * rho - 1.0)).abs() <= 1e-12 * (rho * rho + 1.0), "{l} vs {}", rho * rho - 1.0);
        prop_assert!((l - level14(&e, &p)).abs() <= 1e-13 * (l + 1.0) + 1e-14);
        prop_assert_eq!(e.contains(&p), l < 0.0);

        let g = e.gradient(&p);
        let h = 1e-5 * e.a().min(e.b());
        let dx = Vector2::new(h, 0.0);
        let dy = Vector2::new(0.0, h);
        let fd = Vector2::new(
            (e.level(&(p + dx)) - e.level(&(p - dx))) / (2.0 * h),
            (e.level(&(p + dy)) - e.level(&(p - dy))) / (2.0 * h),
        );
        let tol = 1e-8 * (g.norm() + (l + 2.0) / e.a().min(e.b()));
        prop_assert!((g - fd).norm() <= tol, "grad {g} vs fd {fd}");
        let (l2, g2) = e.level_and_gradient(&p);
        prop_assert_eq!(l2, l);
        prop_assert_eq!(g2, g);

        let u = e.to_unit(&p);
        let mag = p.norm() + e.center().norm() + e.a().max(e.b());
        prop_assert!((u - Vector2::new(rho * theta.cos(), rho * theta.sin())).norm() <= 1e-13 * mag / e.a().min(e.b()));
        prop_assert!((e.from_unit(&u) - p).norm() <= 1e-13 * mag);
    }

    /// The field on the ellipse equals the derivative of eq 17 (SPEC §3), computed here by hand:
    /// `ẋ = −ω(a cos φ sin ωt + b sin φ cos ωt)`, `ẏ = ω(−a sin φ sin ωt + b cos φ cos ωt)`.
    /// Tolerance 1e-12·|ω|(a² + b²)·max(a,b)/(ab) (the size of the products in `H x̃`).
    /// `on_cycle` agrees with eq 17 (1e-13 of the size) and its velocity with a central
    /// difference of its position (step 1e-4/|ω|; error ≤ 1e-8 relative, tolerance 1e-7).
    /// The printed eq 18 differs from the true derivative by `2ωb sin φ cos ωt` in `ẋ`; where that
    /// exceeds 1e-6 the field must not match it.
    #[test]
    fn field_is_derivative_of_eq17(lc in cycle(), t in -50.0..50.0f64) {
        let e = lc.ellipse();
        let (a, b, w, phi) = (e.a(), e.b(), lc.omega(), e.phi());
        let (c, s) = (phi.cos(), phi.sin());
        let (sw, cw) = ((w * t).sin(), (w * t).cos());
        let pos = e.center() + Vector2::new(a * c * cw - b * s * sw, a * s * cw + b * c * sw);
        let vel = Vector2::new(-w * (a * c * sw + b * s * cw), w * (-a * s * sw + b * c * cw));
        let size = a.max(b) + e.center().norm();
        let tol = 1e-12 * h_scale(&lc) * size;

        let f = lc.field(&pos);
        prop_assert!((f - vel).norm() <= tol, "field {f} vs d/dt eq17 {vel} (tol {tol})");

        let (p_lib, v_lib) = lc.on_cycle(t);
        prop_assert!((p_lib - pos).norm() <= 1e-13 * size);
        prop_assert!((v_lib - vel).norm() <= 1e-13 * w.abs() * size);
        let dt = 1e-4 / w.abs();
        let fd = (lc.on_cycle(t + dt).0 - lc.on_cycle(t - dt).0) / (2.0 * dt);
        prop_assert!((fd - vel).norm() <= 1e-7 * w.abs() * a.max(b) + 1e-10 * size / dt);

        let printed = Vector2::new(-w * (a * c * sw - b * s * cw), w * (-a * s * sw + b * c * cw));
        let gap = 2.0 * (w * b * s * cw).abs();
        if gap > 1e-6 {
            prop_assert!((f - printed).norm() >= 0.5 * gap, "field matches the misprinted eq 18");
        }
    }

    /// The field of eq 16/20 as `H x̃ − l x̃` with `H` built here from `h11, h12, h21`, the
    /// Jacobian against central differences of the field (step `1e-5·min(a,b)`; the field is
    /// cubic so the truncation error is `h²/6·|f'''|` ≲ 1e-9 relative: tolerance 1e-7 of
    /// `|J| + |f|/min(a,b)`), and the acceleration `J f` against the central difference of `f`
    /// along the flow (same tolerance scaled by `|f|`).
    #[test]
    fn field_and_jacobian(lc in cycle(), rho in 0.0..3.0f64, theta in -4.0..4.0f64) {
        let e = *lc.ellipse();
        let (a, b, w) = (e.a(), e.b(), lc.omega());
        let (c, s) = (e.phi().cos(), e.phi().sin());
        let k = w / (a * b);
        let hm = Matrix2::new(
            k * (a * a - b * b) * s * c, -k * (a * a * c * c + b * b * s * s),
            k * (b * b * c * c + a * a * s * s), -k * (a * a - b * b) * s * c,
        );
        let p = point_at(&e, rho, theta);
        let d = p - e.center();
        let l = level14(&e, &p);
        let f_mine = hm * d - l * d;
        let f = lc.field(&p);
        let fscale = (h_scale(&lc) + l.abs() + 1.0) * (d.norm() + e.center().norm());
        prop_assert!((f - f_mine).norm() <= 1e-13 * fscale, "field {f} vs {f_mine}");

        let (f2, j) = lc.field_and_jacobian(&p);
        prop_assert!((f2 - f).norm() <= 1e-13 * fscale);
        prop_assert_eq!(lc.jacobian(&p), j);

        let h = 1e-5 * a.min(b);
        let dx = Vector2::new(h, 0.0);
        let dy = Vector2::new(0.0, h);
        let cx = (lc.field(&(p + dx)) - lc.field(&(p - dx))) / (2.0 * h);
        let cy = (lc.field(&(p + dy)) - lc.field(&(p - dy))) / (2.0 * h);
        let jfd = Matrix2::from_columns(&[cx, cy]);
        let jscale = j.norm() + fscale / a.min(b);
        prop_assert!((j - jfd).norm() <= 1e-7 * jscale, "J {j} vs fd {jfd}");

        let (v, acc) = lc.velocity_and_acceleration(&p);
        prop_assert_eq!(v, f2);
        prop_assert!((acc - j * f2).norm() <= 1e-13 * j.norm() * f2.norm());
        let tau = h / (f.norm() + 1e-300);
        if f.norm() > 1e-6 {
            let afd = (lc.field(&(p + tau * f)) - lc.field(&(p - tau * f))) / (2.0 * tau);
            prop_assert!((acc - afd).norm() <= 1e-7 * jscale * f.norm(), "acc {acc} vs fd {afd}");
        }
    }
}

proptest! {
    #![proptest_config(config(200))]

    /// Lemma 3.1 in the exact form of SPEC §3: from outside, `l` decreases monotonically to 0 and
    /// follows `l(t) = K e^{−2t}/(1 − K e^{−2t})`, `K = l0/(1 + l0)`; from inside (not the centre)
    /// it rises monotonically to 0 the same way; no solution crosses the ellipse. RK4 with
    /// `h = min(0.02/|ω|, 0.02/(2(2|l0| + 1) + 1))` (RK4 is affine-invariant, and in the unit frame
    /// the motion is a rotation at rate ω plus the radial approach at rate ≤ 2(2l + 1)), so the
    /// accumulated error is ≲ 1e-9 relative: tolerance 1e-7·(1 + |l0|) against the closed form.
    /// Monotonicity to 1e-14·(|l| + 1) per step.
    #[test]
    fn level_follows_closed_form(lc in cycle(), rho in prop_oneof![1.02..5.0f64, 0.05..0.98f64], theta in -4.0..4.0f64) {
        let e = *lc.ellipse();
        let p0 = point_at(&e, rho, theta);
        let l0 = e.level(&p0);
        let outside = l0 > 0.0;
        let h = (0.02 / lc.omega().abs()).min(0.02 / (2.0 * (2.0 * l0.abs() + 1.0) + 1.0));
        let t_end = if outside { 4.0 } else { 4.0 - rho.ln() };
        let n = (t_end / h).ceil() as usize;
        let h = t_end / n as f64;
        let mut p = p0;
        let mut l_prev = l0;
        for i in 1..=n {
            p = rk4(&lc, p, h);
            let l = e.level(&p);
            let t = i as f64 * h;
            let closed = LimitCycle::level_after(l0, t);
            prop_assert!((l - closed).abs() <= 1e-7 * (1.0 + l0.abs()), "t = {t}: l = {l}, closed form {closed}");
            let slack = 1e-14 * (l.abs() + 1.0);
            if outside {
                prop_assert!(l <= l_prev + slack, "l rose from {l_prev} to {l} at t = {t}");
                prop_assert!(l > -slack, "crossed into the ellipse: l = {l}");
            } else {
                prop_assert!(l >= l_prev - slack, "l fell from {l_prev} to {l} at t = {t}");
                prop_assert!(l < slack, "crossed out of the ellipse: l = {l}");
            }
            l_prev = l;
        }
        // Converged: |l(T)| = |K| e^{−2T}/|1 − K e^{−2T}| ≤ e^{−8}(1 + …) here.
        prop_assert!(l_prev.abs() <= 1e-3 * (1.0 + l0.abs()), "l(T) = {l_prev}");
        // The closed form itself: l(0) = l0 (to 4ε(1 + |l0|)²: `1 − K` with `K = l0/(1 + l0)` loses
        // the bits of `1/(1 + l0)` for large l0) and l̇ = −2 l (l + 1) (central difference, 1e-6).
        let err0 = (LimitCycle::level_after(l0, 0.0) - l0).abs();
        prop_assert!(err0 <= 4.0 * f64::EPSILON * (1.0 + l0.abs()).powi(2), "l(0) - l0 = {err0}");
        let (t, dt) = (0.3, 1e-5);
        let lt = LimitCycle::level_after(l0, t);
        let ld = (LimitCycle::level_after(l0, t + dt) - LimitCycle::level_after(l0, t - dt)) / (2.0 * dt);
        prop_assert!((ld + 2.0 * lt * (lt + 1.0)).abs() <= 1e-6 * (1.0 + (lt * (lt + 1.0)).abs()));
    }
}

proptest! {
    #![proptest_config(config(300))]

    /// The segment test against 10,001 samples of the segment (SPEC §5). Between samples spaced
    /// `Δ = 1e-4` the level (a quadratic `A s² + …` in the segment parameter) dips below the
    /// sampled minimum by at most `A Δ²/4`; cases whose sampled minimum is within
    /// `1e-9 + A Δ²/2` of 0 (near tangency) are skipped. Otherwise the answer must be
    /// "passes through" exactly when the sampled minimum is negative.
    #[test]
    fn segment_matches_dense_sampling(
        e in ellipse(), r0 in 0.0..3.0f64, t0 in -4.0..4.0f64, r1 in 0.0..3.0f64, t1 in -4.0..4.0f64,
        degenerate in prop::bool::weighted(0.05),
    ) {
        let p0 = point_at(&e, r0, t0);
        let p1 = if degenerate { p0 } else { point_at(&e, r1, t1) };
        let n = 10_000;
        let min_l = sampled_min_level(&e, &p0, &p1, n);
        let du = e.to_unit(&p1) - e.to_unit(&p0);
        let a = du.norm_squared();
        let delta = 1.0 / n as f64;
        let margin = 1e-9 + a * delta * delta / 2.0;
        prop_assume!(min_l.abs() > margin);
        let hits = e.segment_hits_interior(&p0, &p1);
        prop_assert_eq!(hits, min_l < 0.0, "min sampled level {}", min_l);
        prop_assert_eq!(e.segment_hits_interior(&p1, &p0), hits);
        if !degenerate {
            // The interval, where it exists, holds the interior samples and only those (the
            // margin again).
            if let Some((lo, hi)) = e.line_interior_interval(&p0, &p1) {
                prop_assert!(lo < hi);
                let mid = 0.5 * (lo + hi);
                prop_assert!(e.level(&(p0 + mid * (p1 - p0))) < 0.0);
            }
        }
    }

    /// `Ellipse::segment_min_level` against the same 10,001 samples: the sampled minimum lies
    /// at or above it (up to rounding of the levels, `1e-12` relative) and at most `A Δ²/4`
    /// above it (the quadratic's dip between two samples `Δ` apart), and a segment passes
    /// through the interior exactly when it is negative (away from tangency, as above).
    #[test]
    fn segment_min_level_matches_dense_sampling(
        e in ellipse(), r0 in 0.0..3.0f64, t0 in -4.0..4.0f64, r1 in 0.0..3.0f64, t1 in -4.0..4.0f64,
        degenerate in prop::bool::weighted(0.05),
    ) {
        let p0 = point_at(&e, r0, t0);
        let p1 = if degenerate { p0 } else { point_at(&e, r1, t1) };
        let n = 10_000;
        let min_l = sampled_min_level(&e, &p0, &p1, n);
        let m = e.segment_min_level(&p0, &p1);
        let a = (e.to_unit(&p1) - e.to_unit(&p0)).norm_squared();
        let delta = 1.0 / n as f64;
        let round = 1e-12 * (1.0 + min_l.abs() + a);
        prop_assert!(min_l >= m - round, "sampled {} below the minimum {}", min_l, m);
        prop_assert!(min_l - m <= a * delta * delta / 4.0 + round, "sampled {} far above {}", min_l, m);
        prop_assert!((e.segment_min_level(&p1, &p0) - m).abs() <= round, "not symmetric");
        if min_l.abs() > 1e-9 + a * delta * delta / 2.0 {
            prop_assert_eq!(m < 0.0, e.segment_hits_interior(&p0, &p1));
        }
    }

    /// A segment from a point exactly on the ellipse (axis-aligned, `φ = 0`, a dyadic semi-axis
    /// so that the end point's level is exactly 0): pointing outwards it does not pass through,
    /// pointing inwards it does; the tangent direction does not.
    #[test]
    fn segment_from_point_on_ellipse(
        cx in -20i32..20, cy in -20i32..20, ka in -2i32..3, kb in -2i32..3, dx in 0.01..5.0f64, dy in -5.0..5.0f64,
        side in any::<bool>(),
    ) {
        let (a, b) = (2f64.powi(ka), 2f64.powi(kb));
        let e = Ellipse::new(Vector2::new(cx as f64, cy as f64), a, b, 0.0).unwrap();
        let sx = if side { 1.0 } else { -1.0 };
        let p0 = Vector2::new(cx as f64 + sx * a, cy as f64);
        prop_assert_eq!(e.level(&p0), 0.0);
        prop_assert!(!e.segment_hits_interior(&p0, &(p0 + Vector2::new(sx * dx, dy))));
        prop_assert!(e.segment_hits_interior(&p0, &(p0 + Vector2::new(-sx * dx, dy))));
        prop_assert!(!e.segment_hits_interior(&p0, &(p0 + Vector2::new(0.0, dy))));
        prop_assert!(!e.segment_hits_interior(&p0, &p0));
    }
}

proptest! {
    #![proptest_config(config(48))]

    /// `LimitCycle::rk4_settles_inside` against RK4 of the ellipse's own field in absolute
    /// coordinates (this file's `rk4`), started on the ellipse and run for `60/dt` steps (the
    /// approach runs at rate `2(l + 1)`, at least 1 above `l = −0.5`). Where it says the
    /// solutions settle inside, the integrated level is within `1e-6 + 1e-3|l|` of the level
    /// it gives (below −0.5, where the approach slows toward the centre, only below −0.5 too);
    /// where it says they do not, the integrated level stays above `−1.05e-2` (the tolerance,
    /// `RK4_CYCLE_TOLERANCE`, and 5 % for the end of the approach) over the last
    /// tenth of the run. `ω dt` from 0.01 to 1.5 rad per step, `dt` from 0.004 to 0.05, any
    /// ellipse (the unit frame makes the answer independent of it).
    #[test]
    fn rk4_settled_level_matches_integration(
        e in ellipse(), theta in 0.01..1.5f64, dt in 0.004..0.05f64, neg in any::<bool>(), start in -4.0..4.0f64,
    ) {
        let omega = if neg { -theta / dt } else { theta / dt };
        let lc = LimitCycle::new(e, omega).unwrap();
        let n = (60.0 / dt).ceil() as usize;
        let mut p = point_at(&e, 1.0, start);
        let mut low = f64::INFINITY;
        for i in 0..n {
            p = rk4(&lc, p, dt);
            if i >= n - n / 10 {
                low = low.min(level14(&e, &p));
            }
        }
        let end = level14(&e, &p);
        match lc.rk4_settles_inside(dt) {
            Some(l) if l < -0.5 => prop_assert!(end < -0.5, "ω dt = {theta}: said {l}, ended at {end}"),
            Some(l) => {
                prop_assert!(l < -tvset::limit_cycle::RK4_CYCLE_TOLERANCE);
                prop_assert!((end - l).abs() <= 1e-6 + 1e-3 * l.abs(), "ω dt = {theta}, dt = {dt}: said {l}, ended at {end}");
            }
            None => prop_assert!(
                low >= -1.05 * tvset::limit_cycle::RK4_CYCLE_TOLERANCE,
                "ω dt = {theta}, dt = {dt}: said on or outside, went down to {low}"
            ),
        }
    }
}
