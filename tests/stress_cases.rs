//! Scenarios that a stress search outside the random suite's ranges (`tests/random_scenarios.rs`)
//! found, pinned with the property each broke. All are valid scenarios at the edge of the
//! settings the guarantees are measured for (transition times of a few steps, dt up to 0.047, k
//! from 0.3 to 1.9; or a leader blocked for tens of seconds).
//!
//! - **G, G2** diverged before the transition in's plan was required to follow eq 16's level
//!   identity under RK4 (`supervisor::keeps_level_identity`): a vehicle leaving a cycle at speed,
//!   with no clear plan onto the obstacle it had just detected, planned to go back onto the cycle
//!   it was leaving from far outside that ellipse (level about 59), where RK4's step of eq 16 is
//!   unstable at this `dt`; the cycle solution ran off to 1e16 within two steps, the plan's
//!   checks judged positions that far away clear, and the reference went to NaN (G) or took the
//!   follower to 1e261 (G2).
//! - **B, C, E** entered ellipses before detection looked one step ahead where a step crosses
//!   most of the safety band (a thin ellipse at speed, or a small `k`): detected already deep in
//!   the band, the vehicle was left a two-step transition in, or a late one it lagged behind.
//! - **A, A2** entered ellipses before a vehicle flagged blocked was limited to calm exits: the
//!   leader left its cycle by a blend that caught up with a virtual reference tens of seconds
//!   ahead (43 and 410 m/s), and its follower crossed safety bands within a step.
//! - **H** (session 12's stress search) jumped through an ellipse: with `T_out` of two steps the
//!   exit's blends include one of a single step; the leader, circling obstacle 1 while its
//!   virtual reference ran 6 m ahead past obstacle 0, left by that blend, its reference jumping
//!   through obstacle 0 in one step (180 m/s, level −0.986 along the chord) while the step's
//!   cubic of `l`, built from its two slow ends, and so the metrics, said +0.02. A step whose
//!   displacement its end velocities do not explain is now judged by its chord too
//!   (`supervisor::hermite_min_level`), and a blend's peak speed counts each step's chord.
//! - **I** (the same search, seed 3999) ended in an obstacle's centre: a 0.06 m ellipse at
//!   13.5 m/s turns `ω dt ≈ 1.5` rad per step of dt = 0.0087, and RK4's step of eq 16 shrinks
//!   such a turn faster than eq 16 pushes back, so the cycle solutions, and the leader on
//!   one, spiralled into the centre (level −1). Such a step size is now refused up front,
//!   naming the obstacle (`ObstacleField::check_rk4_cycles`).

use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::ellipse::Ellipse;
use tvset::limit_cycle::LimitCycle;
use tvset::obstacle::{Obstacle, ObstacleField};
use tvset::quintic::Kinematics;
use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};
use tvset::supervisor::{
    integrate_cycle, keeps_level_identity, rk4_cycle_step, AvoidanceConfig, ModeKind, Role, Supervisor,
    SupervisorParams, VirtualFuture,
};

/// The leader leaves obstacle 0's slow cycle (ω = −0.158) at 48 m/s and detects obstacle 1 with
/// no clear plan onto it: it diverged at t = 25.23 with "leader has reference = NaN".
const G_LEADER: &str = r#"{"name": "stress-1064", "leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [-0.9232015420720433, -0.375838188855911]}}, "followers": [{"offset": [-12.883593211285877, -4.847792044486951], "initial_state": [-5.250550949454087, -14.381281083877134, 1.8950170250947167, 3.15745322727609]}], "controller": {"gamma": 0.6177782445355254, "c0": 0.6853444931079286}, "obstacles": [{"center": [-11.51254597681449, -4.003296719580657], "a": 3.3565621632108606, "b": 1.5168970626337717, "phi": -1.442211865033748, "omega": -0.1575685184670546}, {"center": [-24.359582260052285, -7.97564524485921], "a": 0.6411269021011089, "b": 3.2903762001727466, "phi": -2.4024613737951808, "speed": 2.8438721648239875}], "avoidance": {"safety_level": 1.8664182021817364, "transition_in": 0.14658550681261756, "transition_out": 0.36209294513847357, "max_revolutions": 3.162953852062068, "lookahead": 0.46406627989368554, "emergency_time": 0.6067441209120823, "policy": "guarded"}, "simulation": {"t_end": 27.0, "dt": 0.04671893632063515, "record_every": 1}}"#;

