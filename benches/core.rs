//! Criterion benchmarks of the core evaluations: the formation controller (eq 11 for the
//! double integrator), the limit-cycle field with its Jacobian (eqs 16/20), the segment–ellipse
//! test (SPEC §5) and the quintic transition (eq 35).
//!
//! Each benchmark iterates over a small pre-generated array of random inputs (so that no single
//! cheap branch is the only one measured), passes every input through `black_box` and consumes
//! every output with `black_box`. `Throughput::Elements` is the number of evaluations per
//! iteration, so criterion's figures read as evaluations per second; divide the reported time
//! by the element count for the time of one evaluation.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{Vector2, Vector4};
use tvset::control::FormationController;
use tvset::ellipse::Ellipse;
use tvset::kinematics::Kinematics;
use tvset::limit_cycle::LimitCycle;
use tvset::quintic::Quintic;

/// Inputs per benchmark iteration.
const N: usize = 256;

/// A small deterministic generator (SplitMix64), so the inputs are the same on every run.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn vec2(&mut self, r: f64) -> Vector2<f64> {
        Vector2::new(self.uniform(-r, r), self.uniform(-r, r))
    }
    fn vec4(&mut self, r: f64) -> Vector4<f64> {
        Vector4::new(self.uniform(-r, r), self.uniform(-r, r), self.uniform(-r, r), self.uniform(-r, r))
    }
}

fn controller(c: &mut Criterion) {
    let mut rng = Rng(1);
    let ctrl = FormationController::new(0.2, 0.2).unwrap();
    // Consistent references (as the simulator builds them); random states mix μ ≥ 0 and μ < 0,
    // so both branches of the gain are taken.
    let inputs: Vec<_> = (0..N)
        .map(|_| {
            let state = rng.vec4(20.0);
            let target = rng.vec4(20.0);
            let acc = rng.vec2(1.0);
            let rate = Vector4::new(target[2], target[3], acc.x, acc.y);
            (state, target, rate, acc)
        })
        .collect();
    let mut g = c.benchmark_group("controller");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("FormationController::control", |b| {
        b.iter(|| {
            for (state, target, rate, ff) in black_box(&inputs) {
                black_box(ctrl.control(black_box(state), black_box(target), black_box(rate), black_box(ff)));
            }
        })
    });
    g.finish();
}

fn limit_cycle(c: &mut Criterion) {
    let mut rng = Rng(2);
    let cycle = LimitCycle::new(Ellipse::new(Vector2::new(-15.0, 0.0), 2.0, 4.0, -0.8).unwrap(), -0.75).unwrap();
    // Points inside, near and far outside the cycle.
    let points: Vec<_> = (0..N).map(|_| cycle.ellipse().center() + rng.vec2(12.0)).collect();
    let mut g = c.benchmark_group("limit_cycle");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("field_and_jacobian", |b| {
        b.iter(|| {
            for p in black_box(&points) {
                black_box(cycle.field_and_jacobian(black_box(p)));
            }
        })
    });
    g.bench_function("field", |b| {
        b.iter(|| {
            for p in black_box(&points) {
                black_box(cycle.field(black_box(p)));
            }
        })
    });
    g.finish();
}

fn segment(c: &mut Criterion) {
    let mut rng = Rng(3);
    let e = Ellipse::new(Vector2::new(26.0, 1.5), 2.0, 4.0, -0.8).unwrap();
    // Segments around the ellipse: some miss the line, some cross, some stop short.
    let segs: Vec<_> = (0..N).map(|_| (e.center() + rng.vec2(8.0), e.center() + rng.vec2(8.0))).collect();
    let hits = segs.iter().filter(|(a, b)| e.segment_hits_interior(a, b)).count();
    assert!(hits > N / 10 && hits < N * 9 / 10, "inputs should mix hits and misses ({hits}/{N})");
    let mut g = c.benchmark_group("segment");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("segment_hits_interior", |b| {
        b.iter(|| {
            for (p0, p1) in black_box(&segs) {
                black_box(e.segment_hits_interior(black_box(p0), black_box(p1)));
            }
        })
    });
    g.finish();
}

fn quintic(c: &mut Criterion) {
    let mut rng = Rng(4);
    let ends: Vec<_> = (0..N)
        .map(|_| {
            let s = Kinematics::new(rng.vec2(30.0), rng.vec2(3.0), rng.vec2(1.0));
            let e = Kinematics::new(rng.vec2(30.0), rng.vec2(3.0), rng.vec2(1.0));
            let t0 = rng.uniform(0.0, 50.0);
            (t0, t0 + rng.uniform(0.5, 3.0), s, e)
        })
        .collect();
    let curves: Vec<_> = ends.iter().map(|(t0, t1, s, e)| Quintic::new(*t0, *t1, s, e).unwrap()).collect();
    let times: Vec<_> = curves.iter().map(|q| q.t0() + rng.uniform(0.0, 1.0) * q.duration()).collect();
    let mut g = c.benchmark_group("quintic");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("Quintic::new", |b| {
        b.iter(|| {
            for (t0, t1, s, e) in black_box(&ends) {
                black_box(Quintic::new(black_box(*t0), black_box(*t1), black_box(s), black_box(e)).unwrap());
            }
        })
    });
    g.bench_function("Quintic::eval", |b| {
        b.iter(|| {
            for (q, t) in black_box(&curves).iter().zip(black_box(&times)) {
                black_box(q.eval(black_box(*t)));
            }
        })
    });
    g.bench_function("Quintic::new+eval", |b| {
        b.iter(|| {
            for ((t0, t1, s, e), t) in black_box(&ends).iter().zip(black_box(&times)) {
                let q = Quintic::new(black_box(*t0), black_box(*t1), black_box(s), black_box(e)).unwrap();
                black_box(q.eval(black_box(*t)));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, controller, limit_cycle, segment, quintic);
criterion_main!(benches);
