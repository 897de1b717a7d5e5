//! Adversarial stress search for violations of the guarded policy's guarantees (SPEC §6) in
//! scenarios the random suite (`tests/common`) does not draw. Throwaway helper.
//!
//! `cargo run --release --example stress_search -- FIRST_SEED COUNT [THREADS] [OUTDIR] [TAGS]`
//!
//! Each seed draws a random set of *stressors* (thin ellipses, near-touching neighbours,
//! obstacles just ahead of a start, large dt, extreme gains, small k, fast leaders, many
//! followers in a tight formation, clusters, sharp waypoint turns, auto directions, long
//! horizons, extreme ω, random avoidance settings, far translation) and checks:
//! safety (min level ≥ −1e-6 per vehicle and obstacle, from the metrics and from an independent
//! dense check of the recorded trajectories), no panic / NaN, divergences (named), bounded
//! switching, and liveness (nominal at the end or flagged blocked, error decay after the last
//! rejoin). One line per finding (`FIND ...`), the scenario written to OUTDIR/seed.json, and a
//! summary. TAGS (comma list) forces those stressors on in every seed (and only them when it
//! starts with `=`).
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use nalgebra::Vector2;
use tvset::ellipse::Ellipse;
use tvset::obstacle::Rotation;
use tvset::path::Path;
use tvset::scenario::{ControllerSpec, FollowerSpec, LeaderSpec, ObstacleSpec, PathSpec, Scenario, SimulationSpec};
use tvset::sim::{SimOptions, Simulation};
use tvset::supervisor::{AvoidanceConfig, EventKind, ModeKind};
use tvset::{Error, VehicleId};

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)]
mod common;
use common::Rng;

const STRESSORS: &[&str] = &[
    "thin", "touching", "ahead", "big_dt", "gains", "small_k", "fast", "crowd", "cluster", "sharp", "auto", "long",
    "omega", "avoid_cfg", "translate", "big_k", "tiny", "slow_follow",
];

fn log_range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    (rng.range(lo.ln(), hi.ln())).exp()
}

struct Case {
    #[allow(dead_code)]
    seed: u64,
    tags: Vec<&'static str>,
    scenario: Scenario,
    /// Every vehicle starts at level >= k of every obstacle (the guarantees' precondition).
    starts_outside_band: bool,
    t_last_obstacle: f64,
}

fn ellipse_of(o: &ObstacleSpec) -> Ellipse {
    Ellipse::new(Vector2::from(o.center), o.a, o.b, o.phi).unwrap()
}

fn overlaps_any(o: &ObstacleSpec, others: &[ObstacleSpec]) -> bool {
    let e = ellipse_of(o);
    others.iter().any(|p| ellipse_of(p).overlaps(&e))
}

/// The centre at distance `gap` (beyond touching) from `base` along `dir` for an ellipse shaped
/// like `o` (bisection on the centre distance).
fn place_touching(base: &ObstacleSpec, o: &ObstacleSpec, dir: Vector2<f64>, gap: f64) -> [f64; 2] {
    let c0 = Vector2::from(base.center);
    let mut lo = 0.0;
    let mut hi = 2.0 * (base.a.max(base.b) + o.a.max(o.b)) + 1.0;
    let at = |s: f64| {
        let c = c0 + dir * s;
        ObstacleSpec { center: [c.x, c.y], ..*o }
    };
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if ellipse_of(base).overlaps(&ellipse_of(&at(mid))) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let c = c0 + dir * (hi + gap);
    [c.x, c.y]
}

