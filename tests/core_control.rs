//! Property tests of the universal formula (eq 11) and the double-integrator formation
//! controller (eqs 23–33, SPEC §2 and §8).
//!
//! Every property states its tolerance next to the assertion, scaled by the magnitudes of the
//! quantities that enter the computation.

use nalgebra::{Vector2, Vector4};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::control::{
    universal_gain, ControlAffineAgent, DoubleIntegratorAgent, FormationController, UniversalController,
};
use tvset::path::{Path, Sinusoid};

/// Machine epsilon, for tolerances.
const EPS: f64 = f64::EPSILON;

/// Absolute floor for gains that are themselves subnormal (below ~2e-308 a result keeps fewer
/// than 53 bits, so relative tolerances cannot apply): such a gain is 0 to within 1e-300.
const TINY: f64 = 1e-300;

/// Failures are persisted in `proptest-regressions/<file>.txt` at the package root.
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/core_control.txt"))),
        ..ProptestConfig::default()
    }
}

fn v4(a: [f64; 4]) -> Vector4<f64> {
    Vector4::new(a[0], a[1], a[2], a[3])
}

/// `V = ex² + ey² + evx² + evy² + ex·evx + ey·evy` (eq 31), written out independently.
fn lyap(e: &Vector4<f64>) -> f64 {
    e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3] + e[0] * e[2] + e[1] * e[3]
}

/// `V′ = (P + Pᵀ) e`, written out independently.
fn lyap_grad(e: &Vector4<f64>) -> Vector4<f64> {
    Vector4::new(2.0 * e[0] + e[2], 2.0 * e[1] + e[3], e[0] + 2.0 * e[2], e[1] + 2.0 * e[3])
}

/// A consistent reference: target `p`, rate `ṗ` with `ṗ_pos = p_vel`, feed-forward `u_e = ṗ_acc`.
fn consistent(p: Vector4<f64>, acc: Vector2<f64>) -> (Vector4<f64>, Vector4<f64>, Vector2<f64>) {
    (p, Vector4::new(p[2], p[3], acc.x, acc.y), acc)
}

fn arr4(r: f64) -> impl Strategy<Value = [f64; 4]> {
    [-r..r, -r..r, -r..r, -r..r]
}

fn gains() -> impl Strategy<Value = (f64, f64)> {
    // γ ∈ (0, 1] (1 itself included explicitly), c0 > 0 over three decades.
    (prop_oneof![3 => 1e-3..1.0f64, 1 => Just(1.0)], 1e-2..10.0f64)
}

