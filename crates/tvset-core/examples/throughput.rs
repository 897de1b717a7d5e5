//! Stepping throughput of a large formation, in a warm loop:
//! `cargo run --release --example throughput [-- Q [M [STEPS [PARALLEL]]]]`.
//!
//! Builds [`Scenario::grid`]`(Q, M)` (defaults 100,000 followers, no obstacles), records
//! nothing, takes 150 steps (1.5 s of the run), then times `STEPS` (default 20) single steps
//! and prints the fastest, as follower-steps per second, and the mean over the `STEPS` (with
//! obstacles the steps differ: a step in which followers detect an obstacle plans their
//! transitions, so the fastest step is one without detections and the mean is the figure).
//! Then times a whole run of `STEPS` steps from the start (`Simulation::step_to_end`, as
//! `simulate` runs it), fastest of three, as follower-steps per second.
//! `PARALLEL` is `0` (default) or `1`; parallel steps run on rayon's pool
//! (`RAYON_NUM_THREADS` threads, default one per core).
//!
//! Compare builds side by side in one session (these machines are noisy): for instance the
//! default build against `RUSTFLAGS="-C target-cpu=native"`.
use std::time::{Duration, Instant};

use tvset_core::scenario::Scenario;
use tvset_core::sim::{SimOptions, Simulation};

fn arg<T: std::str::FromStr>(k: usize, default: T) -> Result<T, Box<dyn std::error::Error>>
where
    T::Err: std::error::Error + 'static,
{
    Ok(std::env::args().nth(k).map(|s| s.parse()).transpose()?.unwrap_or(default))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let q: usize = arg(1, 100_000)?;
    let m: usize = arg(2, 0)?;
    let steps: usize = arg(3, 20)?;
    let parallel = arg::<u8>(4, 0)? != 0;
    let warm = 150;
    let dt = 0.01;
    let opts = SimOptions {
        t_end: (warm + steps) as f64 * dt,
        dt,
        record_every: 0,
        parallel,
        policy: None,
        ..Default::default()
    };
    let mut sim = Simulation::new(&Scenario::grid(q, m).model()?, &opts)?;
    for _ in 0..warm {
        sim.step()?;
    }
    // Parallel stepping happens on rayon's threads only (`Simulation::step_to_end` moves
    // there): time the steps from inside the pool.
    let timed = |sim: &mut Simulation| -> Result<(Duration, Duration), tvset_core::Error> {
        let mut best = Duration::MAX;
        let all = Instant::now();
        for _ in 0..steps {
            let start = Instant::now();
            sim.step()?;
            best = best.min(start.elapsed());
        }
        Ok((best, all.elapsed() / steps.max(1) as u32))
    };
    let (best, mean) = if parallel { rayon::scope(|_| timed(&mut sim))? } else { timed(&mut sim)? };
    let rate = q as f64 / best.as_secs_f64();
    println!(
        "q = {q}, m = {m}, parallel = {parallel}: fastest of {steps} steps {:.3} ms = {:.2} M follower-steps/s; mean {:.3} ms",
        best.as_secs_f64() * 1e3,
        rate / 1e6,
        mean.as_secs_f64() * 1e3
    );
    // A whole run of `STEPS` steps from the start, as `simulate` takes it (`step_to_end`: with
    // no obstacle, blocks of steps pack by pack; this run records nothing), the build excluded.
    let run_opts = SimOptions { t_end: steps as f64 * dt, ..opts };
    let mut best_run = Duration::MAX;
    for _ in 0..3 {
        let mut sim = Simulation::new(&Scenario::grid(q, m).model()?, &run_opts)?;
        let start = Instant::now();
        sim.step_to_end()?;
        best_run = best_run.min(start.elapsed());
    }
    println!(
        "  whole run of {steps} steps (step_to_end, fastest of 3): {:.1} ms = {:.2} M follower-steps/s",
        best_run.as_secs_f64() * 1e3,
        (q * steps) as f64 / best_run.as_secs_f64() / 1e6
    );
    Ok(())
}
