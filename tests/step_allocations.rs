//! `Simulation::step` and `Onboard::control` perform no heap allocation, sequentially and
//! with parallel stepping (SPEC §8: a counting global allocator counts every thread, rayon's
//! workers included), over runs that pass through every mode.
//!
//! A plain `main` (`harness = false` in Cargo.toml): the counter is global, and libtest's own
//! threads allocate concurrently with a test.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use tvset::onboard::{Hold, Onboard, OnboardOptions};
use tvset::scenario::Scenario;
use tvset::sim::{SimOptions, Simulation};
use tvset::supervisor::{ModeKind, Policy};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; the counter is a relaxed atomic.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `drive` on a freshly built simulation beyond the event log's growth,
/// and the modes it went through. The event log starts with room for `8·(q + 1) + 256` events
/// and grows by doubling past that (the paper's literal rules chatter): one allocation per
/// doubling is expected, nothing else.
fn count(s: &Scenario, opts: &SimOptions, drive: impl FnOnce(&mut Simulation)) -> (usize, [bool; 4]) {
    let model = s.model().unwrap();
    let mut sim = Simulation::new(&model, opts).unwrap();
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    drive(&mut sim);
    COUNTING.store(false, Ordering::SeqCst);
    let n = ALLOCATIONS.load(Ordering::SeqCst);
    let r = sim.finish().unwrap();
    let mut cap = 8 * (r.q + 1) + 256;
    let mut growth = 0;
    while cap < r.events.len() {
        cap *= 2;
        growth += 1;
    }
    let n = n.saturating_sub(growth);
    let mut seen = [false; 4];
    for &code in &r.modes {
        seen[code as usize] = true;
    }
    (n, seen)
}

fn main() {
    // Warm-up: the first parallel run of a process starts rayon's threads, whose start-up
    // (thread-locals, registration) allocates once per thread.
    let warm = Scenario::grid(400, 25);
    let opts = SimOptions { t_end: 1.0, dt: 0.01, record_every: 0, parallel: true, policy: None, ..Default::default() };
    Simulation::new(&warm.model().unwrap(), &opts).unwrap().run().unwrap();
    let paper = Scenario::paper();
    let grid = Scenario::grid(400, 25);
    let all = [true; 4];
    for policy in [Policy::Guarded, Policy::Paper] {
        // The paper preset, step by step, through every mode.
        let opts = SimOptions {
            t_end: 80.0,
            dt: 0.01,
            record_every: 1,
            parallel: false,
            policy: Some(policy),
            ..Default::default()
        };
        let (n, seen) = count(&paper, &opts, |sim| {
            while !sim.finished() {
                sim.step().unwrap();
            }
        });
        assert_eq!(n, 0, "paper preset, {policy:?}: {n} allocations in step()");
        if policy == Policy::Guarded {
            assert_eq!(seen, all, "the run passes through every mode");
        }
        // 400 followers, sequential and parallel, recording every other step.
        for parallel in [false, true] {
            let opts = SimOptions {
                t_end: 8.0,
                dt: 0.01,
                record_every: 2,
                parallel,
                policy: Some(policy),
                ..Default::default()
            };
            let (n, seen) = count(&grid, &opts, |sim| sim.step_to_end().unwrap());
            assert_eq!(n, 0, "grid, {policy:?}, parallel = {parallel}: {n} allocations in step_to_end()");
            assert!(seen[ModeKind::OnCycle as usize], "grid, {policy:?}: some follower circles an obstacle");
        }
    }
    // No obstacle: step_to_end takes blocks of steps pack by pack (`tests/block_steps.rs`),
    // sequentially and on the pool, 800 steps (25 blocks), recording nothing, or every step
    // and every third (in sequence, several packs write their slots of rows appended before
    // each block; on the pool, recording every step, no blocks: each step alone).
    let open = Scenario::grid(400, 0);
    for (parallel, record_every) in [(false, 0), (true, 0), (false, 1), (false, 3), (true, 1)] {
        let opts = SimOptions { t_end: 8.0, dt: 0.01, record_every, parallel, policy: None, ..Default::default() };
        let (n, _) = count(&open, &opts, |sim| sim.step_to_end().unwrap());
        assert_eq!(
            n, 0,
            "no obstacle, parallel = {parallel}, record_every = {record_every}: {n} allocations in step_to_end()"
        );
    }
    // Among obstacles with one pack of followers, recording nothing or every step (one pack
    // records inside its blocks): blocks wherever every follower is idle, steps elsewhere (the
    // paper preset, through every mode; 7 followers, whose levels are batched and plans
    // integrated ahead).
    let small = Scenario::grid(7, 3);
    for (policy, record_every) in [Policy::Guarded, Policy::Paper].into_iter().flat_map(|p| [(p, 0), (p, 1)]) {
        let opts = SimOptions { t_end: 80.0, dt: 0.01, record_every, policy: Some(policy), ..Default::default() };
        let (n, _) = count(&paper, &opts, |sim| sim.step_to_end().unwrap());
        let what = format!("{policy:?}, record_every = {record_every}");
        assert_eq!(n, 0, "paper preset, {what}: {n} allocations in step_to_end()'s blocks and steps");
        let opts = SimOptions { t_end: 30.0, ..opts };
        let (n, _) = count(&small, &opts, |sim| sim.step_to_end().unwrap());
        assert_eq!(n, 0, "grid(7, 3), {what}: {n} allocations in step_to_end()'s blocks and steps");
    }
    // Individual step() calls from this (non-pool) thread with parallel stepping: sequential
    // there (rayon's global injector would allocate a block per 63 hand-offs).
    let opts = SimOptions { t_end: 8.0, dt: 0.01, record_every: 0, parallel: true, policy: None, ..Default::default() };
    let (n, _) = count(&grid, &opts, |sim| {
        while !sim.finished() {
            sim.step().unwrap();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 800 parallel step() calls from outside the pool");
    // `Onboard::control` in a zero-order-hold loop on the paper preset and a grid of 400
    // followers, both policies and both holds, through every mode.
    for (s, t_end) in [(&paper, 80.0), (&grid, 8.0)] {
        for policy in [Policy::Guarded, Policy::Paper] {
            for hold in [Hold::Mean, Hold::Sample] {
                let model = s.model().unwrap();
                let dt = 0.01;
                // (A clone taken at once, before the first call: it allocates nothing either.)
                let fresh = Onboard::new(&model, &OnboardOptions { dt, policy: Some(policy), hold }).unwrap();
                let mut ctrl = fresh.clone();
                let mut x = model.initial_states.clone();
                let mut u = vec![nalgebra::Vector2::zeros(); x.len()];
                let mut seen = [false; 4];
                ALLOCATIONS.store(0, Ordering::SeqCst);
                COUNTING.store(true, Ordering::SeqCst);
                for _ in 0..(t_end / dt) as usize {
                    ctrl.control(&x, None, &mut u).unwrap();
                    for (i, (xi, ui)) in x.iter_mut().zip(&u).enumerate() {
                        seen[ctrl.follower_mode(i) as usize] = true;
                        *xi = common::zoh_step(xi, ui, dt);
                    }
                }
                COUNTING.store(false, Ordering::SeqCst);
                let n = ALLOCATIONS.load(Ordering::SeqCst);
                assert_eq!(n, 0, "Onboard::control, {policy:?}, {hold:?}: {n} allocations");
                assert!(seen[ModeKind::OnCycle as usize], "Onboard, {policy:?}, {hold:?}: some follower circles");
            }
        }
    }
    eprintln!("step_allocations: ok");
}