proptest! {
    #![proptest_config(config(2000))]

    /// SPEC §2: along the closed loop, with a consistent reference, `V̇ = −γV − c0|σ|² − √λ`.
    /// `V̇` is computed independently as `V′(η̇ − ṗ)` with `η̇ = [vx, vy, u]` (both by this file's
    /// own formula and by `closed_loop_vdot`); the right-hand side from SPEC's reduced `σ`, `μ`.
    #[test]
    fn vdot_identity(
        x in arr4(10.0), p in arr4(10.0), acc in [-10.0..10.0f64, -10.0..10.0],
        k in -4i32..=4, (gamma, c0) in gains(),
    ) {
        let sc = 10f64.powi(k);
        let state = v4(x) * sc;
        let (target, rate, ue) = consistent(v4(p) * sc, Vector2::new(acc[0], acc[1]) * sc);
        let ctrl = FormationController::new(gamma, c0).unwrap();
        let u = ctrl.control(&state, &target, &rate, &ue);
        prop_assert!(u.iter().all(|c| c.is_finite()));

        let e = state - target;
        let g = lyap_grad(&e);
        let eta_dot = Vector4::new(state[2], state[3], u.x, u.y);
        let d = eta_dot - rate;
        let vdot_mine = g.dot(&d);
        let vdot_lib = ctrl.closed_loop_vdot(&state, &target, &rate, &u);

        let v = lyap(&e);
        let sigma = Vector2::new(e[0] + 2.0 * e[2], e[1] + 2.0 * e[3]);
        let s = sigma.norm_squared();
        prop_assume!(s > 0.0);
        let mu = (2.0 * e[0] + e[2]) * e[2] + (2.0 * e[1] + e[3]) * e[3] + gamma * v;
        let sqrt_lam = (mu * mu + s * s).sqrt();
        let expected = -gamma * v - c0 * s - sqrt_lam;

        // Tolerance: 1e-12 relative to the sum of the magnitudes of every product that enters
        // V′(η̇ − ṗ) and the right-hand side (rounding is ~10 ulp of that sum).
        let scale = (0..4).map(|i| g[i].abs() * (eta_dot[i].abs() + rate[i].abs())).sum::<f64>()
            + gamma * v + c0 * s + sqrt_lam + mu.abs();
        let tol = 1e-12 * scale;
        prop_assert!((vdot_mine - expected).abs() <= tol, "mine {vdot_mine} vs {expected} (tol {tol})");
        prop_assert!((vdot_lib - expected).abs() <= tol, "lib {vdot_lib} vs {expected} (tol {tol})");
        // V̇ ≤ −γV up to the same rounding.
        prop_assert!(vdot_mine <= -gamma * v + tol);

        // The library's intermediate terms agree with SPEC's reduced formulas (same tolerance,
        // scaled by the terms of μ).
        let t = ctrl.terms(&state, &target, &rate, &ue);
        prop_assert!((t.sigma - sigma).norm() <= 1e-14 * (e.norm()), "sigma {} vs {}", t.sigma, sigma);
        let mu_scale = (g[0] * e[2]).abs() + (g[1] * e[3]).abs() + gamma * v
            + sigma.norm() * (ue.norm() + Vector2::new(rate[2], rate[3]).norm())
            + Vector2::new(g[0], g[1]).norm() * (Vector2::new(state[2], state[3]).norm() + Vector2::new(rate[0], rate[1]).norm());
        prop_assert!((t.mu - mu).abs() <= 1e-13 * mu_scale, "mu {} vs {mu}", t.mu);
        prop_assert!((t.guaranteed_vdot(gamma, c0) - expected).abs() <= tol);
    }

    /// The fast `FormationController` equals the generic `UniversalController` applied to
    /// `DoubleIntegratorAgent`, for arbitrary (also inconsistent) references.
    #[test]
    fn fast_path_equals_generic(
        x in arr4(10.0), p in arr4(10.0), pd in arr4(10.0), ue in [-10.0..10.0f64, -10.0..10.0],
        k in -3i32..=3, (gamma, c0) in gains(), consistent_ref in any::<bool>(),
    ) {
        let sc = 10f64.powi(k);
        let state = v4(x) * sc;
        let (target, rate, ff) = if consistent_ref {
            consistent(v4(p) * sc, Vector2::new(ue[0], ue[1]) * sc)
        } else {
            (v4(p) * sc, v4(pd) * sc, Vector2::new(ue[0], ue[1]) * sc)
        };
        let fast = FormationController::new(gamma, c0).unwrap();
        let generic = UniversalController::new(gamma, c0).unwrap();
        let agent = DoubleIntegratorAgent { target, target_rate: rate, feedforward: ff };

        let tf = fast.terms(&state, &target, &rate, &ff);
        let tg = generic.terms(&agent, 0.0, &state);
        let mut ug = Vector2::zeros();
        generic.control(&agent, 0.0, &state, &mut ug);
        prop_assert_eq!(ug, tg.u);
        let uf = fast.control(&state, &target, &rate, &ff);
        prop_assert_eq!(uf, tf.u);

        // σ and V are the same expressions in both: 2 ulp of their magnitudes.
        let e = state - target;
        prop_assert!((tf.sigma - tg.sigma).norm() <= 4.0 * EPS * (e.norm() * 3.0));
        prop_assert!((tf.v - tg.v).abs() <= 8.0 * EPS * lyap(&e.abs()));

        // μ is grouped differently: 1e-13 of the sum of the magnitudes of its terms.
        let mut dv = Vector4::zeros();
        agent.lyapunov_gradient(0.0, &state, &mut dv);
        let drift = Vector4::new(state[2], state[3], 0.0, 0.0);
        let dmu = 1e-13 * ((0..4).map(|i| dv[i].abs() * (drift[i].abs() + rate[i].abs())).sum::<f64>()
            + tg.sigma.abs().dot(&ff.abs()) + gamma * tg.v);
        prop_assert!((tf.mu - tg.mu).abs() <= dmu, "mu {} vs {}", tf.mu, tg.mu);

        // u: the gain (μ + √λ)/s moves by at most 2·Δμ/s when μ moves by Δμ, so
        // |Δu| ≤ |σ|·(2Δμ/s + 1e-13·(c0 + gain)) + 1e-13·|u_e|.
        let s = tg.sigma.norm_squared();
        prop_assume!(s > 0.0);
        let gain = universal_gain(tg.mu, s);
        let tol = tg.sigma.norm() * (2.0 * dmu / s + 1e-13 * (c0 + gain)) + 1e-13 * ff.norm();
        prop_assert!((uf - ug).norm() <= tol, "fast {uf} vs generic {ug} (tol {tol})");
    }

    /// The gain `(μ + √λ)/s` against an independent reference over `s = |σ|²` from 1e-300 to
    /// 1e300 and `μ` of both signs (SPEC §8); gains below the normal range get the floor `TINY`. For `μ < 0` and `r = s/|μ| < 1e-2` the reference is
    /// the series `r/2 − r³/8 + r⁵/16 − 5r⁷/128 + 7r⁹/256` (truncation < 1e-19 relative), where
    /// the naive formula cancels to nothing; elsewhere it is the naive formula on operands scaled
    /// by an exact power of two. Tolerance: 1e-13 relative, except 5e-11 where the naive
    /// reference itself loses up to `4ε/r²` (μ < 0, r ≥ 1e-2).
    #[test]
    fn gain_matches_reference(
        mu_mant in 1.0..10.0f64, mu_exp in -300i32..=299, neg in any::<bool>(),
        s_mant in 1.0..10.0f64, s_exp in -300i32..=299, zero_mu in prop::bool::weighted(0.05),
    ) {
        let mu = if zero_mu { 0.0 } else { (if neg { -1.0 } else { 1.0 }) * mu_mant * 10f64.powi(mu_exp) };
        let s = s_mant * 10f64.powi(s_exp);
        // For μ > 0 the gain is ≈ 2μ/s; keep it representable.
        prop_assume!(mu <= 0.0 || (mu_exp - s_exp) < 300);
        let g = universal_gain(mu, s);
        prop_assert!(g.is_finite() && g >= 0.0, "gain({mu}, {s}) = {g}");

        let m = mu.abs().max(s);
        let scale = 2f64.powi(-m.log2().floor() as i32);
        let (mn, sn) = (mu * scale, s * scale);
        let (reference, tol) = if mu < 0.0 && s / mu.abs() < 1e-2 {
            let r = s / mu.abs();
            let r2 = r * r;
            (r * (0.5 + r2 * (-1.0 / 8.0 + r2 * (1.0 / 16.0 + r2 * (-5.0 / 128.0 + r2 * 7.0 / 256.0)))), 1e-13)
        } else if mu < 0.0 {
            ((mn + (mn * mn + sn * sn).sqrt()) / sn, 5e-11)
        } else {
            ((mn + (mn * mn + sn * sn).sqrt()) / sn, 1e-13)
        };
        prop_assert!((g - reference).abs() <= tol * reference + TINY, "gain({mu}, {s}) = {g}, reference {reference}");
    }

    /// Continuity of the gain between neighbouring `|σ|` (s → s·(1 + 1e-6)) and across μ = 0:
    /// `|d ln g / d ln s| ≤ 1`, so the relative change is at most 1e-6 plus rounding (tolerance
    /// 1.1e-6); at `μ = ±1e-12·s` the gain is 1 to 1e-11.
    #[test]
    fn gain_continuous(mu_mant in -10.0..10.0f64, mu_exp in -300i32..=299, s_mant in 1.0..10.0f64, s_exp in -300i32..=299) {
        let mu = mu_mant * 10f64.powi(mu_exp);
        let s = s_mant * 10f64.powi(s_exp);
        prop_assume!(mu <= 0.0 || (mu_exp - s_exp) < 300);
        let g0 = universal_gain(mu, s);
        let g1 = universal_gain(mu, s * (1.0 + 1e-6));
        prop_assert!(g0.is_finite() && g1.is_finite());
        prop_assert!((g1 - g0).abs() <= 1.1e-6 * g0.max(g1) + TINY, "{g0} -> {g1} at mu = {mu}, s = {s}");
        let (gm, gp) = (universal_gain(-1e-12 * s, s), universal_gain(1e-12 * s, s));
        prop_assert!((gm - 1.0).abs() < 1e-11 && (gp - 1.0).abs() < 1e-11, "{gm} {gp} at s = {s}");
    }

    /// The controller is finite and continuous as the state approaches the manifold σ = 0,
    /// with |σ| from about 1e-150 to 1e150: `e = 10^j·(e0 + δ·n)` with `e0` on σ = 0
    /// (`ev = −ep/2`) and `δ ∈ [1e-12, 1e-5]`. There `μ < 0` (γ < 1), the naive formula cancels,
    /// and the gain is `s/(√λ − μ) ∈ [0, 1]`; it must equal the series `r/2 − r³/8` in
    /// `r = s/|μ|` to 1e-12 relative (`r` is tiny here), so `u − u_e = −(c0 + gain)σ` → 0.
    #[test]
    fn controller_near_sigma_zero(
        ep in [1.0..10.0f64, -10.0..10.0], n in [-1.0..1.0f64, -1.0..1.0], delta_exp in -12.0..-5.0f64,
        j in -138i32..=138, gamma in 1e-3..0.99f64, c0 in 1e-2..10.0f64,
        p in arr4(10.0), acc in [-10.0..10.0f64, -10.0..10.0],
    ) {
        prop_assume!(n[0].abs() + n[1].abs() > 1e-3);
        let sc = 10f64.powi(j);
        let delta = 10f64.powf(delta_exp);
        let e_unit = Vector4::new(ep[0], ep[1], -0.5 * ep[0] + delta * n[0], -0.5 * ep[1] + delta * n[1]);
        let e = e_unit * sc;
        // The reference lives at the same scale as e (so state − target keeps σ's digits); the
        // rate and feed-forward are consistent.
        let (target, rate, ue) = consistent(v4(p) * sc, Vector2::new(acc[0], acc[1]) * sc);
        let state = target + e;
        let ctrl = FormationController::new(gamma, c0).unwrap();
        let t = ctrl.terms(&state, &target, &rate, &ue);
        let u = t.u;
        prop_assert!(u.iter().all(|c| c.is_finite()) && t.mu.is_finite() && t.sqrt_lambda.is_finite());
        let s = t.sigma.norm_squared();
        prop_assume!(s > 0.0);
        prop_assert!(t.mu < 0.0, "mu = {}", t.mu);
        let gain = universal_gain(t.mu, s);
        let r = s / t.mu.abs();
        let series = r * (0.5 - r * r / 8.0);
        prop_assert!((gain - series).abs() <= 1e-12 * series, "gain {gain} vs series {series}");
        // |u − u_e| = (c0 + gain)|σ| ≤ (c0 + 1)|σ|: 1e-12 relative plus rounding of u_e.
        let du = (u - ue).norm();
        prop_assert!(du <= (c0 + gain) * t.sigma.norm() * (1.0 + 1e-12) + 4.0 * EPS * ue.norm());
        prop_assert!(du >= (c0 + gain) * t.sigma.norm() * (1.0 - 1e-12) - 4.0 * EPS * ue.norm());
    }

    /// Homogeneity: for a zero reference `u(2^j e) = 2^j u(e)` in exact arithmetic, for `j` from
    /// −495 to 495 (|σ| from ~1e-150 to ~1e150). Scaling by a power of two is exact, so only a
    /// change of code path (plain `sqrt` against `hypot` in `√λ`) may move the result: tolerance
    /// 1e-13 relative.
    #[test]
    fn controller_scale_invariant(x in arr4(10.0), j in -495i32..=495, (gamma, c0) in gains()) {
        prop_assume!(x.iter().all(|c| c.abs() > 1e-3));
        let ctrl = FormationController::new(gamma, c0).unwrap();
        let z4 = Vector4::zeros();
        let z2 = Vector2::zeros();
        let e = v4(x);
        let sc = 2f64.powi(j);
        let u1 = ctrl.control(&e, &z4, &z4, &z2);
        let us = ctrl.control(&(e * sc), &z4, &z4, &z2);
        prop_assert!(us.iter().all(|c| c.is_finite()));
        prop_assert!((us / sc - u1).norm() <= 1e-13 * u1.norm(), "{} vs {}", us / sc, u1);
    }
}

