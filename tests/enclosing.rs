//! Property tests of the enclosing-ellipse fit (issue 6, geometric half).
//!
//! The optimality check uses an independent computation: Titterington's multiplicative
//! algorithm on the lifted points `(x, y, 1)` (a different scheme from the library's
//! Todd–Yildirim steps, in a different formulation), whose weights give a lower bound
//! `2π √det X(u)` on the area of every enclosing ellipse and, scaled to contain the points, an
//! upper bound on the optimum.

use std::f64::consts::{PI, TAU};

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use proptest::prelude::*;
use tvset::ellipse::Ellipse;
use tvset::enclosing::{
    enclosing_circles, enclosing_ellipse, enclosing_ellipse_with_margin, enclosing_rectangles, fit_points, fit_shapes,
    inflate, max_level, merge, Circle, FitOptions, Rectangle, Shape,
};

const TOL: f64 = 1e-9;

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

/// Lower and upper bounds on the optimal enclosing area, from Titterington's algorithm.
fn titterington_bounds(pts: &[Vector2<f64>], target: f64, cap: usize) -> (f64, f64) {
    // Normalise affinely (area scales by the determinant): about the mean, rotated to the
    // principal axes and each axis scaled to unit RMS spread, so that the lifted moment matrix
    // is well conditioned even for a sliver far from the origin (with only a bounding-box
    // scaling, a thin triangle at (58, −14) got a "lower bound" 5e-11 above its exact optimum).
    let n = pts.len() as f64;
    let mean = pts.iter().fold(Vector2::zeros(), |s, p| s + p) / n;
    let mut c = Matrix2::zeros();
    for p in pts {
        c += (p - mean) * (p - mean).transpose() / n;
    }
    let theta = 0.5 * (2.0 * c[(0, 1)]).atan2(c[(0, 0)] - c[(1, 1)]);
    let r = rot(-theta);
    let rotated: Vec<Vector2<f64>> = pts.iter().map(|p| r * (p - mean)).collect();
    let spread = |k: usize| (rotated.iter().map(|p| p[k] * p[k]).sum::<f64>() / n).sqrt();
    let (sx, sy) = (spread(0), spread(1));
    let q: Vec<Vector3<f64>> = rotated.iter().map(|p| Vector3::new(p.x / sx, p.y / sy, 1.0)).collect();
    let scale = sx * sy;
    let n = q.len();
    let mut u = vec![1.0 / n as f64; n];
    let (mut best_lo, mut best_hi) = (0.0f64, f64::INFINITY);
    for _ in 0..cap {
        let mut x = Matrix3::zeros();
        for (qi, ui) in q.iter().zip(&u) {
            x += *ui * qi * qi.transpose();
        }
        let Some(xi) = x.try_inverse() else { break };
        let g: Vec<f64> = q.iter().map(|qi| qi.dot(&(xi * qi))).collect();
        let gmax = g.iter().cloned().fold(0.0, f64::max);
        let lower = 2.0 * PI * x.determinant().sqrt();
        best_lo = best_lo.max(lower);
        best_hi = best_hi.min(lower * (gmax - 1.0) / 2.0);
        if best_hi / best_lo - 1.0 < target {
            break;
        }
        for (ui, gi) in u.iter_mut().zip(&g) {
            *ui *= gi / 3.0;
        }
        let t: f64 = u.iter().sum();
        u.iter_mut().for_each(|w| *w /= t);
    }
    (best_lo * scale, best_hi * scale)
}

/// Twice the largest triangle area over hull-ish triples, relative to the squared extent: a
/// cheap non-degeneracy measure for the generated sets.
fn relative_width(pts: &[Vector2<f64>]) -> f64 {
    let mut diam2: f64 = 0.0;
    let mut area2: f64 = 0.0;
    for (i, a) in pts.iter().enumerate() {
        for (j, b) in pts.iter().enumerate().skip(i + 1) {
            diam2 = diam2.max((b - a).norm_squared());
            for c in pts.iter().skip(j + 1) {
                let d1 = b - a;
                let d2 = c - a;
                area2 = area2.max((d1.x * d2.y - d1.y * d2.x).abs());
            }
        }
    }
    if diam2 == 0.0 {
        0.0
    } else {
        area2 / diam2
    }
}

