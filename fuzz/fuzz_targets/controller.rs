//! `FormationController::control` (eq 11 with eqs 30–33), the generic `UniversalController` and
//! `universal_gain` from arbitrary floats.
//!
//! Property: never a panic. `FormationController::new` is `Ok` exactly for finite
//! `gamma ∈ (0, 1]` and finite `c0 > 0`, else an `Err` naming `gamma` or `c0`. With moderate
//! inputs (zero or magnitudes in `[1e-30, 1e30]`) the control is finite, the generic formula's
//! control is finite, and `universal_gain` is finite and non-negative.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::Vector2;
use tvset_core::control::{universal_gain, DoubleIntegratorAgent, FormationController, UniversalController};
use tvset_fuzz::{moderate, Floats};

fuzz_target!(|data: &[u8]| {
    let mut f = Floats::new(data);
    let (gamma, c0) = (f.f64(), f.f64());
    let ctrl = match FormationController::new(gamma, c0) {
        Ok(c) => c,
        Err(err) => {
            let msg = err.to_string();
            assert!(msg.contains("gamma") || msg.contains("c0"), "{msg}");
            assert!(
                !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0 && c0.is_finite() && c0 > 0.0),
                "valid gains rejected: {msg}"
            );
            return;
        }
    };
    assert!(gamma > 0.0 && gamma <= 1.0 && c0 > 0.0 && c0.is_finite());
    let generic = UniversalController::new(gamma, c0).expect("gains valid for eq 32 are valid for eq 11");
    while !f.is_empty() {
        let (x, p, pd) = (f.vec4(), f.vec4(), f.vec4());
        let ue = Vector2::new(f.f64(), f.f64());
        let u = ctrl.control(&x, &p, &pd, &ue);
        let terms = ctrl.terms(&x, &p, &pd, &ue);
        let agent = DoubleIntegratorAgent { target: p, target_rate: pd, feedforward: ue };
        let mut ug = Vector2::zeros();
        generic.control(&agent, 0.0, &x, &mut ug);
        let all_moderate =
            x.iter().chain(p.iter()).chain(pd.iter()).chain(ue.iter()).chain([gamma, c0].iter()).all(|&v| moderate(v));
        if all_moderate {
            assert!(u.iter().all(|v| v.is_finite()), "control {u} for x {x}, p {p}, pd {pd}, ue {ue}");
            assert_eq!(terms.u, u, "terms().u differs from control()");
            assert!(ug.iter().all(|v| v.is_finite()), "generic control {ug} for x {x}, p {p}, pd {pd}, ue {ue}");
        }
        let (mu, s) = (f.f64(), f.f64().abs());
        let g = universal_gain(mu, s);
        if moderate(mu) && moderate(s) {
            assert!(g.is_finite() && g >= 0.0, "universal_gain({mu}, {s}) = {g}");
        }
    }
});
