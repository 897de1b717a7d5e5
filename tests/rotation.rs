//! The rotation of a limit cycle: perimeters and arcs of ellipses, rates from speeds, the
//! scenario schema's `omega` / `speed` / `direction`, and the supervisor's automatic choice of
//! side (`"direction": "auto"`).

mod common;

use std::f64::consts::{PI, TAU};

use nalgebra::Vector2;
use proptest::prelude::*;
use tvset::ellipse::Ellipse;
use tvset::limit_cycle::LimitCycle;
use tvset::obstacle::{Obstacle, Rotation};
use tvset::scenario::{FollowerSpec, LeaderSpec, ObstacleSpec, PathSpec, Scenario};
use tvset::sim::{SimOptions, SimResult, Simulation};
use tvset::supervisor::ModeKind;

/// Perimeter by the trapezoidal rule on `n` points of `θ ↦ |d/dθ (a cos θ, b sin θ)|`, which is
/// periodic and analytic, so the rule converges geometrically: an independent reference.
fn perimeter_trapezoid(a: f64, b: f64, n: usize) -> f64 {
    let h = TAU / n as f64;
    (0..n).map(|k| (a * (k as f64 * h).sin()).hypot(b * (k as f64 * h).cos())).sum::<f64>() * h
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The AGM perimeter equals the trapezoidal reference to 1e-12 relative, for axis ratios up
    /// to 20.
    #[test]
    fn perimeter_matches_quadrature(a in 0.05f64..20.0, ratio in 0.05f64..1.0, phi in -PI..PI) {
        let b = a * ratio;
        let e = Ellipse::new(Vector2::new(1.0, -2.0), a, b, phi).unwrap();
        let reference = perimeter_trapezoid(a, b, 4000);
        prop_assert!((e.perimeter() - reference).abs() <= 1e-12 * reference, "{} vs {reference}", e.perimeter());
    }

    /// `rate_for_speed` gives a cycle whose motion (eq 17) covers the perimeter in one period:
    /// the mean speed over a period, `∫|ẋ| dt / T` by the trapezoidal rule on eq 18's exact
    /// velocity, is the speed asked for, to 1e-10 relative.
    #[test]
    fn rate_for_speed_gives_that_mean_speed(a in 0.2f64..8.0, b in 0.2f64..8.0, phi in -PI..PI, v in 0.05f64..5.0) {
        let e = Ellipse::new(Vector2::new(3.0, 4.0), a, b, phi).unwrap();
        let w = Obstacle::rate_for_speed(&e, v).unwrap();
        let lc = LimitCycle::new(e, -w).unwrap();
        let n = 4000;
        let period = lc.period();
        let mean = (0..n).map(|k| lc.on_cycle(period * k as f64 / n as f64).1.norm()).sum::<f64>() / n as f64;
        prop_assert!((mean - v).abs() <= 1e-10 * v, "{mean} vs {v}");
    }
}

#[test]
fn circle_perimeter_is_exact() {
    for r in [1e-3, 0.5, 1.0, 7.0, 1e4] {
        let e = Ellipse::new(Vector2::zeros(), r, r, 0.0).unwrap();
        assert!((e.perimeter() - TAU * r).abs() <= 4.0 * f64::EPSILON * TAU * r, "r = {r}");
    }
    // The 2:1 ellipse: 4a E(√3/2) with E(√3/2) = 1.2110560275684595 (A&S table 17.1).
    let e = Ellipse::new(Vector2::zeros(), 2.0, 1.0, 0.3).unwrap();
    assert!((e.perimeter() - 8.0 * 1.211_056_027_568_459_5).abs() < 1e-14, "{}", e.perimeter());
}

fn base_scenario(obstacle: ObstacleSpec) -> Scenario {
    Scenario {
        name: None,
        leader: LeaderSpec { path: PathSpec::Line { start: [0.0, 0.0], velocity: [1.0, 0.0] } },
        followers: vec![FollowerSpec { offset: [-3.0, 0.0], initial_state: [-3.0, 0.0, 1.0, 0.0] }],
        controller: Default::default(),
        obstacles: vec![obstacle],
        avoidance: Default::default(),
        simulation: Default::default(),
    }
}

