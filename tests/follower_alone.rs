//! Followers do not interact (each tracks the leader, eq 11, and avoids the shared obstacle
//! field on its own), so each follower of a large formation must step exactly as it does
//! alone: the same final state, acceleration estimate and mode, the same events, switches,
//! blocked flag, peak control, control energy and minimum level, bit for bit.
//!
//! The formation's followers are stepped 24 to a pack, with every shortcut of the wide packs:
//! the vector step, the clear-step tests of the broad phase (padded reach, then the disc tests
//! with the step's length), the cells looked up for a whole pack, the lanes on references of
//! their own gathered into vectors, the levels batched 24 at a time and the transitions planned
//! ahead (sequentially). A follower alone is a pack of one, stepped without any of them (its
//! levels and plans one at a time, its cells looked up where needed). Any shortcut that drops
//! a level, misses a detection or steps a lane toward the wrong target shows up here as a
//! difference in that follower's numbers.

use tvset::scenario::Scenario;
use tvset::sim::{PairLevels, SimOptions, Simulation, PARALLEL_MIN_FOLLOWERS};
use tvset::supervisor::{EventKind, ModeKind, Policy};
use tvset::VehicleId;

/// What one follower ends a run with: state and acceleration bits, mode, its events
/// `(t bits, kind, obstacle)`, and its metrics (bits).
#[derive(Debug, PartialEq)]
struct Outcome {
    state: [u64; 4],
    acc: [u64; 2],
    mode: ModeKind,
    events: Vec<(u64, EventKind, usize)>,
    switches: u32,
    blocked: bool,
    peak: u64,
    energy: u64,
    min_level: u64,
}

fn options(policy: Policy, parallel: bool) -> SimOptions {
    SimOptions {
        t_end: 5.0,
        dt: 0.01,
        record_every: 0,
        parallel,
        policy: Some(policy),
        pair_levels: PairLevels::PerVehicle,
    }
}

/// Runs `s` to its end and returns the outcomes of the followers `of`.
fn outcomes(s: &Scenario, opts: &SimOptions, of: &[usize]) -> Vec<Outcome> {
    let mut sim = Simulation::new(&s.model().unwrap(), opts).unwrap();
    sim.step_to_end().unwrap();
    let ends: Vec<_> = of.iter().map(|&i| (sim.state(i), sim.acceleration(i), sim.follower_mode(i))).collect();
    let r = sim.finish().unwrap();
    of.iter()
        .zip(ends)
        .map(|(&i, (x, u, mode))| Outcome {
            state: [x[0].to_bits(), x[1].to_bits(), x[2].to_bits(), x[3].to_bits()],
            acc: [u[0].to_bits(), u[1].to_bits()],
            mode,
            events: r
                .events
                .iter()
                .filter(|e| e.vehicle == VehicleId::Follower(i))
                .map(|e| (e.t.to_bits(), e.kind, e.obstacle))
                .collect(),
            switches: r.metrics.switches[i + 1],
            blocked: r.metrics.blocked[i + 1],
            peak: r.metrics.peak_control[i].to_bits(),
            energy: r.metrics.control_energy[i].to_bits(),
            min_level: r.metrics.vehicle_min_level(i + 1).to_bits(),
        })
        .collect()
}

/// Every follower of `s` that meets an obstacle (one with an event), and every 17th of the
/// others, each against its run alone.
fn check(s: &Scenario, policy: Policy, parallel: bool) {
    let q = s.followers.len();
    let opts = options(policy, parallel);
    let all: Vec<usize> = (0..q).collect();
    let together = outcomes(s, &opts, &all);
    let met: Vec<usize> = all.iter().copied().filter(|&i| !together[i].events.is_empty()).collect();
    assert!(met.len() >= s.obstacles.len() / 2, "{policy:?}: only {} followers met an obstacle", met.len());
    let on_cycle = met.iter().filter(|&&i| together[i].events.iter().any(|e| e.1 == EventKind::ReachedCycle)).count();
    assert!(on_cycle > 0, "{policy:?}: no follower reached a cycle");
    let checked = all.iter().copied().filter(|&i| i % 17 == 0 || !together[i].events.is_empty());
    for i in checked {
        let alone = Scenario { followers: vec![s.followers[i].clone()], ..s.clone() };
        let mine = outcomes(&alone, &options(policy, false), &[0]);
        // (Its events name it follower 0 there: the outcomes leave the name out.)
        assert_eq!(
            together[i], mine[0],
            "{policy:?}, parallel = {parallel}: follower {i} of {q} differs from its run alone"
        );
    }
}

#[test]
fn each_follower_of_a_formation_steps_as_it_does_alone() {
    // Ten rows of 24-lane packs: obstacles 2 ahead of every 10th follower, met by the
    // follower behind each (approach, detection, transition, cycle, exit within 5 s).
    let s = Scenario::grid(300, 30);
    for policy in [Policy::Guarded, Policy::Paper] {
        check(&s, policy, false);
    }
}

#[test]
fn each_follower_of_a_formation_stepped_in_parallel_steps_as_it_does_alone() {
    let s = Scenario::grid(PARALLEL_MIN_FOLLOWERS.max(300), 30);
    check(&s, Policy::Guarded, true);
}