proptest! {
    #![proptest_config(config(3000))]

    /// Exact homogeneity up to the top of float64: with every input (state, target, its rate,
    /// the feed-forward; any reference, consistent or not) scaled by `2^j`, `j` from 0 to
    /// 1,010, eq 11 gives `2^j u` bit for bit wherever that is finite (and an infinite
    /// component exactly where `2^j u` overflows). Below |e| ≈ 1e75 this is plain
    /// floating-point scaling; above, `control` evaluates eq 11 rescaled (from |e| ≈ 1e154
    /// `V` and `|σ|²` overflow and the plain formula gives NaN). With the result at the
    /// moderate scale checked against the reference formula elsewhere, this pins the control
    /// at every magnitude.
    #[test]
    fn controller_exactly_homogeneous_to_the_top_of_float64(
        x in arr4(10.0), p in arr4(10.0), pd in arr4(10.0), ue in [-10.0..10.0f64, -10.0..10.0],
        j in prop_oneof![0i32..=1010, 480i32..=560], (gamma, c0) in gains(),
    ) {
        let ctrl = FormationController::new(gamma, c0).unwrap();
        let (x, p, pd, ue) = (v4(x), v4(p), v4(pd), Vector2::new(ue[0], ue[1]));
        let u = ctrl.control(&x, &p, &pd, &ue);
        // Away from `σ = 0` and its tiny-σ branch (thresholds that do not scale with `j`).
        let sigma = lyap_grad(&(x - p)).fixed_rows::<2>(2).into_owned();
        prop_assume!(sigma.norm() > 1e-3);
        let sc = 2f64.powi(j);
        let us = ctrl.control(&(x * sc), &(p * sc), &(pd * sc), &(ue * sc));
        for k in 0..2 {
            let want = u[k] * sc;
            prop_assert!(
                us[k].to_bits() == want.to_bits(),
                "j = {j}: component {k} is {:e}, 2^j u = {want:e} (u = {u:?})", us[k]
            );
        }
    }
}

