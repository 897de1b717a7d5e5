//! `Onboard`, the supervised controller fed measured states.
//!
//! * Fed a simulation's states and acceleration estimates step by step, it returns that
//!   simulation's recorded controls, modes and events bit for bit (the paper preset under both
//!   policies, and seeded random scenarios with fixed and `auto` directions).
//! * Closing the loop on double integrators under a zero-order hold (integrated exactly), no
//!   vehicle enters an avoidance ellipse, judged on each period's exact parabola, and the
//!   formation is held at the end.
//! * Bad input is rejected with the field's name, before anything changes.

mod common;

use nalgebra::{Vector2, Vector4};
use tvset::onboard::{Hold, Onboard, OnboardOptions};
use tvset::scenario::Scenario;
use tvset::sim::{Model, SimOptions, Simulation};
use tvset::supervisor::{Event, ModeKind, Policy};
use tvset::{Error, VehicleId};

/// What one call returned and reported.
struct Tick {
    u: Vec<Vector2<f64>>,
    modes: Vec<u8>,
    events: Vec<Event>,
}

fn tick(ctrl: &Onboard, u: &[Vector2<f64>]) -> Tick {
    let q = ctrl.n_followers();
    let mut modes = vec![ctrl.leader_mode() as u8];
    modes.extend((0..q).map(|i| ctrl.follower_mode(i) as u8));
    Tick { u: u.to_vec(), modes, events: ctrl.events().to_vec() }
}

/// Runs `model` through a `Simulation` (recording every step) and an `Onboard` fed the
/// simulation's states and acceleration estimates at each step (and at the end), and returns
/// the first disagreement between what the simulation recorded and what the controller
/// returned.
fn replay(model: &Model, t_end: f64, dt: f64, policy: Option<Policy>) -> Result<usize, String> {
    let opts = SimOptions { t_end, dt, record_every: 1, policy, ..Default::default() };
    let mut sim = Simulation::new(model, &opts).map_err(|e| e.to_string())?;
    let mut ctrl =
        Onboard::new(model, &OnboardOptions { dt, policy, hold: Hold::Sample }).map_err(|e| e.to_string())?;
    let q = model.offsets.len();
    let mut u = vec![Vector2::zeros(); q];
    let mut ticks = Vec::new();
    loop {
        let x: Vec<Vector4<f64>> = (0..q).map(|i| sim.state(i)).collect();
        let a: Vec<Vector2<f64>> = (0..q).map(|i| sim.acceleration(i)).collect();
        ctrl.control(&x, Some(&a), &mut u).map_err(|e| format!("onboard at tick {}: {e}", ticks.len()))?;
        ticks.push(tick(&ctrl, &u));
        if sim.finished() {
            break;
        }
        sim.step().map_err(|e| e.to_string())?;
    }
    let r = sim.finish().map_err(|e| e.to_string())?;
    if r.t.len() != ticks.len() {
        return Err(format!("{} records against {} ticks", r.t.len(), ticks.len()));
    }
    let mut events = r.events.iter().peekable();
    for (n, tk) in ticks.iter().enumerate() {
        for (i, ui) in tk.u.iter().enumerate() {
            let rec = Vector2::new(r.controls[(n * q + i) * 2], r.controls[(n * q + i) * 2 + 1]);
            if ui.x.to_bits() != rec.x.to_bits() || ui.y.to_bits() != rec.y.to_bits() {
                return Err(format!("tick {n}, follower {i}: control {ui:?}, recorded {rec:?}"));
            }
        }
        let rec_modes = &r.modes[n * (q + 1)..(n + 1) * (q + 1)];
        if tk.modes != rec_modes {
            return Err(format!("tick {n}: modes {:?}, recorded {rec_modes:?}", tk.modes));
        }
        for e in &tk.events {
            match events.next() {
                Some(s) if s == e => {}
                other => return Err(format!("tick {n}: event {e:?}, logged {other:?}")),
            }
        }
        if let Some(s) = events.peek() {
            if s.t.to_bits() == (n as f64 * dt).to_bits() {
                return Err(format!("tick {n}: logged {s:?}, not reported"));
            }
        }
    }
    if let Some(s) = events.next() {
        return Err(format!("logged {s:?} after the last tick"));
    }
    Ok(r.events.len())
}

