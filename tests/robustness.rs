//! Robustness: random bytes at the scenario parsers and extreme floats (NaN, ±inf, ±1e300,
//! subnormals, 0, −0) at the public Rust API. Every property is "no panic, and either `Ok` with
//! finite outputs or an `Err` that names the field"; each test says which entry point and which
//! field names it accepts. (The fuzz targets in `fuzz/` check the same properties with coverage
//! guidance; these run in the normal test suite.)

mod common;

use nalgebra::{Vector2, Vector4};
use proptest::prelude::*;
use tvset::control::FormationController;
use tvset::ellipse::Ellipse;
use tvset::enclosing::{enclosing_ellipse, FitOptions};
use tvset::error::Error;
use tvset::limit_cycle::LimitCycle;
use tvset::quintic::{Kinematics, Quintic};
use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};

/// Extreme and ordinary floats: the specials, any bit pattern, and plain numbers.
fn extreme() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => prop::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            1e-300,
            5e-324,
            -5e-324,
            f64::MIN_POSITIVE / 4.0,
            0.0,
            -0.0,
        ]),
        1 => any::<f64>(),
        3 => -100.0..100.0f64,
    ]
}

/// Zero or a magnitude in `[1e-30, 1e30]`: no intermediate of the API can overflow.
fn moderate(x: f64) -> bool {
    x == 0.0 || (x.is_finite() && (1e-30..=1e30).contains(&x.abs()))
}

/// A small valid scenario.
const BASE: &str = common::SMALL_SCENARIO;