fn rot(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

fn boundary(e: &Ellipse, k: usize) -> impl Iterator<Item = Vector2<f64>> + '_ {
    (0..k).map(move |i| {
        let t = TAU * i as f64 / k as f64;
        e.from_unit(&v(t.cos(), t.sin()))
    })
}

fn points_strategy() -> impl Strategy<Value = Vec<Vector2<f64>>> {
    (
        prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3..30),
        0.01f64..100.0,
        0.05f64..1.0,
        -PI..PI,
        (-100.0f64..100.0, -100.0f64..100.0),
    )
        .prop_map(|(raw, scale, aspect, theta, (tx, ty))| {
            let r = rot(theta);
            raw.into_iter().map(|(x, y)| r * v(scale * x, scale * aspect * y) + v(tx, ty)).collect()
        })
}

fn ellipse_strategy() -> impl Strategy<Value = Ellipse> {
    ((-10.0f64..10.0, -10.0f64..10.0), 0.05f64..5.0, 0.05f64..5.0, -PI..PI)
        .prop_map(|((x, y), a, b, phi)| Ellipse::new(v(x, y), a, b, phi).unwrap())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// Containment, certified gap, and the independent optimality check.
    #[test]
    fn fit_contains_points_and_is_optimal(pts in points_strategy()) {
        prop_assume!(relative_width(&pts) > 1e-6);
        let fit = fit_points(&pts, &FitOptions::default()).unwrap();
        let e = fit.ellipse;
        for p in &pts {
            prop_assert!(e.level(p) <= 1e-12, "level {} at {p:?}", e.level(p));
        }
        prop_assert!(fit.converged, "{fit:?}");
        prop_assert!(fit.gap <= TOL + 1e-13 && fit.gap >= -1e-12, "gap {}", fit.gap);
        let (lo, hi) = titterington_bounds(&pts, 1e-7, 200_000);
        prop_assert!(hi / lo - 1.0 < 1e-4, "independent bounds too loose: {lo} {hi}");
        // Every enclosing ellipse has area >= lo; the optimum is <= hi.
        prop_assert!(e.area() >= lo * (1.0 - 1e-12), "area {} below the lower bound {lo}", e.area());
        prop_assert!(e.area() <= hi * (1.0 + TOL + 1e-12), "area {} above the optimum's bound {hi}", e.area());
    }

    /// The fit commutes with rotations and translations.
    #[test]
    fn fit_is_rotation_and_translation_invariant(
        pts in points_strategy(), theta in -PI..PI, tx in -1e3f64..1e3, ty in -1e3f64..1e3,
    ) {
        prop_assume!(relative_width(&pts) > 1e-6);
        let opts = FitOptions { tolerance: 1e-13, max_iterations: 100_000, ..FitOptions::default() };
        let r = rot(theta);
        let t = v(tx, ty);
        let moved: Vec<_> = pts.iter().map(|p| r * p + t).collect();
        let e0 = enclosing_ellipse(&pts, &opts).unwrap();
        let e1 = enclosing_ellipse(&moved, &opts).unwrap();
        // Moving the points rounds them to ε·|c|, relative ε·|c|/b to the short axis: a triangle
        // 1e-5 thick moved 388 away changes its optimum by 5e-10, and the fit's centre, rounded
        // as well, costs about as much again (the fit's own certified gap says 1.2e-9).
        let area_tol = 1e-11f64.max(16.0 * f64::EPSILON * (e0.center().norm() + e1.center().norm()) / e0.b());
        prop_assert!((e1.area() / e0.area() - 1.0).abs() < area_tol, "{} vs {}", e1.area(), e0.area());
        let size = e0.bounding_radius();
        let dc = (e1.center() - (r * e0.center() + t)).norm();
        prop_assert!(dc <= 1e-5 * size, "centre moved by {dc} (size {size})");
        // Same shape: the shape matrices agree after rotation.
        let q0 = r * e0.shape_matrix() * r.transpose();
        let q1 = e1.shape_matrix();
        prop_assert!((q1 - q0).norm() <= 1e-4 * q0.norm(), "{q0} vs {q1}");
    }

    /// The margin-grown obstacle (circles of radius `margin` around every point) is inside, and
    /// the direct fit is no larger than inflating the plain fit.
    #[test]
    fn margin_fit_contains_grown_obstacle(pts in points_strategy(), rel_margin in 0.001f64..2.0) {
        prop_assume!(relative_width(&pts) > 1e-6);
        let opts = FitOptions::default();
        let plain = enclosing_ellipse(&pts, &opts).unwrap();
        let margin = rel_margin * plain.bounding_radius();
        let e = enclosing_ellipse_with_margin(&pts, margin, &opts).unwrap();
        for p in &pts {
            for i in 0..64 {
                let t = TAU * i as f64 / 64.0;
                let x = p + margin * v(t.cos(), t.sin());
                prop_assert!(e.level(&x) <= 1e-9, "level {} at {x:?}", e.level(&x));
            }
            let disk = Ellipse::new(*p, margin, margin, 0.0).unwrap();
            prop_assert!(max_level(&e, &disk) <= 1e-12);
        }
        let inflated = inflate(&plain, margin).unwrap();
        prop_assert!(e.area() <= inflated.area() * (1.0 + 1e-8), "{} > {}", e.area(), inflated.area());
        // `inflate` also contains the grown obstacle.
        for p in &pts {
            let disk = Ellipse::new(*p, margin, margin, 0.0).unwrap();
            prop_assert!(max_level(&inflated, &disk) <= 1e-12);
        }
    }

    /// `inflate` contains the ellipse grown by the margin.
    #[test]
    fn inflate_contains_minkowski_sum(e in ellipse_strategy(), margin in 0.0f64..5.0) {
        let big = inflate(&e, margin).unwrap();
        for i in 0..720 {
            let t = TAU * i as f64 / 720.0;
            let x = e.from_unit(&v(t.cos(), t.sin()));
            let n = e.gradient(&x).normalize();
            let y = x + margin * n;
            prop_assert!(big.level(&y) <= 1e-9, "level {} at {y:?}", big.level(&y));
        }
    }

    /// `merge` contains both inputs (exactly, and on dense boundary samples), and is no larger
    /// than the fit of dense boundary samples scaled to contain both.
    #[test]
    fn merge_contains_both(e1 in ellipse_strategy(), e2 in ellipse_strategy()) {
        let m = merge(&e1, &e2).unwrap();
        prop_assert!(max_level(&m, &e1) <= 0.0 && max_level(&m, &e2) <= 0.0);
        for e in [&e1, &e2] {
            for x in boundary(e, 2000) {
                prop_assert!(m.level(&x) <= 1e-9, "level {} at {x:?}", m.level(&x));
            }
        }
        prop_assert!(m.area() >= e1.area().max(e2.area()) * (1.0 - 1e-12));
        // Every enclosing ellipse of the union encloses its boundary samples: lower bound.
        let samples: Vec<_> = boundary(&e1, 64).chain(boundary(&e2, 64)).collect();
        let (lo, _) = titterington_bounds(&samples, 1e-6, 5_000);
        prop_assert!(m.area() >= lo * (1.0 - 1e-12));
        // Upper bound: the sample fit, scaled (exactly) to contain both ellipses.
        let fit = enclosing_ellipse(&samples, &FitOptions::default()).unwrap();
        let k = max_level(&fit, &e1).max(max_level(&fit, &e2)).max(0.0);
        prop_assert!(m.area() <= fit.area() * (1.0 + k) * (1.0 + 1e-8), "{} vs {}", m.area(), fit.area() * (1.0 + k));
    }

    /// Disks: each one inside, and the area above the independent lower bound of boundary samples.
    #[test]
    fn circles_are_contained(
        raw in prop::collection::vec(((-10.0f64..10.0, -10.0f64..10.0), 0.01f64..3.0), 1..8),
    ) {
        let circles: Vec<Circle> = raw.iter().map(|&((x, y), r)| Circle::new(v(x, y), r)).collect();
        let fit = fit_shapes(&circles.iter().map(|c| Shape::Circle(*c)).collect::<Vec<_>>(), 0.0, &FitOptions::default())
            .unwrap();
        let e = fit.ellipse;
        // The active-set loop converges linearly; nearly osculating disks can exhaust the
        // iteration bound, and then the certified gap is reported instead (still tiny).
        prop_assert!(fit.gap <= if fit.converged { TOL + 1e-12 } else { 1e-6 }, "{fit:?}");
        let mut samples = Vec::new();
        for c in &circles {
            for i in 0..360 {
                let t = TAU * i as f64 / 360.0;
                let x = c.center + c.radius * v(t.cos(), t.sin());
                prop_assert!(e.level(&x) <= 1e-9);
                if i % 6 == 0 {
                    samples.push(x);
                }
            }
        }
        let (lo, _) = titterington_bounds(&samples, 1e-6, 5_000);
        prop_assert!(e.area() >= lo * (1.0 - 1e-12));
        prop_assert_eq!(enclosing_circles(&circles, &FitOptions::default()).unwrap(), e);
    }

    /// The vertices of a regular polygon (plus any further points on the same circle) give that
    /// circle.
    #[test]
    fn points_on_a_circle_give_the_circle(
        k in 3usize..12, extra in prop::collection::vec(0.0f64..TAU, 0..10),
        r in 0.01f64..100.0, rot0 in 0.0f64..TAU, (cx, cy) in (-100.0f64..100.0, -100.0f64..100.0),
    ) {
        let c = v(cx, cy);
        let mut pts: Vec<_> =
            (0..k).map(|i| rot0 + TAU * i as f64 / k as f64).chain(extra).map(|t| c + r * v(t.cos(), t.sin())).collect();
        pts.reverse();
        let fit = fit_points(&pts, &FitOptions::default()).unwrap();
        let e = fit.ellipse;
        prop_assert!((e.area() / (PI * r * r) - 1.0).abs() <= TOL + 1e-12, "area {} vs {}", e.area(), PI * r * r);
        prop_assert!((e.a() / r - 1.0).abs() < 1e-4 && (e.b() / r - 1.0).abs() < 1e-4, "{e:?} vs r = {r}");
        prop_assert!((e.center() - c).norm() < 1e-4 * r, "{e:?} vs {c:?}");
    }

    /// A rectangle's corners give its circumscribed ellipse: semi-axes w/√2, h/√2, area πwh/2.
    #[test]
    fn rectangle_corners_give_the_circumscribed_ellipse(
        w in 0.01f64..100.0, h in 0.01f64..100.0, angle in -PI..PI, (cx, cy) in (-100.0f64..100.0, -100.0f64..100.0),
    ) {
        let rect = Rectangle::new(v(cx, cy), w, h, angle);
        let e = enclosing_rectangles(&[rect], &FitOptions::default()).unwrap();
        let e2 = enclosing_ellipse(&rect.corners(), &FitOptions::default()).unwrap();
        prop_assert_eq!(e, e2);
        // The corners carry rounding errors of ε·(|c| + w + h), relative ε·(|c| + w + h)/min(w, h)
        // to the short axis: a thin rectangle far from the origin (h/w = 3e-4 at |c| = 90) has
        // its area right only to 1.3e-12.
        let rounding = 16.0 * f64::EPSILON * (cx.abs() + cy.abs() + w + h);
        let tol = 1e-12f64.max(rounding / w.min(h));
        let tol_long = 1e-12f64.max(rounding / w.max(h));
        prop_assert!((e.area() / (PI * w * h / 2.0) - 1.0).abs() < tol, "{} vs {}", e.area(), PI * w * h / 2.0);
        let (big, small) = (w.max(h) / 2f64.sqrt(), w.min(h) / 2f64.sqrt());
        prop_assert!((e.a() / big - 1.0).abs() < tol_long && (e.b() / small - 1.0).abs() < tol, "{e:?}");
        prop_assert!((e.center() - v(cx, cy)).norm() < 1e-12 * (1.0 + cx.abs() + cy.abs()));
        // The axes are the rectangle's: the shape matrix is R diag(2/w², 2/h²) Rᵀ.
        let r = rot(angle);
        let q = r * Matrix2::new(2.0 / (w * w), 0.0, 0.0, 2.0 / (h * h)) * r.transpose();
        prop_assert!((e.shape_matrix() - q).norm() <= 1e-10 * q.norm());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// `converged` means exactly that the certified gap is within the tolerance, and a fit short
    /// of it is over only by the rounding floor of the module docs, `ε (|c| + a) / b` (bounded
    /// by 4 times it: the centre's two roundings give up to `2√2`; measured up to 0.9): thin sets
    /// (relative thickness 1e-7 to 1) up to 1e3 from the origin, at tolerances down to 1e-13.
    /// Before, `converged` was the normalised fit's flag, blind to the containment factor that
    /// the rounding of the centre adds to the gap: at tolerance 1e-13, 97 % of such sets reported
    /// `converged: true` with gaps up to 1.9e-5 (44 % at the default 1e-9).
    #[test]
    fn converged_means_the_gap_is_within_the_tolerance(
        raw in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3..12), log_thickness in -7.0f64..0.0,
        theta in -PI..PI, (tx, ty) in (-1e3f64..1e3, -1e3f64..1e3),
        tolerance in prop::sample::select(vec![1e-13, 1e-11, 1e-9]),
    ) {
        let (r, thickness) = (rot(theta), 10f64.powf(log_thickness));
        let pts: Vec<_> = raw.iter().map(|&(x, y)| r * v(x, thickness * y) + v(tx, ty)).collect();
        prop_assume!(relative_width(&pts) > 1e-8);
        let opts = FitOptions { tolerance, max_iterations: 100_000, ..FitOptions::default() };
        let fit = fit_points(&pts, &opts).unwrap();
        let e = fit.ellipse;
        for p in &pts {
            prop_assert!(e.level(p) <= 0.0, "level {} at {p:?}", e.level(p));
        }
        let floor = f64::EPSILON * (e.center().norm() + e.a()) / e.b();
        // (Containment is as computed, so the gap can be that much below 0 too.)
        prop_assert!(fit.gap >= -1e-12 - 4.0 * floor, "{fit:?}");
        prop_assert_eq!(fit.converged, fit.gap <= tolerance, "{:?}", fit);
        prop_assert!(fit.gap <= tolerance + 4.0 * floor, "gap {} above the floor {floor:e}: {fit:?}", fit.gap);
    }
}