#[test]
fn fed_the_paper_preset_it_returns_the_simulations_controls_modes_and_events() {
    let model = Scenario::paper().model().unwrap();
    for policy in [Policy::Guarded, Policy::Paper] {
        let events = replay(&model, 80.0, 0.01, Some(policy)).unwrap_or_else(|e| panic!("{policy:?}: {e}"));
        // Both policies avoid all three obstacles (the paper's rules chatter: more events).
        assert!(events >= 16, "{policy:?}: {events} events");
    }
}

#[test]
fn fed_random_scenarios_it_returns_the_simulations_controls_modes_and_events() {
    let n: u64 = std::env::var("TVSET_ONBOARD_SCENARIOS").ok().and_then(|s| s.parse().ok()).unwrap_or(24);
    let mut with_events = 0;
    for seed in 1..=n {
        for auto in [false, true] {
            let mut g = common::random_scenario(seed);
            if auto {
                g.scenario.obstacles = g.scenario.obstacles.iter().map(|o| o.auto()).collect();
            }
            let model = g.scenario.model().unwrap();
            let t_end = g.t_end.min(60.0);
            match replay(&model, t_end, g.dt, None) {
                Ok(e) => with_events += usize::from(e > 0),
                Err(e) => panic!("seed {seed} (auto: {auto}): {e}"),
            }
        }
    }
    // The check must see avoidance: most scenarios have their vehicles meet obstacles.
    assert!(with_events as u64 >= n, "{with_events} of {} runs had events", 2 * n);
}

#[test]
fn fed_a_grid_of_several_packs_it_returns_the_simulations_controls_modes_and_events() {
    // 100 followers (five packs of the simulator's vector step) among 10 obstacles, which the
    // rows behind meet as the formation moves: idle lanes on the vector path beside busy ones.
    let model = Scenario::grid(100, 10).model().unwrap();
    let events = replay(&model, 12.0, 0.01, None).unwrap();
    assert!(events > 0, "no follower met an obstacle");
}

