//! A digest of many whole `SimResult`s, to check that a change to the simulator leaves every
//! result the same bit for bit: `cargo run --release --example digest [-- SEEDS]`.
//!
//! Each line is one run: a hash of its JSON (`serde_json` with `float_roundtrip` writes every
//! `f64` exactly) and its name. Runs: the paper preset under both policies, grid formations
//! sequential and parallel with and without obstacles, and `SEEDS` (default 60) random
//! scenarios of the integration tests. The last line hashes all of them. Compare the output of
//! two builds with `diff`.
use std::hash::{Hash, Hasher};

use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};
use tvset::supervisor::Policy;

#[path = "../tests/common/mod.rs"]
mod common;

fn digest(name: &str, scenario: &Scenario, opts: &SimOptions, all: &mut impl Hasher) {
    let line = match simulate(scenario, opts) {
        Ok(r) => serde_json::to_string(&r).expect("a result serializes"),
        Err(e) => format!("error: {e}"),
    };
    // `DefaultHasher::new()` has fixed keys: the same bytes hash the same in every run.
    let mut h = std::collections::hash_map::DefaultHasher::new();
    line.hash(&mut h);
    line.hash(all);
    println!("{:016x}  {name}", h.finish());
}

fn main() {
    let seeds: u64 = std::env::args().nth(1).map(|s| s.parse().expect("SEEDS is a count")).unwrap_or(60);
    let mut all = std::collections::hash_map::DefaultHasher::new();
    for policy in [Policy::Paper, Policy::Guarded] {
        let opts = SimOptions { t_end: 80.0, dt: 0.01, record_every: 1, policy: Some(policy), ..Default::default() };
        digest(&format!("paper preset, {}", policy.as_str()), &Scenario::paper(), &opts, &mut all);
    }
    for (q, m, t_end, every) in [(10, 0, 20.0, 1), (100, 10, 10.0, 7), (1000, 100, 3.0, 0), (3000, 300, 1.0, 0)] {
        for parallel in [false, true] {
            let opts = SimOptions { t_end, dt: 0.01, record_every: every, parallel, ..Default::default() };
            digest(&format!("grid q={q} m={m} parallel={parallel}"), &Scenario::grid(q, m), &opts, &mut all);
        }
    }
    for seed in 1..=seeds {
        let g = common::random_scenario(seed);
        let opts = SimOptions { t_end: g.t_end, dt: g.dt, record_every: 3, ..Default::default() };
        digest(&format!("random seed {seed}"), &g.scenario, &opts, &mut all);
    }
    println!("{:016x}  all", all.finish());
}