fn gen(seed: u64, forced: &[&'static str], only: bool) -> Option<Case> {
    let mut rng = Rng::new(seed.wrapping_mul(0x1234_5678_9abc_def1) ^ 0x5eed);
    let mut tags: Vec<&'static str> = forced.to_vec();
    if !only {
        let n_stress = rng.int(1, 3);
        for _ in 0..n_stress {
            let s = STRESSORS[rng.int(0, STRESSORS.len() - 1)];
            if !tags.contains(&s) {
                tags.push(s);
            }
        }
    }
    let has = |t: &str| tags.contains(&t);
    let speed = if has("fast") { log_range(&mut rng, 1.5, 20.0) } else { rng.range(0.6, 1.4) };
    // The leader's path.
    let path = if has("sharp") {
        let n = rng.int(4, 10);
        let mut times = vec![0.0];
        let mut points = vec![[0.0, 0.0]];
        let mut heading: f64 = rng.range(-0.5, 0.5);
        let mut t = 0.0;
        for _ in 1..n {
            let seg = rng.range(4.0, 25.0);
            t += seg;
            let turn = rng.sign() * rng.range(0.5, 3.0); // up to ~170 degrees
            heading += turn;
            let last: [f64; 2] = *points.last().unwrap();
            let d = speed * seg * rng.range(0.3, 1.2);
            points.push([last[0] + d * heading.cos(), last[1] + d * heading.sin()]);
            times.push(t);
        }
        PathSpec::Waypoints { times, points }
    } else {
        match rng.int(0, 2) {
            0 => PathSpec::Sinusoid {
                origin: [0.0, 0.0],
                speed,
                amplitude: rng.range(0.0, 4.0),
                frequency: rng.range(0.05, 0.6),
            },
            1 => {
                let ang = rng.range(-3.2, 3.2);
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
                    y += rng.range(-8.0, 8.0);
                }
                PathSpec::Waypoints { times, points }
            }
        }
    };
    let controller = if has("gains") {
        ControllerSpec { gamma: log_range(&mut rng, 1e-3, 1.0), c0: log_range(&mut rng, 1e-3, 300.0) }
    } else {
        ControllerSpec { gamma: rng.range(0.1, 1.0), c0: rng.range(0.05, 1.0) }
    };
    let mut avoidance = AvoidanceConfig::default();
    if has("small_k") {
        avoidance.safety_level = log_range(&mut rng, 0.01, 0.4);
    }
    if has("big_k") {
        avoidance.safety_level = rng.range(2.0, 12.0);
    }
    if has("avoid_cfg") {
        avoidance.transition_in = log_range(&mut rng, 0.05, 6.0);
        avoidance.transition_out = log_range(&mut rng, 0.05, 8.0);
        avoidance.lookahead = avoidance.transition_out * rng.range(1.0, 4.0);
        avoidance.emergency_time = rng.range(0.0, 3.0);
        avoidance.max_revolutions = log_range(&mut rng, 0.05, 6.0);
    }
    let k = avoidance.safety_level;
    let mut scenario = Scenario {
        name: Some(format!("stress-{seed}")),
        leader: LeaderSpec { path },
        followers: vec![FollowerSpec { offset: [0.0, 0.0], initial_state: [0.0; 4] }],
        controller,
        obstacles: Vec::new(),
        avoidance,
        simulation: SimulationSpec::default(),
    };
    let model_path = scenario.model().ok()?.path;
    // Formation.
    let offsets: Vec<[f64; 2]> = if has("crowd") {
        let q = rng.int(25, 100);
        let side = (q as f64).sqrt().ceil() as usize;
        let sp = rng.range(0.3, 2.0);
        (0..q)
            .map(|i| {
                let (r, c) = (i / side, i % side);
                [-(2.0 + c as f64 * sp), (r as f64 - (side as f64 - 1.0) / 2.0) * sp]
            })
            .collect()
    } else {
        let q = rng.int(1, 12);
        (0..q).map(|_| [rng.range(-15.0, 5.0), rng.range(-10.0, 10.0)]).collect()
    };
    let q = offsets.len();
    // Obstacle shapes.
    let shape = |rng: &mut Rng| -> (f64, f64) {
        let size = if has("tiny") { log_range(rng, 0.03, 0.5) } else { log_range(rng, 0.4, 4.0) };
        let ratio = if has("thin") { log_range(rng, 3.0, 50.0) } else { rng.range(1.0, 3.0) };
        if rng.unit() < 0.5 {
            (size, size / ratio)
        } else {
            (size / ratio, size)
        }
    };
    let rotation = |rng: &mut Rng, o: &mut ObstacleSpec| {
        let w = if has("omega") { log_range(rng, 0.01, 20.0) } else { rng.range(0.2, 1.0) };
        let auto = has("auto") && rng.unit() < 0.8;
        if has("omega") && rng.unit() < 0.3 {
            o.omega = None;
            o.speed = Some(log_range(rng, 0.1, 20.0));
            o.direction = Some(if auto { Rotation::Auto } else if rng.unit() < 0.5 { Rotation::Clockwise } else { Rotation::CounterClockwise });
        } else if auto {
            o.omega = Some(w);
            o.direction = Some(Rotation::Auto);
        } else {
            o.omega = Some(rng.sign() * w);
        }
    };
    let mut obstacles: Vec<ObstacleSpec> = Vec::new();
    let m_target = if has("cluster") { rng.int(5, 14) } else { rng.int(1, 6) };
    let mut t_obs = rng.range(8.0, 18.0) / speed.max(1.0) * speed.min(1.0).max(0.6);
    let mut t_last: f64 = 0.0;
    let start = model_path.sample(0.0);
    let mut tries = 0;
    let cluster_center = {
        let off = offsets[rng.int(0, q - 1)];
        let b = model_path.sample(t_obs).pos;
        Vector2::new(b.x + off[0] * rng.unit(), b.y + off[1] * rng.unit())
    };
    while obstacles.len() < m_target && tries < 600 {
        tries += 1;
        let (a, b) = shape(&mut rng);
        let phi = rng.range(-3.2, 3.2);
        let center = if has("cluster") {
            let r = rng.range(0.0, 2.0 + 2.0 * (m_target as f64).sqrt());
            let th = rng.range(0.0, std::f64::consts::TAU);
            cluster_center + Vector2::new(r * th.cos(), r * th.sin())
        } else {
            let along_leader = rng.unit() < 0.5;
            let base = model_path.sample(t_obs).pos;
            let off = if along_leader { [0.0, 0.0] } else { offsets[rng.int(0, q - 1)] };
            let lateral = rng.range(-2.0, 2.0);
            t_obs += rng.range(2.0, 10.0);
            Vector2::new(base.x + off[0] + lateral * 0.3, base.y + off[1] + lateral)
        };
        let mut o = ObstacleSpec { center: [center.x, center.y], a, b, phi, omega: None, speed: None, direction: None };
        rotation(&mut rng, &mut o);
        if overlaps_any(&o, &obstacles) {
            continue;
        }
        if ellipse_of(&o).level(&start.pos) <= k * 1.2 {
            continue;
        }
        obstacles.push(o);
        t_last = t_last.max(t_obs);
        // A near-touching neighbour.
        if has("touching") && rng.unit() < 0.7 {
            let (a2, b2) = shape(&mut rng);
            let th = rng.range(0.0, std::f64::consts::TAU);
            let gap = log_range(&mut rng, 1e-5, 0.3);
            let mut o2 = ObstacleSpec { center: [0.0, 0.0], a: a2, b: b2, phi: rng.range(-3.2, 3.2), ..o };
            rotation(&mut rng, &mut o2);
            o2.center = place_touching(&o, &o2, Vector2::new(th.cos(), th.sin()), gap);
            if !overlaps_any(&o2, &obstacles) && ellipse_of(&o2).level(&start.pos) > k * 1.2 {
                obstacles.push(o2);
            }
        }
    }
    if has("cluster") {
        // Rough time at which the leader passes the cluster.
        t_last = t_last.max(t_obs + 20.0);
    }
    // An obstacle just ahead of the leader's start, or of a follower's.
    let mut ahead_out_of_scope = false;
    if has("ahead") {
        let (a, b) = shape(&mut rng);
        let phi = rng.range(-3.2, 3.2);
        let in_scope = rng.unit() < 0.75;
        let level = if in_scope { k * rng.range(1.0, 1.6) + 1e-9 } else { k * rng.range(0.05, 1.0) };
        ahead_out_of_scope = !in_scope;
        let of_leader = rng.unit() < 0.5;
        let (p0, v0) = if of_leader {
            (start.pos, start.vel)
        } else {
            // Placed later for the follower: use its slot.
            let off = offsets[0];
            (start.pos + Vector2::from(off), start.vel)
        };
        let dir = if v0.norm() > 0.0 { v0 / v0.norm() } else { Vector2::new(1.0, 0.0) };
        // p0 = c − r·dir at the chosen level: r² |D^{1/2} R dir|² = 1 + level.
        let e_unit = Ellipse::new(Vector2::zeros(), a, b, phi).unwrap();
        let l_dir = e_unit.level(&dir) + 1.0;
        let r = ((1.0 + level) / l_dir).sqrt();
        let c = p0 + dir * r;
        let mut o = ObstacleSpec { center: [c.x, c.y], a, b, phi, omega: None, speed: None, direction: None };
        rotation(&mut rng, &mut o);
        if !overlaps_any(&o, &obstacles) {
            obstacles.push(o);
        }
    }
    scenario.obstacles = obstacles;
    if scenario.model().is_err() {
        return None;
    }
    // Followers near their slots (or, for "ahead" of a follower, exactly at the slot).
    scenario.followers.clear();
    let jitter = if has("crowd") { 0.3 } else { 6.0 };
    for (i, off) in offsets.iter().enumerate() {
        for attempt in 0..200 {
            let (x, y, vx, vy) = if has("ahead") && i == 0 && attempt == 0 {
                (start.pos.x + off[0], start.pos.y + off[1], start.vel.x, start.vel.y)
            } else {
                (
                    start.pos.x + off[0] + rng.range(-jitter, jitter),
                    start.pos.y + off[1] + rng.range(-jitter, jitter),
                    start.vel.x + rng.range(-2.0, 2.0),
                    start.vel.y + rng.range(-2.0, 2.0),
                )
            };
            let p = Vector2::new(x, y);
            let lv = scenario.obstacles.iter().map(|o| ellipse_of(o).level(&p)).fold(f64::INFINITY, f64::min);
            let need = if has("ahead") && i == 0 && attempt == 0 { 0.0 } else { k };
            if lv > need {
                scenario.followers.push(FollowerSpec { offset: *off, initial_state: [x, y, vx, vy] });
                break;
            }
        }
    }
    if scenario.followers.is_empty() {
        return None;
    }
    if has("slow_follow") {
        // Followers that start far from their slots, fast.
        for f in &mut scenario.followers {
            let p = Vector2::new(f.initial_state[0], f.initial_state[1]);
            let lv = scenario.obstacles.iter().map(|o| ellipse_of(o).level(&p)).fold(f64::INFINITY, f64::min);
            let _ = lv;
            f.initial_state[2] += rng.range(-6.0, 6.0);
            f.initial_state[3] += rng.range(-6.0, 6.0);
        }
    }
    if has("translate") {
        let s = log_range(&mut rng, 1e3, 1e6) * rng.sign();
        let dx = [s, s * rng.range(-1.0, 1.0)];
        match &mut scenario.leader.path {
            PathSpec::Sinusoid { origin, .. } => {
                origin[0] += dx[0];
                origin[1] += dx[1];
            }
            PathSpec::Line { start, .. } => {
                start[0] += dx[0];
                start[1] += dx[1];
            }
            PathSpec::Waypoints { points, .. } => {
                for p in points {
                    p[0] += dx[0];
                    p[1] += dx[1];
                }
            }
        }
        for o in &mut scenario.obstacles {
            o.center[0] += dx[0];
            o.center[1] += dx[1];
        }
        for f in &mut scenario.followers {
            f.initial_state[0] += dx[0];
            f.initial_state[1] += dx[1];
        }
    }
    let dt = if has("big_dt") { rng.range(0.02, 0.05) } else { rng.range(0.005, 0.02) };
    let t_end = if has("long") { rng.range(250.0, 500.0) } else { t_last.max(20.0) + rng.range(40.0, 70.0) };
    scenario.simulation = SimulationSpec { t_end, dt, record_every: 1 };
    scenario.validate().ok()?;
    let model = scenario.model().ok()?;
    let mut outside = !ahead_out_of_scope;
    let starts: Vec<Vector2<f64>> = std::iter::once(model.path.sample(0.0).pos)
        .chain(model.initial_states.iter().map(|x| Vector2::new(x[0], x[1])))
        .collect();
    for p in &starts {
        for o in model.obstacles.obstacles() {
            if o.ellipse().level(p) < k {
                outside = false;
            }
        }
    }
    Some(Case { seed, tags, scenario, starts_outside_band: outside, t_last_obstacle: t_last })
}