/// An error's message must name `field` (or, for the listed variants, what they name instead).
fn assert_names(err: &Error, field: &str) -> Result<(), TestCaseError> {
    let msg = err.to_string();
    prop_assert!(msg.contains(field), "error {msg:?} does not name `{field}`");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Random bytes (as lossy UTF-8) never panic the JSON or TOML parser; an error is a
    /// `Scenario` error with a non-empty path and message.
    #[test]
    fn parsers_survive_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let text = String::from_utf8_lossy(&bytes);
        for r in [Scenario::from_json(&text), Scenario::from_toml(&text)] {
            match r {
                Ok(s) => prop_assert!(!s.followers.is_empty()),
                Err(Error::Scenario { path, message }) => prop_assert!(!path.is_empty() && !message.is_empty()),
                Err(other) => prop_assert!(false, "not a scenario error: {other:?}"),
            }
        }
    }

    /// A valid scenario with random bytes overwritten (JSON and its TOML form) never panics the
    /// parsers; an `Ok` result validated, so it builds its model.
    #[test]
    fn parsers_survive_mutated_scenarios(edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8)) {
        let toml = Scenario::from_json(BASE).unwrap().to_toml().unwrap();
        for (text, is_toml) in [(BASE.to_string(), false), (toml, true)] {
            let mut bytes = text.into_bytes();
            for (i, b) in &edits {
                let k = i.index(bytes.len());
                bytes[k] = *b;
            }
            let text = String::from_utf8_lossy(&bytes);
            let r = if is_toml { Scenario::from_toml(&text) } else { Scenario::from_json(&text) };
            match r {
                Ok(s) => prop_assert!(s.model().is_ok()),
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            }
        }
    }

    /// `Ellipse::new` is `Ok` exactly for a finite centre and angle and finite `a, b > 0` with
    /// finite, non-zero `1/a²`, `1/b²`; otherwise the error names `center[k]`, `a`, `b` or `phi`. Level, gradient, segment and interval queries at extreme points never panic,
    /// and are finite at moderate points of a moderate ellipse.
    #[test]
    fn ellipse_accepts_exactly_valid_input(cx in extreme(), cy in extreme(), a in extreme(), b in extreme(),
                                           phi in extreme(), px in extreme(), py in extreme(), qx in extreme(), qy in extreme()) {
        let valid = cx.is_finite() && cy.is_finite() && phi.is_finite() && a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0
            && (1.0 / (a * a)).is_finite() && (1.0 / (b * b)).is_finite() && 1.0 / (a * a) > 0.0 && 1.0 / (b * b) > 0.0;
        match Ellipse::new(Vector2::new(cx, cy), a, b, phi) {
            Ok(e) => {
                prop_assert!(valid, "accepted a = {a}, b = {b}, phi = {phi}, centre ({cx}, {cy})");
                let (p, q) = (Vector2::new(px, py), Vector2::new(qx, qy));
                let l = e.level(&p);
                let g = e.gradient(&p);
                let _ = e.segment_hits_interior(&p, &q);
                if let Some((lo, hi)) = e.line_interior_interval(&p, &q) {
                    prop_assert!(lo <= hi);
                }
                if [cx, cy, a, b, phi, px, py].into_iter().all(moderate) && a.min(b) >= 1e-15 && a.max(b) <= 1e15 {
                    prop_assert!(l.is_finite() && g.iter().all(|v| v.is_finite()), "l = {l}, grad = {g}");
                }
            }
            Err(err) => {
                prop_assert!(!valid, "rejected a valid ellipse: {err}");
                let msg = err.to_string();
                prop_assert!(["center[0]", "center[1]", "`a`", "`b`", "phi"].iter().any(|n| msg.contains(n)), "{msg}");
            }
        }
    }

    /// `LimitCycle::new` with an extreme `omega` is `Ok` only with a finite `H` (its field at a
    /// moderate point of a moderate, well-proportioned ellipse is then finite), otherwise the
    /// error names `omega`.
    #[test]
    fn limit_cycle_rejects_or_stays_finite(a in 0.1..10.0f64, b in 0.1..10.0f64, phi in -4.0..4.0f64,
                                          omega in extreme(), px in extreme(), py in extreme()) {
        let e = Ellipse::new(Vector2::new(1.0, -2.0), a, b, phi).unwrap();
        match LimitCycle::new(e, omega) {
            Ok(lc) => {
                prop_assert!(omega.is_finite() && omega != 0.0);
                prop_assert!(lc.h_matrix().iter().all(|v| v.is_finite()));
                let (f, j) = lc.field_and_jacobian(&Vector2::new(px, py));
                if moderate(px) && moderate(py) && px.abs().max(py.abs()) <= 1e60f64.powf(1.0 / 3.0) && moderate(omega) {
                    prop_assert!(f.iter().chain(j.iter()).all(|v| v.is_finite()), "f = {f}, J = {j}");
                }
            }
            Err(err) => {
                prop_assert!(!(omega.is_finite() && omega != 0.0 && omega.abs() < 1e300), "rejected omega = {omega}");
                assert_names(&err, "omega")?;
            }
        }
    }

    /// `Quintic::new` is `Ok` only for finite times with `t1 > t0` and finite kinematics, and then
    /// samples finitely on `[t0, t1]` for moderate data; an error names `t0`, `t1`, `t1 - t0`,
    /// `start.…` or `end.…`.
    #[test]
    fn quintic_rejects_or_stays_finite(t0 in extreme(), t1 in extreme(), k in prop::collection::vec(extreme(), 12), s in 0.0..=1.0f64) {
        let v = |i: usize| Vector2::new(k[i], k[i + 1]);
        let (start, end) = (Kinematics::new(v(0), v(2), v(4)), Kinematics::new(v(6), v(8), v(10)));
        match Quintic::new(t0, t1, &start, &end) {
            Ok(q) => {
                prop_assert!(t0.is_finite() && t1.is_finite() && t1 > t0 && start.is_finite() && end.is_finite());
                let small = |x: f64| moderate(x) && x.abs() <= 1e6;
                if k.iter().chain([t0, t1].iter()).all(|&x| small(x)) && t1 - t0 >= 1e-3 {
                    let sample = q.eval(t0 + s * (t1 - t0));
                    prop_assert!(sample.is_finite(), "{sample:?}");
                }
            }
            Err(err) => {
                let msg = err.to_string();
                prop_assert!(["`t0`", "`t1`", "t1 - t0", "start.", "end."].iter().any(|n| msg.contains(n)), "{msg}");
            }
        }
    }

    /// `FormationController::new` is `Ok` exactly for finite `gamma ∈ (0, 1]` and finite
    /// `c0 > 0` (else the error names the gain); `control` at extreme states never panics, and is
    /// finite when every input is moderate.
    #[test]
    fn controller_rejects_or_stays_finite(gamma in extreme(), c0 in extreme(), x in prop::collection::vec(extreme(), 14)) {
        let valid = gamma.is_finite() && gamma > 0.0 && gamma <= 1.0 && c0.is_finite() && c0 > 0.0;
        match FormationController::new(gamma, c0) {
            Ok(c) => {
                prop_assert!(valid);
                let v4 = |i: usize| Vector4::new(x[i], x[i + 1], x[i + 2], x[i + 3]);
                let u = c.control(&v4(0), &v4(4), &v4(8), &Vector2::new(x[12], x[13]));
                if x.iter().chain([gamma, c0].iter()).all(|&v| moderate(v)) {
                    prop_assert!(u.iter().all(|v| v.is_finite()), "u = {u} for {x:?}");
                }
            }
            Err(err) => {
                prop_assert!(!valid, "rejected gamma = {gamma}, c0 = {c0}");
                let msg = err.to_string();
                prop_assert!(msg.contains("gamma") || msg.contains("c0"), "{msg}");
            }
        }
    }

    /// `enclosing_ellipse` over points with extreme coordinates never panics; an `Ok` fit is a
    /// finite ellipse holding every point (for moderate points), an error names `points`.
    #[test]
    fn enclosing_fit_rejects_or_contains(coords in prop::collection::vec(extreme(), 0..24)) {
        let pts: Vec<Vector2<f64>> = coords.chunks_exact(2).map(|c| Vector2::new(c[0], c[1])).collect();
        let opts = FitOptions { max_iterations: 2000, ..FitOptions::default() };
        match enclosing_ellipse(&pts, &opts) {
            Ok(e) => {
                prop_assert!(e.a().is_finite() && e.b().is_finite() && e.center().iter().all(|v| v.is_finite()));
                if coords.iter().all(|&c| moderate(c)) {
                    for p in &pts {
                        prop_assert!(e.level(p) <= 1e-9, "point {p} outside the fit: l = {}", e.level(p));
                    }
                }
            }
            Err(err) => assert_names(&err, "points")?,
        }
    }

    /// The paper-like base scenario with one numeric field replaced by an extreme value, through
    /// TOML (which can hold NaN and inf): either an error naming that field (or, for geometry and
    /// states, what it collides with: an obstacle overlap, a start inside, a divergence), or a
    /// valid scenario whose short run ends in a divergence error or finite numbers only.
    #[test]
    fn scenario_with_one_extreme_field(field in 0usize..12, value in extreme()) {
        let mut s = Scenario::from_json(BASE).unwrap();
        let (path, slot): (&str, &mut f64) = match field {
            0 => ("followers[0].offset[1]", &mut s.followers[0].offset[1]),
            1 => ("followers[0].initial_state[0]", &mut s.followers[0].initial_state[0]),
            2 => ("followers[0].initial_state[3]", &mut s.followers[0].initial_state[3]),
            3 => ("controller.gamma", &mut s.controller.gamma),
            4 => ("controller.c0", &mut s.controller.c0),
            5 => ("obstacles[0].center[0]", &mut s.obstacles[0].center[0]),
            6 => ("obstacles[0].a", &mut s.obstacles[0].a),
            7 => ("obstacles[0].phi", &mut s.obstacles[0].phi),
            8 => ("obstacles[0].omega", s.obstacles[0].omega.as_mut().unwrap()),
            9 => ("avoidance.lookahead", &mut s.avoidance.lookahead),
            10 => ("simulation.dt", &mut s.simulation.dt),
            _ => ("simulation.t_end", &mut s.simulation.t_end),
        };
        *slot = value;
        let text = s.to_toml().unwrap();
        match Scenario::from_toml(&text) {
            Ok(parsed) => {
                prop_assert!(value.is_finite(), "{path} = {value} accepted");
                let opts = SimOptions { t_end: parsed.simulation.t_end.min(0.5), ..parsed.simulation.options() };
                let steps = opts.t_end / opts.dt + parsed.avoidance.lookahead / opts.dt;
                if steps <= 1e5 {
                    match simulate(&parsed, &opts) {
                        Ok(r) => prop_assert!(
                            r.states.iter().chain(&r.controls).chain(&r.leader).all(|v| v.is_finite()),
                            "{path} = {value}: non-finite result"
                        ),
                        // A step size that RK4 would draw the obstacle's cycle inside with
                        // (`ObstacleField::check_rk4_cycles`) is refused naming the rate.
                        Err(e) => prop_assert!(
                            matches!(e, Error::Diverged { .. })
                                || (matches!(&e, Error::InvalidParameter { name, .. } if name == "obstacles[0].omega")
                                    && (path == "obstacles[0].omega" || path == "simulation.dt")),
                            "{path} = {value}: {e}"
                        ),
                    }
                }
            }
            Err(err) => match &err {
                // A tiny `dt` may be reported on the duration it makes too many steps of, with
                // the `dt` in the message.
                Error::Scenario { path: p, .. } => prop_assert!(
                    p == path || (path == "simulation.dt" && p.starts_with("avoidance.") && err.to_string().contains("dt = ")),
                    "{path} = {value}: {err}"
                ),
                Error::OverlappingObstacles { .. } | Error::StartsInsideObstacle { .. } => {
                    prop_assert!(path.starts_with("obstacles[0]") || path.starts_with("followers[0]"), "{err}")
                }
                Error::Diverged { .. } => prop_assert!(path.starts_with("followers[0]"), "{path} = {value}: {err}"),
                other => prop_assert!(false, "{path} = {value}: unexpected {other:?}"),
            },
        }
    }
}