/// The lowest level of `ellipse` along the zero-order-hold parabola `p + v τ + u τ²/2`,
/// `τ ∈ [0, dt]`, sampled at 33 points (an independent check of the safety margin).
fn parabola_min_level(e: &tvset::ellipse::Ellipse, x: &Vector4<f64>, u: &Vector2<f64>, dt: f64) -> f64 {
    let (p, v) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
    (0..=32)
        .map(|k| {
            let tau = dt * k as f64 / 32.0;
            e.level(&(p + v * tau + 0.5 * u * tau * tau))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Closes the loop on exact zero-order-hold double integrators from the model's initial
/// states for `t_end`; returns the lowest level any follower reached (every period's parabola,
/// every obstacle) and the largest final distance from a follower to its reference.
fn closed_loop(model: &Model, t_end: f64, dt: f64, hold: Hold) -> (f64, f64, usize) {
    let mut ctrl = Onboard::new(model, &OnboardOptions { dt, hold, ..Default::default() }).unwrap();
    let mut x = model.initial_states.clone();
    let mut u = vec![Vector2::zeros(); x.len()];
    let mut lowest = f64::INFINITY;
    let mut switches = 0;
    for _ in 0..(t_end / dt).round() as u64 {
        ctrl.control(&x, None, &mut u).unwrap();
        for (xi, ui) in x.iter_mut().zip(&u) {
            for o in model.obstacles.obstacles() {
                lowest = lowest.min(parabola_min_level(o.ellipse(), xi, ui, dt));
            }
            *xi = common::zoh_step(xi, ui, dt);
        }
    }
    ctrl.control(&x, None, &mut u).unwrap();
    let error = (0..x.len())
        .map(|i| {
            let t = ctrl.target(i);
            (x[i] - Vector4::new(t.pos.x, t.pos.y, t.vel.x, t.vel.y)).norm()
        })
        .fold(0.0, f64::max);
    for i in 0..x.len() {
        switches += ctrl.follower_switches(i) as usize;
    }
    (lowest, error, switches)
}

/// The zero-order hold's bound on how far a follower may cross an ellipse: its period's
/// position differs from the simulator's step by `O(dt³)`, and a follower on a cycle rides
/// the ellipse itself (level 0). Measured: at most `28·dt³` over 200 random scenarios.
fn hold_slack(dt: f64) -> f64 {
    50.0 * dt * dt * dt
}

#[test]
fn a_zero_order_hold_loop_on_the_paper_preset_stays_out_and_holds_the_formation() {
    let model = Scenario::paper().model().unwrap();
    for dt in [0.005, 0.01, 0.02] {
        let (lowest, error, switches) = closed_loop(&model, 80.0, dt, Hold::Mean);
        assert!(lowest >= -hold_slack(dt), "dt = {dt}: a follower reached level {lowest}");
        assert!(error < 1e-5, "dt = {dt}: final formation error {error}");
        // Each follower went round its obstacles (in and out of each cycle: 4 switches each).
        assert!(switches >= 12, "dt = {dt}: {switches} switches");
    }
    // The sampled law lags a short transition's quintic when held (the hold `Mean` exists
    // for this): at dt = 0.02 a follower crosses its ellipse by far more than the bound.
    let (lowest, _, _) = closed_loop(&model, 80.0, 0.02, Hold::Sample);
    assert!(lowest < -1e-3, "the sampled law's lowest level {lowest}");
}

#[test]
fn a_zero_order_hold_loop_stays_out_on_random_scenarios() {
    let n: u64 = std::env::var("TVSET_ONBOARD_SCENARIOS").ok().and_then(|s| s.parse().ok()).unwrap_or(24);
    for seed in 1..=n {
        let g = common::random_scenario(seed);
        let model = g.scenario.model().unwrap();
        let (lowest, _, _) = closed_loop(&model, g.t_end, g.dt, Hold::Mean);
        assert!(lowest >= -hold_slack(g.dt), "seed {seed} (dt = {}): a follower reached level {lowest}", g.dt);
    }
}

#[test]
fn bad_input_is_rejected_by_name_before_anything_changes() {
    let model = Scenario::paper().model().unwrap();
    let x = model.initial_states.clone();
    let mut u = vec![Vector2::zeros(); 2];
    let fresh = || Onboard::new(&model, &OnboardOptions::default()).unwrap();
    let name = |e: Error| match e {
        Error::InvalidParameter { name, .. } | Error::NonFinite { name, .. } => name,
        other => panic!("unexpected {other:?}"),
    };
    let mut c = fresh();
    assert_eq!(name(c.control(&x[..1], None, &mut u).unwrap_err()), "states");
    assert_eq!(name(c.control(&x, None, &mut u[..1]).unwrap_err()), "out");
    assert_eq!(name(c.control(&x, Some(&[Vector2::zeros()]), &mut u).unwrap_err()), "accelerations");
    let mut bad = x.clone();
    bad[1][2] = f64::NAN;
    assert_eq!(name(c.control(&bad, None, &mut u).unwrap_err()), "states[1][2]");
    bad[1][2] = 1e101;
    assert_eq!(name(c.control(&bad, None, &mut u).unwrap_err()), "states[1][2]");
    let acc = [Vector2::zeros(), Vector2::new(0.0, f64::INFINITY)];
    assert_eq!(name(c.control(&x, Some(&acc), &mut u).unwrap_err()), "accelerations[1][1]");
    // Inside the first obstacle's ellipse (centre (-15, 0)) at the first call.
    let mut inside = x.clone();
    inside[0] = Vector4::new(-15.0, 0.0, 1.0, 0.0);
    match c.control(&inside, None, &mut u).unwrap_err() {
        Error::StartsInsideObstacle { vehicle: VehicleId::Follower(0), obstacle: 0, level } => assert!(level <= 0.0),
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(c.ticks(), 0);
    // Nothing changed: the same calls as a fresh controller's give the same bits.
    let mut d = fresh();
    let mut v = vec![Vector2::zeros(); 2];
    let mut xs = x.clone();
    for _ in 0..300 {
        c.control(&xs, None, &mut u).unwrap();
        d.control(&xs, None, &mut v).unwrap();
        assert_eq!(u, v);
        xs = xs.iter().zip(&u).map(|(xi, ui)| common::zoh_step(xi, ui, 0.01)).collect();
    }
    assert_eq!(c.follower_mode(0), d.follower_mode(0));
    let with_dt = |dt| Onboard::new(&model, &OnboardOptions { dt, ..Default::default() });
    assert!(matches!(with_dt(0.0).unwrap_err(), Error::InvalidParameter { name, .. } if name == "dt"));
    assert!(
        matches!(with_dt(f64::NAN).unwrap_err(), Error::InvalidParameter { name, .. } | Error::NonFinite { name, .. } if name == "dt")
    );
}

#[test]
fn before_the_first_call_it_reports_the_start() {
    let model = Scenario::paper().model().unwrap();
    let c = Onboard::new(&model, &OnboardOptions::default()).unwrap();
    assert_eq!((c.ticks(), c.t(), c.n_followers()), (0, 0.0, 2));
    assert_eq!(c.leader_mode(), ModeKind::Nominal);
    use tvset::path::Path;
    assert_eq!(c.leader(), model.path.sample(0.0));
    assert!(c.events().is_empty());
}

/// Measured states that jump (a sensor glitch, a vehicle moved by hand): every call returns
/// finite controls or a named error, never a panic or a NaN; under the guarded policy no run
/// diverges; a divergence (the paper policy's cycle entered far outside its ellipse: RK4 of
/// eq 16 is unstable there, SPEC §6) names the follower's reference, and every later call
/// returns the same error.
#[test]
fn jumping_measurements_give_finite_controls_or_a_named_error() {
    let mut rng = common::Rng::new(7);
    let mut diverged = 0;
    for seed in 1..=20u64 {
        let g = common::random_scenario(seed);
        let model = g.scenario.model().unwrap();
        for policy in [Policy::Guarded, Policy::Paper] {
            for hold in [Hold::Mean, Hold::Sample] {
                let mut c = Onboard::new(&model, &OnboardOptions { dt: g.dt, policy: Some(policy), hold }).unwrap();
                let q = model.offsets.len();
                let mut u = vec![Vector2::zeros(); q];
                let mut x = model.initial_states.clone();
                for n in 0..2500 {
                    if n > 0 && rng.unit() < 0.02 {
                        let i = rng.int(0, q - 1);
                        x[i] = Vector4::new(
                            rng.range(-30.0, 60.0),
                            rng.range(-30.0, 30.0),
                            rng.range(-10.0, 10.0),
                            rng.range(-10.0, 10.0),
                        );
                    }
                    match c.control(&x, None, &mut u) {
                        Ok(()) => {
                            assert!(u.iter().all(|v| v.iter().all(|c| c.abs() <= 1e100)), "seed {seed}, call {n}")
                        }
                        Err(e) => {
                            assert_eq!(policy, Policy::Paper, "seed {seed}, {hold:?}, call {n}: {e}");
                            let named = matches!(&e, Error::Diverged { vehicle: VehicleId::Follower(_), quantity, .. } if quantity == "reference" || quantity == "control");
                            assert!(named, "seed {seed}, call {n}: {e}");
                            assert_eq!(c.control(&x, None, &mut u).unwrap_err(), e, "the error is returned again");
                            diverged += 1;
                            break;
                        }
                    }
                    x = x.iter().zip(&u).map(|(xi, ui)| common::zoh_step(xi, ui, g.dt)).collect();
                }
            }
        }
    }
    // (Seeded: two of the 40 paper-policy runs diverge, so the error path is exercised.)
    assert!(diverged > 0, "no paper-policy run diverged: the error path went unchecked");
}
