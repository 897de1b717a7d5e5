//! `Onboard`, the supervised controller fed measured states.
//!
//! * Fed a simulation's states and acceleration estimates step by step, it returns that
//!   simulation's recorded controls, modes and events bit for bit (the paper preset under both
//!   policies, and seeded random scenarios with fixed and `auto` directions); fed a parallel
//!   simulation recording nothing, stepped on a pool of two threads, its modes and events
//!   step by step, and the controls a parallel twin records.
//! * Closing the loop on double integrators under a zero-order hold (integrated exactly), no
//!   vehicle enters an avoidance ellipse, judged on each period's exact parabola, and the
//!   formation is held at the end.
//! * Bad input is rejected with the field's name, before anything changes: at the first call,
//!   and mid-run (a property over the call, the follower, the component and the value).

mod common;

use nalgebra::{Vector2, Vector4};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::onboard::{Hold, Onboard, OnboardOptions};
use tvset::scenario::Scenario;
use tvset::sim::{Model, SimOptions, SimResult, Simulation, PARALLEL_MIN_FOLLOWERS};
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
    compare_with_record(&ticks, &r)
}

/// The first disagreement between the controller's `ticks` and the recording `r` of a
/// simulation recording every step (controls, modes, events, bit for bit), or the number of
/// events logged.
fn compare_with_record(ticks: &[Tick], r: &SimResult) -> Result<usize, String> {
    let (q, dt) = (r.q, r.dt);
    if r.t.len() != ticks.len() {
        return Err(format!("{} records against {} ticks", r.t.len(), ticks.len()));
    }
    let mut events = r.events.iter().peekable();
    for (n, tk) in ticks.iter().enumerate() {
        for (i, ui) in tk.u.iter().enumerate() {
            let rec = Vector2::new(r.controls[(n * q + i) * 2], r.controls[(n * q + i) * 2 + 1]);
            if !same_bits(ui, &rec) {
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

/// What [`replay_parallel`] saw.
struct ParallelReplay {
    /// Events logged by the run.
    events: usize,
    /// Followers that left the nominal mode at some step.
    avoiding: usize,
    /// The followers' modes seen (by code).
    modes: [bool; 4],
}

/// Bit-for-bit equality of two vectors of floats (`-0.0 ≠ 0.0`, NaN = NaN of the same bits).
fn same_bits<const N: usize>(a: &nalgebra::SVector<f64, N>, b: &nalgebra::SVector<f64, N>) -> bool {
    a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Runs `model` through a parallel `Simulation` recording nothing (`record_every = 0`), on the
/// calling thread (a worker of a rayon pool, so that its steps run in parallel), with an
/// `Onboard` (`Hold::Sample`) fed its states and acceleration estimates at each step, and, in
/// lockstep, a parallel twin recording every step (its recording written in per-thread slots).
/// At each step: the twin's state and estimate are the unrecorded run's bit for bit (so the
/// twin's recorded controls are the unrecorded run's stage-1 controls), the controller's
/// leader mode is the simulation's before the step, and its followers' modes and its events
/// are the simulation's after the step (its accessors and the events the step logged). At the
/// end: the controller's controls, modes and events (also at the final tick) are the twin's
/// recorded ones bit for bit, and the unrecorded run's metrics agree with the controls the
/// controller returned (the peak control, the largest stage-1 control of every step) and its
/// supervisors (switches, blocked).
fn replay_parallel(model: &Model, t_end: f64, dt: f64, policy: Option<Policy>) -> Result<ParallelReplay, String> {
    let q = model.offsets.len();
    if q < PARALLEL_MIN_FOLLOWERS || rayon::current_thread_index().is_none() {
        return Err(format!("{q} followers outside a pool: the steps would not run in parallel"));
    }
    let opts = SimOptions { t_end, dt, record_every: 0, parallel: true, policy, ..Default::default() };
    let err = |e: Error| e.to_string();
    let mut sim = Simulation::new(model, &opts).map_err(err)?;
    let mut twin = Simulation::new(model, &SimOptions { record_every: 1, ..opts }).map_err(err)?;
    let mut ctrl = Onboard::new(model, &OnboardOptions { dt, policy, hold: Hold::Sample }).map_err(err)?;
    let mut u = vec![Vector2::zeros(); q];
    let mut x = vec![Vector4::zeros(); q];
    let mut a = vec![Vector2::zeros(); q];
    let mut ticks = Vec::new();
    let mut peak_sq = vec![0.0f64; q];
    let mut avoided = vec![false; q];
    let mut modes = [false; 4];
    loop {
        let n = ticks.len();
        for i in 0..q {
            (x[i], a[i]) = (sim.state(i), sim.acceleration(i));
            if !same_bits(&x[i], &twin.state(i)) || !same_bits(&a[i], &twin.acceleration(i)) {
                return Err(format!("tick {n}, follower {i}: the recording twin is elsewhere"));
            }
        }
        if sim.finished() {
            break;
        }
        ctrl.control(&x, Some(&a), &mut u).map_err(|e| format!("onboard at tick {n}: {e}"))?;
        ticks.push(tick(&ctrl, &u));
        for (p, ui) in peak_sq.iter_mut().zip(&u) {
            *p = p.max(ui.norm_squared());
        }
        if ctrl.leader_mode() != sim.leader_mode() {
            return Err(format!("tick {n}: leader {:?}, simulated {:?}", ctrl.leader_mode(), sim.leader_mode()));
        }
        let logged = sim.events().len();
        sim.step().map_err(err)?;
        twin.step().map_err(err)?;
        for (i, avoided) in avoided.iter_mut().enumerate() {
            let (mine, simulated) = (ctrl.follower_mode(i), sim.follower_mode(i));
            if mine != simulated {
                return Err(format!("tick {n}, follower {i}: mode {mine:?}, simulated {simulated:?}"));
            }
            *avoided |= mine != ModeKind::Nominal;
            modes[mine as usize] = true;
        }
        if ctrl.events() != &sim.events()[logged..] {
            return Err(format!("tick {n}: events {:?}, logged {:?}", ctrl.events(), &sim.events()[logged..]));
        }
    }
    let events = sim.events().len();
    let r = sim.finish().map_err(err)?;
    if !r.t.is_empty() || !r.controls.is_empty() {
        return Err("a run recording nothing recorded".into());
    }
    for (i, p) in peak_sq.iter().enumerate() {
        let (mine, simulated) = (p.sqrt(), r.metrics.peak_control[i]);
        if mine.to_bits() != simulated.to_bits() {
            return Err(format!("follower {i}: peak control {mine:e}, simulated {simulated:e}"));
        }
        // (The supervisors have seen the same steps: the final tick is not a step.)
        let mine = (ctrl.follower_switches(i), ctrl.follower_blocked(i));
        if (r.metrics.switches[i + 1], r.metrics.blocked[i + 1]) != mine {
            return Err(format!("follower {i}: switches and blocked {mine:?}, simulated differently"));
        }
    }
    // The final tick, against the twin's final record.
    ctrl.control(&x, Some(&a), &mut u).map_err(|e| format!("onboard at the final tick: {e}"))?;
    ticks.push(tick(&ctrl, &u));
    let logged = compare_with_record(&ticks, &twin.finish().map_err(err)?)?;
    if logged < events {
        return Err(format!("the twin logged {logged} events, the unrecorded run {events}"));
    }
    Ok(ParallelReplay { events, avoiding: avoided.iter().filter(|&&b| b).count(), modes })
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

#[test]
fn fed_a_parallel_simulation_recording_nothing_it_returns_its_controls_modes_and_events() {
    // 600 followers (more than two rayon tasks of 256) among 40 obstacles, on a pool of two
    // threads: each step's followers are split between them.
    let model = Scenario::grid(600, 40).model().unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for policy in [Policy::Guarded, Policy::Paper] {
        let seen = pool
            .install(|| replay_parallel(&model, 12.0, 0.01, Some(policy)))
            .unwrap_or_else(|e| panic!("{policy:?}: {e}"));
        // The check must see avoidance: rows of followers meet the obstacles.
        assert!(seen.avoiding >= 10, "{policy:?}: {} followers left the nominal mode", seen.avoiding);
        assert!(seen.events >= 20, "{policy:?}: {} events", seen.events);
        // Onto the cycles and back (the paper's rules switch without transitions).
        let expected = if policy == Policy::Guarded { [true; 4] } else { [true, false, true, false] };
        assert_eq!(seen.modes, expected, "{policy:?}: the followers' modes seen");
    }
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
                            // (Compared as text: a divergence's value may be NaN, which is not equal to itself.)
                            let again = c.control(&x, None, &mut u).unwrap_err();
                            assert_eq!(format!("{again:?}"), format!("{e:?}"), "the error is returned again");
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

/// A bad variant of a good call's inputs.
#[derive(Debug, Clone, Copy)]
enum Bad {
    /// `states[i][k]` replaced by the value (NaN, ±∞, or beyond 1e100).
    State(usize, usize, f64),
    /// `accelerations[i][k]` replaced by the value.
    Acceleration(usize, usize, f64),
    /// `states` one row short (`false`) or long (`true`).
    StateRows(bool),
    /// `accelerations` one row short or long.
    AccelerationRows(bool),
    /// `out` one row short or long.
    OutRows(bool),
}

impl Bad {
    /// Follower indices taken modulo `q`.
    fn within(self, q: usize) -> Self {
        match self {
            Bad::State(i, k, v) => Bad::State(i % q, k, v),
            Bad::Acceleration(i, k, v) => Bad::Acceleration(i % q, k, v),
            other => other,
        }
    }
}

/// Makes the call `bad` spoils from the good inputs `x`, `a` on `ctrl`, and checks its error:
/// the variant, the field it names (and the value), and that the message names the field.
fn bad_call(ctrl: &mut Onboard, x: &[Vector4<f64>], a: &[Vector2<f64>], bad: Bad) -> Result<(), String> {
    let (mut x, mut a) = (x.to_vec(), a.to_vec());
    let mut out = vec![Vector2::new(7.0, -7.0); x.len()];
    let resize = |len: usize, longer: bool| if longer { len + 1 } else { len - 1 };
    let (field, value) = match bad {
        Bad::State(i, k, v) => {
            x[i][k] = v;
            (format!("states[{i}][{k}]"), Some(v))
        }
        Bad::Acceleration(i, k, v) => {
            a[i][k] = v;
            (format!("accelerations[{i}][{k}]"), Some(v))
        }
        Bad::StateRows(longer) => {
            x.resize(resize(x.len(), longer), Vector4::zeros());
            ("states".into(), None)
        }
        Bad::AccelerationRows(longer) => {
            a.resize(resize(a.len(), longer), Vector2::zeros());
            ("accelerations".into(), None)
        }
        Bad::OutRows(longer) => {
            out.resize(resize(out.len(), longer), Vector2::zeros());
            ("out".into(), None)
        }
    };
    let e = match ctrl.control(&x, Some(&a), &mut out) {
        Ok(()) => return Err(format!("{bad:?} accepted")),
        Err(e) => e,
    };
    let message = e.to_string();
    let named = match (&e, value) {
        (Error::NonFinite { name, value: got }, Some(v)) => {
            !v.is_finite() && *name == field && got.to_bits() == v.to_bits()
        }
        (Error::InvalidParameter { name, .. }, Some(v)) => v.is_finite() && *name == field,
        (Error::InvalidParameter { name, .. }, None) => *name == field,
        _ => false,
    };
    if !named || !message.contains(&format!("`{field}`")) {
        return Err(format!("{bad:?}: {e:?} ({message}), expected one naming {field}"));
    }
    Ok(())
}

/// The scenarios of the mid-run property: the paper preset, a grid of 40 followers among 8
/// obstacles, and seeded random ones.
fn mid_run_models() -> &'static [(String, Model, f64)] {
    static MODELS: std::sync::OnceLock<Vec<(String, Model, f64)>> = std::sync::OnceLock::new();
    MODELS.get_or_init(|| {
        let mut v = vec![
            ("paper".to_string(), Scenario::paper().model().unwrap(), 0.01),
            ("grid(40, 8)".to_string(), Scenario::grid(40, 8).model().unwrap(), 0.01),
        ];
        for seed in 1..=6 {
            let g = common::random_scenario(seed);
            v.push((format!("random-{seed}"), g.scenario.model().unwrap(), g.dt));
        }
        v
    })
}

/// When the bad call comes.
#[derive(Debug, Clone, Copy)]
enum When {
    /// After `k` good calls.
    Tick(usize),
    /// Right after the `j`-th good call that reported events (a detection, a switch: the
    /// supervisors' state has just changed).
    AfterEvents(usize),
}

/// Closes the loop on exact zero-order-hold double integrators from `model`'s initial states
/// (the accelerations given, when `with_acc`, are the controls held) and makes the call `bad`
/// spoils at `when`; that call must return its named error, and the controller must be left
/// as a clone taken before it: the same state right after it (`Debug`, every field), and the
/// same controls, modes and events bit for bit over the next `after` good calls. `Ok(false)`
/// when the run ended before `when`.
fn bad_call_mid_run(
    model: &Model,
    dt: f64,
    hold: Hold,
    with_acc: bool,
    when: When,
    bad: Bad,
    after: usize,
) -> Result<bool, String> {
    let mut ctrl =
        Onboard::new(model, &OnboardOptions { dt, hold, ..Default::default() }).map_err(|e| e.to_string())?;
    let q = model.offsets.len();
    let bad = bad.within(q);
    let mut x = model.initial_states.clone();
    let mut a = vec![Vector2::zeros(); q];
    let mut u = vec![Vector2::zeros(); q];
    let (mut v, mut clone) = (u.clone(), None::<Onboard>);
    let mut with_events = 0;
    let mut left = after;
    for n in 0..10_000 {
        let due = match when {
            When::Tick(k) => n == k,
            When::AfterEvents(j) => {
                !ctrl.events().is_empty() && {
                    with_events += 1;
                    with_events == j + 1
                }
            }
        };
        if due {
            let before = ctrl.clone();
            bad_call(&mut ctrl, &x, &a, bad).map_err(|e| format!("tick {n}: {e}"))?;
            let (now, then) = (format!("{ctrl:?}"), format!("{before:?}"));
            if now != then || ctrl.ticks() != n as u64 || ctrl.error().is_some() {
                return Err(format!("tick {n}: {bad:?} changed the controller"));
            }
            clone = Some(before);
        }
        let acc = with_acc.then_some(&a[..]);
        ctrl.control(&x, acc, &mut u).map_err(|e| format!("tick {n}: {e}"))?;
        if let Some(c) = clone.as_mut() {
            c.control(&x, acc, &mut v).map_err(|e| format!("tick {n}, the clone: {e}"))?;
            let (mine, theirs) = (tick(&ctrl, &u), tick(c, &v));
            let same_u = mine.u.iter().zip(&theirs.u).all(|(p, r)| same_bits(p, r));
            if !same_u || mine.modes != theirs.modes || mine.events != theirs.events {
                return Err(format!("tick {n}, after {bad:?}: the controller and its clone differ"));
            }
            left -= 1;
            if left == 0 {
                return Ok(true);
            }
        }
        a.clone_from(&u);
        for (xi, ui) in x.iter_mut().zip(&u) {
            *xi = common::zoh_step(xi, ui, dt);
        }
    }
    Ok(false)
}

fn bad_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(-f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e300),
        Just(-1e300),
        // Just beyond the limit.
        Just(1.000_000_000_000_001e100),
        Just(f64::MAX),
    ]
}

fn bad_input() -> impl Strategy<Value = Bad> {
    prop_oneof![
        3 => (0usize..40, 0usize..4, bad_value()).prop_map(|(i, k, v)| Bad::State(i, k, v)),
        2 => (0usize..40, 0usize..2, bad_value()).prop_map(|(i, k, v)| Bad::Acceleration(i, k, v)),
        1 => any::<bool>().prop_map(Bad::StateRows),
        1 => any::<bool>().prop_map(Bad::AccelerationRows),
        1 => any::<bool>().prop_map(Bad::OutRows),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/onboard.txt"))),
        ..ProptestConfig::default()
    })]

    /// Bad input mid-run (after up to 3000 good calls, or right after a call that reported
    /// events), on the paper preset, a grid and random scenarios, under both holds, with and
    /// without acceleration estimates: the named error, and nothing changed.
    #[test]
    fn bad_input_mid_run_is_rejected_by_name_before_anything_changes(
        scenario in 0usize..8,
        hold in prop_oneof![Just(Hold::Mean), Just(Hold::Sample)],
        with_acc in any::<bool>(),
        when in prop_oneof![(0usize..3000).prop_map(When::Tick), (0usize..12).prop_map(When::AfterEvents)],
        bad in bad_input(),
    ) {
        let (name, model, dt) = &mid_run_models()[scenario];
        let reached = bad_call_mid_run(model, *dt, hold, with_acc, when, bad, 40)
            .map_err(|e| TestCaseError::fail(format!("{name}, {hold:?}, with_acc {with_acc}, {when:?}: {e}")))?;
        prop_assume!(reached, "the run ended before {:?}", when);
    }
}