/// Found by the `ellipse` fuzz target: a segment from 1e9 semi-axes away through the centre was
/// reported as missing the ellipse, because `B² − A C` cancelled two squares of 4e36. The
/// discriminant is now `|d|² − (d × u0)²`.
#[test]
fn far_segment_through_a_small_ellipse_hits_it() {
    let e = Ellipse::new(Vector2::zeros(), 1.0, 1.0, 0.0).unwrap();
    for r in [1e6, 1e9, 1e12] {
        let (p0, p1) = (Vector2::new(r, 0.0), Vector2::new(-r, 0.0));
        assert!(e.segment_hits_interior(&p0, &p1), "segment ±{r} through the centre");
        let (lo, hi) = e.line_interior_interval(&p0, &p1).unwrap();
        assert!(lo < 0.5 && hi > 0.5 && hi - lo < 1e-5, "({lo}, {hi}) for ±{r}");
        // Parallel, just outside: misses.
        let (q0, q1) = (Vector2::new(r, 1.5), Vector2::new(-r, 1.5));
        assert!(!e.segment_hits_interior(&q0, &q1));
    }
}

/// Found by the `ellipse` fuzz target after that change: with ends ~1e155 semi-axes away, `B`
/// and `C` overflow while `|d|² − (d × u0)²` stays finite, and the interval came out as
/// `(NaN, inf)`. Such a line now has no interval (as before the change).
#[test]
fn overflowing_segment_has_no_nan_interval() {
    let e = Ellipse::new(Vector2::new(0.0, -220.875), 64.05912990196077, 4.774213514846937e-153, 0.0).unwrap();
    let (p0, p1) = (Vector2::new(-5e-324, 320.0), Vector2::new(0.0, 257.25));
    if let Some((lo, hi)) = e.line_interior_interval(&p0, &p1) {
        assert!(lo <= hi, "({lo}, {hi})");
    }
    assert!(!e.segment_hits_interior(&p0, &p1));
}

