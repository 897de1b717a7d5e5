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
use tvset::sim::{simulate, SimOptions, Simulation};

fn deriv(x: &Vector4<f64>, u: &Vector2<f64>) -> Vector4<f64> {
    Vector4::new(x[2], x[3], u.x, u.y)
}

fn scenario(q: usize, sinusoid: bool) -> Scenario {
    let mut s = Scenario::grid(q, 0);
    if sinusoid {
        s.leader.path = PathSpec::Sinusoid { origin: [0.0, 0.0], speed: 1.0, amplitude: 2.0, frequency: 0.3 };
    }
    s
}

/// Compares the states of a run (`states(n, i)`: follower `i` after `n` steps) with RK4
/// written here.
fn check_states(s: &Scenario, steps: usize, what: &str, mut states: impl FnMut(usize, usize) -> [f64; 4]) {
    let model = s.model().unwrap();
    let dt = 0.01;
    let ctrl = model.controller;
    let mut xs = model.initial_states.clone();
    for n in 0..=steps {
        for (i, x) in xs.iter().enumerate() {
            let got = states(n, i);
            for k in 0..4 {
                assert_eq!(
                    got[k].to_bits(),
                    x[k].to_bits(),
                    "{what}: follower {i}, step {n}, component {k}: {} vs {}",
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

fn check(q: usize, sinusoid: bool, parallel: bool) {
    check_scenario(&scenario(q, sinusoid), &format!("q = {q}, sinusoid = {sinusoid}, parallel = {parallel}"), parallel);
}

/// [`check`] for any scenario without obstacles.
fn check_scenario(s: &Scenario, what: &str, parallel: bool) {
    let q = s.followers.len();
    let steps = 150;
    let opts = SimOptions { t_end: steps as f64 * 0.01, dt: 0.01, record_every: 1, parallel, ..Default::default() };
    let r = simulate(s, &opts).unwrap();
    assert_eq!(r.t.len(), steps + 1);
    check_states(s, steps, what, |n, i| std::array::from_fn(|k| r.states[(n * q + i) * 4 + k]));
    // Recording nothing takes another path through the step (no per-follower bookkeeping):
    // the same states, read after every step, and the same metrics.
    let quiet = SimOptions { record_every: 0, ..opts };
    let mut sim = Simulation::new(&s.model().unwrap(), &quiet).unwrap();
    let mut at = vec![[0.0; 4]; (steps + 1) * q];
    for n in 0..=steps {
        for (i, slot) in at[n * q..(n + 1) * q].iter_mut().enumerate() {
            *slot = sim.state(i).into();
        }
        sim.step().unwrap();
    }
    check_states(s, steps, &format!("{what}, recording nothing"), |n, i| at[n * q + i]);
    let r0 = sim.finish().unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&r0.metrics.peak_control), bits(&r.metrics.peak_control), "{what}: peak |u|");
    assert_eq!(bits(&r0.metrics.control_energy), bits(&r.metrics.control_energy), "{what}: energy");
    assert_eq!(r0.metrics.final_formation_error.to_bits(), r.metrics.final_formation_error.to_bits(), "{what}");
}

#[test]
fn vector_step_is_scalar_eq_11_and_rk4_bit_for_bit() {
    for q in [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 24, 25, 33, 49] {
        for sinusoid in [false, true] {
            check(q, sinusoid, false);
        }
    }
}

#[test]
fn vector_step_is_bit_identical_in_parallel() {
    check(600, true, true);
}

/// A follower that starts exactly on its nominal target (`σ = 0`: its lane of the vector step
/// is not exact and is stepped one at a time) among idle ones, in full and partial packs:
/// the pack's other lanes take the vector step's results (on AVX-512 written into the pack in
/// place), that lane starts from its own state.
#[test]
fn lane_on_target_among_vector_lanes() {
    for (q, i) in [(24, 5), (33, 20), (49, 30)] {
        let mut s = scenario(q, true);
        let k = s.model().unwrap().path.sample(0.0);
        let off = s.followers[i].offset;
        s.followers[i].initial_state = [k.pos.x + off[0], k.pos.y + off[1], k.vel.x, k.vel.y];
        check_scenario(&s, &format!("q = {q}, follower {i} on target"), false);
    }
}