/// A follower (k = 0.31, dt = 0.025) went to x = 1.2e261 at t = 41.35. (Since the detection
/// looks a step ahead, c14901e, this run no longer reaches that plan: it stays as a run that
/// must end finite; the leader's case above still fails without the check.)
const G2_FOLLOWER: &str = r#"{"name": "stress-1166", "leader": {"path": {"kind": "sinusoid", "origin": [0.0, 0.0], "speed": 2.843215468347372, "amplitude": 1.9473506075529232, "frequency": 0.3500482296408103}}, "followers": [{"offset": [-12.709941934272022, -9.530626214524121], "initial_state": [-27.90689277978774, 0.5417881462114753, 0.899682072308746, -0.6454810674111267]}], "controller": {"gamma": 0.6583129355504076, "c0": 0.7984416357044449}, "obstacles": [{"center": [41.073714725163, -4.753316086313188], "a": 3.483364139254574, "b": 0.5983716427343927, "phi": -1.8644037565369267, "omega": 1.9942343972268657, "direction": "auto"}, {"center": [61.58245799852932, -8.175534270817622], "a": 0.4249509623199707, "b": 1.0076723247816457, "phi": 2.450695007677095, "speed": 1.024438894966378}, {"center": [45.266151583606245, -8.607649103164642], "a": 1.5007483592132749, "b": 1.6349384999885808, "phi": 1.3996752208972634, "speed": 4.930837062041896}, {"center": [36.590103862576996, -9.67200523273147], "a": 2.257713365842357, "b": 0.26856155109271695, "phi": -0.8327289901752692, "speed": 0.6197169156656567}, {"center": [62.13455525519492, -10.215138947216179], "a": 0.421277225264996, "b": 1.2862023649883114, "phi": -0.5098773914041881, "speed": 0.6024607163678087}], "avoidance": {"safety_level": 0.31174632700932786, "transition_in": 0.7311164611573097, "transition_out": 5.057661701121032, "max_revolutions": 1.4693484116391278, "lookahead": 11.2512219116818, "emergency_time": 0.3842423929003068, "policy": "guarded"}, "simulation": {"t_end": 43.0, "dt": 0.025350572059446515, "record_every": 1}}"#;

/// A leader flagged blocked at t = 43.1 used to leave obstacle 0's cycle at t = 77 by a blend
/// that caught up with its virtual reference 34 s ahead (peak speed 43 m/s, 48 times its
/// nominal speed); its follower tracked it and crossed obstacle 0's safety band in a step
/// (min l = −0.245).
const A_BLOCKED_LEADER: &str = r#"{"name": "stress-2346", "leader": {"path": {"kind": "waypoints", "times": [0.0, 19.89343812795496, 39.78687625590992, 59.680314383864875, 79.57375251181983, 99.4671906397748], "points": [[0.0, 0.0], [16.056918575792896, 8.098738047954631], [32.11383715158579, 10.039641121108284], [48.17075572737868, 1.1989875062367243], [64.22767430317158, -7.585080893698455], [80.28459287896449, -17.065263384526613]]}}, "followers": [{"offset": [-23.851980835761765, 8.969686955589221], "initial_state": [-37.26437145238332, 3.6470222843897275, 3.197824761349189, -3.036967166441841]}], "controller": {"gamma": 0.5729407726485785, "c0": 0.3004873765995736}, "obstacles": [{"center": [20.25507424985918, 10.225765607134033], "a": 1.2936427969653488, "b": 0.3954205510781515, "phi": -1.3493330843491342, "omega": -0.6994296012575444}, {"center": [24.09178695539622, 11.866471350971482], "a": 3.382815006616769, "b": 1.469411336355073, "phi": 0.5500451660673744, "omega": -0.6303344891887606}], "avoidance": {"safety_level": 1.0, "transition_in": 1.0, "transition_out": 2.0, "max_revolutions": 2.0, "lookahead": 6.0, "emergency_time": 1.0, "policy": "guarded"}, "simulation": {"t_end": 81.0, "dt": 0.017035219958356308, "record_every": 1}}"#;