/// A value `m·10^x` with a random sign, `m` in [1, 10), `x` in `lo..=hi` (or exactly 0).
fn spread(lo: i32, hi: i32) -> impl Strategy<Value = f64> {
    prop_oneof![
        9 => (1.0..10.0f64, lo..=hi, any::<bool>()).prop_map(|(m, x, neg)| if neg { -m } else { m } * 10f64.powi(x)),
        1 => Just(0.0),
    ]
}

/// Eq 11 for a double integrator written out independently, with `hypot` for `√λ`: `None`
/// where an intermediate is not finite or `|σ|²` is below 1e-290 (tiny-σ territory). Also
/// returns the scale of the result's rounding: `|u_e|` plus `(c0 + gain)|σ|` with the gain
/// of `Σ|μ's terms|` (a cancellation in `μ` is amplified by at most that).
fn reference_control(
    gamma: f64,
    c0: f64,
    x: &Vector4<f64>,
    p: &Vector4<f64>,
    pd: &Vector4<f64>,
    ue: &Vector2<f64>,
) -> Option<(Vector2<f64>, f64)> {
    let e = x - p;
    let dv = lyap_grad(&e);
    let sigma = Vector2::new(dv[2], dv[3]);
    let terms = [
        dv[0] * (x[2] - pd[0]),
        dv[1] * (x[3] - pd[1]),
        dv[2] * (ue.x - pd[2]),
        dv[3] * (ue.y - pd[3]),
        gamma * lyap(&e),
    ];
    let mu: f64 = terms.iter().sum();
    let mu_abs: f64 = terms.iter().map(|t| t.abs()).sum();
    let s = sigma.norm_squared();
    if !(mu_abs.is_finite() && s.is_finite() && s >= 1e-290) {
        return None;
    }
    let gain_of = |m: f64| {
        let root = m.hypot(s);
        if m >= 0.0 {
            (m + root) / s
        } else {
            s / (root - m)
        }
    };
    let (gain, gain_abs) = (gain_of(mu), gain_of(mu_abs));
    let u = ue - (c0 + gain) * sigma;
    // (Largest components, not norms: a norm's squares would overflow near 1e154.)
    let scale = ue.amax() + (c0 + gain_abs) * sigma.amax();
    (u.iter().all(|c| c.is_finite()) && scale.is_finite()).then_some((u, scale))
}

