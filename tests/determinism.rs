//! Parallel stepping is deterministic: a formation of 600 followers meeting obstacles gives
//! the same `SimResult`, bit for bit, stepped sequentially or with rayon, and on every run.

use tvset::scenario::{FollowerSpec, LeaderSpec, ObstacleSpec, PathSpec, Scenario};
use tvset::sim::{simulate, SimOptions, SimResult, PARALLEL_MIN_FOLLOWERS};
use tvset::supervisor::{EventKind, Policy};

/// `q` followers in a square grid formation (spacing 4) behind a leader on the line
/// `y = 0`, `ẋ = 1`, starting near their slots; `m` obstacles (0.6 × 0.9 ellipses), each 2
/// ahead of a follower in its row, so that the rows behind meet them as the formation moves.
/// Obstacles are 4 apart (no overlaps) and 2 from every start (no start inside).
fn grid_formation(q: usize, m: usize) -> Scenario {
    let side = (q as f64).sqrt().ceil() as usize;
    let spacing = 4.0;
    let slot = |i: usize| {
        let (r, c) = (i / side, i % side);
        [-(5.0 + c as f64 * spacing), (r as f64 - (side as f64 - 1.0) / 2.0) * spacing]
    };
    let mut state = 0x5eed_u64;
    let mut jitter = move || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let followers = (0..q)
        .map(|i| {
            let o = slot(i);
            FollowerSpec {
                offset: o,
                initial_state: [o[0] + 0.3 * jitter(), o[1] + 0.3 * jitter(), 1.0 + 0.2 * jitter(), 0.2 * jitter()],
            }
        })
        .collect();
    let stride = (q / m.max(1)).max(1);
    let obstacles = (0..m)
        .map(|j| {
            let p = slot((j * stride) % q);
            ObstacleSpec::new(
                [p[0] + spacing / 2.0, p[1]],
                0.6,
                0.9,
                0.3 * (j as f64).sin(),
                if j % 2 == 0 { 0.5 } else { -0.5 },
            )
        })
        .collect();
    let mut s = Scenario::paper();
    s.name = Some(format!("grid formation, q = {q}, m = {m}"));
    s.leader = LeaderSpec { path: PathSpec::Line { start: [0.0, 0.0], velocity: [1.0, 0.0] } };
    s.followers = followers;
    s.obstacles = obstacles;
    s
}

fn run(s: &Scenario, parallel: bool, policy: Policy, record_every: usize) -> SimResult {
    let opts = SimOptions { t_end: 6.0, dt: 0.01, record_every, parallel, policy: Some(policy) };
    simulate(s, &opts).expect("the grid formation runs")
}

#[test]
fn parallel_stepping_is_bit_identical_to_sequential() {
    let s = grid_formation(600, 40);
    assert!(s.followers.len() >= PARALLEL_MIN_FOLLOWERS, "the parallel path must be taken");
    for policy in [Policy::Guarded, Policy::Paper] {
        for record_every in [1, 7, 0] {
            let seq = run(&s, false, policy, record_every);
            let par = run(&s, true, policy, record_every);
            let par2 = run(&s, true, policy, record_every);
            // The scenario exercises the supervisor: followers detect obstacles and circle them.
            let detections = seq.events.iter().filter(|e| e.kind == EventKind::Detected).count();
            assert!(detections >= 10, "{policy:?}: only {detections} detections");
            assert!(seq == par, "{policy:?}, record_every {record_every}: parallel differs from sequential");
            assert!(par == par2, "{policy:?}, record_every {record_every}: two parallel runs differ");
            // == on f64 also holds for -0.0 vs 0.0; compare the bits of every float as well.
            let bits = |r: &SimResult| -> Vec<u64> {
                r.states
                    .iter()
                    .chain(&r.controls)
                    .chain(&r.formation_error)
                    .chain(&r.metrics.min_level)
                    .chain(&r.metrics.peak_control)
                    .chain(&r.metrics.control_energy)
                    .map(|v| v.to_bits())
                    .collect()
            };
            assert_eq!(bits(&seq), bits(&par), "{policy:?}, record_every {record_every}");
        }
    }
}

#[test]
fn below_the_threshold_parallel_is_the_sequential_path() {
    let s = grid_formation(100, 8);
    assert_eq!(run(&s, false, Policy::Guarded, 5), run(&s, true, Policy::Guarded, 5));
}
