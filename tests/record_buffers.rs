//! `simulate_with_buffers` (and `Simulation::with_buffers`) records into a past result's
//! buffers (`SimResult::into_buffers`): checked here to give the result `simulate` gives, bit
//! for bit (compared through `Debug`, which prints each `f64` so that it reads back to the
//! same bits), whatever the buffers held and whatever their sizes: those of a run of another
//! random scenario, smaller or larger, with another `record_every`, or filled with garbage;
//! and to record into the buffers themselves (the same memory) wherever their capacity
//! suffices.

mod common;

use proptest::prelude::*;
use tvset::sim::{simulate, simulate_with_buffers, RecordBuffers, SimOptions, SimResult};

fn opts(g: &common::Generated, record_every: usize, steps: f64) -> SimOptions {
    SimOptions { t_end: (steps * g.t_end / g.dt).round() * g.dt, dt: g.dt, record_every, ..Default::default() }
}

/// The buffers' base addresses and capacities, in `RecordBuffers` order.
fn layout(b: &RecordBuffers) -> [(usize, usize); 7] {
    [
        (b.t.as_ptr() as usize, b.t.capacity()),
        (b.states.as_ptr() as usize, b.states.capacity()),
        (b.leader.as_ptr() as usize, b.leader.capacity()),
        (b.controls.as_ptr() as usize, b.controls.capacity()),
        (b.modes.as_ptr() as usize, b.modes.capacity()),
        (b.mode_obstacles.as_ptr() as usize, b.mode_obstacles.capacity()),
        (b.formation_error.as_ptr() as usize, b.formation_error.capacity()),
    ]
}

fn lengths(r: &SimResult) -> [usize; 7] {
    [
        r.t.len(),
        r.states.len(),
        r.leader.len(),
        r.controls.len(),
        r.modes.len(),
        r.mode_obstacles.len(),
        r.formation_error.len(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn a_run_into_recycled_buffers_is_the_fresh_run(
        seed_a in 0u64..10_000,
        seed_b in 0u64..10_000,
        every_a in prop::sample::select(vec![0usize, 1, 3, 50]),
        every_b in prop::sample::select(vec![0usize, 1, 3, 50]),
        steps_a in 0.05f64..0.3,
        steps_b in 0.05f64..0.3,
        garbage in any::<bool>(),
    ) {
        let (ga, gb) = (common::random_scenario(seed_a), common::random_scenario(seed_b));
        let oa = opts(&ga, every_a, steps_a);
        let ob = opts(&gb, every_b, steps_b);
        let mut buffers = match simulate(&ga.scenario, &oa) {
            Ok(r) => r.into_buffers(),
            Err(_) => RecordBuffers::default(),
        };
        if garbage {
            buffers.states.extend([f64::NAN, -0.0, 1e300]);
            buffers.modes.extend([7, 255]);
            buffers.mode_obstacles.push(-9);
        }
        let before = layout(&buffers);
        let fresh = simulate(&gb.scenario, &ob);
        let reused = simulate_with_buffers(&gb.scenario, &ob, buffers);
        prop_assert_eq!(format!("{fresh:?}"), format!("{reused:?}"));
        if let Ok(r) = reused {
            let want = lengths(&r);
            let after = layout(&r.into_buffers());
            for (k, ((p0, cap0), (p1, _))) in before.iter().zip(&after).enumerate() {
                // Where the old capacity held the new run's recording, the run wrote into it.
                if want[k] > 0 && *cap0 >= want[k] {
                    prop_assert_eq!(p0, p1, "buffer {} was reallocated", k);
                }
            }
        }
    }
}

/// `RecordBuffers::lengths` are the lengths of the recording of a finished run.
#[test]
fn lengths_are_the_recordings() {
    for (q, every, t_end) in [(2, 1, 80.0), (7, 3, 2.0), (30, 0, 1.0), (1, 1000, 0.5)] {
        let s = tvset::scenario::Scenario::grid(q, 0);
        let o = SimOptions { t_end, dt: 0.01, record_every: every, ..Default::default() };
        let (_, n_records) = o.steps_and_records().unwrap();
        let r = simulate(&s, &o).unwrap();
        assert_eq!(RecordBuffers::lengths(q, n_records as usize), Some(lengths(&r)), "q = {q}, every {every}");
    }
    assert_eq!(RecordBuffers::lengths(usize::MAX / 2, 3), None);
}