proptest! {
    #![proptest_config(config(4000))]

    /// Every input of its own magnitude, from 1e-150 to 1e150 (a small error against a huge
    /// `ṗ` or `u_e`, a huge error against moderate rates, …): wherever the independent
    /// formula's intermediates are finite, `control` agrees with it to 1e-12 of the result's
    /// scale. This covers the main path and both branches of the extreme-magnitude evaluation
    /// (a tiny `σ` against the inputs once lost `|σ|²` to underflow there and returned `u_e`).
    #[test]
    fn controller_matches_an_independent_formula_across_magnitudes(
        x in [spread(-150, 150), spread(-150, 150), spread(-150, 150), spread(-150, 150)],
        p in [spread(-150, 150), spread(-150, 150), spread(-150, 150), spread(-150, 150)],
        pd in [spread(-150, 150), spread(-150, 150), spread(-150, 150), spread(-150, 150)],
        ue in [spread(-150, 150), spread(-150, 150)],
        (gamma, c0) in gains(),
    ) {
        check_against_reference(gamma, c0, x, p, pd, ue)?;
    }

    /// The same with a moderate state and target (errors from 1e-10 to 1e10) against rates
    /// and feed-forwards up to 1e300: `σ` far below the largest input, the regime where the
    /// rescaled evaluation must not lose `|σ|²` to underflow.
    #[test]
    fn controller_matches_an_independent_formula_against_huge_rates(
        x in [spread(-10, 10), spread(-10, 10), spread(-10, 10), spread(-10, 10)],
        p in [spread(-10, 10), spread(-10, 10), spread(-10, 10), spread(-10, 10)],
        pd in [spread(-10, 300), spread(-10, 300), spread(-10, 300), spread(-10, 300)],
        ue in [spread(-10, 300), spread(-10, 300)],
        (gamma, c0) in gains(),
    ) {
        check_against_reference(gamma, c0, x, p, pd, ue)?;
    }
}

