//! `SimOptions::pair_levels`: the minimum levels kept per vehicle are the row minima of the
//! per-vehicle-and-obstacle table bit for bit, and nothing else about a run changes.

mod common;

use tvset::scenario::Scenario;
use tvset::sim::{simulate, PairLevels, SimOptions, SimResult, PAIR_LEVELS_AUTO_MAX};

fn run(s: &Scenario, opts: SimOptions, pair_levels: PairLevels) -> SimResult {
    simulate(s, &SimOptions { pair_levels, ..opts }).expect("the scenario runs")
}

/// Runs `s` both ways and checks the identity.
fn check(s: &Scenario, opts: SimOptions, what: &str) {
    let all = run(s, opts, PairLevels::All);
    let per = run(s, opts, PairLevels::PerVehicle);
    let (q, m) = (all.q, all.m);
    assert_eq!(all.metrics.min_level_columns, m, "{what}");
    assert_eq!(per.metrics.min_level_columns, m.min(1), "{what}");
    assert_eq!(per.metrics.min_level.len(), (q + 1) * m.min(1), "{what}");
    for v in 0..=q {
        let row_min = all.metrics.min_level[v * m..(v + 1) * m].iter().fold(f64::INFINITY, |a, &l| a.min(l));
        assert_eq!(all.metrics.vehicle_min_level(v).to_bits(), row_min.to_bits(), "{what}: vehicle row {v}");
        assert_eq!(per.metrics.vehicle_min_level(v).to_bits(), row_min.to_bits(), "{what}: vehicle row {v}");
        if m > 0 {
            assert_eq!(per.metrics.min_level[v].to_bits(), row_min.to_bits(), "{what}: vehicle row {v}");
            assert_eq!(all.metrics.pair_min_level(v, m - 1, m), Some(all.metrics.min_level[v * m + m - 1]));
            // (With one obstacle the two are the same.)
            let kept = (m == 1).then(|| per.metrics.min_level[v]);
            assert_eq!(per.metrics.pair_min_level(v, 0, m), kept, "{what}: no per-pair level kept");
        }
    }
    // Everything else is the same run.
    let mut same = per.clone();
    same.metrics.min_level = all.metrics.min_level.clone();
    same.metrics.min_level_columns = m;
    assert!(same == all, "{what}: the runs differ beyond the kept levels");
}

#[test]
fn per_vehicle_levels_are_the_row_minima_on_random_scenarios() {
    for seed in 1..=40 {
        let g = common::random_scenario(seed);
        let opts = SimOptions { t_end: g.t_end, dt: g.dt, record_every: 5, ..Default::default() };
        check(&g.scenario, opts, &format!("seed {seed}"));
    }
}

#[test]
fn per_vehicle_levels_are_the_row_minima_in_parallel_on_a_grid() {
    let opts = SimOptions { t_end: 4.0, dt: 0.01, record_every: 0, parallel: true, ..Default::default() };
    check(&Scenario::grid(600, 40), opts, "grid 600 × 40");
    check(&Scenario::grid(300, 0), opts, "grid 300 × 0");
}

#[test]
fn auto_keeps_the_table_up_to_its_bound() {
    let max = PAIR_LEVELS_AUTO_MAX;
    // (q + 1)·m at the bound and one past it.
    assert!(PairLevels::Auto.per_pair(1023, 1024) && (1023 + 1) * 1024 == max);
    assert!(!PairLevels::Auto.per_pair(1024, 1024));
    assert!(!PairLevels::Auto.per_pair(usize::MAX, 2), "no overflow");
    assert!(PairLevels::All.per_pair(1 << 20, 1 << 20));
    assert!(!PairLevels::PerVehicle.per_pair(1, 1));
    assert_eq!(SimOptions::default().pair_levels, PairLevels::Auto);
    // And a run past it keeps one column.
    let s = Scenario::grid(1100, 1000);
    let r = simulate(&s, &SimOptions { t_end: 0.05, record_every: 0, ..Default::default() }).unwrap();
    assert_eq!((r.metrics.min_level_columns, r.metrics.min_level.len()), (1, 1101));
}

#[test]
fn names_round_trip_and_bad_names_are_named() {
    for p in [PairLevels::Auto, PairLevels::All, PairLevels::PerVehicle] {
        assert_eq!(PairLevels::parse(p.as_str()).unwrap(), p);
        assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{}\"", p.as_str()));
    }
    let e = PairLevels::parse("dense").unwrap_err().to_string();
    assert!(e.contains("pair_levels") && e.contains("dense"), "{e}");
}
