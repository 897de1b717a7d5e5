//! Scenarios that a stress search outside the random suite's ranges (`tests/random_scenarios.rs`)
//! found, pinned with the property each broke. Both are valid scenarios at the edge of the
//! avoidance settings (transition times of a few steps, dt up to 0.047, k from 0.3 to 1.9).
//!
//! Both diverged before the transition in's plan was required to follow eq 16's level identity
//! under RK4 (`supervisor::keeps_level_identity`): a vehicle leaving a cycle at speed, with no
//! clear plan onto the obstacle it had just detected, planned to go back onto the cycle it was
//! leaving from far outside that ellipse (level about 59), where RK4's step of eq 16 is unstable
//! at this `dt`; the cycle solution ran off to 1e16 within two steps, the plan's checks judged
//! positions that far away clear, and the reference went to NaN (G) or took the follower to
//! 1e261 (G2).

use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::ellipse::Ellipse;
use tvset::limit_cycle::LimitCycle;
use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};
use tvset::supervisor::{integrate_cycle, keeps_level_identity, rk4_cycle_step};

/// The leader leaves obstacle 0's slow cycle (ω = −0.158) at 48 m/s and detects obstacle 1 with
/// no clear plan onto it: it diverged at t = 25.23 with "leader has reference = NaN".
const G_LEADER: &str = r#"{"name": "stress-1064", "leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [-0.9232015420720433, -0.375838188855911]}}, "followers": [{"offset": [-12.883593211285877, -4.847792044486951], "initial_state": [-5.250550949454087, -14.381281083877134, 1.8950170250947167, 3.15745322727609]}], "controller": {"gamma": 0.6177782445355254, "c0": 0.6853444931079286}, "obstacles": [{"center": [-11.51254597681449, -4.003296719580657], "a": 3.3565621632108606, "b": 1.5168970626337717, "phi": -1.442211865033748, "omega": -0.1575685184670546}, {"center": [-24.359582260052285, -7.97564524485921], "a": 0.6411269021011089, "b": 3.2903762001727466, "phi": -2.4024613737951808, "speed": 2.8438721648239875}], "avoidance": {"safety_level": 1.8664182021817364, "transition_in": 0.14658550681261756, "transition_out": 0.36209294513847357, "max_revolutions": 3.162953852062068, "lookahead": 0.46406627989368554, "emergency_time": 0.6067441209120823, "policy": "guarded"}, "simulation": {"t_end": 27.0, "dt": 0.04671893632063515, "record_every": 1}}"#;

/// A follower (k = 0.31, dt = 0.025) went to x = 1.2e261 at t = 41.35.
const G2_FOLLOWER: &str = r#"{"name": "stress-1166", "leader": {"path": {"kind": "sinusoid", "origin": [0.0, 0.0], "speed": 2.843215468347372, "amplitude": 1.9473506075529232, "frequency": 0.3500482296408103}}, "followers": [{"offset": [-12.709941934272022, -9.530626214524121], "initial_state": [-27.90689277978774, 0.5417881462114753, 0.899682072308746, -0.6454810674111267]}], "controller": {"gamma": 0.6583129355504076, "c0": 0.7984416357044449}, "obstacles": [{"center": [41.073714725163, -4.753316086313188], "a": 3.483364139254574, "b": 0.5983716427343927, "phi": -1.8644037565369267, "omega": 1.9942343972268657, "direction": "auto"}, {"center": [61.58245799852932, -8.175534270817622], "a": 0.4249509623199707, "b": 1.0076723247816457, "phi": 2.450695007677095, "speed": 1.024438894966378}, {"center": [45.266151583606245, -8.607649103164642], "a": 1.5007483592132749, "b": 1.6349384999885808, "phi": 1.3996752208972634, "speed": 4.930837062041896}, {"center": [36.590103862576996, -9.67200523273147], "a": 2.257713365842357, "b": 0.26856155109271695, "phi": -0.8327289901752692, "speed": 0.6197169156656567}, {"center": [62.13455525519492, -10.215138947216179], "a": 0.421277225264996, "b": 1.2862023649883114, "phi": -0.5098773914041881, "speed": 0.6024607163678087}], "avoidance": {"safety_level": 0.31174632700932786, "transition_in": 0.7311164611573097, "transition_out": 5.057661701121032, "max_revolutions": 1.4693484116391278, "lookahead": 11.2512219116818, "emergency_time": 0.3842423929003068, "policy": "guarded"}, "simulation": {"t_end": 43.0, "dt": 0.025350572059446515, "record_every": 1}}"#;