/// `control` against [`reference_control`] (skipped where the reference is not finite).
fn check_against_reference(
    gamma: f64,
    c0: f64,
    x: [f64; 4],
    p: [f64; 4],
    pd: [f64; 4],
    ue: [f64; 2],
) -> Result<(), TestCaseError> {
    let ctrl = FormationController::new(gamma, c0).unwrap();
    let (x, p, pd, ue) = (v4(x), v4(p), v4(pd), Vector2::new(ue[0], ue[1]));
    let Some((want, scale)) = reference_control(gamma, c0, &x, &p, &pd, &ue) else { return Ok(()) };
    let u = ctrl.control(&x, &p, &pd, &ue);
    prop_assert!(
        (u - want).amax() <= 1e-12 * scale + TINY,
        "control {u:?} vs reference {want:?} (scale {scale:e}) for x {x:?}, p {p:?}, pd {pd:?}, ue {ue:?}"
    );
    Ok(())
}

#[test]
fn a_small_error_against_a_huge_rate_keeps_its_control() {
    // σ = (1, 0), μ = ±1e300 (from ṗ_vel = ∓1e300): the inputs' scale (1e300) is far above σ's.
    let ctrl = FormationController::new(0.2, 0.2).unwrap();
    let (x, p, ue) = (Vector4::new(1.0, 0.0, 0.0, 0.0), Vector4::zeros(), Vector2::zeros());
    // μ > 0: gain = (μ + √(μ² + 1)) ≈ 2e300, u = −(c0 + gain)σ.
    let u = ctrl.control(&x, &p, &Vector4::new(0.0, 0.0, -1e300, 0.0), &ue);
    assert!((u.x + 2e300).abs() <= 1e-15 * 2e300 && u.y == 0.0, "{u}");
    // μ < 0: gain = 1/(√(μ² + 1) − μ) ≈ 5e-301, u = −(c0 + gain)σ = (−c0, 0).
    let u = ctrl.control(&x, &p, &Vector4::new(0.0, 0.0, 1e300, 0.0), &ue);
    assert_eq!((u.x, u.y), (-0.2, 0.0));
    // σ = (1e-14, 0) against ṗ_vel = −1e300: μ = 1e286, |σ|² = 1e-28 and μ/|σ|² = 1e314 would
    // overflow, but gain·σ = (μ + √λ)/|σ| ≈ 2e300 does not.
    let u = ctrl.control(&Vector4::new(1e-14, 0.0, 0.0, 0.0), &p, &Vector4::new(0.0, 0.0, -1e300, 0.0), &ue);
    assert!((u.x + 2e300).abs() <= 1e-14 * 2e300 && u.y == 0.0, "{u}");
    // At the top of float64 (k = 1022, scaled down by 2^-3): m = 1e307 exactly, u bit for bit.
    let u = ctrl.control(&x, &p, &Vector4::new(0.0, 0.0, -8e307, 0.0), &ue);
    assert_eq!((u.x, u.y), (-1.6e308, 0.0));
    let u = ctrl.control(&x, &p, &Vector4::new(0.0, 0.0, 8e307, 0.0), &ue);
    assert_eq!((u.x, u.y), (-0.2, 0.0));
    // σ = (1e-163, 0): |σ|² underflows to 0, yet gain·σ ≈ 2μ/|σ| = 4e100 (μ = 2e-63 from an
    // inconsistent ṗ_pos = −1e100); it used to return u_e = 0. The generic formula too.
    let tiny = Vector4::new(1e-163, 0.0, 0.0, 0.0);
    let rate = Vector4::new(-1e100, 0.0, 0.0, 0.0);
    let u = ctrl.control(&tiny, &p, &rate, &ue);
    assert!((u.x + 4e100).abs() <= 1e-14 * 4e100 && u.y == 0.0, "{u}");
    let agent = DoubleIntegratorAgent { target: p, target_rate: rate, feedforward: ue };
    let mut ug = Vector2::zeros();
    UniversalController::new(0.2, 0.2).unwrap().control(&agent, 0.0, &tiny, &mut ug);
    assert!((ug.x + 4e100).abs() <= 1e-14 * 4e100 && ug.y == 0.0, "{ug}");
    // σ = 0 exactly: eq 11 gives u = u_e whatever the rates.
    let e0 = Vector4::new(2.0, 0.0, -1.0, 0.0);
    let u = ctrl.control(&e0, &p, &Vector4::new(1e300, 0.0, -1e300, 0.0), &Vector2::new(3.0, 4.0));
    assert_eq!((u.x, u.y), (3.0, 4.0));
}