/// The same with a block of 65 s: an exit at 410 m/s took the follower through obstacle 3
/// undetected (min l = −0.756).
const A2_BLOCKED_LEADER: &str = r#"{"name": "stress-1492", "leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [2.584388568079677, -0.8668090819616487]}}, "followers": [{"offset": [-7.1884639261851895, 5.8339587175095495], "initial_state": [-11.578182093693085, 11.468589638581015, -0.23173663737575945, -0.5920581504787972]}], "controller": {"gamma": 0.425453496147537, "c0": 0.3415509345406823}, "obstacles": [{"center": [40.48697224166666, -13.460619046924222], "a": 2.99187249124484, "b": 2.655276307359308, "phi": 0.6357085538323242, "omega": -0.704510367416127}, {"center": [49.04492316630893, -16.887097536579553], "a": 1.8780417094734514, "b": 1.4352280364154342, "phi": 2.1189394924798064, "omega": -1.414064066967733}, {"center": [56.67613883389211, -17.777136079592026], "a": 0.8352450376223904, "b": 1.3555244173273555, "phi": 0.690548448938952, "omega": -4.278794286106821}, {"center": [86.7668144581088, -24.29520608307774], "a": 0.5536332451198777, "b": 1.3727089287429999, "phi": -0.636100019668504, "omega": -1.568649493763908}], "avoidance": {"safety_level": 1.2155161747816998, "transition_in": 3.0701230908893695, "transition_out": 1.5818248309999443, "max_revolutions": 3.1904688062959217, "lookahead": 4.9501642839664814, "emergency_time": 2.5004837188527604, "policy": "guarded"}, "simulation": {"t_end": 82.0, "dt": 0.008603754635385095, "record_every": 1}}"#;

/// A thin ellipse (b/a = 0.148) at speed 2.56, dt = 0.018: follower 0 at 8.7 m/s went from
/// l = 1.31 to 0.135 in one step, was left a two-step transition in, and ended inside
/// (min l = −0.118).
const B_THIN_FAST: &str = r#"{"name": "stress-1029", "leader": {"path": {"kind": "sinusoid", "origin": [0.0, 0.0], "speed": 2.5592988080815062, "amplitude": 0.19678614466580857, "frequency": 0.15120873941966745}}, "followers": [{"offset": [-11.055570660861747, -0.9269995458336648], "initial_state": [-13.446656725311442, 2.7456483197686623, -0.4286805769849229, 0.3715839478640741]}], "controller": {"gamma": 0.20057292659023596, "c0": 0.7644985801061134}, "obstacles": [{"center": [33.93552085750021, -1.7745478597680244], "a": 0.2109856698950524, "b": 1.4281102561477712, "phi": -0.6950618782145099, "omega": 2.004781864255311}, {"center": [38.92589131425783, 0.13963194951554678], "a": 2.420317895137539, "b": 0.9415808543015398, "phi": -0.05812487882181472, "omega": 2.7400534086534947}], "avoidance": {"safety_level": 1.0, "transition_in": 1.0, "transition_out": 2.0, "max_revolutions": 2.0, "lookahead": 6.0, "emergency_time": 1.0, "policy": "guarded"}, "simulation": {"t_end": 21.0, "dt": 0.01836786105793123, "record_every": 1}}"#;

/// A thin ellipse (b/a = 0.13) at speed 2.5, dt = 0.015: detected late, the follower tracked
/// its cycle solution with a lag that took it inside for 95 steps (min l = −3.1e-3).
const C_THIN_LAG: &str = r#"{"name": "stress-1443", "leader": {"path": {"kind": "sinusoid", "origin": [0.0, 0.0], "speed": 2.5104202076093847, "amplitude": 3.1517231111666, "frequency": 0.28742119312941844}}, "followers": [{"offset": [0.24194323354667802, 9.592670682315639], "initial_state": [5.711001584553468, 10.565875384208647, 1.7175606513181916, 1.7887925202617296]}], "controller": {"gamma": 0.21743360070216095, "c0": 0.5744553708903742}, "obstacles": [{"center": [40.14487056193654, -4.08369468541216], "a": 3.29312775497929, "b": 0.4799472296378853, "phi": 2.1973331291878857, "omega": 2.097390283420551}, {"center": [39.81984773962293, 3.3999367735182027], "a": 2.755955821395365, "b": 0.35605616517891614, "phi": 0.8039315114560148, "omega": -1.286277090516805}], "avoidance": {"safety_level": 1.0, "transition_in": 1.0, "transition_out": 2.0, "max_revolutions": 2.0, "lookahead": 6.0, "emergency_time": 1.0, "policy": "guarded"}, "simulation": {"t_end": 21.0, "dt": 0.014905527025757972, "record_every": 1}}"#;

