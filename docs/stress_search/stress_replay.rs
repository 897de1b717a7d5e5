//! Replays a scenario file found by `stress_search` and explains its first safety violation:
//! `cargo run --release --example stress_replay -- FILE.json [ROW] [OBSTACLE] [dt=..] [policy=paper]`
//! prints the metrics, the events of the row around the violation and its mode / level trace.
use nalgebra::Vector2;
use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};
use tvset::supervisor::Policy;
use tvset::VehicleId;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let s = Scenario::load(&args[1]).unwrap_or_else(|e| panic!("{e}"));
    let mut opts = SimOptions { t_end: s.simulation.t_end, dt: s.simulation.dt, record_every: 1, ..Default::default() };
    let mut pos: Vec<&String> = Vec::new();
    for a in &args[2..] {
        if let Some(v) = a.strip_prefix("dt=") {
            opts.dt = v.parse().unwrap();
        } else if let Some(v) = a.strip_prefix("t_end=") {
            opts.t_end = v.parse().unwrap();
        } else if let Some(v) = a.strip_prefix("policy=") {
            opts.policy = Some(Policy::parse(v).unwrap());
        } else {
            pos.push(a);
        }
    }
    let r = match simulate(&s, &opts) {
        Ok(r) => r,
        Err(e) => {
            println!("error: {e}");
            return;
        }
    };
    let model = s.model().unwrap();
    let (q, m) = (r.q, r.m);
    let cols = r.metrics.min_level_columns;
    // The worst pair, unless given.
    let (mut row, mut obs, mut worst) = (0usize, 0usize, f64::INFINITY);
    for v in 0..=q {
        for j in 0..cols {
            let l = r.metrics.min_level[v * cols + j];
            if l < worst {
                (row, obs, worst) = (v, j, l);
            }
        }
    }
    if let Some(v) = pos.first() {
        row = v.parse().unwrap();
    }
    if let Some(j) = pos.get(1) {
        obs = j.parse().unwrap();
    }
    println!(
        "q = {q}, m = {m}, dt = {}, worst pair row {row} obstacle {obs}: min l = {:.4e}; switches {:?}; blocked {:?}; final error {:.3e}",
        r.dt,
        r.metrics.min_level[row * cols + obs],
        &r.metrics.switches[..(q + 1).min(12)],
        r.metrics.blocked.iter().enumerate().filter(|(_, b)| **b).map(|(i, _)| i).collect::<Vec<_>>(),
        r.metrics.final_formation_error
    );
    let e = model.obstacles.get(obs).ellipse();
    println!("obstacle {obs}: {:?}", s.obstacles[obs]);
    let n = r.t.len();
    let state = |k: usize| -> [f64; 4] {
        if row == 0 {
            let l = &r.leader[k * 6..k * 6 + 4];
            [l[0], l[1], l[2], l[3]]
        } else {
            let x = &r.states[(k * q + row - 1) * 4..(k * q + row) * 4];
            [x[0], x[1], x[2], x[3]]
        }
    };
    let lv = |k: usize| {
        let x = state(k);
        e.level(&Vector2::new(x[0], x[1]))
    };
    // Dense check on the cubic Hermite position interpolant of each recorded step, and the
    // longest step of this row.
    let (mut dmin, mut dat, mut longest) = (f64::INFINITY, 0.0, (0.0f64, 0.0));
    for k in 1..n {
        let (a, b) = (state(k - 1), state(k));
        let h = r.t[k] - r.t[k - 1];
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        if len > longest.0 {
            longest = (len, r.t[k]);
        }
        for i in 0..=16 {
            let s = i as f64 / 16.0;
            let (h00, h10, h01, h11) = (2.0 * s * s * s - 3.0 * s * s + 1.0, s * s * s - 2.0 * s * s + s, -2.0 * s * s * s + 3.0 * s * s, s * s * s - s * s);
            let p = Vector2::new(
                a[0] * h00 + a[2] * h * h10 + b[0] * h01 + b[2] * h * h11,
                a[1] * h00 + a[3] * h * h10 + b[1] * h01 + b[3] * h * h11,
            );
            let l = e.level(&p);
            if l < dmin {
                (dmin, dat) = (l, r.t[k]);
            }
        }
    }
    println!("dense min l (position Hermite) = {dmin:.4e} at t = {dat:.4}; longest step {:.4} at t = {:.4}", longest.0, longest.1);
    let kmin = (0..n).min_by(|&a, &b| lv(a).total_cmp(&lv(b))).unwrap();
    let tmin = r.t[kmin];
    let who = if row == 0 { VehicleId::Leader } else { VehicleId::Follower(row - 1) };
    println!("recorded minimum l = {:.4e} at t = {tmin:.4} (step {kmin})", lv(kmin));
    println!("{} events; first: {:?}", r.events.len(), r.events.iter().take(8).collect::<Vec<_>>());
    println!("events of {who} (all):");
    for ev in r.events.iter().filter(|ev| ev.vehicle == who) {
        println!("  t = {:9.4} {:?} obstacle {}", ev.t, ev.kind, ev.obstacle);
    }
    println!("leader events:");
    for ev in r.events.iter().filter(|ev| ev.vehicle == VehicleId::Leader).take(30) {
        println!("  t = {:9.4} {:?} obstacle {}", ev.t, ev.kind, ev.obstacle);
    }
    // Trace around the first step below -1e-6 (or the minimum).
    let first_bad = (0..n).find(|&k| lv(k) < -1e-6).unwrap_or(kmin);
    let lo = first_bad.saturating_sub(60);
    let hi = (kmin + 10).min(n - 1).max(first_bad + 10).min(n - 1);
    println!("trace (t, mode, mode obstacle, level of {obs}, x, y, vx, vy, |v|, u):");
    let mut k = lo;
    while k <= hi {
        let x = state(k);
        let u = if row > 0 {
            let c = &r.controls[(k * q + row - 1) * 2..(k * q + row) * 2];
            (c[0]).hypot(c[1])
        } else {
            f64::NAN
        };
        println!(
            "  {:9.4} {} {:3} {:+.4e}  {:10.5} {:10.5} {:8.4} {:8.4} |v|={:7.3} |u|={:8.3}",
            r.t[k],
            r.modes[k * (q + 1) + row],
            r.mode_obstacles[k * (q + 1) + row],
            lv(k),
            x[0],
            x[1],
            x[2],
            x[3],
            x[2].hypot(x[3]),
            u
        );
        k += if k + 6 < first_bad || k > kmin + 3 { 5 } else { 1 };
    }
}