/// Found by the `enclosing` fuzz target: points `(0, 0)`, `(−0, 0)` and `(0, −1)` with a margin
/// were fitted by a disk around the origin alone. The hull sorted `−0.0` apart from `0.0`, kept
/// both as distinct points, and dropped `(0, −1)` as collinear.
#[test]
fn signed_zeros_do_not_drop_hull_points() {
    use tvset::enclosing::enclosing_ellipse_with_margin;
    let pts = [Vector2::new(0.0, 0.0), Vector2::new(0.0, 0.0), Vector2::new(0.0, -1.0), Vector2::new(-0.0, 0.0)];
    let e = enclosing_ellipse_with_margin(&pts, 0.09375, &FitOptions::default()).unwrap();
    for p in &pts {
        assert!(e.level(p) <= 1e-9, "{p} outside {e:?}");
    }
}

/// Found by the `scenario_json` fuzz target: a run of zero steps (`t_end = 0`) from a state of
/// 1e300 returned `Ok` with a NaN control in its recording. Such a scenario is now refused by
/// name (a start beyond the simulator's range), and a `Model` built with that state directly
/// diverges at t = 0.
#[test]
fn zero_step_run_from_a_huge_state_is_an_error_not_a_nan() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fuzz/corpus/scenario_json/regress-huge-state-zero-steps.json"
    ))
    .unwrap();
    let err = Scenario::from_json(&text).unwrap_err();
    assert!(
        matches!(&err, Error::Scenario { path, message } if path == "followers[0].initial_state[0]" && message.contains("1e300")),
        "{err:?}"
    );
    let s = Scenario::from_json(&text.replace("1e300", "1")).unwrap();
    assert_eq!(s.simulation.t_end, 0.0);
    let mut model = s.model().unwrap();
    model.initial_states[0][0] = 1e300;
    let err = tvset::sim::Simulation::new(&model, &s.simulation.options()).and_then(|sim| sim.run()).unwrap_err();
    // (Its start, 1e300, is beyond the divergence limit: reported before the run, naming the
    // component. Before, it was caught by the NaN control at t = 0, which is now finite.)
    assert!(
        matches!(err, Error::Diverged { t, quantity: ref q, value, .. } if t == 0.0 && q.starts_with("state[") && value.abs() > tvset::sim::DIVERGENCE_LIMIT),
        "{err:?}"
    );
}

