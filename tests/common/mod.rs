//! Shared helpers of the integration tests: a tiny seeded PRNG and a random-scenario generator.
#![allow(dead_code)]

use tvset::scenario::{ControllerSpec, FollowerSpec, LeaderSpec, ObstacleSpec, PathSpec, Scenario, SimulationSpec};
use tvset::supervisor::AvoidanceConfig;

/// A small valid scenario file (JSON): a line leader, one follower, one obstacle far from
/// everyone. The base that the bad-input and robustness tests alter one field at a time.
pub const SMALL_SCENARIO: &str = r#"{
  "leader": {"path": {"kind": "line", "start": [0, 0], "velocity": [1, 0]}},
  "followers": [{"offset": [-2, 0], "initial_state": [0, 1, 0, 0]}],
  "obstacles": [{"center": [40, 10], "a": 2, "b": 1, "phi": 0.3, "omega": 0.5}],
  "simulation": {"t_end": 2.0, "dt": 0.01}
}"#;

/// SplitMix64: a small, well-mixed, seedable generator (no external crate needed).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn int(&mut self, lo: usize, hi_inclusive: usize) -> usize {
        lo + (self.next_u64() % (hi_inclusive - lo + 1) as u64) as usize
    }
    pub fn sign(&mut self) -> f64 {
        if self.next_u64() & 1 == 0 {
            1.0
        } else {
            -1.0
        }
    }
}

/// What a generated scenario is, beyond the scenario itself.
pub struct Generated {
    pub scenario: Scenario,
    pub dt: f64,
    pub t_end: f64,
    /// Time after which the leader's nominal path has passed every obstacle.
    pub t_last_obstacle: f64,
}

/// A random scenario: 3–20 followers, 1–8 non-overlapping obstacles on or near the paths of
/// the leader and of the formation, both rotation directions, random offsets, initial states
/// outside every ellipse, one of the three path kinds, dt in [0.005, 0.02].
pub fn random_scenario(seed: u64) -> Generated {
    let mut rng = Rng::new(seed);
    let speed = rng.range(0.6, 1.4);
    let path = match rng.int(0, 2) {
        0 => PathSpec::Sinusoid {
            origin: [0.0, 0.0],
            speed,
            amplitude: rng.range(0.0, 3.0),
            frequency: rng.range(0.1, 0.4),
        },
        1 => {
            let ang = rng.range(-0.6, 0.6);
            PathSpec::Line { start: [0.0, 0.0], velocity: [speed * ang.cos(), speed * ang.sin()] }
        }
        _ => {
            let n = rng.int(4, 8);
            let mut times = Vec::new();
            let mut points = Vec::new();
            let mut y = 0.0;
            for k in 0..n {
                times.push(k as f64 * 15.0);
                points.push([k as f64 * 15.0 * speed, y]);
                y += rng.range(-5.0, 5.0);
            }
            PathSpec::Waypoints { times, points }
        }
    };
    let mut scenario = Scenario {
        name: Some(format!("random-{seed}")),
        leader: LeaderSpec { path },
        // A placeholder follower while the obstacles are placed (the model needs one).
        followers: vec![FollowerSpec { offset: [0.0, 0.0], initial_state: [0.0; 4] }],
        controller: ControllerSpec { gamma: rng.range(0.1, 1.0), c0: rng.range(0.05, 1.0) },
        obstacles: Vec::new(),
        avoidance: AvoidanceConfig::default(),
        simulation: SimulationSpec::default(),
    };
    let model_path = scenario.model().expect("path is valid").path;
    use tvset::path::Path;
    let q = rng.int(3, 20);
    let offsets: Vec<[f64; 2]> = (0..q).map(|_| [rng.range(-15.0, 3.0), rng.range(-10.0, 10.0)]).collect();
    // Obstacles along the leader's path or a follower's formation path.
    let m = rng.int(1, 8);
    let mut t_obs = rng.range(12.0, 18.0);
    let mut t_last = 0.0f64;
    let mut tries = 0;
    while scenario.obstacles.len() < m && tries < 400 {
        tries += 1;
        let along_leader = rng.unit() < 0.5;
        let base = model_path.sample(t_obs).pos;
        let off = if along_leader { [0.0, 0.0] } else { offsets[rng.int(0, q - 1)] };
        let lateral = rng.range(-2.0, 2.0);
        let a = rng.range(1.0, 3.5);
        let b = rng.range(1.0, 3.5);
        let o = ObstacleSpec::new(
            [base.x + off[0] + lateral * 0.3, base.y + off[1] + lateral],
            a,
            b,
            rng.range(-std::f64::consts::PI, std::f64::consts::PI),
            rng.sign() * rng.range(0.2, 1.0),
        );
        let mut candidate = scenario.clone();
        candidate.obstacles.push(o);
        // Keep the leader's start (and a margin around it) clear.
        let clear_start = {
            let e = tvset::ellipse::Ellipse::new(nalgebra::Vector2::from(o.center), o.a, o.b, o.phi).unwrap();
            e.level(&model_path.sample(0.0).pos) > 1.0
        };
        if clear_start && candidate.model().is_ok() {
            scenario = candidate;
            t_last = t_last.max(t_obs + (a.max(b) * 2.0 + 20.0) / speed);
        }
        t_obs += rng.range(3.0, 12.0);
    }
    scenario.followers.clear();
    // Followers start near their formation slots, outside every avoidance ellipse (and the
    // leader's start is outside too: the generator places obstacles from t = 12 on).
    for off in offsets {
        for _attempt in 0..1000 {
            let start = model_path.sample(0.0);
            let x = start.pos.x + off[0] + rng.range(-6.0, 6.0);
            let y = start.pos.y + off[1] + rng.range(-6.0, 6.0);
            let f = FollowerSpec { offset: off, initial_state: [x, y, rng.range(-2.0, 2.0), rng.range(-2.0, 2.0)] };
            let mut candidate = scenario.clone();
            candidate.followers.push(f);
            let model = candidate.model().expect("valid");
            if tvset::sim::Simulation::check_start(&model).is_ok() {
                scenario = candidate;
                break;
            }
        }
    }
    let dt = rng.range(0.005, 0.02);
    let t_end = t_last.max(30.0) + 40.0;
    scenario.simulation = SimulationSpec { t_end, dt, record_every: 1 };
    Generated { scenario, dt, t_end, t_last_obstacle: t_last }
}

/// One period of the exact zero-order-hold double integrator.
pub fn zoh_step(x: &nalgebra::Vector4<f64>, u: &nalgebra::Vector2<f64>, dt: f64) -> nalgebra::Vector4<f64> {
    let (p, v) = (nalgebra::Vector2::new(x[0], x[1]), nalgebra::Vector2::new(x[2], x[3]));
    let (p, v) = (p + v * dt + 0.5 * u * dt * dt, v + u * dt);
    nalgebra::Vector4::new(p.x, p.y, v.x, v.y)
}
