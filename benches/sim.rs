//! Criterion benchmarks of the simulator: the paper preset end to end (8,000 steps), and one
//! step of formations of 100, 10,000 and 100,000 followers among 0, 10 and 1,000 obstacles,
//! sequential and parallel.
//!
//! SPEC §8: a stepper that advances in place decays toward equilibrium, where eq 11 takes
//! cheaper paths, so every iteration starts from the same prepared state: `iter_batched`
//! clones a prepared [`Simulation`] (untimed) and times only the step (or the run).
//! `Throughput::Elements` is the number of follower-steps, so the figures read as rates.
//!
//! The large scenarios are square grid formations (spacing 4) behind a leader on a line,
//! with obstacles 2 ahead of every `q/m`-th follower in its row (the rows behind meet them as
//! the formation moves); the prepared state is 1.5 s into the run, when the first followers
//! are meeting their obstacles. `cargo bench -p tvset --bench sim -- <filter>` runs a subset.
//!
//! `onboard/*`: [`Onboard::control`], the same supervised controller fed measured states, in a
//! loop closed on exact zero-order-hold double integrators: one call at t = 30 on the paper
//! preset and on a 10,000-follower grid among 1,000 obstacles at t = 1.5, and the preset's
//! whole loop of 8,000 calls (plant included), under both holds.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use nalgebra::{Vector2, Vector4};
use tvset::onboard::{Hold, Onboard, OnboardOptions};
use tvset::scenario::Scenario;
use tvset::sim::{SimOptions, Simulation};

/// A simulation of `s` that records nothing, advanced `steps` steps, with one step to go:
/// `step_to_end` then takes exactly one step, on a rayon thread when parallel.
fn prepared(s: &Scenario, parallel: bool, steps: usize) -> Simulation {
    let opts = SimOptions {
        t_end: (steps + 1) as f64 * 0.01,
        dt: 0.01,
        record_every: 0,
        parallel,
        policy: None,
        ..Default::default()
    };
    let mut sim = Simulation::new(&s.model().expect("valid scenario"), &opts).expect("starts clear");
    for _ in 0..steps {
        sim.step().expect("no divergence");
    }
    sim
}

fn paper_preset(c: &mut Criterion) {
    let scenario = Scenario::paper();
    let model = scenario.model().unwrap();
    let mut g = c.benchmark_group("paper_preset");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    // t in [0, 80] at dt = 0.01: 8,000 steps of 2 followers.
    g.throughput(Throughput::Elements(8_000 * 2));
    for (name, record_every) in [("run_8000_steps_record_all", 1), ("run_8000_steps_record_none", 0)] {
        let opts =
            SimOptions { t_end: 80.0, dt: 0.01, record_every, parallel: false, policy: None, ..Default::default() };
        let sim = Simulation::new(&model, &opts).unwrap();
        g.bench_function(name, |b| {
            b.iter_batched(|| sim.clone(), |s| black_box(s.run().unwrap()), BatchSize::SmallInput)
        });
    }
    // One step in the middle of the encounters (t = 30).
    g.throughput(Throughput::Elements(2));
    let mid = prepared(&scenario, false, 3_000);
    g.bench_function("one_step_at_t30", |b| {
        b.iter_batched_ref(
            || mid.clone(),
            |s| {
                s.step_to_end().unwrap();
                black_box(s.steps_taken())
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn one_step(c: &mut Criterion) {
    // (q, m, parallel)
    let cases: &[(usize, usize, bool)] = &[
        (100, 0, false),
        (100, 10, false),
        (10_000, 0, false),
        (10_000, 10, false),
        (10_000, 1_000, false),
        (10_000, 0, true),
        (100_000, 0, false),
        (100_000, 0, true),
        (100_000, 1_000, false),
    ];
    let mut g = c.benchmark_group("step");
    for &(q, m, parallel) in cases {
        let sim = prepared(&Scenario::grid(q, m), parallel, 150);
        let big = q >= 10_000;
        g.sample_size(if big { 10 } else { 30 });
        g.warm_up_time(Duration::from_millis(if big { 500 } else { 1000 }));
        g.measurement_time(Duration::from_secs(if q >= 100_000 { 4 } else { 2 }));
        g.throughput(Throughput::Elements(q as u64));
        let name = format!("q{q}_m{m}_{}", if parallel { "parallel" } else { "sequential" });
        let batch = if big { BatchSize::PerIteration } else { BatchSize::SmallInput };
        g.bench_function(name, |b| {
            b.iter_batched_ref(
                || sim.clone(),
                |s| {
                    s.step_to_end().unwrap();
                    black_box(s.steps_taken())
                },
                batch,
            )
        });
    }
    g.finish();
}

/// One period of the exact zero-order-hold double integrator for every follower.
fn hold_period(x: &mut [Vector4<f64>], u: &[Vector2<f64>], dt: f64) {
    for (xi, ui) in x.iter_mut().zip(u) {
        let (p, v) = (Vector2::new(xi[0], xi[1]), Vector2::new(xi[2], xi[3]));
        let (p, v) = (p + v * dt + 0.5 * ui * dt * dt, v + ui * dt);
        *xi = Vector4::new(p.x, p.y, v.x, v.y);
    }
}

/// An onboard controller of `s` after `ticks` calls in a zero-order-hold loop, with the
/// vehicles' states at the next call.
fn onboard_at(s: &Scenario, hold: Hold, ticks: usize) -> (Onboard, Vec<Vector4<f64>>) {
    let model = s.model().expect("valid scenario");
    let mut ctrl = Onboard::new(&model, &OnboardOptions { dt: 0.01, policy: None, hold }).expect("valid options");
    let mut x = model.initial_states.clone();
    let mut u = vec![Vector2::zeros(); x.len()];
    for _ in 0..ticks {
        ctrl.control(&x, None, &mut u).expect("no divergence");
        hold_period(&mut x, &u, 0.01);
    }
    (ctrl, x)
}

fn onboard(c: &mut Criterion) {
    let mut g = c.benchmark_group("onboard");
    let paper = Scenario::paper();
    let grid = Scenario::grid(10_000, 1_000);
    for hold in [Hold::Mean, Hold::Sample] {
        for (name, s, ticks) in [("paper_call_at_t30", &paper, 3_000), ("q10000_m1000_call_at_t1.5", &grid, 150)] {
            let (ctrl, x) = onboard_at(s, hold, ticks);
            let q = x.len();
            g.sample_size(if q > 100 { 10 } else { 30 });
            g.throughput(Throughput::Elements(q as u64));
            let mut u = vec![Vector2::zeros(); q];
            g.bench_function(format!("{name}_{}", hold.as_str()), |b| {
                b.iter_batched_ref(
                    || ctrl.clone(),
                    |c| {
                        c.control(&x, None, &mut u).unwrap();
                        black_box(u[0])
                    },
                    BatchSize::SmallInput,
                )
            });
        }
        let (fresh, x0) = onboard_at(&paper, hold, 0);
        g.sample_size(20).measurement_time(Duration::from_secs(4));
        g.throughput(Throughput::Elements(8_000 * 2));
        g.bench_function(format!("paper_loop_8000_calls_{}", hold.as_str()), |b| {
            b.iter_batched(
                || (fresh.clone(), x0.clone()),
                |(mut c, mut x)| {
                    let mut u = vec![Vector2::zeros(); x.len()];
                    for _ in 0..8_000 {
                        c.control(&x, None, &mut u).unwrap();
                        hold_period(&mut x, &u, 0.01);
                    }
                    black_box(x)
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, paper_preset, one_step, onboard);
criterion_main!(benches);