/// Point sets a stress probe found (none of them drawn by the property above): nearly collinear
/// triangles a few ulps across at 1e10 (they panicked, index `usize::MAX` in the Todd–Yildirim
/// step, or gave NaN semi-axes), one at 1e154, and one below the range of semi-axes (an error
/// about the internal `a`). Each gives a finite fit holding the points, or an error naming
/// `points`.
#[test]
fn nearly_collinear_and_tiny_sets_are_fitted_or_named() {
    let sets: [[(f64, f64); 3]; 5] = [
        [(1e10, 0.0), (1e10, 6.661338147750939e-16), (9999999999.999994, 6.661338147750939e-6)],
        [(1e10, 0.0), (1e10, 2.2204460492503133e-21), (9999999999.999998, 2.220446049250313e-6)],
        [(1e10, 0.0), (1e10, 6.6613381477509394e-21), (9999999999.999994, 6.661338147750939e-6)],
        [(1e154, 0.0), (1e154, 1.0000000000000001e125), (9.99999999999999e153, 1.0000000000000003e139)],
        [(0.0, 0.0), (1e-155, 0.0), (0.0, 1e-155)],
    ];
    let opts = FitOptions { max_iterations: 2000, ..FitOptions::default() };
    for set in sets {
        let pts: Vec<Vector2<f64>> = set.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
        match enclosing_ellipse(&pts, &opts) {
            Ok(e) => {
                assert!(e.a().is_finite() && e.b().is_finite() && e.center().iter().all(|v| v.is_finite()), "{set:?}");
                for p in &pts {
                    assert!(e.level(p) <= 1e-9, "{set:?}: point {p} outside the fit: l = {}", e.level(p));
                }
            }
            Err(err) => assert!(err.to_string().contains("points"), "{set:?}: {err}"),
        }
    }
}