/// Thin triangles far from the origin at tolerance 1e-13, which reported `converged: true` with
/// a certified gap of 1.2e-9 (about 1e-5 thick, 388 from the origin, as in the comment of
/// `fit_is_rotation_and_translation_invariant`) and 1.9e-5 (1e-7 thick, 670 away), both found by
/// a probe: the normalised fit had converged (gap below 1e-13), the gap of the ellipse it maps to
/// (its centre rounded at 670) could not. Each is now `converged: false` with that gap, below
/// the floor `ε (|c| + a) / b`.
#[test]
fn thin_far_triangles_below_the_rounding_floor_are_not_converged() {
    let sets: [[(f64, f64); 3]; 2] = [
        [(244.632528, 302.342853), (244.509271, 301.89742), (244.099104, 300.415301)],
        [
            (635.5471530126752, 204.4788257816351),
            (635.2654248539959, 204.08069355991358),
            (635.2664953229307, 204.08220631359572),
        ],
    ];
    let opts = FitOptions { tolerance: 1e-13, max_iterations: 100_000, ..FitOptions::default() };
    for set in sets {
        let pts: Vec<_> = set.iter().map(|&(x, y)| v(x, y)).collect();
        let fit = fit_points(&pts, &opts).unwrap();
        let e = fit.ellipse;
        let floor = f64::EPSILON * (e.center().norm() + e.a()) / e.b();
        assert!(!fit.converged && fit.gap > 1e-10 && fit.gap <= floor, "{set:?}: floor {floor:e}, {fit:?}");
        assert!(pts.iter().all(|p| e.level(p) <= 0.0), "{set:?}: {fit:?}");
    }
}

