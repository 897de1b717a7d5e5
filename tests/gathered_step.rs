//! In a step that records nothing, the followers of wide packs that go round an obstacle (on a
//! cycle, a quintic or a blend of their own) are gathered out of their packs and stepped
//! together, many to a vector; in a recorded step each takes its scalar RK4 step after its
//! pack's. Both are the same operations in the same order: a run recording nothing and the
//! same run recording every step agree bit for bit at every step (every follower's state,
//! acceleration estimate and mode), and in their events and metrics, sequentially and in
//! parallel, under both policies.

use tvset::scenario::Scenario;
use tvset::sim::{SimOptions, Simulation};
use tvset::supervisor::{EventKind, ModeKind, Policy};

fn sim(s: &Scenario, record_every: usize, parallel: bool, policy: Policy) -> Simulation {
    let opts = SimOptions { t_end: 8.0, dt: 0.01, record_every, parallel, policy: Some(policy), ..Default::default() };
    Simulation::new(&s.model().unwrap(), &opts).unwrap()
}

fn bits(v: impl IntoIterator<Item = f64>) -> Vec<u64> {
    v.into_iter().map(f64::to_bits).collect()
}

fn check(q: usize, m: usize, parallel: bool, policy: Policy) {
    let s = Scenario::grid(q, m);
    let what = format!("q = {q}, m = {m}, parallel = {parallel}, {policy:?}");
    let (mut quiet, mut recorded) = (sim(&s, 0, parallel, policy), sim(&s, 1, parallel, policy));
    let mut own_steps = 0usize;
    // (Parallel stepping runs on a rayon pool thread only, as `Simulation::run` does.)
    let mut drive = || {
        while !quiet.finished() {
            quiet.step().unwrap();
            recorded.step().unwrap();
            for i in 0..q {
                let (a, b) = (quiet.state(i), recorded.state(i));
                assert_eq!(
                    bits(a.iter().copied()),
                    bits(b.iter().copied()),
                    "{what}: follower {i} at step {}",
                    quiet.steps_taken()
                );
                let (a, b) = (quiet.acceleration(i), recorded.acceleration(i));
                assert_eq!(bits(a.iter().copied()), bits(b.iter().copied()), "{what}: follower {i}'s acceleration");
                let mode = quiet.follower_mode(i);
                assert_eq!(mode, recorded.follower_mode(i), "{what}: follower {i}'s mode");
                own_steps += usize::from(mode != ModeKind::Nominal);
            }
        }
    };
    if parallel {
        rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(drive);
    } else {
        drive();
    }
    // The runs exercise the gathered step: many follower-steps on references of their own.
    assert!(own_steps > 20 * q, "{what}: only {own_steps} follower-steps off the nominal target");
    assert_eq!(quiet.events(), recorded.events(), "{what}: events");
    assert!(quiet.events().iter().filter(|e| e.kind == EventKind::Detected).count() >= m / 2, "{what}: detections");
    let (a, b) = (quiet.finish().unwrap().metrics, recorded.finish().unwrap().metrics);
    for (name, x, y) in [
        ("min_level", &a.min_level, &b.min_level),
        ("peak_control", &a.peak_control, &b.peak_control),
        ("control_energy", &a.control_energy, &b.control_energy),
    ] {
        assert_eq!(bits(x.iter().copied()), bits(y.iter().copied()), "{what}: metrics.{name}");
    }
}

#[test]
fn gathered_lanes_step_as_their_scalar_steps() {
    for policy in [Policy::Guarded, Policy::Paper] {
        // 600 followers: 25 packs, 60 of them avoiding at once (more than a dense pack holds,
        // so the ring of gathered lanes wraps); 50: two packs and a short one.
        for (q, m) in [(600, 60), (50, 5)] {
            check(q, m, false, policy);
        }
        check(600, 60, true, policy);
    }
}