#[test]
fn controller_at_extreme_magnitudes_matches_the_rescaled_formula_and_keeps_nan() {
    // A state near the top of float64 with a moderate target: e ≈ 1.6e308, σ and V overflow;
    // the control is finite where (c0 + gain)·σ is, and +-inf where it is not.
    let ctrl = FormationController::new(0.2, 0.2).unwrap();
    let z4 = Vector4::zeros();
    let z2 = Vector2::zeros();
    let tiny = ctrl.control(&Vector4::new(1e-3, 0.0, 0.0, 0.0), &z4, &z4, &z2);
    let big = ctrl.control(&Vector4::new(1e305, 0.0, 0.0, 0.0), &z4, &z4, &z2);
    // 1e305 = 1e308 · 1e-3 is not a power of two apart: compare to 1e-12 relative.
    let rel = (big / 1e308 - tiny).norm() / tiny.norm();
    assert!(big.iter().all(|c| c.is_finite()) && rel < 1e-12, "{big} vs {tiny}, rel {rel:e}");
    let over = ctrl.control(&Vector4::new(1.7e308, 0.0, 0.0, 0.0), &z4, &z4, &z2);
    assert!(over.x == f64::NEG_INFINITY && over.y == 0.0, "{over}");
    // Non-finite inputs still give a non-finite control (and do not loop).
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let u = ctrl.control(&Vector4::new(bad, 0.0, 0.0, 0.0), &z4, &z4, &z2);
        assert!(u.iter().any(|c| !c.is_finite()), "{bad}: {u}");
        // (σ ≠ 0 here, so this reaches the extreme-magnitude branch's finiteness check.)
        let u = ctrl.control(&Vector4::new(1.0, 0.0, 0.0, 0.0), &z4, &z4, &Vector2::new(0.0, bad));
        assert!(u.iter().any(|c| !c.is_finite()), "{bad}: {u}");
    }
}

