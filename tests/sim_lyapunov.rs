//! Along simulated trajectories, between switches, each follower's `V` (eq 30) decays at least
//! as fast as `e^{-γ t}` (Theorem 2.2 with eq 33), to integration tolerance.

use proptest::prelude::*;
use tvset::control::formation_lyapunov;
use tvset::scenario::{ControllerSpec, FollowerSpec, LeaderSpec, ObstacleSpec, PathSpec, Scenario, SimulationSpec};
use tvset::sim::{simulate, SimOptions};
use tvset::supervisor::{AvoidanceConfig, ModeKind};

fn scenario(
    gamma: f64,
    c0: f64,
    amp: f64,
    freq: f64,
    followers: Vec<([f64; 2], [f64; 4])>,
    with_obstacle: bool,
) -> Scenario {
    Scenario {
        name: None,
        leader: LeaderSpec {
            path: PathSpec::Sinusoid { origin: [0.0, 0.0], speed: 1.0, amplitude: amp, frequency: freq },
        },
        followers: followers
            .into_iter()
            .map(|(offset, initial_state)| FollowerSpec { offset, initial_state })
            .collect(),
        controller: ControllerSpec { gamma, c0 },
        obstacles: if with_obstacle { vec![ObstacleSpec::new([30.0, 0.0], 2.0, 3.0, 0.4, -0.5)] } else { vec![] },
        avoidance: AvoidanceConfig::default(),
        simulation: SimulationSpec::default(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// For every pair of consecutive steps at which a follower tracks its nominal formation
    /// target (eq 28), and the leader is on its nominal path from a step before to a step after, `V(t + dt) <= V(t) e^{-γ dt} (1 + 1e-6) + 1e-12`: RK4's local error is
    /// far below the slack of `V̇ = −γV − c0|σ|² − √λ`, and the bound is the theorem's.
    #[test]
    fn v_decays_exponentially_between_switches(
        gamma in 0.05f64..=1.0,
        c0 in 0.01f64..2.0,
        amp in 0.0f64..3.0,
        freq in 0.05f64..0.5,
        dt in 0.005f64..0.02,
        followers in proptest::collection::vec(
            (
                (-15.0f64..5.0, -10.0f64..10.0),
                (-10.0f64..10.0, -10.0f64..10.0, -3.0f64..3.0, -3.0f64..3.0),
            ),
            1..4,
        ),
        with_obstacle in any::<bool>(),
    ) {
        let fl: Vec<([f64; 2], [f64; 4])> = followers
            .iter()
            .map(|&((ox, oy), (dx, dy, vx, vy))| ([ox, oy], [ox + dx, oy + dy, vx, vy]))
            .collect();
        let s = scenario(gamma, c0, amp, freq, fl.clone(), with_obstacle);
        let model = s.model().unwrap();
        prop_assume!(tvset::sim::Simulation::check_start(&model).is_ok());
        let r = simulate(&s, &SimOptions { t_end: 40.0, dt, record_every: 1, ..Default::default() }).unwrap();
        let q = r.q;
        let v = |k: usize, i: usize| {
            let x = &r.states[(k * q + i) * 4..(k * q + i) * 4 + 4];
            let l = &r.leader[k * 6..k * 6 + 6];
            let off = fl[i].0;
            formation_lyapunov(&nalgebra::Vector4::new(x[0] - l[0] - off[0], x[1] - l[1] - off[1], x[2] - l[2], x[3] - l[3]))
        };
        let decay = (-gamma * dt).exp();
        let mut checked = 0;
        for k in 0..r.t.len() - 1 {
            for i in 0..q {
                // The follower tracks its formation target (leader's reference + offset), whatever
                // the leader does.
                let nominal = |k: usize| r.modes[k * (q + 1) + 1 + i] == ModeKind::Nominal as u8;
                // Its reference switches with the leader's mode: the references meet to second
                // order only (position, velocity, acceleration; the jerk jumps), so RK4's local
                // error there is O(dt³ Δjerk) rather than O(dt⁵). And while the leader goes
                // round an obstacle its reference at RK4's stages comes from the leader's own
                // RK4 stages on the limit cycle, not from one smooth curve, so the follower's
                // local error is O(dt³) there too (seen: V 1.5e-12 -> 2.6e-12 at dt = 0.02).
                // Only steps with the leader nominal from one step before to two after are
                // "between switches" with a smooth target.
                let nominal_leader = ModeKind::Nominal as u8;
                let mut window = k.saturating_sub(1)..(k + 3).min(r.t.len());
                let leader_steady = window.all(|kk| r.modes[kk * (q + 1)] == nominal_leader);
                if nominal(k) && nominal(k + 1) && leader_steady {
                    let (a, b) = (v(k, i), v(k + 1, i));
                    prop_assert!(b <= a * decay * (1.0 + 1e-6) + 1e-12, "follower {i}, t = {}: V {a:e} -> {b:e}", r.t[k]);
                    checked += 1;
                }
            }
        }
        prop_assert!(checked > 0);
    }
}
