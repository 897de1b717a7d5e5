//! Minimum-area enclosing ellipses from arbitrary point sets, disks, rectangles, ellipses and
//! margins (NaN, ±inf, ±1e300, subnormals, ±0 included).
//!
//! Property: never a panic or a hang (the fits are bounded by `max_iterations`). An `Ok` fit
//! is a finite ellipse that contains every input point (level `l <= 0`, as the docs promise;
//! checked for moderate inputs with a `1e-9` slack on the level); an `Err` names a field
//! (`points`, `vertices`, `margin`, `circles`, `rectangles`, `ellipses`, an option, or the
//! ellipse's `a`/`b`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::Vector2;
use tvset_core::ellipse::Ellipse;
use tvset_core::enclosing::{
    enclosing_circles, enclosing_ellipse_with_margin, enclosing_ellipses, enclosing_rectangles, fit_points, inflate,
    max_level, merge, Circle, FitOptions, Rectangle,
};
use tvset_fuzz::{check_error, moderate, Floats};

fuzz_target!(|data: &[u8]| {
    let mut f = Floats::new(data);
    let mode = f.count(3);
    let n = f.count(24);
    let opts = FitOptions {
        tolerance: if f.count(1) == 0 { 1e-9 } else { f.f64() },
        max_iterations: 1 + f.count(255) * 8,
        min_half_width: if f.count(1) == 0 { None } else { Some(f.f64()) },
    };
    let check = |res: tvset_core::Result<Ellipse>, pts: &[Vector2<f64>], all_moderate: bool| match res {
        Ok(e) => {
            assert!(e.a().is_finite() && e.b().is_finite() && e.a() > 0.0 && e.b() > 0.0, "{e:?}");
            if all_moderate {
                for p in pts {
                    let l = e.level(p);
                    assert!(l <= 1e-9, "point {p} outside the fit (l = {l}): {e:?}");
                }
            }
        }
        Err(err) => check_error(&err),
    };
    match mode {
        0 => {
            let pts: Vec<Vector2<f64>> = (0..n).map(|_| f.vec2()).collect();
            let all_moderate = pts.iter().all(|p| moderate(p.x) && moderate(p.y));
            check(fit_points(&pts, &opts).map(|r| r.ellipse), &pts, all_moderate);
            let margin = f.f64();
            check(enclosing_ellipse_with_margin(&pts, margin, &opts), &pts, all_moderate && moderate(margin));
        }
        1 => {
            let circles: Vec<Circle> = (0..n.min(8)).map(|_| Circle::new(f.vec2(), f.f64())).collect();
            let centers: Vec<Vector2<f64>> = circles.iter().map(|c| c.center).collect();
            let all_moderate =
                circles.iter().all(|c| moderate(c.center.x) && moderate(c.center.y) && moderate(c.radius));
            check(enclosing_circles(&circles, &opts), &centers, all_moderate);
        }
        2 => {
            let rects: Vec<Rectangle> =
                (0..n.min(8)).map(|_| Rectangle::new(f.vec2(), f.f64(), f.f64(), f.f64())).collect();
            let corners: Vec<Vector2<f64>> = rects.iter().flat_map(|r| r.corners()).collect();
            let all_moderate = corners.iter().all(|p| moderate(p.x) && moderate(p.y))
                && rects.iter().all(|r| moderate(r.width) && moderate(r.height) && moderate(r.angle));
            check(enclosing_rectangles(&rects, &opts), &corners, all_moderate);
        }
        _ => {
            let ells: Vec<Ellipse> =
                (0..n.min(6)).filter_map(|_| Ellipse::new(f.vec2(), f.f64(), f.f64(), f.f64()).ok()).collect();
            let centers: Vec<Vector2<f64>> = ells.iter().map(|e| e.center()).collect();
            let all_moderate =
                ells.iter().all(|e| [e.center().x, e.center().y, e.a(), e.b(), e.phi()].into_iter().all(moderate));
            check(enclosing_ellipses(&ells, &opts), &centers, all_moderate);
            if let [a, b, ..] = ells[..] {
                check(merge(&a, &b), &centers[..2], all_moderate);
                let _ = max_level(&a, &b);
                let m = f.f64();
                check(inflate(&a, m), &centers[..1], all_moderate && moderate(m));
            }
        }
    }
});
