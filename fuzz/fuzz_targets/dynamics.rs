//! The limit-cycle field (eqs 16/20) and the quintic transitions (eq 35) from arbitrary floats.
//!
//! Property: never a panic or a hang. `LimitCycle::new` is `Ok` only with a finite `H`, and an
//! `Err` names `omega`; `Quintic::new` is `Ok` only for finite data with `t1 > t0`, and an `Err`
//! names `t0`, `t1`, `t1 - t0`, `start.*` or `end.*`. On moderate inputs (zero or magnitudes in
//! `[1e-30, 1e30]`, and for the quintic a duration of at least `1e-6`) the field, Jacobian and
//! quintic samples on `[t0, t1]` are finite, and the quintic meets its end positions.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tvset_core::ellipse::Ellipse;
use tvset_core::limit_cycle::LimitCycle;
use tvset_core::quintic::{Kinematics, Quintic};
use tvset_fuzz::{moderate, Floats};

fuzz_target!(|data: &[u8]| {
    let mut f = Floats::new(data);
    // Limit cycle.
    let (c, a, b, phi, omega) = (f.vec2(), f.f64(), f.f64(), f.f64(), f.f64());
    let cycle_moderate = [c.x, c.y, a, b, phi, omega].into_iter().all(moderate);
    if let Ok(e) = Ellipse::new(c, a, b, phi) {
        match LimitCycle::new(e, omega) {
            Ok(lc) => {
                assert!(lc.h_matrix().iter().all(|v| v.is_finite()));
                let p = f.vec2();
                let (fv, j) = lc.field_and_jacobian(&p);
                let fv2 = lc.field(&p);
                let t = f.f64();
                let (pos, vel) = lc.on_cycle(t);
                let _ = LimitCycle::level_after(f.f64(), t);
                let _ = lc.period();
                // Moderate and well-proportioned: |p - c| / min(a, b) and |omega| (a/b + b/a)
                // stay far from overflow.
                let ratio = (a / b).max(b / a);
                if cycle_moderate && moderate(p.x) && moderate(p.y) && ratio < 1e6 && a.min(b) > 1e-10 {
                    assert!(fv.iter().chain(j.iter()).all(|v| v.is_finite()), "field {fv}, J {j} at {p}");
                    assert!(fv2.iter().all(|v| v.is_finite()));
                    if moderate(t) {
                        assert!(pos.iter().chain(vel.iter()).all(|v| v.is_finite()), "on_cycle({t})");
                    }
                }
            }
            Err(err) => assert!(err.to_string().contains("omega"), "{err}"),
        }
    }
    // Quintic.
    let (t0, t1) = (f.f64(), f.f64());
    let k0 = Kinematics::new(f.vec2(), f.vec2(), f.vec2());
    let k1 = Kinematics::new(f.vec2(), f.vec2(), f.vec2());
    let nums: Vec<f64> = [t0, t1]
        .into_iter()
        .chain(
            [k0, k1]
                .iter()
                .flat_map(|k| k.pos.iter().chain(k.vel.iter()).chain(k.acc.iter()).copied().collect::<Vec<_>>()),
        )
        .collect();
    let quintic_moderate = nums.iter().all(|&x| moderate(x) && x.abs() <= 1e6) && t1 - t0 >= 1e-6;
    match Quintic::new(t0, t1, &k0, &k1) {
        Ok(q) => {
            assert!(t0.is_finite() && t1.is_finite() && t1 > t0 && k0.is_finite() && k1.is_finite());
            let s = f.f64();
            let t = if s.is_finite() { t0 + (t1 - t0) * s.clamp(0.0, 1.0) } else { t0 };
            let k = q.eval(t);
            let _ = q.jerk(t);
            let _ = q.coefficients();
            if quintic_moderate {
                assert!(k.is_finite(), "quintic sample {k:?} at {t}");
                let (a, b) = (q.eval(t0), q.eval(t1));
                let tol = |x: f64| 1e-6 * (1.0 + x.abs());
                for i in 0..2 {
                    assert!((a.pos[i] - k0.pos[i]).abs() <= tol(k0.pos[i]), "start {a:?} vs {k0:?}");
                    let scale = nums.iter().fold(1.0f64, |m, x| m.max(x.abs()));
                    assert!(
                        (b.pos[i] - k1.pos[i]).abs() <= 1e-6 * scale * scale.max(1.0 / (t1 - t0)).powi(2),
                        "end {b:?} vs {k1:?}"
                    );
                }
            }
        }
        Err(err) => {
            let msg = err.to_string();
            assert!(["t0", "t1", "start.", "end."].iter().any(|n| msg.contains(n)), "{msg}");
        }
    }
});