/// Two separate disks whose seed boundary samples all lie inside the first round's fit, taken
/// at the loose early tolerance (1e-3): no contact to add, and that loose fit was returned
/// (gap 7.2e-4, `converged: false`; found by `circles_are_contained`). It must be tightened to
/// the requested tolerance instead.
#[test]
fn a_loose_first_round_that_contains_everything_is_tightened() {
    let circles = [
        Circle::new(v(6.173430543693689, -8.344173665904677), 0.35907765414170423),
        Circle::new(v(6.2101948142265915, -5.752963658760315), 1.5793459757806394),
    ];
    let shapes: Vec<Shape> = circles.iter().map(|c| Shape::Circle(*c)).collect();
    let fit = fit_shapes(&shapes, 0.0, &FitOptions::default()).unwrap();
    assert!(fit.converged && fit.gap <= TOL + 1e-12 && fit.gap >= -1e-12, "{fit:?}");
    // Contained, and not above an ellipse known to contain the disks: the fit of the
    // circumscribed 720-gons around them (contained in it, checked), whose area is within
    // 1/cos²(π/720) − 1 ≈ 1.9e-5 (and its own gap) of the disks' optimum; the loose fit was
    // 7.2e-4 above it. Below, Titterington's lower bound for points on the circles.
    let n = 720;
    let (mut on, mut around) = (Vec::new(), Vec::new());
    for c in &circles {
        for i in 0..n {
            let t = TAU * (i as f64 + 0.5) / n as f64;
            let u = v(t.cos(), t.sin());
            let x = c.center + c.radius * u;
            assert!(fit.ellipse.level(&x) <= 1e-9, "{x:?} outside {fit:?}");
            on.push(x);
            around.push(c.center + (c.radius / (PI / n as f64).cos()) * u);
        }
    }
    let outer = fit_points(&around, &FitOptions::default()).unwrap().ellipse;
    assert!(around.iter().all(|p| outer.level(p) <= 1e-12));
    let (lo, _) = titterington_bounds(&on, 1e-3, 2_000);
    let area = fit.ellipse.area();
    assert!(lo * (1.0 - 1e-12) <= area && area <= outer.area() * (1.0 + 1e-9), "{lo} <= {area} <= {}", outer.area());
}

