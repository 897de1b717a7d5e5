//! The simulator steps idle followers (nominal, no obstacle near) several at a time with SIMD
//! vectors: that step is eq 11 ([`FormationController::control`]) and classical RK4 bit for
//! bit. Checked against RK4 written here with the public controller and path, for formations
//! that fill a vector pack partly, exactly and over several packs, behind a sinusoid (non-zero
//! acceleration feed-forward) and a line, sequentially and in parallel. Under
//! `RUSTFLAGS="-C target-cpu=native"` on an AVX-512 machine the same test covers the
//! eight-lane build.

use nalgebra::{Vector2, Vector4};
use tvset::path::Path;
use tvset::scenario::{PathSpec, Scenario};
use tvset::sim::{simulate, SimOptions};

fn deriv(x: &Vector4<f64>, u: &Vector2<f64>) -> Vector4<f64> {
    Vector4::new(x[2], x[3], u.x, u.y)
}

fn check(q: usize, sinusoid: bool, parallel: bool) {
    let mut s = Scenario::grid(q, 0);
    if sinusoid {
        s.leader.path = PathSpec::Sinusoid { origin: [0.0, 0.0], speed: 1.0, amplitude: 2.0, frequency: 0.3 };
    }
    let model = s.model().unwrap();
    let (dt, steps) = (0.01, 150);
    let opts = SimOptions { t_end: steps as f64 * dt, dt, record_every: 1, parallel, ..Default::default() };
    let r = simulate(&s, &opts).unwrap();
    assert_eq!(r.t.len(), steps + 1);
    let ctrl = model.controller;
    let mut xs = model.initial_states.clone();
    for n in 0..=steps {
        for (i, x) in xs.iter().enumerate() {
            let got = &r.states[(n * q + i) * 4..(n * q + i) * 4 + 4];
            for k in 0..4 {
                assert_eq!(
                    got[k].to_bits(),
                    x[k].to_bits(),
                    "q = {q}, sinusoid = {sinusoid}, parallel = {parallel}: follower {i}, step {n}, component {k}: \
                     {} vs {}",
                    got[k],
                    x[k]
                );
            }
        }
        if n == steps {
            break;
        }
        let t = n as f64 * dt;
        let h2 = 0.5 * dt;
        let kin = [t, t + h2, t + h2, t + dt].map(|tk| model.path.sample(tk));
        for (x, off) in xs.iter_mut().zip(&model.offsets) {
            let u = |x: &Vector4<f64>, k: usize| {
                let s = kin[k];
                let p = Vector4::new(s.pos.x + off.x, s.pos.y + off.y, s.vel.x, s.vel.y);
                let pd = Vector4::new(s.vel.x, s.vel.y, s.acc.x, s.acc.y);
                ctrl.control(x, &p, &pd, &s.acc)
            };
            let x1 = *x;
            let k1 = deriv(&x1, &u(&x1, 0));
            let x2 = x1 + h2 * k1;
            let k2 = deriv(&x2, &u(&x2, 1));
            let x3 = x1 + h2 * k2;
            let k3 = deriv(&x3, &u(&x3, 2));
            let x4 = x1 + dt * k3;
            let k4 = deriv(&x4, &u(&x4, 3));
            *x = x1 + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
    }
}

#[test]
fn vector_step_is_scalar_eq_11_and_rk4_bit_for_bit() {
    for q in [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 33] {
        for sinusoid in [false, true] {
            check(q, sinusoid, false);
        }
    }
}

#[test]
fn vector_step_is_bit_identical_in_parallel() {
    check(600, true, true);
}