/// One RK4 step of the closed loop `η̇ = [v, u(t, η)]` tracking `reference(t)`.
fn closed_loop_rhs(
    ctrl: &FormationController,
    path: &Sinusoid,
    offset: Vector2<f64>,
    t: f64,
    x: &Vector4<f64>,
) -> Vector4<f64> {
    let (target, rate, ue) = reference(path, offset, t);
    let u = ctrl.control(x, &target, &rate, &ue);
    Vector4::new(x[2], x[3], u.x, u.y)
}

/// Target `p = [x_L + l, ẋ_L]`, rate `ṗ = [ẋ_L, ẍ_L]`, `u_e = ẍ_L` (eq 28).
fn reference(path: &Sinusoid, offset: Vector2<f64>, t: f64) -> (Vector4<f64>, Vector4<f64>, Vector2<f64>) {
    let k = path.sample(t);
    let p = Vector4::new(k.pos.x + offset.x, k.pos.y + offset.y, k.vel.x, k.vel.y);
    let pd = Vector4::new(k.vel.x, k.vel.y, k.acc.x, k.acc.y);
    (p, pd, k.acc)
}

proptest! {
    #![proptest_config(config(200))]

    /// `V(t) ≤ V(t0)·e^{−γ(t−t0)}` along RK4-integrated closed-loop trajectories tracking random
    /// sinusoidal leaders with random offsets (SPEC §2). Each outer step of 0.01 s is split into
    /// RK4 sub-steps of at most 0.2/κ, κ = 2(c0 + gain) + 1 (the stiffest rate of the σ
    /// dynamics), so the integration error is far below the stated tolerance: relative 1e-6 of
    /// the bound plus 1e-13·V(t0) absolute.
    #[test]
    fn lyapunov_decay_along_rk4(
        x0 in arr4(15.0), origin in [-10.0..10.0f64, -10.0..10.0], speed in -2.0..2.0f64,
        amp in 0.0..4.0f64, freq in 0.0..1.5f64, offset in [-10.0..10.0f64, -10.0..10.0],
        (gamma, c0) in gains(),
    ) {
        let path = Sinusoid::new(Vector2::new(origin[0], origin[1]), speed, amp, freq).unwrap();
        let offset = Vector2::new(offset[0], offset[1]);
        let ctrl = FormationController::new(gamma, c0).unwrap();
        let mut x = v4(x0);
        let (p0, _, _) = reference(&path, offset, 0.0);
        let v0 = lyap(&(x - p0));
        let dt = 0.01;
        let mut t = 0.0;
        for step in 1..=800 {
            let (p, pd, ue) = reference(&path, offset, t);
            let terms = ctrl.terms(&x, &p, &pd, &ue);
            let s = terms.sigma.norm_squared();
            let gain = if s > 0.0 { universal_gain(terms.mu, s) } else { 0.0 };
            let kappa = 2.0 * (c0 + gain) + 1.0;
            let n = ((dt * kappa / 0.2).ceil() as usize).clamp(1, 100_000);
            let h = dt / n as f64;
            for _ in 0..n {
                let k1 = closed_loop_rhs(&ctrl, &path, offset, t, &x);
                let k2 = closed_loop_rhs(&ctrl, &path, offset, t + 0.5 * h, &(x + 0.5 * h * k1));
                let k3 = closed_loop_rhs(&ctrl, &path, offset, t + 0.5 * h, &(x + 0.5 * h * k2));
                let k4 = closed_loop_rhs(&ctrl, &path, offset, t + h, &(x + h * k3));
                x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                t += h;
            }
            t = step as f64 * dt;
            let (p, _, _) = reference(&path, offset, t);
            let v = lyap(&(x - p));
            let bound = v0 * (-gamma * t).exp();
            prop_assert!(v <= bound * (1.0 + 1e-6) + 1e-13 * v0, "t = {t}: V = {v} > bound {bound}");
        }
    }
}
