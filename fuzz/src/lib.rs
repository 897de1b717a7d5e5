//! Shared pieces of tvset's fuzz targets: a decoder that turns fuzz bytes into "interesting"
//! floats, and the scenario property (parse → validate → a short, bounded simulation).
//!
//! Every target states its property at the top of its file; a violated property panics, which
//! libFuzzer reports as a crash (with the input saved under `fuzz/artifacts/<target>/`).

use nalgebra::{Vector2, Vector4};
use tvset_core::scenario::Scenario;
use tvset_core::sim::simulate;
use tvset_core::Error;

/// Special values every float decoded by [`Floats`] may take, chosen by one byte.
pub const SPECIALS: [f64; 20] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e300,
    -1e300,
    1e-300,
    f64::MIN_POSITIVE,
    5e-324,
    -5e-324,
    f64::MAX,
    f64::MIN,
    f64::EPSILON,
    1e150,
    1e-150,
    0.5,
    2.0,
];

/// Reads `f64`s from fuzz bytes: a selector byte picks a [`SPECIALS`] entry, a small number
/// (two bytes: `i16 / 64`) or the raw bits of the next eight bytes. Past the end of the input
/// every value is `0.0`.
#[derive(Debug, Clone)]
pub struct Floats<'a> {
    data: &'a [u8],
}

impl<'a> Floats<'a> {
    /// A reader over `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Floats { data }
    }

    fn byte(&mut self) -> u8 {
        match self.data.split_first() {
            Some((&b, rest)) => {
                self.data = rest;
                b
            }
            None => 0,
        }
    }

    /// The next float.
    pub fn f64(&mut self) -> f64 {
        let sel = self.byte();
        match sel {
            0..=79 => SPECIALS[sel as usize % SPECIALS.len()],
            80..=199 => {
                let v = i16::from_le_bytes([self.byte(), self.byte()]);
                f64::from(v) / 64.0
            }
            _ => {
                let mut b = [0u8; 8];
                for x in &mut b {
                    *x = self.byte();
                }
                f64::from_le_bytes(b)
            }
        }
    }

    /// The next byte, as a count in `0..=max`.
    pub fn count(&mut self, max: usize) -> usize {
        self.byte() as usize % (max + 1)
    }

    /// Whether any input is left.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The next two floats as a vector.
    pub fn vec2(&mut self) -> Vector2<f64> {
        Vector2::new(self.f64(), self.f64())
    }

    /// The next four floats as a vector.
    pub fn vec4(&mut self) -> Vector4<f64> {
        Vector4::new(self.f64(), self.f64(), self.f64(), self.f64())
    }
}

/// Whether `x` is "moderate": zero or of magnitude in `[1e-30, 1e30]`. Outputs computed from
/// moderate inputs must be finite (no intermediate can overflow); extreme inputs may give
/// infinities, but never a panic.
pub fn moderate(x: f64) -> bool {
    x == 0.0 || (x.is_finite() && (1e-30..=1e30).contains(&x.abs()))
}

/// Bound on simulated steps × vehicles (leader included) for one fuzz input.
pub const STEP_BUDGET: f64 = 10_000.0;

/// The scenario property, for the text of a scenario file (`toml` selects the parser):
///
/// * parsing never panics or hangs;
/// * an `Err` has a non-empty message, and a [`Error::Scenario`] names a non-empty field path;
/// * an `Ok` scenario has only finite numbers, builds its model, and simulates (with `t_end`
///   clamped so that steps × vehicles, look-ahead included, stay within [`STEP_BUDGET`])
///   without panicking to either an `Err` (non-empty message) or a result whose every number is
///   finite (the metrics' `min_level` may be `+inf` for a pair that never came near).
pub fn check_scenario_text(text: &str, toml: bool) {
    let parsed = if toml { Scenario::from_toml(text) } else { Scenario::from_json(text) };
    let scenario = match parsed {
        Ok(s) => s,
        Err(e) => {
            check_error(&e);
            return;
        }
    };
    check_scenario(&scenario);
    // A scenario that parsed must serialise and parse back to itself.
    let back = Scenario::from_json(&scenario.to_json()).expect("a valid scenario's JSON must parse back");
    assert_eq!(back, scenario, "JSON round trip changed the scenario");
}

/// The part of [`check_scenario_text`] after parsing: validation and a bounded simulation.
pub fn check_scenario(scenario: &Scenario) {
    let s = scenario;
    let mut nums: Vec<f64> = Vec::new();
    for f in &s.followers {
        nums.extend(f.offset);
        nums.extend(f.initial_state);
    }
    for o in &s.obstacles {
        nums.extend(o.center);
        nums.extend([o.a, o.b, o.phi]);
        nums.extend(o.omega.into_iter().chain(o.speed));
    }
    nums.extend([s.controller.gamma, s.controller.c0, s.simulation.t_end, s.simulation.dt]);
    let a = &s.avoidance;
    nums.extend([a.safety_level, a.transition_in, a.transition_out, a.max_revolutions, a.lookahead, a.emergency_time]);
    assert!(nums.iter().all(|v| v.is_finite()), "a validated scenario holds a non-finite number: {nums:?}");
    s.model().expect("a validated scenario must build its model");

    let mut opts = s.simulation.options();
    let vehicles = (s.followers.len() + 1) as f64;
    let budget = STEP_BUDGET / vehicles;
    let ahead = (a.lookahead.max(a.transition_out) / opts.dt).round();
    if !(ahead <= budget) {
        return; // the leader's look-ahead alone exceeds the budget: validated, not simulated
    }
    opts.t_end = opts.t_end.min((budget - ahead) * opts.dt);
    opts.record_every = opts.record_every.min(1000);
    match simulate(s, &opts) {
        Ok(r) => {
            let finite = |name: &str, v: &[f64]| {
                if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                    panic!("simulation result `{name}` holds {x}");
                }
            };
            finite("t", &r.t);
            finite("states", &r.states);
            finite("leader", &r.leader);
            finite("controls", &r.controls);
            finite("formation_error", &r.formation_error);
            finite("peak_control", &r.metrics.peak_control);
            finite("control_energy", &r.metrics.control_energy);
            finite("final_formation_error", &[r.metrics.final_formation_error]);
            assert!(r.metrics.min_level.iter().all(|l| !l.is_nan()), "min_level holds NaN");
        }
        Err(e) => check_error(&e),
    }
}

/// An error must say what is wrong: a non-empty message, and a field path for scenario errors.
pub fn check_error(e: &Error) {
    let msg = e.to_string();
    assert!(!msg.trim().is_empty(), "empty error message: {e:?}");
    match e {
        Error::Scenario { path, .. } => assert!(!path.is_empty(), "scenario error without a path: {e:?}"),
        Error::InvalidParameter { name, .. } | Error::NonFinite { name, .. } => {
            assert!(!name.trim().is_empty(), "error without a field name: {e:?}")
        }
        Error::Diverged { value, quantity, .. } => {
            assert!(!quantity.is_empty(), "divergence without a quantity: {e:?}");
            assert!(!value.is_finite() || value.abs() > 1.0, "divergence at a small value: {e:?}");
        }
        _ => {}
    }
}