/// The schema's rules: exactly one of `omega` and `speed`; with `direction`, a magnitude > 0;
/// `speed` alone means `auto`; unknown directions rejected; every error names
/// `obstacles[0].<field>` and the value.
#[test]
fn scenario_rotation_fields() {
    let o = ObstacleSpec::new([20.0, 0.5], 2.0, 3.0, 0.4, -0.5);
    let model = |o: ObstacleSpec| base_scenario(o).model();
    let err = |o: ObstacleSpec| model(o).unwrap_err().to_string();

    let signed = model(o).unwrap();
    assert_eq!(signed.obstacles.get(0).rotation(), Rotation::Clockwise);
    assert_eq!(signed.obstacles.get(0).cycle().omega(), -0.5);

    let cw = model(ObstacleSpec { omega: Some(0.5), direction: Some(Rotation::Clockwise), ..o }).unwrap();
    assert_eq!(cw.obstacles.get(0).cycle().omega(), -0.5);
    let ccw = model(ObstacleSpec { omega: Some(0.5), direction: Some(Rotation::CounterClockwise), ..o }).unwrap();
    assert_eq!(ccw.obstacles.get(0).cycle().omega(), 0.5);
    let auto = model(o.auto()).unwrap();
    assert!(auto.obstacles.get(0).is_auto());
    assert_eq!(auto.obstacles.get(0).cycle_of(false).omega(), 0.5);
    assert_eq!(auto.obstacles.get(0).cycle_of(true).omega(), -0.5);

    let by_speed = model(ObstacleSpec { omega: None, speed: Some(1.5), ..o }).unwrap();
    let obs = by_speed.obstacles.get(0);
    assert_eq!(obs.rotation(), Rotation::Auto);
    assert!((obs.cycle().omega() - TAU * 1.5 / obs.ellipse().perimeter()).abs() < 1e-15);

    let e = err(ObstacleSpec { speed: Some(1.0), ..o });
    assert!(e.contains("obstacles[0].speed") && e.contains("not both"), "{e}");
    let e = err(ObstacleSpec { omega: None, ..o });
    assert!(e.contains("obstacles[0].omega") && e.contains("missing"), "{e}");
    let e = err(ObstacleSpec { omega: Some(-0.5), direction: Some(Rotation::Auto), ..o });
    assert!(e.contains("obstacles[0].omega") && e.contains("-0.5") && e.contains("magnitude"), "{e}");
    let e = err(ObstacleSpec { omega: None, speed: Some(-2.0), ..o });
    assert!(e.contains("obstacles[0].speed") && e.contains("-2"), "{e}");
    let e = err(ObstacleSpec { omega: Some(0.0), ..o });
    assert!(e.contains("obstacles[0].omega"), "{e}");

    let json = base_scenario(ObstacleSpec { omega: Some(0.5), direction: Some(Rotation::Auto), ..o })
        .to_json()
        .replace("\"auto\"", "\"sideways\"");
    let e = Scenario::from_json(&json).unwrap_err().to_string();
    assert!(e.contains("obstacles[0].direction") && e.contains("sideways"), "{e}");

    // Round trips keep every field, in both formats.
    for spec in [o, o.auto(), ObstacleSpec { omega: None, speed: Some(0.7), direction: Some(Rotation::Clockwise), ..o }]
    {
        let s = base_scenario(spec);
        assert_eq!(Scenario::from_json(&s.to_json()).unwrap(), s);
        assert_eq!(Scenario::from_toml(&s.to_toml().unwrap()).unwrap(), s);
    }
}

/// A leader on a straight line through an ellipse at a random lateral offset and heading; one
/// follower far to the side, so that only the leader meets the obstacle.
struct Approach {
    scenario: Scenario,
    t_end: f64,
    start: [f64; 2],
    velocity: [f64; 2],
}

fn approach(seed: u64) -> Approach {
    let mut rng = common::Rng::new(seed);
    let heading = rng.range(-PI, PI);
    let speed = rng.range(0.6, 1.4);
    let (a, b) = (rng.range(1.0, 4.0), rng.range(1.0, 4.0));
    let dist = rng.range(15.0, 25.0);
    let dir = Vector2::new(heading.cos(), heading.sin());
    let normal = Vector2::new(-dir.y, dir.x);
    // A lateral offset within 90 % of the ellipse's half-width across the path.
    let phi = rng.range(-PI, PI);
    let e0 = Ellipse::new(Vector2::zeros(), a, b, phi).unwrap();
    let (c, s) = (phi.cos(), phi.sin());
    let across = ((a * (c * normal.x + s * normal.y)).powi(2) + (b * (-s * normal.x + c * normal.y)).powi(2)).sqrt();
    let lateral = rng.range(-0.9, 0.9) * across;
    let center = dir * dist + normal * lateral;
    assert!(e0.bounding_radius() < dist);
    let velocity = [speed * dir.x, speed * dir.y];
    let far = normal * 80.0;
    let o = ObstacleSpec::new([center.x, center.y], a, b, phi, rng.range(0.2, 1.0)).auto();
    let mut scenario = base_scenario(o);
    scenario.leader.path = PathSpec::Line { start: [0.0, 0.0], velocity };
    scenario.followers =
        vec![FollowerSpec { offset: [far.x, far.y], initial_state: [far.x, far.y, velocity[0], velocity[1]] }];
    Approach { scenario, t_end: (dist + 2.0 * a.max(b)) / speed + 25.0, start: [0.0, 0.0], velocity }
}

