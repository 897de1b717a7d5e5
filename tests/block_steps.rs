//! `Simulation::step_to_end` (and so `simulate`) steps the followers in blocks of up to
//! `BLOCK_STEPS` steps, pack by pack, while every follower is idle: with no obstacle in the
//! field, or among obstacles with at most one pack of followers (a block then ends after the
//! first step that brings a follower near an obstacle); recorded steps inside a block record
//! their rows there (but for parallel stepping, whose blocks end at each). Checked here against
//! `Simulation::step` called step by step: the same result bit for bit (every recorded value,
//! metric and event, compared through `Debug`, which prints each `f64` so that it reads back
//! to the same bits and tells −0 from +0), over random formations, run lengths,
//! `record_every` and paths, sequentially and in parallel, with and without obstacles; and the
//! same error, at the same step, with the diverged follower at the same last good state, when
//! a follower diverges inside a block, and the same recording up to it.

mod common;

use proptest::prelude::*;
use tvset::path::Path;
use tvset::scenario::{FollowerSpec, PathSpec, Scenario};
use tvset::sim::{simulate, SimOptions, SimResult, Simulation, BLOCK_STEPS};
use tvset::supervisor::Policy;
use tvset::Error;

/// The run taken step by step with [`Simulation::step`] (no blocks), and the simulation as it
/// stopped.
fn step_by_step(s: &Scenario, opts: &SimOptions) -> (Result<SimResult, Error>, Option<Simulation>) {
    let mut sim = Simulation::new(&s.model().unwrap(), opts).unwrap();
    while !sim.finished() {
        if let Err(e) = sim.step() {
            return (Err(e), Some(sim));
        }
    }
    (sim.finish(), None)
}

/// The run through `step_to_end` (blocks where they apply), and the simulation as it stopped.
fn blocked(s: &Scenario, opts: &SimOptions) -> (Result<SimResult, Error>, Option<Simulation>) {
    let mut sim = Simulation::new(&s.model().unwrap(), opts).unwrap();
    match sim.step_to_end() {
        Err(e) => (Err(e), Some(sim)),
        Ok(()) => (sim.finish(), None),
    }
}

/// Asserts that both runs end the same way: equal results bit for bit, or the same error at
/// the same step with the diverged follower in the same state.
fn assert_same(s: &Scenario, opts: &SimOptions, what: &str) -> bool {
    let (a, sim_a) = step_by_step(s, opts);
    let (b, sim_b) = blocked(s, opts);
    match (&a, &b) {
        (Ok(ra), Ok(rb)) => {
            assert_eq!(format!("{ra:?}"), format!("{rb:?}"), "{what}: results differ");
            false
        }
        (Err(ea), Err(eb)) => {
            assert_eq!(format!("{ea:?}"), format!("{eb:?}"), "{what}: errors differ");
            let (sa, sb) = (sim_a.unwrap(), sim_b.unwrap());
            assert_eq!(sa.steps_taken(), sb.steps_taken(), "{what}: stopped at different steps");
            if let Error::Diverged { vehicle: tvset::VehicleId::Follower(i), .. } = ea {
                let bits = |v: nalgebra::Vector4<f64>| v.map(f64::to_bits);
                assert_eq!(bits(sa.state(*i)), bits(sb.state(*i)), "{what}: diverged follower {i}'s state");
            }
            // One pack stops at the step that diverged, every follower stepped through it as
            // step by step: the same rows recorded so far (that step's included), events and
            // minimum levels. Several packs (blocks only with no obstacle) may have stepped on
            // past it, but their rows past it are dropped: the same rows too.
            let (ra, rb) = (format!("{:?}", sa.result_so_far()), format!("{:?}", sb.result_so_far()));
            assert_eq!(ra, rb, "{what}: the recording up to the error differs");
            true
        }
        _ => panic!("{what}: step by step {a:?}, through step_to_end {b:?}"),
    }
}

fn opts(steps: usize, record_every: usize, parallel: bool) -> SimOptions {
    SimOptions { t_end: steps as f64 * 0.01, dt: 0.01, record_every, parallel, ..Default::default() }
}

