//! Every instruction set of the simulator's vector loop (`tvset::lanes`: the portable path,
//! AVX2, AVX-512F) gives the same results bit for bit: whole `SimResult`s (the paper preset,
//! grid formations with and without obstacles, random scenarios) hashed in child processes,
//! one per instruction set this processor runs, selected by `TVSET_SIMD`.
use std::hash::{Hash, Hasher};
use std::process::Command;

use tvset::lanes::{isa, Isa};
use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};

mod common;

/// One line per run: a hash of its JSON (every `f64` written exactly).
fn digests() -> Vec<String> {
    let mut runs: Vec<(String, Scenario, SimOptions)> = vec![(
        "paper".into(),
        Scenario::paper(),
        SimOptions { t_end: 80.0, dt: 0.01, record_every: 1, ..Default::default() },
    )];
    for (q, m, t_end) in [(37, 0, 10.0), (300, 30, 3.0), (2000, 0, 0.5)] {
        runs.push((
            format!("grid {q} {m}"),
            Scenario::grid(q, m),
            SimOptions { t_end, record_every: 5, ..Default::default() },
        ));
    }
    for seed in 1..=12 {
        let g = common::random_scenario(seed);
        runs.push((
            format!("seed {seed}"),
            g.scenario,
            SimOptions { t_end: g.t_end, dt: g.dt, record_every: 2, ..Default::default() },
        ));
    }
    runs.into_iter()
        .map(|(name, s, o)| {
            let r = simulate(&s, &o).expect("the run succeeds");
            let mut h = std::collections::hash_map::DefaultHasher::new();
            serde_json::to_string(&r).expect("serializes").hash(&mut h);
            format!("{name}: {:016x}", h.finish())
        })
        .collect()
}

#[test]
#[ignore = "the child of `every_instruction_set_gives_the_same_results`"]
fn simd_child() {
    println!("ISA {}", isa().as_str());
    for d in digests() {
        println!("DIGEST {d}");
    }
}

#[test]
fn every_instruction_set_gives_the_same_results() {
    let exe = std::env::current_exe().expect("the test binary");
    let sets: Vec<Isa> =
        [Isa::Baseline, Isa::Avx2, Isa::Avx512].into_iter().filter(|&i| i <= Isa::detected()).collect();
    let mut results = Vec::new();
    for set in &sets {
        let out = Command::new(&exe)
            .args(["--exact", "simd_child", "--ignored", "--nocapture", "--test-threads=1"])
            .env("TVSET_SIMD", set.as_str())
            .output()
            .expect("the child runs");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(out.status.success(), "{}: {text}\n{}", set.as_str(), String::from_utf8_lossy(&out.stderr));
        // The child ran the instruction set it was asked for (not silently a narrower one).
        assert!(text.contains(&format!("ISA {}\n", set.as_str())), "{}: {text}", set.as_str());
        let lines: Vec<String> = text.lines().filter_map(|l| l.strip_prefix("DIGEST ")).map(str::to_owned).collect();
        assert_eq!(lines.len(), 16, "{text}");
        results.push(lines);
    }
    println!("instruction sets compared: {:?}", sets.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    for (set, r) in sets.iter().zip(&results).skip(1) {
        assert_eq!(r, &results[0], "{} differs from {}", set.as_str(), sets[0].as_str());
    }
    // And the same as this process computes with its own choice.
    assert_eq!(digests(), results[0]);
}