/// Runs a scenario file with its own settings; every recorded array must be finite.
fn run_finite(text: &str) {
    let s = Scenario::from_json(text).unwrap();
    let opts = SimOptions { t_end: s.simulation.t_end, dt: s.simulation.dt, record_every: 1, ..Default::default() };
    let r = simulate(&s, &opts).unwrap_or_else(|e| panic!("{}: {e}", s.name.as_deref().unwrap_or("?")));
    let t_last = *r.t.last().unwrap();
    assert!((t_last - s.simulation.t_end).abs() <= s.simulation.dt, "ended at {t_last}");
    for (name, a) in [("leader", &r.leader), ("states", &r.states), ("controls", &r.controls)] {
        assert!(a.iter().all(|v| v.is_finite()), "{name} has a non-finite value");
    }
    assert!(r.metrics.min_level.iter().all(|v| v.is_finite()));
}

#[test]
fn leader_going_back_from_far_out_does_not_diverge() {
    run_finite(G_LEADER);
}

#[test]
fn follower_going_back_from_far_out_does_not_diverge() {
    run_finite(G2_FOLLOWER);
}

/// The instability itself: from level 59 of G's obstacle 0, two RK4 steps of dt = 0.0467 throw
/// the solution out (the identity is broken); at dt = 0.005 the level decays as it must.
#[test]
fn rk4_of_eq16_far_out_breaks_the_level_identity_at_a_large_step() {
    let e = Ellipse::new(
        Vector2::new(-11.51254597681449, -4.003296719580657),
        3.3565621632108606,
        1.5168970626337717,
        -1.442211865033748,
    )
    .unwrap();
    let cycle = LimitCycle::new(e, -0.1575685184670546).unwrap();
    let z0 = Vector2::new(-22.035308926651776, -9.123364692637061);
    let l0 = e.level(&z0);
    assert!(l0 > 50.0, "{l0}");
    assert!(!keeps_level_identity(&e, l0, &integrate_cycle(&cycle, z0, 0.04671893632063515, 2)));
    let mut z = z0;
    for n in 1..=400 {
        z = rk4_cycle_step(&cycle, &z, 0.005);
        assert!(keeps_level_identity(&e, l0, &z), "step {n}: level {}", e.level(&z));
    }
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/stress_cases.txt"))),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// Where RK4 is well inside its stability interval (`dt·(3 l0 + 2 + ‖H‖) <= 1`; along x̃ the
    /// field's Jacobian `H − l I − x̃ ∇lᵀ` has `x̃·∇l = 2(l + 1)`), the check never rejects a
    /// step of a solution from any start level `l0` in [0, 4] (inside the safety regions of
    /// ordinary settings and beyond): it is not stricter than RK4's accuracy.
    #[test]
    fn stable_steps_keep_the_level_identity(
        (a, b, phi) in (0.2..5.0f64, 0.2..5.0f64, -3.2..3.2f64),
        (omega, l0, th) in (prop_oneof![-4.0..-0.1f64, 0.1..4.0f64], 0.0..4.0f64, -3.2..3.2f64),
        (frac, n) in (0.05..1.0f64, 1usize..300),
    ) {
        let e = Ellipse::new(Vector2::new(3.0, -2.0), a, b, phi).unwrap();
        let cycle = LimitCycle::new(e, omega).unwrap();
        let rho = (1.0 + l0).sqrt();
        let z0 = e.from_unit(&Vector2::new(rho * th.cos(), rho * th.sin()));
        let l_start = e.level(&z0);
        let dt = frac / (3.0 * l_start.max(0.0) + 2.0 + cycle.h_matrix().norm());
        let mut z = z0;
        for i in 1..=n {
            z = rk4_cycle_step(&cycle, &z, dt);
            prop_assert!(keeps_level_identity(&e, l_start, &z), "step {}: level {} from {}", i, e.level(&z), l_start);
        }
    }
}
