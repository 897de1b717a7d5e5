//! The paper's scenario (SPEC §7) under both policies: what the guarded supervisor guarantees,
//! and how the paper's literal rules behave.

use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions, SimResult};
use tvset::supervisor::{EventKind, Policy};
use tvset::VehicleId;

fn run(policy: Policy) -> SimResult {
    let opts = SimOptions { t_end: 80.0, dt: 0.01, record_every: 1, policy: Some(policy), ..Default::default() };
    simulate(&Scenario::paper(), &opts).expect("the paper preset runs")
}

fn count(r: &SimResult, vehicle: VehicleId, kind: EventKind, obstacle: usize) -> usize {
    r.events.iter().filter(|e| e.vehicle == vehicle && e.kind == kind && e.obstacle == obstacle).count()
}

#[test]
fn guarded_paper_preset_is_safe_switches_once_and_converges() {
    let r = run(Policy::Guarded);
    assert_eq!((r.q, r.m), (2, 3));
    assert_eq!(r.t.len(), 8001);
    assert!((r.t[8000] - 80.0).abs() < 1e-9);
    // Safety: min l >= -1e-6 for every vehicle and obstacle over every step.
    for (k, &l) in r.metrics.min_level.iter().enumerate() {
        assert!(l >= -1e-6, "vehicle row {} obstacle {}: min l = {l:e}", k / 3, k % 3);
    }
    // Each vehicle enters and leaves each obstacle it meets exactly once, and rejoins.
    let vehicles = [VehicleId::Leader, VehicleId::Follower(0), VehicleId::Follower(1)];
    let mut met = 0;
    for v in vehicles {
        for j in 0..3 {
            let d = count(&r, v, EventKind::Detected, j);
            assert!(d <= 1, "{v} detected obstacle {j} {d} times");
            if d == 1 {
                met += 1;
                for kind in [EventKind::ReachedCycle, EventKind::Leaving, EventKind::Rejoined] {
                    assert_eq!(count(&r, v, kind, j), 1, "{v}, obstacle {j}, {kind:?}");
                }
            }
        }
    }
    // The paper's encounters: follower 0 at obstacle 0, follower 1 at obstacle 1, leader at 2.
    assert_eq!(count(&r, VehicleId::Follower(0), EventKind::Detected, 0), 1);
    assert_eq!(count(&r, VehicleId::Follower(1), EventKind::Detected, 1), 1);
    assert_eq!(count(&r, VehicleId::Leader, EventKind::Detected, 2), 1);
    assert_eq!(r.metrics.switches.iter().sum::<u32>(), 4 * met);
    assert!(r.metrics.blocked.iter().all(|&b| !b));
    // The formation error at t = 80.
    assert!(r.metrics.final_formation_error < 1e-6, "{:e}", r.metrics.final_formation_error);
    assert!(r.formation_error[8000] < 1e-6);
    // Everything finite.
    assert!(r.states.iter().chain(&r.controls).chain(&r.leader).all(|v| v.is_finite()));
}

#[test]
fn paper_policy_reproduces_the_failures_of_the_literal_rules() {
    let r = run(Policy::Paper);
    let lv = |v: usize, j: usize| r.metrics.min_level[v * 3 + j];
    // 1. The leader exits prematurely, re-detects, and cuts through obstacle 2.
    assert!(lv(0, 2) < -0.5, "leader min l at obstacle 2: {}", lv(0, 2));
    assert!(count(&r, VehicleId::Leader, EventKind::Detected, 2) >= 2);
    // 2. Follower 0 overshoots into the ellipse of obstacle 0 (velocity mismatch at the switch),
    //    follower 1 into obstacle 1.
    assert!(lv(1, 0) < -0.1, "follower 0 min l at obstacle 0: {}", lv(1, 0));
    assert!(lv(2, 1) < 0.0, "follower 1 min l at obstacle 1: {}", lv(2, 1));
    // Chattering: far more switches than one encounter's four.
    assert!(r.metrics.switches[1] > 20 && r.metrics.switches[2] > 20, "{:?}", r.metrics.switches);
    // 4. No liveness rule in the paper: here the leader ends up orbiting obstacle 2 (still on
    //    its cycle at t = 80, after `max_revolutions` turns at t ≈ 83), and the library flags it
    //    then, with an event.
    let leader_mode = r.modes[r.modes.len() - (r.q + 1)];
    assert_eq!(leader_mode, tvset::supervisor::ModeKind::OnCycle as u8);
    assert!(!r.metrics.blocked[0] && count(&r, VehicleId::Leader, EventKind::Blocked, 2) == 0);
    let opts = SimOptions { t_end: 90.0, dt: 0.01, record_every: 0, policy: Some(Policy::Paper), ..Default::default() };
    let longer = simulate(&Scenario::paper(), &opts).unwrap();
    assert!(longer.metrics.blocked[0] && count(&longer, VehicleId::Leader, EventKind::Blocked, 2) == 1);
    // The guarded policy on the same preset keeps every level non-negative.
    let g = run(Policy::Guarded);
    assert!(g.metrics.min_level.iter().all(|&l| l >= -1e-6));
}

