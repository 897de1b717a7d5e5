//! `Ellipse` construction and its level, gradient, segment and overlap tests, from arbitrary
//! floats (NaN, ±inf, ±1e300, subnormals, ±0 included).
//!
//! Property: never a panic or a hang. `Ellipse::new` returns `Ok` exactly when the centre and
//! `phi` are finite and `a, b > 0` are finite with finite, non-zero inverse squares, and an `Err`
//! names one of `center`, `a`, `b`, `phi`. On moderate inputs (zero or magnitudes in
//! `[1e-30, 1e30]`) construction succeeds for positive axes, level and gradient are finite, a
//! segment at most `1e6` semi-axes long with an end point clearly inside (`l < -1e-3`) hits the interior, and an interior interval is
//! ordered.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tvset_core::ellipse::Ellipse;
use tvset_fuzz::{moderate, Floats};

fuzz_target!(|data: &[u8]| {
    let mut f = Floats::new(data);
    let (c, a, b, phi) = (f.vec2(), f.f64(), f.f64(), f.f64());
    let all_moderate = [c.x, c.y, a, b, phi].into_iter().all(moderate);
    let e = match Ellipse::new(c, a, b, phi) {
        Ok(e) => e,
        Err(err) => {
            let msg = err.to_string();
            assert!(["center", "`a`", "`b`", "phi"].iter().any(|n| msg.contains(n)), "{msg}");
            assert!(!(all_moderate && a > 0.0 && b > 0.0), "moderate ellipse rejected: {msg}");
            return;
        }
    };
    assert!(c.iter().chain([a, b, phi].iter()).all(|v| v.is_finite()) && a > 0.0 && b > 0.0);
    assert!(e.shape_matrix().iter().all(|v| v.is_finite()), "shape matrix {}", e.shape_matrix());
    let area = e.area();
    assert!(!area.is_nan() && area > 0.0, "area {area}");

    while !f.is_empty() {
        let (p0, p1) = (f.vec2(), f.vec2());
        let pts_moderate = [p0.x, p0.y, p1.x, p1.y].into_iter().all(moderate) && all_moderate;
        let l0 = e.level(&p0);
        let g0 = e.gradient(&p0);
        let hits = e.segment_hits_interior(&p0, &p1);
        let interval = e.line_interior_interval(&p0, &p1);
        if let Some((lo, hi)) = interval {
            assert!(lo <= hi, "interval ({lo}, {hi}) unordered");
        }
        if pts_moderate {
            assert!(l0.is_finite() && g0.iter().all(|v| v.is_finite()), "level {l0}, gradient {g0} at {p0}");
            // Clearly inside (not within rounding of the boundary, where a tangent segment may
            // have an end a rounding error inside), on a segment at most 1e6 semi-axes long (the
            // test works in the segment's parameter, whose resolution is relative to its length).
            let r = a.min(b);
            let short = (p1 - p0).norm() <= 1e6 * r && (p0 - c).norm() <= 1e6 * r;
            if short && (e.level(&p0) < -1e-3 || e.level(&p1) < -1e-3) {
                assert!(hits, "segment {p0} -> {p1} has an end inside but misses the interior");
            }
        }
        let k = f.f64();
        match e.level_set(k) {
            Ok(s) => assert!(s.a().is_finite() && s.b().is_finite() && s.a() > 0.0),
            Err(err) => {
                let msg = err.to_string();
                assert!(msg.contains("`k`") || msg.contains("`a`") || msg.contains("`b`"), "{msg}");
            }
        }
        if let Ok(other) = Ellipse::new(p1, f.f64().abs(), f.f64().abs(), f.f64()) {
            let ab = e.overlaps(&other);
            if other.contains(&e.center()) || e.contains(&other.center()) {
                assert!(ab, "an ellipse holding the other's centre does not overlap it");
            }
        }
    }
});
