//! The seeded random-scenario suite of the guarded supervisor (SPEC §6's guarantees).
//!
//! `TVSET_RANDOM_SCENARIOS=N` runs N scenarios (default 500); `TVSET_RANDOM_SEED=S` starts at
//! seed S. Every failure names its seed; rerun one with `TVSET_RANDOM_SEED=S TVSET_RANDOM_SCENARIOS=1`.

mod common;

use tvset::sim::{SimOptions, Simulation};
use tvset::supervisor::{EventKind, ModeKind};
use tvset::VehicleId;

fn count() -> u64 {
    std::env::var("TVSET_RANDOM_SCENARIOS").ok().and_then(|s| s.parse().ok()).unwrap_or(500)
}
fn first_seed() -> u64 {
    std::env::var("TVSET_RANDOM_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1)
}

/// The sign of the angular momentum `(p − c) × v` of a vehicle about obstacle `j`'s centre.
fn turning_sign(model: &tvset::sim::Model, j: usize, p: [f64; 2], v: [f64; 2]) -> f64 {
    let c = model.obstacles.get(j).ellipse().center();
    ((p[0] - c.x) * v[1] - (p[1] - c.y) * v[0]).signum()
}

/// Checks one scenario (every obstacle's direction `auto` if asked); returns a description of
/// the first violated guarantee.
fn check(seed: u64, auto: bool) -> Result<(), String> {
    let mut g = common::random_scenario(seed);
    if auto {
        g.scenario.obstacles = g.scenario.obstacles.iter().map(|o| o.auto()).collect();
    }
    let model = g.scenario.model().map_err(|e| format!("invalid scenario: {e}"))?;
    let q = model.offsets.len();
    let m = model.obstacles.len();
    let opts = SimOptions { t_end: g.t_end, dt: g.dt, record_every: 1, ..Default::default() };
    let r = Simulation::new(&model, &opts).and_then(|s| s.run()).map_err(|e| format!("run failed: {e}"))?;
    // Safety: no vehicle ever enters any avoidance ellipse (min l >= -1e-6, every step).
    for v in 0..=q {
        for j in 0..m {
            let l = r.metrics.min_level[v * m + j];
            if l < -1e-6 {
                return Err(format!("vehicle row {v} entered obstacle {j}: min l = {l:e}"));
            }
        }
    }
    // The minimum levels are min(k, the minimum over every step, each judged on its cubic
    // interpolant): at most min(k, the minimum over the recorded positions), and close to it
    // (the interpolant dips between samples by O(dt²), under 1e-2 at these speeds and steps).
    let k = model.avoidance.safety_level;
    let n = r.t.len();
    for v in 0..=q {
        let pos = |s: usize| match v {
            0 => nalgebra::Vector2::new(r.leader[6 * s], r.leader[6 * s + 1]),
            _ => nalgebra::Vector2::new(r.states[(s * q + v - 1) * 4], r.states[(s * q + v - 1) * 4 + 1]),
        };
        for j in 0..m {
            let e = model.obstacles.get(j).ellipse();
            let recorded = (0..n).map(|s| e.level(&pos(s))).fold(k, f64::min);
            let l = r.metrics.min_level[v * m + j];
            if !(l <= recorded + 1e-9 && recorded - l < 1e-2) {
                return Err(format!(
                    "vehicle row {v}, obstacle {j}: min_level {l} against min(k, recorded minimum) {recorded} (k = {k})"
                ));
            }
        }
    }
    // Bounded switching: at most three detections of one obstacle per vehicle and encounter (the
    // detection, and at most two returns: an emergency re-detection, or a return onto the cycle
    // being left when nothing else can be planned), and four switches per detection.
    //
    // A follower's encounters are counted per encounter of the leader: while the leader goes round
    // an obstacle, its formation's targets go round with it, and a follower's slot may cross the
    // same obstacle once per turn of the leader (each crossing a new encounter of the follower,
    // the formation target leading it round). A leader encounter runs from its detection of an
    // obstacle to its rejoin or to its detection of another obstacle (its own returns belong to
    // it); the stretches of nominal path between them count as encounters too. The leader's own
    // detections are counted over the whole run.
    let row = |v: VehicleId| match v {
        VehicleId::Leader => 0,
        VehicleId::Follower(i) => i + 1,
    };
    let mut detections = vec![0u32; (q + 1) * m];
    let mut per_leader_encounter = vec![0u32; (q + 1) * m];
    let mut worst: Option<(usize, u32)> = None;
    let mut leader_obstacle: Option<usize> = None;
    for e in &r.events {
        if e.vehicle == VehicleId::Leader {
            let next = match e.kind {
                EventKind::Detected if leader_obstacle != Some(e.obstacle) => Some(Some(e.obstacle)),
                EventKind::Rejoined => Some(None),
                _ => None,
            };
            if let Some(next) = next {
                leader_obstacle = next;
                per_leader_encounter[m..].fill(0);
            }
        }
        if e.kind == EventKind::Detected {
            let k = row(e.vehicle) * m + e.obstacle;
            detections[k] += 1;
            per_leader_encounter[k] += 1;
            if per_leader_encounter[k] > 3 && worst.is_none() {
                worst = Some((k, per_leader_encounter[k]));
            }
        }
    }
    // While the leader circles a cycle it is blocked at, its formation circles with it and may
    // meet the same obstacles again and again, within that one encounter of the leader.
    let leader_blocked = r.metrics.blocked[0];
    if let Some((k, d)) = worst {
        if !(leader_blocked && k >= m) {
            let within = if k >= m { " within one encounter of the leader" } else { "" };
            return Err(format!("vehicle row {} detected obstacle {} {d} times{within}", k / m, k % m));
        }
    }
    for v in 0..=q {
        let d: u32 = detections[v * m..(v + 1) * m].iter().sum();
        if r.metrics.switches[v] > 4 * d {
            return Err(format!("vehicle row {v}: {} switches for {d} detections", r.metrics.switches[v]));
        }
    }
    // One direction per encounter: while a vehicle is on a cycle, it turns about the obstacle's
    // centre the same way from the detection to the rejoin (the sign of (p − c) × v, recorded
    // positions and velocities: the leader's reference, the followers' states).
    for v in 0..=q {
        let mut current: Option<(i32, f64)> = None;
        for k in 0..r.t.len() {
            let mode = r.modes[k * (q + 1) + v];
            let j = r.mode_obstacles[k * (q + 1) + v];
            if mode == ModeKind::Nominal as u8 {
                current = None;
                continue;
            }
            if current.is_some_and(|(cj, _)| cj != j) {
                current = None;
            }
            if mode != ModeKind::OnCycle as u8 {
                continue;
            }
            let (p, vel) = if v == 0 {
                let l = &r.leader[k * 6..k * 6 + 4];
                ([l[0], l[1]], [l[2], l[3]])
            } else {
                let s = &r.states[(k * q + v - 1) * 4..(k * q + v) * 4];
                ([s[0], s[1]], [s[2], s[3]])
            };
            let sign = turning_sign(&model, j as usize, p, vel);
            match current {
                Some((_, s0)) if s0 != sign => {
                    return Err(format!(
                        "vehicle row {v} changed direction around obstacle {j} at t = {} within one encounter",
                        r.t[k]
                    ))
                }
                Some(_) => {}
                None => current = Some((j, sign)),
            }
        }
    }
    // Liveness: every vehicle is back on its nominal reference at the end, or flagged blocked.
    let n = r.t.len();
    let last_modes = &r.modes[(n - 1) * (q + 1)..n * (q + 1)];
    for (v, (&mode, &blocked)) in last_modes.iter().zip(&r.metrics.blocked).enumerate() {
        // A blocked leader keeps its whole formation circling: its flag stands for all.
        if mode != ModeKind::Nominal as u8 && !blocked && !leader_blocked {
            return Err(format!("vehicle row {v} ends in mode {mode} without being flagged blocked"));
        }
    }
    // After the last rejoin, with everyone nominal, each follower's error decays at least as
    // V's bound gives: |e(t)| <= sqrt(3) |e(t0)| e^{-gamma (t - t0)/2} (0.5|e|^2 <= V <= 1.5|e|^2).
    if r.metrics.blocked.iter().any(|&b| b) {
        return Ok(());
    }
    let t_rejoin = r.events.iter().filter(|e| e.kind == EventKind::Rejoined).map(|e| e.t).fold(0.0, f64::max);
    let k0 = r.t.iter().position(|&t| t >= t_rejoin).unwrap();
    let all_nominal_after = (k0..n).all(|k| r.modes[k * (q + 1)..(k + 1) * (q + 1)].iter().all(|&c| c == 0));
    if !all_nominal_after {
        return Err(format!("a vehicle left nominal mode after the last rejoin at t = {t_rejoin}"));
    }
    let gamma = model.controller.gamma();
    let err = |k: usize, i: usize| {
        let s = &r.states[(k * q + i) * 4..(k * q + i) * 4 + 4];
        let l = &r.leader[k * 6..k * 6 + 6];
        let off = model.offsets[i];
        let e = [s[0] - l[0] - off.x, s[1] - l[1] - off.y, s[2] - l[2], s[3] - l[3]];
        e.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    for i in 0..q {
        let e0 = err(k0, i);
        let e1 = err(n - 1, i);
        let bound = 3f64.sqrt() * e0 * (-gamma * (r.t[n - 1] - r.t[k0]) / 2.0).exp() + 1e-7;
        if e1 > bound {
            return Err(format!("follower {i}: error {e1:e} at the end exceeds the decay bound {bound:e}"));
        }
    }
    Ok(())
}

fn run_suite(auto: bool) {
    let n = count();
    let s0 = first_seed();
    let failures: Vec<String> = (s0..s0 + n)
        .filter_map(|seed| {
            check(seed, auto).err().map(|e| format!("seed {seed}{}: {e}", if auto { " (auto)" } else { "" }))
        })
        .collect();
    assert!(failures.is_empty(), "{} of {n} scenarios failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn random_scenarios_keep_the_guarantees() {
    run_suite(false);
}

#[test]
fn random_scenarios_with_auto_direction_keep_the_guarantees() {
    run_suite(true);
}

/// Seed 1860 (fixed directions): a follower's exit blend caught up with a formation target far
/// ahead and reached the next obstacle's safety region at speed 11, with only a six-step
/// transition in left; its tracking lag ended inside the ellipse (min l = −4.9e-6). The exit now
/// prefers a blend with a gentle handover (supervisor docs, **Exit** (iv)).
#[test]
fn seed_1860_fast_exit_hands_over_gently() {
    check(1860, false).unwrap();
}