/// A small safety level (k = 0.104, dt = 0.017): detected at l ≈ 0.6 of a band it crossed in a
/// step, follower 0 was inside by the end of its two-step transition in (min l = −0.074).
const E_SMALL_K: &str = r#"{"name": "stress-1079", "leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [1.3204985929404391, -0.2965119452818882]}}, "followers": [{"offset": [-5.018010005271821, 1.099406611489334], "initial_state": [-4.357235613610264, -3.248402327788538, -0.6639052611640452, 1.015549071749028]}], "controller": {"gamma": 0.86237538400731, "c0": 0.9704777668815343}, "obstacles": [{"center": [61.50676870151769, -13.94706560549805], "a": 2.803304673617498, "b": 0.8526676869287614, "phi": -1.3315255130091865, "omega": -0.3913168761887077}], "avoidance": {"safety_level": 0.10381546166461808, "transition_in": 1.0, "transition_out": 2.0, "max_revolutions": 2.0, "lookahead": 4.235816854551216, "emergency_time": 1.0, "policy": "guarded"}, "simulation": {"t_end": 55.0, "dt": 0.016843397655939618, "record_every": 1}}"#;

/// H: a line leader circling obstacle 1 while its virtual reference runs past obstacle 0;
/// `transition_out` 0.057 at dt 0.0334 (two steps), look-ahead 0.0856.
const H_ONE_STEP_BLEND: &str = r#"{"name": "R1-one-step-exit-blend", "leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [0.0474, 0.889]}}, "followers": [{"offset": [-3.0, 0.0], "initial_state": [-3.0, 0.0, 0.0, 0.9]}], "obstacles": [{"center": [1.2153, 21.4009], "a": 2.5653, "b": 1.5325, "phi": 2.0812, "omega": 0.3844}, {"center": [1.2512, 16.7002], "a": 1.1685, "b": 0.8063, "phi": -2.4826, "omega": -0.2995}], "avoidance": {"transition_in": 1.85, "transition_out": 0.057, "lookahead": 0.0856, "emergency_time": 0.29}, "simulation": {"t_end": 40.0, "dt": 0.0334, "record_every": 1}}"#;

/// Runs a scenario file with its own settings; every recorded array must be finite.
fn run_finite(text: &str) -> tvset::sim::SimResult {
    let s = Scenario::from_json(text).unwrap();
    let opts = SimOptions { t_end: s.simulation.t_end, dt: s.simulation.dt, record_every: 1, ..Default::default() };
    let r = simulate(&s, &opts).unwrap_or_else(|e| panic!("{}: {e}", s.name.as_deref().unwrap_or("?")));
    let t_last = *r.t.last().unwrap();
    assert!((t_last - s.simulation.t_end).abs() <= s.simulation.dt, "ended at {t_last}");
    for (name, a) in [("leader", &r.leader), ("states", &r.states), ("controls", &r.controls)] {
        assert!(a.iter().all(|v| v.is_finite()), "{name} has a non-finite value");
    }
    r
}

#[test]
fn leader_going_back_from_far_out_does_not_diverge() {
    run_finite(G_LEADER);
}

#[test]
fn follower_going_back_from_far_out_does_not_diverge() {
    run_finite(G2_FOLLOWER);
}

/// A vehicle flagged blocked leaves its cycle only by a calm blend (peak speed at most twice
/// the larger of its own and its virtual reference's, plus 1): here none appears, so the
/// leader keeps circulating, flagged, and every vehicle stays out of every ellipse.
#[test]
fn a_blocked_leader_does_not_leave_at_speed() {
    for text in [A_BLOCKED_LEADER, A2_BLOCKED_LEADER] {
        let r = run_finite(text);
        assert!(r.metrics.blocked[0], "the leader is flagged blocked");
        let min = r.metrics.min_level.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min >= -1e-6, "min l = {min}");
        let peak = r.leader.chunks(6).map(|k| k[2].hypot(k[3])).fold(0.0, f64::max);
        assert!(peak < 10.0, "leader reference peak speed {peak}");
    }
}