#[test]
fn recording_stride_and_no_recording() {
    let base = SimOptions { t_end: 10.0, dt: 0.01, ..Default::default() };
    let full = simulate(&Scenario::paper(), &SimOptions { record_every: 1, ..base }).unwrap();
    let strided = simulate(&Scenario::paper(), &SimOptions { record_every: 7, ..base }).unwrap();
    let none = simulate(&Scenario::paper(), &SimOptions { record_every: 0, ..base }).unwrap();
    // Stride 7 over 1000 steps: 0, 7, ..., 994 and the final step 1000.
    assert_eq!(strided.t.len(), 1000 / 7 + 2);
    assert_eq!(*strided.t.last().unwrap(), full.t[1000]);
    for (k, &t) in strided.t.iter().enumerate() {
        let i = (t / 0.01).round() as usize;
        assert_eq!(&strided.states[k * 8..k * 8 + 8], &full.states[i * 8..i * 8 + 8], "t = {t}");
    }
    assert!(none.t.is_empty() && none.states.is_empty() && none.controls.is_empty());
    // Metrics do not depend on the recording.
    assert_eq!(none.metrics, full.metrics);
    assert_eq!(strided.metrics, full.metrics);
    assert_eq!(none.events, full.events);
}

#[test]
fn divergence_stops_with_an_error_naming_time_vehicle_and_value() {
    let mut s = Scenario::paper();
    // Within the divergence limit at the start (beyond it is an error at t = 0), and a gain
    // of 1e4 takes the velocity past it in the first step.
    s.followers[0].initial_state = [-20.0, -2.0, 9e99, 0.0];
    s.controller.c0 = 1e4;
    let err = simulate(&s, &SimOptions { t_end: 1.0, ..Default::default() }).unwrap_err();
    match &err {
        tvset::Error::Diverged { t, vehicle, quantity, value } => {
            assert_eq!(*vehicle, VehicleId::Follower(0));
            assert!(*t > 0.0 && *t <= 1.0, "t = {t}");
            assert!(quantity.starts_with("state[") || quantity == "control", "{quantity}");
            assert!(value.is_finite() && value.abs() > tvset::sim::DIVERGENCE_LIMIT, "{value}");
        }
        other => panic!("expected Diverged, got {other:?}"),
    }
    let msg = err.to_string();
    // A finite but exploding value is printed in scientific notation, not as 108 digits.
    assert!(msg.contains("follower 0") && msg.contains("e103") && msg.len() < 100, "{msg}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    /// Every vehicle's `switches` is the number of its mode switches in the event log and its
    /// `blocked` flag whether the log has its `blocked` event, whatever the end time and
    /// recording stride under both policies. Each event but `blocked` is one switch, except a
    /// `reached_cycle` at the same time as its `detected` (the paper's followers switch onto
    /// the cycle directly: one switch, both events). (The leader is planned 6 s ahead; its
    /// metrics once counted switches past `t_end`: at `t_end = 16` it had one and no event.)
    #[test]
    fn switches_and_blocked_agree_with_the_event_log(
        t_end in 0.0f64..80.0,
        record_every in proptest::sample::select(vec![0usize, 1, 7]),
        paper in proptest::bool::ANY,
    ) {
        let policy = if paper { Policy::Paper } else { Policy::Guarded };
        let opts = SimOptions { t_end, dt: 0.01, record_every, policy: Some(policy), ..Default::default() };
        let r = simulate(&Scenario::paper(), &opts).expect("the paper preset runs");
        for (row, v) in [VehicleId::Leader, VehicleId::Follower(0), VehicleId::Follower(1)].into_iter().enumerate() {
            let mine = || r.events.iter().filter(|e| e.vehicle == v);
            let log: Vec<_> = mine().collect();
            let direct = log.windows(2).filter(|w| {
                w[0].kind == EventKind::Detected && w[1].kind == EventKind::ReachedCycle && w[0].t == w[1].t
            });
            let switches = log.iter().filter(|e| e.kind != EventKind::Blocked).count() - direct.count();
            let blocked = mine().any(|e| e.kind == EventKind::Blocked);
            proptest::prop_assert_eq!(r.metrics.switches[row] as usize, switches, "{} switches", v);
            proptest::prop_assert_eq!(r.metrics.blocked[row], blocked, "{} blocked", v);
        }
    }
}