#[derive(Default)]
struct Stats {
    runs: u64,
    rejected: u64,
    per_tag_runs: BTreeMap<&'static str, u64>,
    per_tag_fail: BTreeMap<&'static str, u64>,
    kinds: BTreeMap<String, u64>,
    diverged: Vec<String>,
    max_switch_per_detection: f64,
    max_detections: u32,
    blocked_runs: u64,
    steps: u64,
    worst_level: f64,
}

/// Independent check of a recorded trajectory: the minimum level over each step's cubic
/// Hermite position interpolant (p, v at both ends), sampled densely (not the chord: a vehicle
/// riding on an ellipse has every chord inside it).
fn dense_min_level(e: &Ellipse, p0: [f64; 4], p1: [f64; 4], dt: f64) -> f64 {
    let (a, b) = (Vector2::new(p0[0], p0[1]), Vector2::new(p1[0], p1[1]));
    let (va, vb) = (Vector2::new(p0[2], p0[3]) * dt, Vector2::new(p1[2], p1[3]) * dt);
    let mut m = e.level(&a).min(e.level(&b));
    for i in 1..16 {
        let s = i as f64 / 16.0;
        let (h00, h10, h01, h11) =
            (2.0 * s * s * s - 3.0 * s * s + 1.0, s * s * s - 2.0 * s * s + s, -2.0 * s * s * s + 3.0 * s * s, s * s * s - s * s);
        let p = a * h00 + va * h10 + b * h01 + vb * h11;
        m = m.min(e.level(&p));
    }
    m
}