/// Where the next step would cross more than half the safety band, detection happens a step
/// early, outside the band, and the transition in has room to work: all three stay out of
/// every ellipse.
#[test]
fn a_band_crossed_in_a_step_is_detected_a_step_early() {
    for (name, text) in [("B", B_THIN_FAST), ("C", C_THIN_LAG), ("E", E_SMALL_K)] {
        let r = run_finite(text);
        let min = r.metrics.min_level.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min >= -1e-6, "{name}: min l = {min}");
    }
}

/// A thin ellipse's bounding disc reaches levels of 50 and more. A follower inside it but
/// still outside the band (level 59), closing at 37.5 m/s, is detected a step early (its next
/// position would be at level 0.1), but at dt = 0.047 no cycle solution can be integrated from
/// where it is: with no plan at all it keeps its nominal reference (before, it entered the
/// cycle directly there, whose RK4 solution is at 10¹⁴¹ two steps later), and detection runs
/// again at the next step.
#[test]
fn an_early_detection_with_no_plan_keeps_the_reference() {
    let e = Ellipse::new(Vector2::new(0.0, 0.0), 2.26, 0.27, 0.0).unwrap();
    let field = ObstacleField::new(vec![Obstacle::new(e, 0.5).unwrap()], 1.0).unwrap();
    let dt = 0.047;
    let params = SupervisorParams::new(AvoidanceConfig::default(), dt).unwrap();
    let now = Kinematics::new(Vector2::new(0.0, 2.09), Vector2::new(0.0, -37.5), Vector2::zeros());
    let prev = Kinematics::new(Vector2::new(0.0, 2.09 + 37.5 * dt), now.vel, Vector2::zeros());
    assert!(e.level(&now.pos) > 50.0 && e.level(&(now.pos + now.vel * dt)) < 0.5);
    // The nominal future: straight on at the same speed.
    struct Straight(Kinematics, f64);
    impl VirtualFuture for Straight {
        fn at_step(&self, k: usize) -> Kinematics {
            let s = &self.0;
            Kinematics::new(s.pos + s.vel * (k as f64 * self.1), s.vel, s.acc)
        }
    }
    let mut sup = Supervisor::new();
    let mut events = Vec::new();
    sup.supervise(&params, &field, Role::Follower, 10, 0.47, &now, Some(&prev), &Straight(now, dt), &mut |k, j| {
        events.push((k, j))
    });
    assert_eq!(sup.mode(), ModeKind::Nominal, "events {events:?}");
    assert!(events.is_empty(), "{events:?}");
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

/// RK4's own invariant cycle lies outside the ellipse where `ω dt` is 0.05–0.3 (levels up to
/// about 2e-5): a solution started on the ellipse climbs to it, which the check must allow
/// (with a slack of 1e-6 it did not: 2.38e-6 after one step here, and every transition in from
/// near the ellipse was refused).
#[test]
fn rk4s_own_cycle_outside_the_ellipse_keeps_the_identity() {
    let e = Ellipse::new(Vector2::new(0.0, 0.0), 1.0, 1.0, 0.0).unwrap();
    for (omega, dt) in [(3.9, 0.053), (4.0, 0.05), (8.0, 0.025)] {
        let cycle = LimitCycle::new(e, omega).unwrap();
        for l0 in [-1e-5f64, 0.0, 5e-6] {
            let z0 = e.from_unit(&Vector2::new((1.0 + l0).sqrt(), 0.0));
            let l_start = e.level(&z0);
            let mut z = z0;
            for n in 1..=400 {
                z = rk4_cycle_step(&cycle, &z, dt);
                assert!(
                    keeps_level_identity(&e, l_start, &z),
                    "ω = {omega}, dt = {dt}, l0 = {l0}: step {n} at {}",
                    e.level(&z)
                );
            }
        }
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

/// H: no recorded step of the leader's reference or of the follower passes through an
/// ellipse, judged independently of the library's step test: 201 samples of every step's cubic
/// Hermite interpolant of the positions (from the recorded positions and velocities; along an
/// orbit it follows the arc to `O(dt⁴)`, across a jump it is about the chord), and the leader's
/// reference never moves faster than 5 m/s (its path's speed is 0.89). Before the fix its
/// reference jumped 6 m through obstacle 0 in one step.
#[test]
fn a_one_step_exit_blend_does_not_jump_through_an_obstacle() {
    let s = Scenario::from_json(H_ONE_STEP_BLEND).unwrap();
    let r = run_finite(H_ONE_STEP_BLEND);
    let dt = s.simulation.dt;
    let ellipses: Vec<Ellipse> =
        s.obstacles.iter().map(|o| Ellipse::new(o.center.into(), o.a, o.b, o.phi).unwrap()).collect();
    // (position, velocity) per recorded step.
    let dense_min = |a: (Vector2<f64>, Vector2<f64>), b: (Vector2<f64>, Vector2<f64>)| {
        let mut m = f64::INFINITY;
        for i in 0..=200 {
            let u = i as f64 / 200.0;
            let (u2, u3) = (u * u, u * u * u);
            let p = (2.0 * u3 - 3.0 * u2 + 1.0) * a.0
                + (u3 - 2.0 * u2 + u) * dt * a.1
                + (-2.0 * u3 + 3.0 * u2) * b.0
                + (u3 - u2) * dt * b.1;
            for e in &ellipses {
                m = m.min(e.level(&p));
            }
        }
        m
    };
    let leader: Vec<_> = r.leader.chunks(6).map(|k| (Vector2::new(k[0], k[1]), Vector2::new(k[2], k[3]))).collect();
    let follower: Vec<_> = r.states.chunks(4).map(|k| (Vector2::new(k[0], k[1]), Vector2::new(k[2], k[3]))).collect();
    for (name, path) in [("leader", &leader), ("follower", &follower)] {
        for (k, w) in path.windows(2).enumerate() {
            let m = dense_min(w[0], w[1]);
            assert!(m >= -1e-6, "{name}: step {k} (t = {:.4}) passes through an ellipse: level {m}", r.t[k]);
        }
    }
    let fastest = leader.windows(2).map(|w| (w[1].0 - w[0].0).norm() / dt).fold(0.0, f64::max);
    assert!(fastest < 5.0, "the leader's reference moved at {fastest} m/s");
    let min = r.metrics.min_level.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(min >= -1e-6, "min l = {min}");
}

/// I: a tiny, fast obstacle (0.058 × 0.093 m at 13.5 m/s, `ω dt ≈ 1.5` at dt = 0.0087) is
/// refused, naming `obstacles[0].omega`, by the simulator and the onboard controller alike; at
/// a fiftieth of the step (`ω dt ≈ 0.03`, where RK4 keeps the cycle solutions on the ellipse)
/// the same scenario runs and stays outside.
#[test]
fn a_cycle_that_rk4_would_shrink_into_its_ellipse_is_refused_by_name() {
    let text = r#"{"leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [1.0, 0.0]}},
        "followers": [{"offset": [-2.0, 0.0], "initial_state": [-2.0, 0.0, 1.0, 0.0]}],
        "obstacles": [{"center": [10.0, 0.03], "a": 0.058, "b": 0.093, "phi": 0.0, "speed": 13.5}],
        "simulation": {"t_end": 20.0, "dt": 0.0087}}"#;
    let s = Scenario::from_json(text).unwrap();
    let named = |e: &tvset::error::Error| matches!(e, tvset::error::Error::InvalidParameter { name, .. } if name == "obstacles[0].omega");
    // (The file itself is valid: whether a step size suits it is the run's question.)
    s.validate().unwrap();
    let opts = s.simulation.options();
    let e = simulate(&s, &opts).unwrap_err();
    assert!(named(&e), "{e}");
    assert!(e.to_string().contains("RK4"), "{e}");
    let model = s.model().unwrap();
    let on = tvset::onboard::OnboardOptions { dt: opts.dt, ..Default::default() };
    let e = tvset::onboard::Onboard::new(&model, &on).unwrap_err();
    assert!(named(&e), "{e}");
    // A fiftieth of the step (`ω dt ≈ 0.03`): accepted, and safe.
    let fine = SimOptions { dt: opts.dt / 50.0, record_every: 0, ..opts };
    let r = simulate(&s, &fine).unwrap();
    let min = r.metrics.min_level.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(min >= -1e-6, "min l = {min}");
}
