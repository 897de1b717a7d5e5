//! The paper's scenario end to end:
//! `cargo run --release -p tvset-core --example paper [-- paper|guarded|nominal [REPEATS [RECORD_EVERY]]]`
//! (`nominal`: the preset with its obstacles removed, the formation alone: the work of
//! `benches/bench_python.py`'s nominal numpy baseline).
//!
//! Prints the event log and the metrics of the `paper` preset over t ∈ [0, 80] at dt = 0.01
//! (recording every `RECORD_EVERY` steps, default 1; 0 records nothing, the metrics and events
//! only), and the fastest of `REPEATS` (default 1) whole `simulate` calls — the same call
//! `tvset.simulate` makes, for a side-by-side comparison with Python.
//!
//! The calls are timed two ways, one loop each: with the previous result freed first (as a Python
//! loop `for _ in ...: tvset.simulate(s)` frees it), and with it still alive while the next run
//! allocates. Only the first compares with Python: once a freed result leaves the top of the heap
//! free, glibc returns it to the kernel (its trim threshold) and the next run page-faults its
//! ~1.4 MB of recording again (about 300 minor faults instead of 130, ~0.8 ms here).
use tvset_core::scenario::Scenario;
use tvset_core::sim::{simulate, SimOptions};
use tvset_core::supervisor::Policy;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mode = std::env::args().nth(1);
    let nominal = mode.as_deref() == Some("nominal");
    let policy = match mode {
        Some(p) if !nominal => Policy::parse(&p)?,
        _ => Policy::Guarded,
    };
    let repeats: usize = std::env::args().nth(2).map(|s| s.parse()).transpose()?.unwrap_or(1).max(1);
    let record_every: usize = std::env::args().nth(3).map(|s| s.parse()).transpose()?.unwrap_or(1);
    let mut scenario = Scenario::paper();
    if nominal {
        scenario.obstacles.clear();
    }
    let opts = SimOptions { t_end: 80.0, dt: 0.01, record_every, policy: Some(policy), ..Default::default() };
    let (mut freed, mut alive) = (std::time::Duration::MAX, std::time::Duration::MAX);
    let mut r = simulate(&scenario, &opts)?;
    // Two loops, not one alternating: each pattern leaves the heap in its own state.
    for _ in 0..repeats {
        drop(r);
        let start = std::time::Instant::now();
        r = simulate(&scenario, &opts)?;
        freed = freed.min(start.elapsed());
    }
    for _ in 0..repeats {
        let start = std::time::Instant::now();
        r = simulate(&scenario, &opts)?;
        alive = alive.min(start.elapsed());
    }
    println!(
        "paper preset, policy = {}, t in [0, 80], dt = 0.01, record_every = {record_every} (fastest of {}: \
         {:.3} ms with the previous result freed first, as a Python loop does; {:.3} ms with it alive)",
        policy.as_str(),
        repeats,
        freed.as_secs_f64() * 1e3,
        alive.as_secs_f64() * 1e3
    );
    println!("\nevents:");
    for e in &r.events {
        println!("  t = {:7.2}  {:<11}  {:<14} obstacle {}", e.t, e.vehicle.to_string(), e.kind.as_str(), e.obstacle);
    }
    println!(
        "\nminimum level l per vehicle (rows) and obstacle (columns), capped at the safety level k = {} \
         (k: never below it):",
        scenario.avoidance.safety_level
    );
    for v in 0..=r.q {
        let name = if v == 0 { "leader".to_string() } else { format!("follower {}", v - 1) };
        let row: Vec<String> = (0..r.m).map(|j| format!("{:>10.4}", r.metrics.min_level[v * r.m + j])).collect();
        println!("  {name:<11} {}", row.join(" "));
    }
    println!("\nswitches: {:?}   blocked: {:?}", r.metrics.switches, r.metrics.blocked);
    println!("peak |u|: {:?}", r.metrics.peak_control);
    println!("integral |u|^2 dt: {:?}", r.metrics.control_energy);
    println!("final formation error: {:.3e}", r.metrics.final_formation_error);
    Ok(())
}