struct Outcome {
    findings: Vec<(String, String)>,
    steps: u64,
    blocked: bool,
    max_det: u32,
    max_sw_ratio: f64,
    worst_level: f64,
    diverged: Option<String>,
}

fn check(case: &Case) -> Outcome {
    let s = &case.scenario;
    let mut out = Outcome {
        findings: Vec::new(),
        steps: 0,
        blocked: false,
        max_det: 0,
        max_sw_ratio: 0.0,
        worst_level: f64::INFINITY,
        diverged: None,
    };
    let model = match s.model() {
        Ok(m) => m,
        Err(e) => {
            out.findings.push(("model_error".into(), e.to_string()));
            return out;
        }
    };
    let q = model.offsets.len();
    let m = model.obstacles.len();
    let n_steps = (s.simulation.t_end / s.simulation.dt).round() as u64;
    // Record every step when affordable (independent checks), else the ends only.
    let full = (q as u64 + 1) * n_steps <= 3_000_000;
    let opts = SimOptions {
        t_end: s.simulation.t_end,
        dt: s.simulation.dt,
        record_every: if full { 1 } else { n_steps.max(1) as usize },
        ..Default::default()
    };
    let t0 = Instant::now();
    let res = catch_unwind(AssertUnwindSafe(|| -> Result<Option<tvset::sim::SimResult>, Error> {
        let mut sim = Simulation::new(&model, &opts)?;
        while !sim.finished() {
            sim.step()?;
            if sim.steps_taken() % 2000 == 0 && t0.elapsed().as_secs() > 240 {
                return Ok(None);
            }
        }
        sim.finish().map(Some)
    }));
    out.steps = n_steps;
    let r = match res {
        Err(p) => {
            let msg = p.downcast_ref::<String>().cloned().or(p.downcast_ref::<&str>().map(|s| s.to_string()));
            out.findings.push(("panic".into(), msg.unwrap_or_default()));
            return out;
        }
        Ok(Ok(None)) => {
            out.findings.push(("timeout".into(), format!("> 240 s, {n_steps} steps, q = {q}, m = {m}")));
            return out;
        }
        Ok(Err(e)) => {
            let d = e.to_string();
            if matches!(e, Error::Diverged { .. }) {
                out.diverged = Some(d.clone());
                out.findings.push(("diverged".into(), d));
            } else {
                out.findings.push(("error".into(), d));
            }
            return out;
        }
        Ok(Ok(Some(r))) => r,
    };
    // NaN anywhere.
    let mt = &r.metrics;
    let nan = mt.min_level.iter().any(|v| v.is_nan())
        || mt.peak_control.iter().chain(&mt.control_energy).any(|v| !v.is_finite())
        || !mt.final_formation_error.is_finite()
        || r.states.iter().chain(&r.leader).chain(&r.controls).chain(&r.formation_error).any(|v| !v.is_finite());
    if nan {
        out.findings.push(("nan".into(), "non-finite value in the result".into()));
    }
    // Safety from the metrics.
    let cols = mt.min_level_columns;
    for v in 0..=q {
        for j in 0..cols {
            let l = mt.min_level[v * cols + j];
            out.worst_level = out.worst_level.min(l);
            if l < -1e-6 {
                let who = if v == 0 { "leader".to_string() } else { format!("follower {}", v - 1) };
                out.findings.push(("unsafe".into(), format!("{who} obstacle {j}: min l = {l:.3e}")));
            }
        }
    }
    // Independent dense check of the recorded trajectories.
    let n = r.t.len();
    if full && n >= 2 {
        let state = |k: usize, v: usize| -> [f64; 4] {
            if v == 0 {
                let l = &r.leader[k * 6..k * 6 + 4];
                [l[0], l[1], l[2], l[3]]
            } else {
                let x = &r.states[(k * q + v - 1) * 4..(k * q + v) * 4];
                [x[0], x[1], x[2], x[3]]
            }
        };
        for j in 0..m {
            let e = model.obstacles.get(j).ellipse();
            let reach = e.bounding_radius() * 1.5 + 1.0;
            for v in 0..=q {
                let mut lmin = f64::INFINITY;
                let mut at = 0.0;
                for kk in 1..n {
                    let (p0, p1) = (state(kk - 1, v), state(kk, v));
                    let c = e.center();
                    let d = (Vector2::new(p0[0], p0[1]) - c).norm();
                    let len = (p1[0] - p0[0]).hypot(p1[1] - p0[1]);
                    if d > reach + 2.0 * len {
                        continue;
                    }
                    let l = dense_min_level(e, p0, p1, r.t[kk] - r.t[kk - 1]);
                    if l < lmin {
                        lmin = l;
                        at = r.t[kk];
                    }
                }
                let metric = if cols == m { mt.min_level[v * cols + j] } else { mt.min_level[v * cols] };
                if lmin < -1e-6 && metric >= -1e-6 {
                    out.findings.push((
                        "unsafe_unreported".into(),
                        format!("row {v} obstacle {j}: dense min l = {lmin:.3e} at t = {at:.3}, metrics {metric:.3e}"),
                    ));
                }
            }
        }
    }
    // Switching: detections per vehicle and obstacle within one leader encounter (as the
    // suite counts), switches per detection.
    let row = |v: VehicleId| match v {
        VehicleId::Leader => 0,
        VehicleId::Follower(i) => i + 1,
    };
    let mut detections = vec![0u32; (q + 1) * m.max(1)];
    let mut per_enc = vec![0u32; (q + 1) * m.max(1)];
    let mut worst: Option<(usize, u32)> = None;
    let mut leader_obs: Option<usize> = None;
    let mut last_event = vec![0.0f64; q + 1];
    let mut reached_at = vec![f64::NAN; q + 1];
    for e in &r.events {
        let v = row(e.vehicle);
        last_event[v] = e.t;
        if e.kind == EventKind::ReachedCycle {
            reached_at[v] = e.t;
        }
        if e.vehicle == VehicleId::Leader {
            let next = match e.kind {
                EventKind::Detected if leader_obs != Some(e.obstacle) => Some(Some(e.obstacle)),
                EventKind::Rejoined => Some(None),
                _ => None,
            };
            if let Some(nx) = next {
                leader_obs = nx;
                per_enc[m..].fill(0);
            }
        }
        if e.kind == EventKind::Detected {
            let kk = v * m + e.obstacle;
            detections[kk] += 1;
            per_enc[kk] += 1;
            out.max_det = out.max_det.max(per_enc[kk]);
            if per_enc[kk] > 3 && worst.is_none() {
                worst = Some((kk, per_enc[kk]));
            }
        }
    }
    let leader_blocked = mt.blocked[0];
    out.blocked = mt.blocked.iter().any(|&b| b);
    if let Some((kk, d)) = worst {
        if !(leader_blocked && kk >= m) {
            out.findings.push((
                "chatter".into(),
                format!("row {} detected obstacle {} {d} times in one (leader) encounter; blocked {}", kk / m, kk % m, mt.blocked[kk / m]),
            ));
        }
    }
    for v in 0..=q {
        let d: u32 = detections[v * m.max(1)..(v + 1) * m.max(1)].iter().sum();
        let sw = mt.switches[v];
        if d > 0 {
            out.max_sw_ratio = out.max_sw_ratio.max(sw as f64 / d as f64);
        }
        if sw > 4 * d {
            out.findings.push(("chatter".into(), format!("row {v}: {sw} switches for {d} detections")));
        }
    }
    // Liveness at the end.
    let last_modes = &r.modes[(n - 1) * (q + 1)..n * (q + 1)];
    let last_obs = &r.mode_obstacles[(n - 1) * (q + 1)..n * (q + 1)];
    let t_end = *r.t.last().unwrap();
    let max_rev = model.avoidance.max_revolutions;
    for v in 0..=q {
        let mode = last_modes[v];
        if mode == ModeKind::Nominal as u8 || mt.blocked[v] || leader_blocked {
            continue;
        }
        let j = last_obs[v];
        let since = t_end - last_event[v];
        if mode == ModeKind::OnCycle as u8 && j >= 0 {
            let w = model.obstacles.get(j as usize).cycle().omega().abs();
            let need = max_rev * std::f64::consts::TAU / w + 2.0;
            if t_end - reached_at[v] > need {
                out.findings.push((
                    "orbit_unflagged".into(),
                    format!("row {v} on cycle {j} for {:.1} s (> {need:.1} s for {max_rev} turns) unflagged", t_end - reached_at[v]),
                ));
            }
        } else if since > model.avoidance.lookahead + model.avoidance.transition_in * 2.0 + 5.0 {
            out.findings.push(("stuck_mode".into(), format!("row {v} in mode {mode} for {since:.1} s at the end")));
        }
    }
    // Formation error decay after the last rejoin (all nominal, none blocked).
    if full && !out.blocked {
        let t_rejoin = r.events.iter().map(|e| e.t).fold(0.0, f64::max);
        let k0 = r.t.iter().position(|&t| t >= t_rejoin).unwrap_or(n - 1);
        let all_nominal = (k0..n).all(|kk| r.modes[kk * (q + 1)..(kk + 1) * (q + 1)].iter().all(|&c| c == 0));
        if all_nominal {
            let gamma = model.controller.gamma();
            for i in 0..q {
                let err = |kk: usize| {
                    let s = &r.states[(kk * q + i) * 4..(kk * q + i) * 4 + 4];
                    let l = &r.leader[kk * 6..kk * 6 + 6];
                    let off = model.offsets[i];
                    let e = [s[0] - l[0] - off.x, s[1] - l[1] - off.y, s[2] - l[2], s[3] - l[3]];
                    e.iter().map(|v| v * v).sum::<f64>().sqrt()
                };
                let (e0, e1) = (err(k0), err(n - 1));
                let bound = 3f64.sqrt() * e0 * (-gamma * (r.t[n - 1] - r.t[k0]) / 2.0).exp() + 1e-5;
                if e1 > bound {
                    out.findings.push(("decay".into(), format!("follower {i}: error {e1:.3e} at the end > bound {bound:.3e} (from {e0:.3e} at t = {:.2})", r.t[k0])));
                    break;
                }
            }
        }
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let first: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let count: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let threads: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(2);
    let outdir = args.get(4).cloned().unwrap_or_else(|| "/tmp/h-stress/found".into());
    let tag_arg = args.get(5).cloned().unwrap_or_default();
    let only = tag_arg.starts_with('=');
    let forced: Vec<&'static str> = tag_arg
        .trim_start_matches('=')
        .split(',')
        .filter(|t| !t.is_empty())
        .map(|t| *STRESSORS.iter().find(|s| **s == t).unwrap_or_else(|| panic!("unknown stressor {t}")))
        .collect();
    std::fs::create_dir_all(&outdir).unwrap();
    std::panic::set_hook(Box::new(|_| {}));
    let next = AtomicU64::new(first);
    let stats = Mutex::new(Stats { worst_level: f64::INFINITY, ..Default::default() });
    let t0 = Instant::now();
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| loop {
                let seed = next.fetch_add(1, Ordering::Relaxed);
                if seed >= first + count {
                    break;
                }
                let Some(case) = gen(seed, &forced, only) else {
                    stats.lock().unwrap().rejected += 1;
                    continue;
                };
                let o = check(&case);
                let mut st = stats.lock().unwrap();
                st.runs += 1;
                st.steps += o.steps;
                st.max_detections = st.max_detections.max(o.max_det);
                st.max_switch_per_detection = st.max_switch_per_detection.max(o.max_sw_ratio);
                st.worst_level = st.worst_level.min(o.worst_level);
                if o.blocked {
                    st.blocked_runs += 1;
                }
                for t in &case.tags {
                    *st.per_tag_runs.entry(t).or_default() += 1;
                }
                if let Some(d) = &o.diverged {
                    st.diverged.push(format!("seed {seed} [{}]: {d}", case.tags.join(",")));
                }
                if !o.findings.is_empty() {
                    let scope = if case.starts_outside_band { "in-scope" } else { "start-in-band" };
                    let mut kinds: Vec<&str> = o.findings.iter().map(|f| f.0.as_str()).collect();
                    kinds.dedup();
                    for kd in &kinds {
                        *st.kinds.entry(format!("{kd} ({scope})")).or_default() += 1;
                    }
                    for t in &case.tags {
                        *st.per_tag_fail.entry(t).or_default() += 1;
                    }
                    let sc = &case.scenario;
                    println!(
                        "FIND seed {seed} [{}] {scope} dt={:.4} k={:.3} q={} m={} gamma={:.3} c0={:.3}: {}",
                        case.tags.join(","),
                        sc.simulation.dt,
                        sc.avoidance.safety_level,
                        sc.followers.len(),
                        sc.obstacles.len(),
                        sc.controller.gamma,
                        sc.controller.c0,
                        o.findings.iter().take(4).map(|(k, d)| format!("{k}: {d}")).collect::<Vec<_>>().join("; ")
                    );
                    let _ = std::fs::write(format!("{outdir}/{seed}.json"), sc.to_json());
                }
                let _ = case.t_last_obstacle;
            });
        }
    });
    let st = stats.into_inner().unwrap();
    println!("\n== {} runs ({} rejected draws), {} steps, {:.0} s", st.runs, st.rejected, st.steps, t0.elapsed().as_secs_f64());
    println!("worst metric level {:.3e}; runs with a blocked vehicle {}; max detections of one obstacle per (leader) encounter {}; max switches per detection {:.2}", st.worst_level, st.blocked_runs, st.max_detections, st.max_switch_per_detection);
    for (k, v) in &st.kinds {
        println!("  {k}: {v}");
    }
    println!("per stressor: failing runs / runs");
    for (t, n) in &st.per_tag_runs {
        println!("  {t}: {} / {n}", st.per_tag_fail.get(t).copied().unwrap_or(0));
    }
    println!("divergences ({}):", st.diverged.len());
    for d in &st.diverged {
        println!("  {d}");
    }
}