fn run(s: &Scenario, t_end: f64) -> SimResult {
    let model = s.model().unwrap();
    let opts = SimOptions { t_end, dt: 0.01, record_every: 1, ..Default::default() };
    Simulation::new(&model, &opts).unwrap().run().unwrap()
}

/// The leader's deviation from its nominal line, `∫ |p(t) − p_nominal(t)| dt` (trapezoidal
/// rule on the recorded reference).
fn deviation(r: &SimResult, start: [f64; 2], v: [f64; 2]) -> f64 {
    let d: Vec<f64> = (0..r.t.len())
        .map(|k| {
            let t = r.t[k];
            (r.leader[k * 6] - start[0] - v[0] * t).hypot(r.leader[k * 6 + 1] - start[1] - v[1] * t)
        })
        .collect();
    d.windows(2).map(|w| 0.5 * (w[0] + w[1]) * r.dt).sum()
}

/// Relative tolerance of the side choice: the chosen side's deviation may exceed the other's
/// by at most this fraction (the choice is made at detection from a coarse integration of the
/// two detours, [`tvset::supervisor::detour_cost`]; near-symmetric approaches make the two
/// almost equal). Measured: the chosen side's deviation is at most 0.99 times the other's over
/// the 300 geometries.
const SIDE_TOLERANCE: f64 = 0.01;

/// On 300 random approach geometries: the `auto` run is bit for bit the run with the side it
/// chose (the choice happens once, at detection, and is kept); the leader turns one way
/// throughout its encounter; and the chosen side's deviation from the nominal path is at most
/// the other side's times `1 + SIDE_TOLERANCE`.
#[test]
fn auto_direction_picks_the_shorter_detour() {
    let mut worst: f64 = 0.0;
    for seed in 0..300u64 {
        let ap = approach(seed);
        let fixed = |rot: Rotation| {
            let mut s = ap.scenario.clone();
            s.obstacles[0].direction = Some(rot);
            run(&s, ap.t_end)
        };
        let auto = run(&ap.scenario, ap.t_end);
        let (ccw, cw) = (fixed(Rotation::CounterClockwise), fixed(Rotation::Clockwise));
        let q = auto.q;
        let on_cycle: Vec<usize> =
            (0..auto.t.len()).filter(|&k| auto.modes[k * (q + 1)] == ModeKind::OnCycle as u8).collect();
        assert!(!on_cycle.is_empty(), "seed {seed}: the leader never reached the cycle");
        let c = ap.scenario.obstacles[0].center;
        let signs: Vec<f64> = on_cycle
            .iter()
            .map(|&k| {
                let l = &auto.leader[k * 6..k * 6 + 4];
                ((l[0] - c[0]) * l[3] - (l[1] - c[1]) * l[2]).signum()
            })
            .collect();
        assert!(signs.iter().all(|&s| s == signs[0]), "seed {seed}: the leader changed direction");
        let (chosen, other) = if signs[0] > 0.0 { (&ccw, &cw) } else { (&cw, &ccw) };
        assert_eq!(&auto.leader, &chosen.leader, "seed {seed}: auto differs from the run with its chosen side");
        assert_eq!(auto.states, chosen.states, "seed {seed}");
        let (dc, doth) = (deviation(chosen, ap.start, ap.velocity), deviation(other, ap.start, ap.velocity));
        worst = worst.max(dc / doth);
        assert!(dc <= doth * (1.0 + SIDE_TOLERANCE), "seed {seed}: chosen side deviates {dc}, the other {doth}");
    }
    eprintln!("worst ratio of the chosen side's deviation to the other's: {worst:.4}");
}