/// `fit_points` on a set whose enclosing ellipse is representable (semi-axes below 1.3e154) but
/// whose area `π a b` is not (`a b` above `f64::MAX / π ≈ 5.7e307`): `Ok` with a finite ellipse
/// holding every point, a finite certified gap `≥ −1e-12`, and `converged` exactly when that gap
/// is within the tolerance; or an error naming `points`.
fn check_huge_fit(pts: &[Vector2<f64>], opts: &FitOptions) -> Result<(), TestCaseError> {
    use tvset::enclosing::fit_points;
    match fit_points(pts, opts) {
        Ok(fit) => {
            let e = fit.ellipse;
            prop_assert!(e.a().is_finite() && e.b().is_finite() && e.center().iter().all(|v| v.is_finite()), "{fit:?}");
            prop_assert!(fit.gap.is_finite() && fit.gap >= -1e-12, "gap {} of {fit:?}", fit.gap);
            prop_assert_eq!(fit.converged, fit.gap <= opts.tolerance, "{:?}", fit);
            for p in pts {
                prop_assert!(e.level(p) <= 1e-9, "point {p} outside {fit:?}: l = {}", e.level(p));
            }
        }
        Err(err) => assert_names(&err, "points")?,
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Three to five points spread evenly (±10 % of the spacing) on an ellipse of semi-axes in
    /// `[7.6e153, 8.4e153]` (`a b ≥ 5.78e307`: the fit's area overflows; its second moments do
    /// not), rotated and moved, fitted to convergence or stopped after one step. Before, the gap
    /// was `area / lower − 1` in absolute units: `∞ / ∞ − 1` (NaN, with `converged: true`) or
    /// `∞ / finite − 1` (checked by [`check_huge_fit`]).
    #[test]
    fn fits_whose_area_overflows_have_a_finite_gap(
        n in 3usize..=5, a in 7.6e153f64..8.4e153, b in 7.6e153f64..8.4e153, start in 0.0..std::f64::consts::TAU,
        jitter in prop::collection::vec(-0.1f64..0.1, 5), phi in -3.2f64..3.2, (cx, cy) in (-1e152f64..1e152, -1e152f64..1e152),
        max_iterations in prop::sample::select(vec![1usize, 10_000]),
    ) {
        let (s, c) = phi.sin_cos();
        let pts: Vec<Vector2<f64>> = (0..n)
            .map(|i| {
                let t = start + std::f64::consts::TAU * (i as f64 + jitter[i]) / n as f64;
                let (x, y) = (a * t.cos(), b * t.sin());
                Vector2::new(cx + c * x - s * y, cy + s * x + c * y)
            })
            .collect();
        check_huge_fit(&pts, &FitOptions { max_iterations, ..FitOptions::default() })?;
    }
}

/// Found by a probe of random sets spread over 1e153 to 1.6e154: five points whose fit (semi-axes
/// 8.7e153 and 6.7e153) had the gap NaN with `converged: true`, and ten points stopped after one
/// step with the gap `∞`.
#[test]
fn huge_sets_found_by_a_probe_have_a_finite_gap() {
    let nan: [(f64, f64); 5] = [
        (-2.3682697030854023e153, 2.670589473384124e151),
        (-7.72227782684743e153, 5.332346060901306e153),
        (3.9169535000279333e151, -5.528030153453944e153),
        (5.656629938087558e153, 3.856277035042196e153),
        (-7.701002740712955e153, -5.392459488517512e153),
    ];
    let inf: [(f64, f64); 10] = [
        (2.989463347906973e153, -5.487830985858721e153),
        (9.098079584964482e152, 6.016231673607823e153),
        (-4.923600106723825e153, 2.6627596483268524e153),
        (-1.143207992890644e153, 8.962951677056903e153),
        (2.661307299779575e152, 1.263550445532968e153),
        (-2.3515214181181834e153, 6.868682604469999e153),
        (3.6789641057423584e153, 4.8398573193765594e153),
        (6.3984933719627745e153, 6.992743204966177e153),
        (-4.670843609363139e153, 7.074556063546963e153),
        (1.4195259873919865e153, -2.100209791003115e153),
    ];
    let to_points = |set: &[(f64, f64)]| set.iter().map(|&(x, y)| Vector2::new(x, y)).collect::<Vec<_>>();
    for (set, max_iterations) in [(to_points(&nan), 10_000), (to_points(&inf), 1)] {
        let opts = FitOptions { max_iterations, ..FitOptions::default() };
        let fit = tvset::enclosing::fit_points(&set, &opts).unwrap();
        assert!(fit.ellipse.area().is_infinite(), "{fit:?}");
        check_huge_fit(&set, &opts).unwrap();
    }
}

/// A scenario the fuzzer found (`fuzz/corpus/scenario_json/regress-huge-auto-ellipse-hang.json`): an `auto`
/// obstacle with a semi-axis of 1e90, which the file format accepts. Choosing its side
/// (`supervisor::detour_cost`) integrated its cycle solution for two revolutions, ~1e92 RK4
/// steps: the run never ended. Now the side choice stops after `DETOUR_MAX_STEPS`, and the
/// run (120 steps) ends, finite or with a named error. The watchdog turns a hang into a
/// failure: the run takes milliseconds; a minute means the loop is back.
#[test]
fn an_enormous_auto_ellipse_does_not_stall_the_run() {
    let text = include_str!("../fuzz/corpus/scenario_json/regress-huge-auto-ellipse-hang.json");
    let scenario = Scenario::from_json(text).expect("the fuzzer's scenario is valid");
    assert_eq!(scenario.obstacles[1].b, 1e90);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let out = simulate(&scenario, &scenario.simulation.options());
        let _ = tx.send(out.map(|r| r.states.iter().all(|v| v.is_finite())));
    });
    match rx.recv_timeout(std::time::Duration::from_secs(60)) {
        Ok(Ok(finite)) => assert!(finite, "non-finite states"),
        Ok(Err(e)) => assert!(!e.to_string().is_empty()),
        Err(_) => panic!("the run with a semi-axis of 1e90 did not end within 60 s"),
    }
}
