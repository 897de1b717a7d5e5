//! Parallel stepping is deterministic: a formation of 600 followers meeting obstacles gives
//! the same `SimResult`, bit for bit, stepped sequentially or with rayon, and on every run.

use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions, SimResult, PARALLEL_MIN_FOLLOWERS};
use tvset::supervisor::{EventKind, Policy};

fn run(s: &Scenario, parallel: bool, policy: Policy, record_every: usize) -> SimResult {
    let opts = SimOptions { t_end: 6.0, dt: 0.01, record_every, parallel, policy: Some(policy), ..Default::default() };
    simulate(s, &opts).expect("the grid formation runs")
}

#[test]
fn parallel_stepping_is_bit_identical_to_sequential() {
    let s = Scenario::grid(600, 40);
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
    let s = Scenario::grid(100, 8);
    assert_eq!(run(&s, false, Policy::Guarded, 5), run(&s, true, Policy::Guarded, 5));
}

/// A simulation built for parallel stepping steps sequentially where `step` is called outside
/// every rayon pool and in parallel inside one: switching between the two, step by step in
/// runs of different lengths, gives the sequential run's `SimResult` bit for bit (what each
/// mode keeps from step to step, such as the levels and plans kept for the next step's
/// detection in sequential stepping, stays valid across the other's steps).
#[test]
fn switching_between_sequential_and_parallel_steps_is_bit_identical() {
    let s = Scenario::grid(PARALLEL_MIN_FOLLOWERS.max(300), 30);
    let opts = SimOptions {
        t_end: 6.0,
        dt: 0.01,
        record_every: 0,
        parallel: true,
        policy: Some(Policy::Guarded),
        ..Default::default()
    };
    let model = s.model().unwrap();
    let seq = run(&s, false, Policy::Guarded, 0);
    let mut sim = tvset::sim::Simulation::new(&model, &opts).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let mut k = 0usize;
    while !sim.finished() {
        // Runs of 1 to 37 steps, alternately on this thread (sequential) and on the pool.
        let len = 1 + (k * 7) % 37;
        for _ in 0..len {
            if k.is_multiple_of(2) {
                sim.step().unwrap();
            } else {
                pool.install(|| sim.step()).unwrap();
            }
        }
        k += 1;
    }
    let mixed = sim.finish().unwrap();
    assert!(mixed.events.iter().filter(|e| e.kind == EventKind::Detected).count() >= 10);
    assert!(mixed == seq, "switching between sequential and parallel steps changed the result");
}