/// A triangle's minimum-area enclosing ellipse has area `4π/(3√3)` times the triangle's (the
/// Steiner circumellipse): a thin one far from the origin, where the independent bound of
/// `titterington_bounds` once came out 5e-11 above this optimum.
#[test]
fn a_thin_triangle_gives_its_steiner_ellipse() {
    let pts = [
        v(58.622659277383065, -14.175358092471692),
        v(19.585676981176476, 29.557577197014393),
        v(10.669323379935683, 39.649927412761734),
    ];
    let (a, b) = (pts[1] - pts[0], pts[2] - pts[0]);
    let steiner = 4.0 * PI / (3.0 * 3f64.sqrt()) * 0.5 * (a.x * b.y - a.y * b.x).abs();
    let area = fit_points(&pts, &FitOptions::default()).unwrap().ellipse.area();
    assert!((area / steiner - 1.0).abs() <= TOL, "{area} vs {steiner}");
    let (lo, hi) = titterington_bounds(&pts, 1e-7, 200_000);
    assert!(lo <= steiner * (1.0 + 1e-12) && steiner <= hi * (1.0 + 1e-12), "{lo} <= {steiner} <= {hi}");
}

#[test]
fn single_circle_and_circle_with_margin() {
    let c = Circle::new(v(3.0, -1.0), 2.0);
    let e = enclosing_circles(&[c], &FitOptions::default()).unwrap();
    assert!((e.a() - 2.0).abs() < 1e-4 && (e.b() - 2.0).abs() < 1e-4, "{e:?}");
    assert!((e.area() / (PI * 4.0) - 1.0).abs() <= TOL);
    let f = fit_shapes(&[Shape::Circle(c)], 0.5, &FitOptions::default()).unwrap();
    assert!((f.ellipse.area() / (PI * 6.25) - 1.0).abs() <= TOL, "{f:?}");
}