fn scenario(q: usize, sinusoid: bool) -> Scenario {
    let mut s = Scenario::grid(q, 0);
    if sinusoid {
        s.leader.path = PathSpec::Sinusoid { origin: [0.0, 0.0], speed: 1.0, amplitude: 2.0, frequency: 0.3 };
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    /// Random formations (one follower possibly on its target, whose lane is stepped one at a
    /// time), lengths (also not multiples of the block) and recording strides.
    #[test]
    fn step_to_end_equals_step_by_step(
        q in 1usize..60,
        steps in 0usize..(3 * BLOCK_STEPS as usize + 5),
        record_every in prop::sample::select(vec![0usize, 1, 2, 7, 33, 1000]),
        sinusoid in any::<bool>(),
        on_target in prop::option::of(0usize..60),
    ) {
        let mut s = scenario(q, sinusoid);
        if let Some(i) = on_target.filter(|&i| i < q) {
            let k = s.model().unwrap().path.sample(0.0);
            let off = s.followers[i].offset;
            s.followers[i].initial_state = [k.pos.x + off[0], k.pos.y + off[1], k.vel.x, k.vel.y];
        }
        assert_same(&s, &opts(steps, record_every, false), &format!("q = {q}, {steps} steps, record_every = {record_every}"));
    }

    /// A follower far out and moving away (its lane leaves the vector step's exact range, and it
    /// may pass the divergence limit of 1e100 after some steps; it starts within it, as a start
    /// beyond it is an error at t = 0), among ordinary ones: the same result or the same error
    /// either way.
    #[test]
    fn divergence_inside_a_block_is_reported_as_step_by_step(
        q in 2usize..60,
        who in 0usize..60,
        mantissa in 5.0f64..9.9,
        speed in 0.0f64..1.0,
        steps in 1usize..(2 * BLOCK_STEPS as usize + 3),
        record_every in prop::sample::select(vec![0usize, 1, 3]),
    ) {
        let mut s = scenario(q, true);
        let i = who % q;
        let x = mantissa * 1e99;
        s.followers[i] = FollowerSpec { offset: s.followers[i].offset, initial_state: [x, x, speed * x, 0.0] };
        let what = format!("q = {q}, follower {i} at {x:e}, speed {speed}, record_every = {record_every}");
        assert_same(&s, &opts(steps, record_every, false), &what);
    }

    /// The same among obstacles, in one pack (q ≤ 24: blocks among obstacles), under both
    /// policies.
    #[test]
    fn divergence_inside_a_block_among_obstacles_is_reported_as_step_by_step(
        q in 3usize..=24,
        who in 0usize..24,
        mantissa in 5.0f64..9.9,
        speed in 0.0f64..1.0,
        steps in 1usize..(2 * BLOCK_STEPS as usize + 3),
        paper in any::<bool>(),
        record_every in prop::sample::select(vec![0usize, 1, 3]),
    ) {
        let mut s = Scenario::grid(q, 3);
        let i = who % q;
        let x = mantissa * 1e99;
        s.followers[i] = FollowerSpec { offset: s.followers[i].offset, initial_state: [x, x, speed * x, 0.0] };
        let policy = if paper { Policy::Paper } else { Policy::Guarded };
        let o = SimOptions { policy: Some(policy), ..opts(steps, record_every, false) };
        // (Some small grids' obstacles overlap, which the simulation refuses.)
        prop_assume!(s.model().is_ok_and(|m| Simulation::new(&m, &o).is_ok()));
        let what = format!("q = {q} among 3 obstacles, {policy:?}, follower {i} at {x:e}, speed {speed}, record_every = {record_every}");
        assert_same(&s, &o, &what);
    }
}

/// Two followers in different packs diverge inside the same block, one at step 17 (alone:
/// `x = 9e99` moving out at `x`/s) and one at step 4 (`x = 9.8e99` at `x/2`/s), either the one
/// with the higher index first or the other: the error names the first by time, at its step,
/// as step by step does, whichever pack was stepped first; recording every step or every
/// third, the recording up to it is step by step's too (the rows past it, which the other
/// packs wrote, dropped).
#[test]
fn the_first_divergence_by_time_is_reported() {
    let q = 60;
    let (late, early) = ((9.0e99, 1.0), (9.8e99, 0.5));
    for ((a, b, first), record_every) in
        [(late, early, 50), (early, late, 3)].into_iter().flat_map(|c| [0, 1, 3].map(|r| (c, r)))
    {
        let mut s = scenario(q, false);
        for (i, (x, speed)) in [(3, a), (50, b)] {
            s.followers[i] = FollowerSpec { offset: s.followers[i].offset, initial_state: [x, 0.0, speed * x, 0.0] };
        }
        let o = opts(3 * BLOCK_STEPS as usize, record_every, false);
        let what = format!("follower {first} first, record_every = {record_every}");
        assert!(assert_same(&s, &o, &what), "the run does not diverge");
        let (err, sim) = blocked(&s, &o);
        match err.unwrap_err() {
            Error::Diverged { vehicle: tvset::VehicleId::Follower(i), .. } if i == first => {}
            e => panic!("expected follower {first} first: {e:?}"),
        }
        assert_eq!(sim.unwrap().steps_taken(), 4, "the first divergence is at the fifth step");
    }
}

/// Above the parallel threshold, parallel blocks give the sequential result bit for bit.
#[test]
fn parallel_blocks_equal_step_by_step() {
    for (steps, record_every) in [(3 * BLOCK_STEPS as usize + 1, 0), (70, 25)] {
        let s = scenario(600, true);
        let o = opts(steps, record_every, true);
        assert_same(&s, &o, &format!("parallel, {steps} steps, record_every = {record_every}"));
        let seq = simulate(&s, &SimOptions { parallel: false, ..o }).unwrap();
        assert_eq!(format!("{seq:?}"), format!("{:?}", simulate(&s, &o).unwrap()), "parallel vs sequential");
    }
}

/// Runs longer than the leader's planning ring (634 slots with the default 6 s lookahead), so
/// that the blocks read it across its wrap, with and without a record every 32 steps (the
/// block length: with two packs a block ends at every recorded step; one pack records inside
/// its blocks).
#[test]
fn long_runs_read_the_ring_across_its_wrap() {
    for q in [30, 5] {
        for record_every in [0, 1, 32, 1000] {
            assert_same(
                &scenario(q, true),
                &opts(700, record_every, false),
                &format!("q = {q}, 700 steps, record_every = {record_every}"),
            );
        }
    }
}

/// The leader's reference passes the divergence limit at t = 6.45 s (its followers, 5e99
/// behind it, do not); with every follower idle it is planned through each step's end, so step
/// by step the run stops at step 645, whose end (t = 6.46) is the first time past it, with the
/// leader's error: inside the block of steps 640..672, which stops short of it, and the same
/// error comes at the same step.
#[test]
fn a_leader_planning_failure_inside_a_block_is_reported_as_step_by_step() {
    let (start, v) = ([9e99, 0.0], [1e99 / 6.45, 0.0]);
    let mut s = scenario(5, false);
    s.leader.path = PathSpec::Line { start, velocity: v };
    for f in &mut s.followers {
        f.offset[0] -= 5e99;
        f.initial_state = [start[0] + f.offset[0], start[1] + f.offset[1], v[0], v[1]];
    }
    let o = opts(700, 0, false);
    assert!(assert_same(&s, &o, "leader planning failure"), "the run does not fail");
    let (err, sim) = blocked(&s, &o);
    assert!(matches!(err, Err(Error::Diverged { t, vehicle: tvset::VehicleId::Leader, .. }) if t == 6.46), "{err:?}");
    assert_eq!(sim.unwrap().steps_taken(), 645);
}

/// The leader is planned as far as a step needs it: through the step's end while every
/// follower is idle, `lookahead` ahead while one runs its switching rules (which read its
/// virtual future). A leader at 5e97 m/s from x = 5e99 passes the divergence limit at
/// t = 100 s (its follower, 5e99 behind, at t = 200 s); with a look-ahead of 150 s a run to
/// t = 99.5 completes, a longer one stops at the step whose end is the failing time, and with
/// the follower in an obstacle's safety region at the start (busy at step 0) the run stops at step 0, whose
/// look-ahead reaches it. Each stop is that of step by step.
#[test]
fn the_leader_is_planned_as_far_as_the_step_needs() {
    let v = [5e97, 0.0];
    let mut s = scenario(1, false);
    s.leader.path = PathSpec::Line { start: [5e99, 0.0], velocity: v };
    s.avoidance.lookahead = 150.0;
    s.followers[0] = FollowerSpec { offset: [-5e99, 0.0], initial_state: [0.0, 0.0, v[0], v[1]] };
    let done = simulate(&s, &opts(9950, 0, false));
    assert!(done.is_ok(), "a run that ends before the leader's failure: {done:?}");
    let fails_at = |s: &Scenario| {
        let o = opts(12_000, 0, false);
        assert!(assert_same(s, &o, "leader failure"), "the run does not fail");
        let (err, sim) = blocked(s, &o);
        match err {
            Err(Error::Diverged { t, vehicle: tvset::VehicleId::Leader, .. }) => (t, sim.unwrap().steps_taken()),
            other => panic!("expected the leader's divergence, got {other:?}"),
        }
    };
    let (t, n) = fails_at(&s);
    assert!((100.0..=100.02).contains(&t), "t = {t}");
    assert_eq!(n as f64 + 1.0, (t / 0.01).round(), "an idle follower: the step whose end is t = {t}");
    s.obstacles.push(tvset::scenario::ObstacleSpec::new([0.0, 1.3], 1.0, 1.0, 0.0, 1.0));
    assert_eq!(fails_at(&s), (t, 0), "a busy follower at step 0: the look-ahead of step 0");
}

/// A divergence in the upper half of a parallel batch (the half whose follower indices are
/// offset when the halves' first divergences are combined).
#[test]
fn a_divergence_in_a_parallel_block_names_the_right_follower() {
    let mut s = scenario(600, true);
    let x = 9.8e99;
    s.followers[450] = FollowerSpec { offset: s.followers[450].offset, initial_state: [x, x, 0.5 * x, 0.0] };
    let o = opts(80, 0, true);
    assert!(assert_same(&s, &o, "parallel divergence"), "the run does not diverge");
    match blocked(&s, &o).0 {
        Err(Error::Diverged { vehicle: tvset::VehicleId::Follower(450), .. }) => {}
        e => panic!("expected follower 450: {e:?}"),
    }
}

/// Among obstacles, small formations (one pack) take blocks while every follower is idle:
/// the paper preset under both policies, recording nothing, every step and every fifth;
/// random scenarios of 3–20 followers among 1–8 obstacles (`common::random_scenario`, both
/// policies, the run cut at a random step, a random `record_every` of 0–4), and grids of 24
/// followers (one pack) and 25 (two: no blocks among obstacles) among obstacles, recording
/// nothing and every third step. Every run ends as it does step by step, bit for bit.
#[test]
fn blocks_among_obstacles_equal_step_by_step() {
    for policy in [Policy::Guarded, Policy::Paper] {
        for record_every in [0, 1, 5] {
            let o = SimOptions { t_end: 80.0, dt: 0.01, record_every, policy: Some(policy), ..Default::default() };
            assert_same(&Scenario::paper(), &o, &format!("paper preset, {policy:?}, record_every = {record_every}"));
        }
        for seed in 0..12u64 {
            let g = common::random_scenario(1000 + seed);
            let mut rng = common::Rng::new(seed);
            let t_end = (rng.range(0.3, 1.0) * g.t_end / g.dt).round() * g.dt;
            let record_every = rng.int(0, 4);
            let o = SimOptions { t_end, dt: g.dt, record_every, policy: Some(policy), ..Default::default() };
            let what =
                format!("random scenario {}, {policy:?}, t_end = {t_end}, record_every = {record_every}", 1000 + seed);
            assert_same(&g.scenario, &o, &what);
        }
        for (q, m) in [(24, 6), (25, 6), (7, 3)] {
            for record_every in [0, 3] {
                let o = SimOptions { t_end: 12.0, dt: 0.01, record_every, policy: Some(policy), ..Default::default() };
                assert_same(
                    &Scenario::grid(q, m),
                    &o,
                    &format!("grid({q}, {m}), {policy:?}, record_every = {record_every}"),
                );
            }
        }
    }
}
