//! `stepper_does_not_allocate`: `Simulation::step` performs no heap allocation, in any mode and
//! across switches (q = 1000 followers, 100 obstacles), counted by a global allocator that
//! sees every thread (SPEC §8).

// A counting global allocator needs `unsafe impl GlobalAlloc`; it only forwards to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use tvset::scenario::{ControllerSpec, FollowerSpec, LeaderSpec, ObstacleSpec, PathSpec, Scenario, SimulationSpec};
use tvset::sim::{SimOptions, Simulation};
use tvset::supervisor::AvoidanceConfig;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A formation of 1000 followers (a 50 × 20 grid behind a line-path leader) and 100 obstacles
/// in a grid across its way: every mode occurs.
fn big_scenario() -> Scenario {
    let followers = (0..1000)
        .map(|k| {
            let (i, j) = ((k % 50) as f64, (k / 50) as f64);
            let off = [-3.0 * j - 2.0, 3.0 * i - 75.0];
            FollowerSpec { offset: off, initial_state: [off[0] - 0.5, off[1] + 0.3, 1.0, 0.0] }
        })
        .collect();
    let obstacles = (0..100)
        .map(|k| {
            let (i, j) = ((k % 10) as f64, (k / 10) as f64);
            ObstacleSpec::new(
                [20.0 + 9.0 * j, -72.0 + 15.0 * i + 4.0 * (j % 2.0)],
                1.2,
                0.8,
                0.3 * i,
                if k % 2 == 0 { 0.6 } else { -0.6 },
            )
        })
        .collect();
    Scenario {
        name: Some("alloc".into()),
        leader: LeaderSpec { path: PathSpec::Line { start: [0.0, 0.0], velocity: [1.0, 0.0] } },
        followers,
        controller: ControllerSpec { gamma: 0.5, c0: 0.5 },
        obstacles,
        avoidance: AvoidanceConfig { max_revolutions: 0.5, ..Default::default() },
        simulation: SimulationSpec::default(),
    }
}

#[test]
fn stepper_does_not_allocate() {
    let model = big_scenario().model().expect("valid scenario");
    for parallel in [false, true] {
        let opts = SimOptions { t_end: 140.0, dt: 0.02, record_every: 10, parallel, ..Default::default() };
        let mut sim = Simulation::new(&model, &opts).expect("valid start");
        let mut seen = [false; 4];
        // One step first: the first parallel step starts rayon's global thread pool (a one-time
        // cost of the process, not of a step).
        sim.step().expect("no divergence");
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        while !sim.finished() {
            sim.step().expect("no divergence");
            for i in (0..1000).step_by(7) {
                seen[sim.follower_mode(i) as usize] = true;
            }
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(after - before, 0, "step() allocated {} times (parallel = {parallel})", after - before);
        // The run went through every mode, with many switches.
        assert!(seen.iter().all(|&s| s), "modes seen: {seen:?}");
        let r = sim.finish().expect("finishes");
        assert!(r.metrics.switches.iter().sum::<u32>() > 1000, "switches: {}", r.metrics.switches.iter().sum::<u32>());
        assert!(r.metrics.min_level.iter().all(|&l| l >= -1e-6), "a vehicle entered an ellipse");
    }
}