#[test]
fn iteration_bound_still_contains() {
    let pts: Vec<_> = (0..200)
        .map(|i| {
            let t = i as f64 * 0.731;
            v(5.0 * t.cos() + 0.3 * (3.0 * t).sin(), 2.0 * t.sin())
        })
        .collect();
    let opts = FitOptions { max_iterations: 2, ..FitOptions::default() };
    let fit = fit_points(&pts, &opts).unwrap();
    assert!(fit.iterations <= 2);
    assert!(pts.iter().all(|p| fit.ellipse.level(p) <= 0.0));
    let full = fit_points(&pts, &FitOptions::default()).unwrap();
    assert!(full.converged && full.gap <= TOL, "{full:?}");
    assert!(fit.gap >= full.gap - 1e-12);
    eprintln!("200 points: {} iterations, gap {:e}", full.iterations, full.gap);
}

#[test]
fn laser_scan_sized_input() {
    // 20 000 noisy points on a rotated ellipse-ish blob.
    let mut state = 12345u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let pts: Vec<_> = (0..20_000)
        .map(|_| {
            let t = TAU * rnd();
            let r = rnd().sqrt();
            rot(0.4) * v(8.0 * r * t.cos(), 3.0 * r * t.sin()) + v(100.0, -40.0)
        })
        .collect();
    let fit = fit_points(&pts, &FitOptions::default()).unwrap();
    assert!(fit.converged, "{fit:?}");
    assert!(pts.iter().all(|p| fit.ellipse.level(p) <= 0.0));
    eprintln!("20000 points: {} iterations, gap {:e}", fit.iterations, fit.gap);
}
