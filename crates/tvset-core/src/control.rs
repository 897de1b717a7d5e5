//! The universal formula of eq 11 and the double-integrator formation controller (eqs 23–33).
//!
//! For an agent `η̇ = f(t,η) + G(t,η) u` with a Lyapunov function `V(t, η)` and the
//! comparison function `w(V) = −γ V` (eq 33), Theorem 2.2 gives
//!
//! ```text
//! ρ = V′ f,   σ = Gᵀ V′ᵀ,   μ = ρ − w(V) + ∂V/∂t + σᵀ u_e,   λ = μ² + (σᵀσ)²,
//! u = u_e − (c0 + (μ + √λ)/(σᵀσ)) σ   if σ ≠ 0,   u = u_e   if σ = 0.        (eq 11)
//! ```
//!
//! Along closed-loop solutions, wherever `σ ≠ 0`, `V̇ = −γ V − c0 |σ|² − √λ ≤ −γ V`.
//!
//! **Numerics.** For `μ < 0` the sum `μ + √λ` cancels catastrophically; [`universal_gain`]
//! evaluates `(μ + √λ)/|σ|²` as `|σ|²/(√λ − μ)` there, which is also exactly 0 at `σ = 0`.
//! `√λ` is `hypot(μ, |σ|²)` outside the range where `μ² + |σ|⁴` cannot overflow or underflow.

use nalgebra::{SMatrix, SVector, Vector2, Vector4};

/// The vector type of [`FormationController::control_lanes`], the portable vector path
/// ([`crate::lanes::Isa::Baseline`]): four `f64` lanes, two SSE2 registers on a baseline
/// x86-64 (two independent dependency chains through each stage's square root and division:
/// faster than one `f64x2` chain, although it spills more).
pub(crate) type Lanes = wide::f64x4;
/// The number of lanes of [`Lanes`].
pub(crate) const LANES: usize = 4;

/// A vector of `f64` lanes for [`FormationController::control_lanes`]: [`Lanes`], and
/// `wide::f64x2` (one SSE2 register) for the simulator's packs of at most two followers, where
/// the second register of a [`Lanes`] would hold only padding; on AVX-512 hardware also
/// `crate::zmm`'s vectors.
pub(crate) trait LaneVector:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
{
    /// Lane masks: all-ones lanes of `Self` for the `wide` vectors, a bit per lane (an
    /// AVX-512 mask register) for `crate::zmm`'s.
    type Mask: Copy + std::ops::BitAnd<Output = Self::Mask>;
    /// The number of lanes.
    const N: usize;
    fn splat(v: f64) -> Self;
    /// Lanes `0..N` of `a`.
    fn load(a: &[f64]) -> Self;
    /// Into `a[0..N]`.
    fn store(self, a: &mut [f64]);
    /// Into the lanes of `a[0..N]` where `mask` is set, the others unchanged.
    fn store_where(self, mask: Self::Mask, a: &mut [f64]);
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// The lanes where `self >= v`.
    fn ge(self, v: f64) -> Self::Mask;
    /// The lanes where `self < v`.
    fn lt(self, v: f64) -> Self::Mask;
    /// The lanes where `self <= v`.
    fn le(self, v: f64) -> Self::Mask;
    /// `if_true` where `mask` is set, `if_false` elsewhere.
    fn select(mask: Self::Mask, if_true: Self, if_false: Self) -> Self;
    /// Bit `l` set where lane `l` of `mask` is.
    fn bitmask(mask: Self::Mask) -> u32;
    /// `maxpd`: `f64::max` where both lanes are finite and not −0.
    fn fast_max(self, other: Self) -> Self;
}

macro_rules! lane_vector {
    ($t:ty, $n:expr) => {
        impl LaneVector for $t {
            type Mask = $t;
            const N: usize = $n;
            #[inline(always)]
            fn splat(v: f64) -> Self {
                <$t>::splat(v)
            }
            #[inline(always)]
            fn load(a: &[f64]) -> Self {
                let mut v = [0.0; $n];
                v.copy_from_slice(&a[..$n]);
                <$t>::new(v)
            }
            #[inline(always)]
            fn store(self, a: &mut [f64]) {
                a[..$n].copy_from_slice(&self.to_array());
            }
            #[inline(always)]
            fn store_where(self, mask: Self, a: &mut [f64]) {
                <$t>::select(mask, self, Self::load(a)).store(a);
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn ge(self, v: f64) -> Self {
                self.simd_ge(<$t>::splat(v))
            }
            #[inline(always)]
            fn lt(self, v: f64) -> Self {
                self.simd_lt(<$t>::splat(v))
            }
            #[inline(always)]
            fn le(self, v: f64) -> Self {
                self.simd_le(<$t>::splat(v))
            }
            #[inline(always)]
            fn select(mask: Self, if_true: Self, if_false: Self) -> Self {
                <$t>::select(mask, if_true, if_false)
            }
            #[inline(always)]
            fn bitmask(mask: Self) -> u32 {
                mask.to_bitmask()
            }
            #[inline(always)]
            fn fast_max(self, other: Self) -> Self {
                <$t>::fast_max(self, other)
            }
        }
    };
}
lane_vector!(wide::f64x4, 4);
lane_vector!(wide::f64x2, 2);

use crate::error::{finite, positive, Error, Result};

/// The gain `(μ + √λ)/|σ|²`, `λ = μ² + |σ|⁴`, of eq 11, with `s = |σ|² ≥ 0`.
///
/// Finite and continuous in `(μ, s)` on `s > 0`; for `μ ≤ 0` it extends continuously to
/// `s = 0` with value 0. At `s = 0` (where eq 11 uses `u = u_e` and the gain multiplies a zero
/// `σ`) it returns 0.
#[inline]
pub fn universal_gain(mu: f64, s: f64) -> f64 {
    let root = sqrt_lambda(mu, s);
    if mu >= 0.0 {
        if s == 0.0 {
            0.0
        } else {
            (mu + root) / s
        }
    } else {
        s / (root - mu)
    }
}

/// `2^k` for `-1022 <= k <= 1023` (a normal number, exactly).
#[inline]
fn pow2(k: i32) -> f64 {
    debug_assert!((-1022..=1023).contains(&k));
    f64::from_bits(((k + 1023) as u64) << 52)
}

/// `√λ = √(μ² + s²)`: plain `sqrt` where the squares are safe, `hypot` outside.
#[inline]
pub fn sqrt_lambda(mu: f64, s: f64) -> f64 {
    const LO: f64 = 1e-150;
    const HI: f64 = 1e150;
    let am = mu.abs();
    if s < HI && am < HI && (s > LO || am > LO) {
        (mu * mu + s * s).sqrt()
    } else {
        hypot_cold(mu, s)
    }
}

/// `hypot`, out of the hot path (only extreme magnitudes take it).
#[cold]
#[inline(never)]
fn hypot_cold(mu: f64, s: f64) -> f64 {
    mu.hypot(s)
}

/// The intermediate quantities of eq 11 at one state, for analysis and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlTerms<const M: usize> {
    /// `V(t, η)`.
    pub v: f64,
    /// `σ = Gᵀ V′ᵀ`.
    pub sigma: SVector<f64, M>,
    /// `μ = ρ + γ V + ∂V/∂t + σᵀ u_e`.
    pub mu: f64,
    /// `√λ = √(μ² + |σ|⁴)`.
    pub sqrt_lambda: f64,
    /// The control `u` of eq 11.
    pub u: SVector<f64, M>,
}

impl<const M: usize> ControlTerms<M> {
    /// The closed-loop derivative `V̇ = −γ V − c0 |σ|² − √λ` that eq 11 guarantees where `σ ≠ 0`.
    pub fn guaranteed_vdot(&self, gamma: f64, c0: f64) -> f64 {
        if self.sigma.norm_squared() == 0.0 {
            return self.mu - gamma * self.v;
        }
        -gamma * self.v - c0 * self.sigma.norm_squared() - self.sqrt_lambda
    }
}

/// A control-affine agent `η̇ = f(t, η) + G(t, η) u` with its Lyapunov function `V(t, η)` and the
/// feed-forward `u_e(t)` of eq 7, everything written into caller-provided outputs.
pub trait ControlAffineAgent<const N: usize, const M: usize> {
    /// The drift `f(t, η)` (eq 6).
    fn drift(&self, t: f64, x: &SVector<f64, N>, out: &mut SVector<f64, N>);
    /// The input matrix `G(t, η)` (eq 6).
    fn input_matrix(&self, t: f64, x: &SVector<f64, N>, out: &mut SMatrix<f64, N, M>);
    /// `V(t, η) ≥ 0`, zero exactly on the target set.
    fn lyapunov(&self, t: f64, x: &SVector<f64, N>) -> f64;
    /// The gradient `V′ᵀ = ∂V/∂η`.
    fn lyapunov_gradient(&self, t: f64, x: &SVector<f64, N>, out: &mut SVector<f64, N>);
    /// The partial time derivative `∂V/∂t`.
    fn lyapunov_time_derivative(&self, t: f64, x: &SVector<f64, N>) -> f64;
    /// The feed-forward `u_e(t)` of eq 7 (the input that keeps the agent on its target set).
    fn feedforward(&self, t: f64, out: &mut SVector<f64, M>);
}

/// The universal formula of eq 11 for any [`ControlAffineAgent`], with `w(V) = −γ V`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniversalController {
    gamma: f64,
    c0: f64,
}

impl UniversalController {
    /// `gamma > 0` is the decay rate of the comparison system `ż = −γ z` (eqs 10, 33) and
    /// `c0 > 0` the extra gain of eq 11.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] or [`Error::NonFinite`] for `gamma` or `c0` not finite and > 0.
    pub fn new(gamma: f64, c0: f64) -> Result<Self> {
        positive("gamma", gamma)?;
        positive("c0", c0)?;
        Ok(UniversalController { gamma, c0 })
    }
    /// The decay rate `γ`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }
    /// The gain `c0`.
    pub fn c0(&self) -> f64 {
        self.c0
    }

    /// Evaluates eq 11 at `(t, x)`, writing `u` into `out`; no heap allocation.
    #[inline]
    pub fn control<A, const N: usize, const M: usize>(
        &self,
        agent: &A,
        t: f64,
        x: &SVector<f64, N>,
        out: &mut SVector<f64, M>,
    ) where
        A: ControlAffineAgent<N, M> + ?Sized,
    {
        *out = self.terms(agent, t, x).u;
    }

    /// Evaluates eq 11 and returns every intermediate quantity.
    pub fn terms<A, const N: usize, const M: usize>(&self, agent: &A, t: f64, x: &SVector<f64, N>) -> ControlTerms<M>
    where
        A: ControlAffineAgent<N, M> + ?Sized,
    {
        let mut f = SVector::<f64, N>::zeros();
        let mut g = SMatrix::<f64, N, M>::zeros();
        let mut dv = SVector::<f64, N>::zeros();
        let mut ue = SVector::<f64, M>::zeros();
        agent.drift(t, x, &mut f);
        agent.input_matrix(t, x, &mut g);
        agent.lyapunov_gradient(t, x, &mut dv);
        agent.feedforward(t, &mut ue);
        let v = agent.lyapunov(t, x);
        let rho = dv.dot(&f);
        let sigma = g.transpose() * dv;
        let mu = rho + self.gamma * v + agent.lyapunov_time_derivative(t, x) + sigma.dot(&ue);
        let s = sigma.norm_squared();
        let u = if sigma.iter().all(|c| *c == 0.0) {
            ue
        } else if mu > 0.0 && s < 1e-200 {
            // Tiny `σ` (its square may even underflow to 0): `(μ + √λ)/|σ|²` would overflow, so
            // the gain is applied as `((μ + √λ)/|σ|)·(σ/|σ|)`, `|σ|` scaled by its largest
            // component so that it does not underflow.
            let a = sigma.amax();
            let n = a * (sigma / a).norm();
            ue - self.c0 * sigma - ((mu + sqrt_lambda(mu, s)) / n) * (sigma / n)
        } else {
            ue - (self.c0 + universal_gain(mu, s)) * sigma
        };
        ControlTerms { v, sigma, mu, sqrt_lambda: sqrt_lambda(mu, s), u }
    }
}

/// The quadratic form of eq 31: `V = eᵀ P e = ex² + ey² + evx² + evy² + ex·evx + ey·evy`
/// for the error `e = η − p` (eq 30).
///
/// `P` is not symmetric; the form is bounded by the eigenvalues 0.5 and 1.5 of its symmetric
/// part (not by "λ_min(P) = λ_max(P) = 1" as the paper says), so eq 12 still holds with
/// `α = 1/2`, `β = 2`.
///
/// Evaluated as `V = ½ eᵀ∇V` (Euler's identity for a quadratic form) from the gradient
/// [`formation_lyapunov_gradient`], which eq 11's control needs anyway: four products and
/// three sums instead of six and five, the same value to within a few ulps of
/// `ex² + evx² + |ex·evx| + ey² + evy² + |ey·evy|` (every term's magnitude is at most that)
/// while `2V` is below `f64::MAX` (beyond, about `|e| > 1e154`, it is `+∞`; the simulator's
/// states stay below 1e100).
#[inline]
pub fn formation_lyapunov(e: &Vector4<f64>) -> f64 {
    0.5 * quadratic_parts([e[0], e[1], e[2], e[3]], 2.0).0
}

/// `(2V, g, σ)` for the error `e` of eq 30, in one order of operations shared by the scalar
/// and the vector controls (so that they agree bit for bit): the gradient
/// `∇V = [g, σ] = [2ex + evx, 2ey + evy, ex + 2evx, ey + 2evy]` (each component correctly
/// rounded: `2·e` is exact) and `2V = eᵀ∇V = (ex·gx + ey·gy) + (evx·σx + evy·σy)`.
#[inline(always)]
fn quadratic_parts<T>(e: [T; 4], two: T) -> (T, [T; 2], [T; 2])
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<Output = T>,
{
    let g = [two * e[0] + e[2], two * e[1] + e[3]];
    let sigma = [e[0] + two * e[2], e[1] + two * e[3]];
    let v2 = (e[0] * g[0] + e[1] * g[1]) + (e[2] * sigma[0] + e[3] * sigma[1]);
    (v2, g, sigma)
}

/// The gradient `(P + Pᵀ) e = [2ex + evx, 2ey + evy, ex + 2evx, ey + 2evy]` of eq 30.
#[inline]
pub fn formation_lyapunov_gradient(e: &Vector4<f64>) -> Vector4<f64> {
    Vector4::new(2.0 * e[0] + e[2], 2.0 * e[1] + e[3], e[0] + 2.0 * e[2], e[1] + 2.0 * e[3])
}

/// The distributed formation controller for planar double integrators (eqs 23–33): eq 11 with
/// `f = A η`, `G = B` (eq 26), `V = (η − p)ᵀ P (η − p)` (eqs 30–31), `w(V) = −γ V` (eq 33) and
/// `∂V/∂t = −V′ ṗ`.
///
/// The target `p` (eq 28, or eq 37 while avoiding an obstacle), its rate `ṗ` and the
/// feed-forward `u_e` are supplied separately. For a consistent reference (position part of
/// `ṗ` equal to the velocity part of `p`, `u_e` equal to the acceleration part of `ṗ`) this is
/// exactly `σ = [ex + 2evx, ey + 2evy]`, `μ = (2ex + evx) evx + (2ey + evy) evy + γ V`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationController {
    gamma: f64,
    /// `γ/2`, the factor of `2V` in `μ` in the scalar and the vector controls alike (exact for
    /// every normal `γ`).
    half_gamma: f64,
    c0: f64,
}

impl FormationController {
    /// `gamma ∈ (0, 1]` (eq 32 holds only there) and `c0 > 0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] / [`Error::NonFinite`] naming `gamma` or `c0`.
    pub fn new(gamma: f64, c0: f64) -> Result<Self> {
        finite("gamma", gamma)?;
        if !(gamma > 0.0 && gamma <= 1.0) {
            return Err(Error::invalid("gamma", gamma, "a decay rate in (0, 1] (eq 32 holds only there)"));
        }
        positive("c0", c0)?;
        Ok(FormationController { gamma, half_gamma: 0.5 * gamma, c0 })
    }
    /// The decay rate `γ`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }
    /// The gain `c0`.
    pub fn c0(&self) -> f64 {
        self.c0
    }

    /// The control `u` of eq 11 for the state `η = [x, y, ẋ, ẏ]` tracking the target `p` with
    /// rate `ṗ` and feed-forward `u_e`. No heap allocation; a few nanoseconds.
    ///
    /// Accurate for every finite input: where `|σ|²` or `|μ|` reach 1e150 (`|e|` beyond about
    /// 1e75, or a huge `ṗ` or `u_e`, where the plain formula's `V`, `|σ|²` or `μ` would go on to
    /// overflow) it is evaluated rescaled by a power of two, so that
    /// `control(2^j · inputs) = 2^j · control(inputs)` bit for bit for `j >= 0` (away from
    /// `σ ≈ 0`, whose thresholds do not scale); a component is infinite only where `u` itself
    /// exceeds `f64::MAX`.
    ///
    /// Always inlined (the simulator's RK4 stages are a chain of four of these, and a call per
    /// stage showed in profiles); the rare tiny-`σ` and extreme-magnitude branches stay out of
    /// line.
    #[inline(always)]
    pub fn control(
        &self,
        state: &Vector4<f64>,
        target: &Vector4<f64>,
        target_rate: &Vector4<f64>,
        feedforward: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (sigma, mu) = self.sigma_mu(state, target, target_rate, feedforward);
        let s = sigma.norm_squared();
        // `σ = 0` itself, not `|σ|² = 0`: below |σ| ≈ 1.6e-162 the square underflows to 0 while
        // the gain times `σ` need not be small (the tiny-`σ` branch below).
        if sigma.x == 0.0 && sigma.y == 0.0 {
            return *feedforward;
        }
        if !(s < 1e150 && mu.abs() < 1e150) {
            // Extreme magnitudes (`|e|` beyond about 1e75; `σ`, `|σ|²` or `μ` may have
            // overflowed), or an input that is not finite.
            return self.control_huge(state, target, target_rate, feedforward);
        }
        if mu > 0.0 && s < 1e-200 {
            return self.control_tiny_sigma(&sigma, mu, s, feedforward);
        }
        feedforward - (self.c0 + universal_gain(mu, s)) * sigma
    }

    /// [`FormationController::control`] where `|σ|²` or `|μ|` reach 1e150: finite inputs of
    /// extreme magnitude (`|e|` beyond about 1e75, or a huge `ṗ` or `u_e`; from about 1e154 on
    /// the plain formula's `V`, `|σ|²` or `μ` overflow).
    ///
    /// Eq 11 is homogeneous: scaling every input (state, target, its rate, the feed-forward) by
    /// `c > 0` scales `e`, `σ` and every factor of `μ`'s products by `c`, so `μ` and `|σ|²` by
    /// `c²`, leaves the gain `(μ + √(μ² + |σ|⁴))/|σ|²` unchanged and scales `u` by `c`; scaling
    /// by a power of two is exact. So:
    ///
    /// * The inputs are scaled by the power of two that brings the largest into `[2, 4)`. Where
    ///   `|σ|²` is then at least 1e-140 (`σ` not tiny against the inputs), eq 11 is evaluated
    ///   there on the main path (every square and product far from overflow and underflow) and
    ///   scaled back, so `control(2^K · inputs) = 2^K · control(inputs)` bit for bit for every
    ///   `K >= 0` and inputs of that kind.
    /// * Otherwise (`σ` below about 1e-70 of the largest input, say a huge `ṗ` against a small
    ///   error) that scale would lose `|σ|²` to underflow, and `μ/|σ|²` may overflow where `u`
    ///   does not; so eq 11 is evaluated with every quantity divided by `|σ|` (no square of
    ///   `σ` is formed), on inputs only scaled down (below `2¹⁰²⁰`). It is then accurate to a
    ///   few ulps of `|u_e| + (c0 + gain)|σ|` (with the gain of `μ`'s terms in absolute value),
    ///   short of intermediates within a small factor of `f64::MAX`, and of `|g|/|σ|` beyond
    ///   `f64::MAX` (the gradient's position part that much larger than `σ`), where the result
    ///   is NaN, which callers report, never a wrong number.
    ///
    /// A component is infinite only where `u` itself exceeds `f64::MAX` (the batch and the
    /// simulator then report an overflow). Non-finite inputs give the plain formula's
    /// (non-finite) result.
    #[cold]
    #[inline(never)]
    fn control_huge(
        &self,
        state: &Vector4<f64>,
        target: &Vector4<f64>,
        target_rate: &Vector4<f64>,
        feedforward: &Vector2<f64>,
    ) -> Vector2<f64> {
        let inputs = || state.iter().chain(target.iter()).chain(target_rate.iter()).chain(feedforward.iter());
        if !inputs().all(|v| v.is_finite()) {
            let (sigma, mu) = self.sigma_mu(state, target, target_rate, feedforward);
            return feedforward - (self.c0 + universal_gain(mu, sigma.norm_squared())) * sigma;
        }
        // The binary exponent `k` of the largest input (`2^k <= top < 2^(k+1)`; here `top` is
        // above 1e70, and `k` is clamped only for safety).
        let top = inputs().fold(0.0f64, |m, v| m.max(v.abs()));
        let k = (((top.to_bits() >> 52) & 0x7ff) as i32 - 1023).clamp(0, 1023);
        let scaled = |c: f64| (state * c, target * c, target_rate * c, feedforward * c);
        // The largest input in [2, 4): `|σ|²` and `|μ|` are below ~1e3, so where `|σ|²` is not
        // tiny this is `control`'s main path (the one the moderate scale takes).
        let (x, p, pd, ue) = scaled(pow2(1 - k));
        let (sigma, mu) = self.sigma_mu(&x, &p, &pd, &ue);
        let s = sigma.norm_squared();
        if s >= 1e-140 {
            return (ue - (self.c0 + universal_gain(mu, s)) * sigma) * pow2(k - 1);
        }
        // `σ` tiny against the inputs (`|σ|²` would underflow, and `μ/|σ|²` overflow, though `u`
        // is representable): eq 11 with every quantity divided by `|σ|` (a `hypot`). With
        // `m = μ/|σ|` (from `ĝ = g/|σ|` and the unit vector `σ/|σ|`, `2V/|σ| = e·[ĝ, σ/|σ|]`)
        // and `h = √λ/|σ| = hypot(m, |σ|)`, the gain times `σ` is `(m + h)·σ/|σ|` for `μ > 0`
        // and `|σ|/(h − m)·σ` otherwise (no cancellation: `h − m >= |m|`). The inputs are only
        // scaled down, below `2^1020`, so that `e` and the gradient stay finite.
        let j = (1019 - k).min(0);
        let (x, p, pd, ue) = scaled(pow2(j));
        let e = x - p;
        let (_, [gx, gy], [sx, sy]) = quadratic_parts([e[0], e[1], e[2], e[3]], 2.0);
        let n = sx.hypot(sy);
        if n == 0.0 {
            // Eq 11 at `σ = 0` (or `σ` below the scaled inputs' resolution, `2⁻¹⁰⁷⁴`).
            return ue * pow2(-j);
        }
        let sigma = Vector2::new(sx, sy);
        let (gx, gy, unit) = (gx / n, gy / n, sigma / n);
        let v2 = (e[0] * gx + e[1] * gy) + (e[2] * unit.x + e[3] * unit.y);
        let m = gx * (x[2] - pd[0])
            + gy * (x[3] - pd[1])
            + unit.x * (ue.x - pd[2])
            + unit.y * (ue.y - pd[3])
            + self.half_gamma * v2;
        let h = m.hypot(n);
        let u = if m > 0.0 { ue - self.c0 * sigma - (m + h) * unit } else { ue - (self.c0 + n / (h - m)) * sigma };
        u * pow2(-j)
    }

    /// The control of [`FormationController::control`] for [`LaneVector::N`] followers at once
    /// (one per lane), with no branch, for the simulator's vectorized loop: states `[x, y, ẋ, ẏ]`,
    /// targets `p`, rates `ṗ`, feed-forwards `u_e`, one vector per component. Every arithmetic
    /// operation is the one [`FormationController::control`] performs, so each lane's result is
    /// the same bit for bit wherever the returned mask is set; it is clear in a lane (and the
    /// caller must use [`FormationController::control`] instead) wherever that function may
    /// leave its main path: `σ = 0`, `|σ|²` below 1e-140, or `λ = μ² + |σ|⁴` from 1e299 on
    /// (then `|σ|²` or `|μ|` may be 1e150 or more, where `√λ` is a `hypot`; tiny `σ` has its
    /// own branch). The two quotients of eq 11's gain are selected operand by operand, so one
    /// division serves every lane.
    #[inline(always)]
    pub(crate) fn control_lanes<L: LaneVector>(
        &self,
        x: [L; 4],
        p: [L; 4],
        pd: [L; 4],
        ue: [L; 2],
    ) -> ([L; 2], L::Mask) {
        self.control_lanes_with(x, p, pd, ue, false)
    }

    /// [`FormationController::control_lanes`] for a consistent reference, the simulator's
    /// nominal targets: `ṗ = [p_vel, u_e]` (`ṗ`'s position part is `p`'s velocity part,
    /// its velocity part the feed-forward). The terms `σ·(u_e − ṗ_vel)` of `μ` are then
    /// `σ·(±0)` and are left out (4 of the ~50 operations of a stage), the same bit for bit
    /// wherever the mask is set: there `σ` is finite, so each term is ±0, and adding ±0 to the
    /// partial sum changes at most the sign of a zero, which the next addition, `+ (γ/2)·2V`,
    /// erases: where the mask is set, `|σ|² ≥ 1e-140` and `V ≥ |σ|²/10` (as
    /// `(ex + 2evx)² ≤ 5(ex² + evx²) ≤ 10(ex² + ex·evx + evx²)`), so the computed `2V` is a
    /// positive normal number and `(γ/2)·2V` is positive or `+0`, never −0; `σ` non-finite
    /// clears the mask either way. (With a non-finite `u_e` the full form clears the mask and this one
    /// may not, but then `u` is not finite, which the simulator's divergence check flags.)
    #[inline(always)]
    pub(crate) fn control_lanes_consistent<L: LaneVector>(
        &self,
        x: [L; 4],
        p: [L; 4],
        ue: [L; 2],
    ) -> ([L; 2], L::Mask) {
        self.control_lanes_with(x, p, [p[2], p[3], ue[0], ue[1]], ue, true)
    }

    /// [`FormationController::control_lanes`], or with `consistent` its form for a consistent
    /// reference ([`FormationController::control_lanes_consistent`]).
    #[inline(always)]
    fn control_lanes_with<L: LaneVector>(
        &self,
        x: [L; 4],
        p: [L; 4],
        pd: [L; 4],
        ue: [L; 2],
        consistent: bool,
    ) -> ([L; 2], L::Mask) {
        // As `sigma_mu`: e = η − p (eq 30), V (eq 31), V′ = [g, σ].
        let two = L::splat(2.0);
        let e = [x[0] - p[0], x[1] - p[1], x[2] - p[2], x[3] - p[3]];
        let (v2, [gx, gy], [sx, sy]) = quadratic_parts(e, two);
        // The sum of `sigma_mu`, left to right.
        let mut mu = gx * (x[2] - pd[0]) + gy * (x[3] - pd[1]);
        if !consistent {
            mu = mu + sx * (ue[0] - pd[2]) + sy * (ue[1] - pd[3]);
        }
        let mu = mu + L::splat(self.half_gamma) * v2;
        let s = sx * sx + sy * sy;
        // As `universal_gain` with `sqrt_lambda` on its plain branch.
        let lambda = mu * mu + s * s;
        let root = lambda.sqrt();
        let nonneg = mu.ge(0.0);
        let gain = L::select(nonneg, mu + root, s) / L::select(nonneg, s, root - mu);
        let u = [ue[0] - (L::splat(self.c0) + gain) * sx, ue[1] - (L::splat(self.c0) + gain) * sy];
        // Where `control` surely takes that path: `σ ≠ 0` and not tiny (`s ≥ 1e-200`), `s`
        // and `|μ|` below 1e150 (as `μ² ≤ λ` and `s² ≤ λ`, rounding being monotone), and `s`
        // above 1e-150 (then `√λ` is the plain root). A lane outside this (narrower) range is
        // merely flagged, never wrong. (`λ` rather than `s` and `|μ|`: two operations fewer.)
        let exact = s.ge(1e-140) & lambda.lt(1e299);
        (u, exact)
    }

    /// [`FormationController::control_lanes_consistent`] for one lane: the same operations on
    /// scalars, with no branch, for loops over lanes that the compiler vectorizes (each
    /// iteration a lane, each `if` a select): the AVX2 and AVX-512 loop paths
    /// ([`crate::lanes`]). For a consistent reference (the simulator's nominal targets:
    /// `ṗ = [p_vel, u_e]`) the result is the same bit for bit as
    /// [`FormationController::control`]'s wherever the flag is set: the terms `σ·(u_e − ṗ_vel)`
    /// of `μ` are then `σ·(±0)` and are left out, by the argument given there.
    #[inline(always)]
    pub(crate) fn control_lane_consistent(&self, x: [f64; 4], p: [f64; 4], ue: [f64; 2]) -> ([f64; 2], bool) {
        let e = [x[0] - p[0], x[1] - p[1], x[2] - p[2], x[3] - p[3]];
        let (v2, [gx, gy], [sx, sy]) = quadratic_parts(e, 2.0);
        let mu = gx * (x[2] - p[2]) + gy * (x[3] - p[3]) + self.half_gamma * v2;
        let s = sx * sx + sy * sy;
        let lambda = mu * mu + s * s;
        let root = lambda.sqrt();
        let nonneg = mu >= 0.0;
        let num = if nonneg { mu + root } else { s };
        let den = if nonneg { s } else { root - mu };
        let gain = num / den;
        let u = [ue[0] - (self.c0 + gain) * sx, ue[1] - (self.c0 + gain) * sy];
        // The range of `control_lanes`'s flag.
        let exact = (s >= 1e-140) & (lambda < 1e299);
        (u, exact)
    }

    /// `(μ + √λ)/|σ|²` overflows for tiny `σ` (against `μ`): apply it as
    /// `((μ + √λ)/|σ|)·(σ/|σ|)`, for `μ > 0`.
    #[cold]
    #[inline(never)]
    fn control_tiny_sigma(&self, sigma: &Vector2<f64>, mu: f64, s: f64, feedforward: &Vector2<f64>) -> Vector2<f64> {
        let n = sigma.x.hypot(sigma.y);
        let unit = sigma / n;
        feedforward - self.c0 * sigma - ((mu + sqrt_lambda(mu, s)) / n) * unit
    }

    #[inline]
    fn sigma_mu(
        &self,
        state: &Vector4<f64>,
        target: &Vector4<f64>,
        target_rate: &Vector4<f64>,
        feedforward: &Vector2<f64>,
    ) -> (Vector2<f64>, f64) {
        let e = state - target;
        let (v2, [gx, gy], [sx, sy]) = quadratic_parts([e[0], e[1], e[2], e[3]], 2.0);
        let sigma = Vector2::new(sx, sy);
        // μ = V′(Aη − ṗ) + σᵀ u_e + γV, with V′ = [g_pos, σ]:
        //   = g_pos·(v − ṗ_pos) + σ·(u_e − ṗ_vel) + (γ/2)·2V, in the order of the vector
        //   controls (`control_lanes_with`, `control_lane_consistent`).
        let mu = gx * (state[2] - target_rate[0])
            + gy * (state[3] - target_rate[1])
            + sigma.x * (feedforward.x - target_rate[2])
            + sigma.y * (feedforward.y - target_rate[3])
            + self.half_gamma * v2;
        (sigma, mu)
    }

    /// Every intermediate quantity of eq 11 at one state (for analysis and tests). They are
    /// computed at the inputs' own scale, so `v`, `mu` and `sqrt_lambda` overflow from about
    /// `|e| > 1e154`; `u` (from [`FormationController::control`]) does not.
    pub fn terms(
        &self,
        state: &Vector4<f64>,
        target: &Vector4<f64>,
        target_rate: &Vector4<f64>,
        feedforward: &Vector2<f64>,
    ) -> ControlTerms<2> {
        let (sigma, mu) = self.sigma_mu(state, target, target_rate, feedforward);
        let s = sigma.norm_squared();
        ControlTerms {
            v: formation_lyapunov(&(state - target)),
            sigma,
            mu,
            sqrt_lambda: sqrt_lambda(mu, s),
            u: self.control(state, target, target_rate, feedforward),
        }
    }

    /// The closed-loop `V̇ = V′ (η̇ − ṗ)` with `η̇ = [ẋ, ẏ, u]`, computed directly (independent
    /// of eq 11's guarantee; tests compare the two).
    pub fn closed_loop_vdot(
        &self,
        state: &Vector4<f64>,
        target: &Vector4<f64>,
        target_rate: &Vector4<f64>,
        u: &Vector2<f64>,
    ) -> f64 {
        let g = formation_lyapunov_gradient(&(state - target));
        let eta_dot = Vector4::new(state[2], state[3], u.x, u.y);
        g.dot(&(eta_dot - target_rate))
    }
}

/// One argument of [`FormationController::control_batch`]: `n` rows of `K` values in C order
/// (`n·K` values, row after row), or a single row broadcast against every row of the batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchRows<'a, const K: usize> {
    name: &'a str,
    data: &'a [f64],
    broadcast: bool,
}

impl<'a, const K: usize> BatchRows<'a, K> {
    /// `data.len() / K` rows; `name` is the argument's name in error messages.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `name` if `data.len()` is not a multiple of `K`.
    pub fn rows(name: &'a str, data: &'a [f64]) -> Result<Self> {
        if !data.len().is_multiple_of(K) {
            return Err(Error::invalid(name, format!("{} values", data.len()), format!("rows of {K} values")));
        }
        Ok(BatchRows { name, data, broadcast: false })
    }

    /// One row of `K` values, used for every row of the batch.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `name` if `row.len() != K`.
    pub fn broadcast(name: &'a str, row: &'a [f64]) -> Result<Self> {
        if row.len() != K {
            return Err(Error::invalid(name, format!("{} values", row.len()), format!("one row of {K} values")));
        }
        Ok(BatchRows { name, data: row, broadcast: true })
    }

    /// The number of rows, or `None` for a broadcast row.
    pub fn len(&self) -> Option<usize> {
        (!self.broadcast).then_some(self.data.len() / K)
    }

    /// Whether this is a batch of no rows (a broadcast row is never empty).
    pub fn is_empty(&self) -> bool {
        self.len() == Some(0)
    }

    /// Row `i` (the broadcast row for every `i`); `i` is in range (checked by the caller).
    #[inline(always)]
    fn row(&self, i: usize) -> [f64; K] {
        let start = if self.broadcast { 0 } else { i * K };
        let r = &self.data[start..start + K];
        std::array::from_fn(|k| r[k])
    }

    /// Rows `i .. i + LANES`, one vector per component.
    #[inline(always)]
    fn lanes(&self, i: usize) -> [Lanes; K] {
        if self.broadcast {
            let r = &self.data[..K];
            return std::array::from_fn(|k| Lanes::splat(r[k]));
        }
        let g = &self.data[i * K..(i + LANES) * K];
        std::array::from_fn(|k| Lanes::new(std::array::from_fn(|l| g[l * K + k])))
    }

    /// Whether rows `r0 .. r1` are finite.
    #[inline]
    fn finite_rows(&self, r0: usize, r1: usize) -> bool {
        all_finite(if self.broadcast { self.data } else { &self.data[r0 * K..r1 * K] })
    }

    /// The first non-finite value in C order, as the error naming `name[i, k]` (`name[k]` for
    /// a broadcast row).
    fn first_non_finite(&self) -> Option<Error> {
        let flat = self.data.iter().position(|v| !v.is_finite())?;
        let name = if self.broadcast {
            format!("{}[{flat}]", self.name)
        } else {
            format!("{}[{}, {}]", self.name, flat / K, flat % K)
        };
        Some(Error::NonFinite { name, value: self.data[flat] })
    }
}

/// Whether every value is finite, [`LANES`] at a time without a branch: `v − v` is `+0` for finite
/// `v` and NaN for ±inf and NaN, and a sum of such terms is `0` exactly when all are.
#[inline]
#[allow(clippy::eq_op)] // `v − v` on purpose: it is what tells non-finite values apart
fn all_finite(values: &[f64]) -> bool {
    let mut chunks = values.chunks_exact(2 * LANES);
    let (mut a, mut b) = (Lanes::splat(0.0), Lanes::splat(0.0));
    for c in &mut chunks {
        let (u, v) = (Lanes::new(std::array::from_fn(|k| c[k])), Lanes::new(std::array::from_fn(|k| c[LANES + k])));
        a += u - u;
        b += v - v;
    }
    let rest = chunks.remainder().iter().fold(0.0, |acc, v| acc + (v - v));
    (a + b).to_array().iter().all(|&z| z == 0.0) && rest == 0.0
}

/// The outcome of one chunk of [`FormationController::control_batch`].
#[derive(Debug, Clone, Copy, PartialEq)]
enum ChunkStatus {
    Ok,
    /// Some input in the chunk is NaN or infinite (which one is found afterwards, in order).
    NonFiniteInput,
    /// The first row (of the whole batch) whose control is not finite.
    Overflow(usize),
}

/// The rows [`FormationController::control_batch`] checks and computes together (their inputs,
/// 10 kB, stay in the L1 cache between the finiteness check and the computation).
const BLOCK_ROWS: usize = 128;
/// The rows of one rayon task of a parallel [`FormationController::control_batch`].
#[cfg(feature = "parallel")]
const CHUNK_ROWS: usize = 16 * 1024;
/// The batch size from which [`FormationController::control_batch`] spreads over rayon's pool.
#[cfg(feature = "parallel")]
pub const PARALLEL_MIN_ROWS: usize = 64 * 1024;

/// The four arguments of a batch, as one value for the workers.
#[derive(Clone, Copy)]
struct BatchArgs<'a> {
    x: BatchRows<'a, 4>,
    p: BatchRows<'a, 4>,
    pd: BatchRows<'a, 4>,
    ue: BatchRows<'a, 2>,
}

impl FormationController {
    /// [`FormationController::control`] for a batch of rows, written into `out` (`n` rows of
    /// `[u_x, u_y]`, C order, `out.len() == 2 n`): row `i` of `out` is exactly (bit for bit)
    /// `control` of row `i` of each argument, a broadcast argument giving the same row to every
    /// `i`. The only heap allocation is one status per chunk (and rayon's own bookkeeping).
    ///
    /// Rows are computed four or eight at a time ([`crate::lanes`]) by the simulator's vector path (`control_lanes`, the
    /// same operations in the same order); a row that path does not cover exactly (`σ = 0`,
    /// tiny `σ`, extreme magnitudes) is recomputed by `control`. With the `parallel` feature,
    /// batches of [`PARALLEL_MIN_ROWS`] rows or more are split into chunks over rayon's pool;
    /// every row is independent, so the result does not depend on the number of threads.
    ///
    /// # Errors
    /// * [`Error::InvalidParameter`] naming the argument if `out.len()` is odd or an argument
    ///   that is not broadcast has a number of rows other than `out.len() / 2`.
    /// * [`Error::NonFinite`] naming the first NaN or infinite input, as `state[i, k]`
    ///   (`state[k]` for a broadcast row), the arguments searched in the order of the signature.
    /// * [`Error::InvalidParameter`] naming the first row whose control overflows float64
    ///   (finite input of extreme magnitude), with its inputs.
    ///
    /// `out` holds no meaningful values after an error.
    ///
    /// ```
    /// use nalgebra::{Vector2, Vector4};
    /// use tvset_core::control::{BatchRows, FormationController};
    ///
    /// let c = FormationController::new(0.2, 0.2)?;
    /// let states = [-20.0, -2.0, -1.0, -2.0, -1.0, -10.0, 3.0, -2.0];
    /// let target = [-5.0, 7.0, 1.0, 0.6];
    /// let (rate, ff) = ([1.0, 0.6, 0.0, 0.0], [0.0, 0.0]);
    /// let mut out = [0.0; 4];
    /// c.control_batch(
    ///     BatchRows::rows("state", &states)?,
    ///     BatchRows::broadcast("target", &target)?,
    ///     BatchRows::broadcast("target_rate", &rate)?,
    ///     BatchRows::broadcast("feedforward", &ff)?,
    ///     &mut out,
    /// )?;
    /// let u = c.control(&Vector4::new(-1.0, -10.0, 3.0, -2.0), &target.into(), &rate.into(), &ff.into());
    /// assert_eq!([out[2], out[3]], [u.x, u.y]);
    /// # Ok::<(), tvset_core::Error>(())
    /// ```
    pub fn control_batch(
        &self,
        state: BatchRows<'_, 4>,
        target: BatchRows<'_, 4>,
        target_rate: BatchRows<'_, 4>,
        feedforward: BatchRows<'_, 2>,
        out: &mut [f64],
    ) -> Result<()> {
        self.control_batch_on(BatchArgs { x: state, p: target, pd: target_rate, ue: feedforward }, out, true)
    }

    fn control_batch_on(&self, a: BatchArgs<'_>, out: &mut [f64], parallel: bool) -> Result<()> {
        if !out.len().is_multiple_of(2) {
            return Err(Error::invalid("out", format!("{} values", out.len()), "rows of 2 values"));
        }
        let n = out.len() / 2;
        let check = |name: &str, len: Option<usize>| match len {
            Some(m) if m != n => {
                Err(Error::invalid(name, format!("{m} rows"), format!("{n} rows (one per output row)")))
            }
            _ => Ok(()),
        };
        check(a.x.name, a.x.len())?;
        check(a.p.name, a.p.len())?;
        check(a.pd.name, a.pd.len())?;
        check(a.ue.name, a.ue.len())?;
        let status = self.run_chunks(a, out, parallel);
        if status.contains(&ChunkStatus::NonFiniteInput) {
            let first = a.x.first_non_finite().or_else(|| a.p.first_non_finite());
            let first = first.or_else(|| a.pd.first_non_finite()).or_else(|| a.ue.first_non_finite());
            if let Some(e) = first {
                return Err(e);
            }
        }
        let overflow = status.iter().find_map(|s| match s {
            ChunkStatus::Overflow(i) => Some(*i),
            _ => None,
        });
        if let Some(i) = overflow {
            let u = [out[2 * i], out[2 * i + 1]];
            return Err(Error::invalid(
                format!("state, target, target_rate, feedforward (row {i})"),
                format!("({:?}, {:?}, {:?}, {:?})", a.x.row(i), a.p.row(i), a.pd.row(i), a.ue.row(i)),
                format!(
                    "inputs for which the control is finite in float64 (got {u:?}); use states of moderate magnitude"
                ),
            ));
        }
        Ok(())
    }

    /// Every chunk's status, in order.
    #[cfg(feature = "parallel")]
    fn run_chunks(&self, a: BatchArgs<'_>, out: &mut [f64], parallel: bool) -> Vec<ChunkStatus> {
        use rayon::prelude::*;
        if parallel && out.len() / 2 >= PARALLEL_MIN_ROWS {
            return out
                .par_chunks_mut(2 * CHUNK_ROWS)
                .enumerate()
                .map(|(c, chunk)| self.control_chunk(&a, c * CHUNK_ROWS, chunk))
                .collect();
        }
        vec![self.control_chunk(&a, 0, out)]
    }

    /// Every chunk's status, in order.
    #[cfg(not(feature = "parallel"))]
    fn run_chunks(&self, a: BatchArgs<'_>, out: &mut [f64], _parallel: bool) -> Vec<ChunkStatus> {
        vec![self.control_chunk(&a, 0, out)]
    }

    /// Rows `r0 .. r0 + out.len() / 2`, block by block: compute, check the inputs and the
    /// outputs. Stops at the first block with a non-finite input or output.
    fn control_chunk(&self, a: &BatchArgs<'_>, r0: usize, out: &mut [f64]) -> ChunkStatus {
        for (b, block) in out.chunks_mut(2 * BLOCK_ROWS).enumerate() {
            let start = r0 + b * BLOCK_ROWS;
            let end = start + block.len() / 2;
            // Compute first, while the inputs stream in from memory; check them afterwards,
            // from the cache (a non-finite input discards the whole result anyway).
            self.control_block(a, start, block);
            let finite = a.x.finite_rows(start, end)
                & a.p.finite_rows(start, end)
                & a.pd.finite_rows(start, end)
                & a.ue.finite_rows(start, end);
            if !finite {
                return ChunkStatus::NonFiniteInput;
            }
            if !all_finite(block) {
                let bad = block.chunks_exact(2).position(|u| !(u[0].is_finite() && u[1].is_finite()));
                return ChunkStatus::Overflow(start + bad.unwrap_or(0));
            }
        }
        ChunkStatus::Ok
    }

    /// Rows `r0 .. r0 + out.len() / 2` into `out`: groups of [`LANES`] rows by
    /// [`FormationController::control_lanes`], the rows it does not cover and the tail by
    /// [`FormationController::control`].
    #[inline]
    fn control_block(&self, a: &BatchArgs<'_>, r0: usize, out: &mut [f64]) {
        let scalar = |i: usize| {
            let u = self.control(
                &Vector4::from(a.x.row(i)),
                &Vector4::from(a.p.row(i)),
                &Vector4::from(a.pd.row(i)),
                &Vector2::from(a.ue.row(i)),
            );
            [u.x, u.y]
        };
        let mut groups = out.chunks_exact_mut(2 * LANES);
        let mut i = r0;
        for g in &mut groups {
            let ([ux, uy], exact) = self.control_lanes(a.x.lanes(i), a.p.lanes(i), a.pd.lanes(i), a.ue.lanes(i));
            let (ux, uy, exact) = (ux.to_array(), uy.to_array(), exact.to_bitmask());
            for l in 0..LANES {
                let u = if exact >> l & 1 == 1 { [ux[l], uy[l]] } else { scalar(i + l) };
                g[2 * l] = u[0];
                g[2 * l + 1] = u[1];
            }
            i += LANES;
        }
        for u in groups.into_remainder().chunks_exact_mut(2) {
            u.copy_from_slice(&scalar(i));
            i += 1;
        }
    }
}

/// A double integrator (eqs 23–26) tracking a target, as a generic [`ControlAffineAgent`]:
/// the reference against which [`FormationController`]'s fast path is tested.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoubleIntegratorAgent {
    /// The target `p` (eq 28).
    pub target: Vector4<f64>,
    /// Its rate `ṗ`.
    pub target_rate: Vector4<f64>,
    /// The feed-forward `u_e`.
    pub feedforward: Vector2<f64>,
}

impl ControlAffineAgent<4, 2> for DoubleIntegratorAgent {
    fn drift(&self, _t: f64, x: &Vector4<f64>, out: &mut Vector4<f64>) {
        *out = Vector4::new(x[2], x[3], 0.0, 0.0);
    }
    fn input_matrix(&self, _t: f64, _x: &Vector4<f64>, out: &mut SMatrix<f64, 4, 2>) {
        *out = SMatrix::<f64, 4, 2>::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    }
    fn lyapunov(&self, _t: f64, x: &Vector4<f64>) -> f64 {
        formation_lyapunov(&(x - self.target))
    }
    fn lyapunov_gradient(&self, _t: f64, x: &Vector4<f64>, out: &mut Vector4<f64>) {
        *out = formation_lyapunov_gradient(&(x - self.target));
    }
    fn lyapunov_time_derivative(&self, _t: f64, x: &Vector4<f64>) -> f64 {
        -formation_lyapunov_gradient(&(x - self.target)).dot(&self.target_rate)
    }
    fn feedforward(&self, _t: f64, out: &mut Vector2<f64>) {
        *out = self.feedforward;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_domain() {
        assert!(FormationController::new(1.0, 0.2).is_ok());
        let e = FormationController::new(1.5, 0.2).unwrap_err().to_string();
        assert!(e.contains("gamma") && e.contains("1.5"), "{e}");
        assert!(FormationController::new(0.0, 0.2).is_err());
        assert!(FormationController::new(0.2, 0.0).is_err());
        assert!(FormationController::new(0.2, f64::NAN).is_err());
        assert!(UniversalController::new(3.0, 0.1).is_ok());
    }

    #[test]
    fn gain_branches_agree_at_zero_mu() {
        for s in [1e-300, 1e-20, 1.0, 1e20, 1e300] {
            let a = universal_gain(0.0, s);
            let b = universal_gain(-1e-12 * s, s);
            assert!((a - 1.0).abs() < 1e-15 && (b - 1.0).abs() < 1e-11, "{s}: {a} {b}");
        }
        assert_eq!(universal_gain(-1.0, 0.0), 0.0);
        assert_eq!(universal_gain(0.0, 0.0), 0.0);
    }

    /// The next value of a 64-bit LCG (Knuth's MMIX constants) as a number of magnitude from
    /// 1e-9 to 1e9, or an exact zero (one in 17).
    fn wide_range_value(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let u = (*state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        if (*state).is_multiple_of(17) {
            0.0
        } else {
            u * 10f64.powi((*state % 19) as i32 - 9)
        }
    }

    #[test]
    fn lane_control_is_bit_identical() {
        let c = FormationController::new(0.2, 0.3).unwrap();
        let mut state = 0x1234_5678_u64;
        let mut next = move || wide_range_value(&mut state);
        let (mut exact, mut total) = (0, 0);
        for _ in 0..5_000 {
            let mut rows = [[0.0; 14]; LANES];
            for (l, r) in rows.iter_mut().enumerate() {
                for v in r.iter_mut() {
                    *v = next();
                }
                if (total + l) % 5 == 0 {
                    // On target: σ = 0.
                    r.copy_within(0..4, 4);
                }
                // A consistent reference: ṗ's position part is p's velocity, u_e is ṗ's rest.
                (r[8], r[9], r[12], r[13]) = (r[6], r[7], r[10], r[11]);
            }
            let col = |k: usize| Lanes::new(std::array::from_fn(|l| rows[l][k]));
            let (u4, ok) = c.control_lanes(
                [col(0), col(1), col(2), col(3)],
                [col(4), col(5), col(6), col(7)],
                [col(8), col(9), col(10), col(11)],
                [col(12), col(13)],
            );
            let (ux, uy, ok) = (u4[0].to_array(), u4[1].to_array(), ok.to_bitmask());
            for (l, r) in rows.iter().enumerate() {
                let v = |k: usize| Vector4::new(r[k], r[k + 1], r[k + 2], r[k + 3]);
                let u = c.control(&v(0), &v(4), &v(8), &Vector2::new(r[12], r[13]));
                total += 1;
                // The one-lane consistent form (the AVX paths' loop body) flags the same rows
                // and, where flagged, gives the same bits (every row's reference is consistent).
                let a = |k: usize| [r[k], r[k + 1], r[k + 2], r[k + 3]];
                let (u1, ok1) = c.control_lane_consistent(a(0), a(4), [r[12], r[13]]);
                assert_eq!(ok1, ok >> l & 1 == 1, "{r:?}");
                if ok >> l & 1 == 1 {
                    exact += 1;
                    assert_eq!((ux[l].to_bits(), uy[l].to_bits()), (u.x.to_bits(), u.y.to_bits()), "{r:?}");
                    assert_eq!((u1[0].to_bits(), u1[1].to_bits()), (u.x.to_bits(), u.y.to_bits()), "{r:?}");
                }
            }
        }
        assert!(exact > total * 7 / 10, "{exact} of {total}");
        // The cold paths are flagged, lane by lane: tiny σ with μ > 0, √λ by hypot, σ = 0.
        let zero = Lanes::splat(0.0);
        let flags = |x0: f64| {
            let (_, ok) = c.control_lanes(
                [Lanes::splat(x0), zero, zero, zero],
                [zero; 4],
                [Lanes::splat(1.0), zero, zero, zero],
                [zero; 2],
            );
            ok.to_bitmask()
        };
        assert_eq!([flags(1e-160), flags(1e200), flags(1.0), flags(0.0)], [0, 0, (1 << LANES) - 1, 0]);
    }

    /// Rows of `[state, target, target_rate, feedforward]` (14 values): magnitudes from 1e-9 to
    /// 1e9, exact zeros, rows on target (`σ = 0`), tiny `σ` and extreme magnitudes (the cold
    /// paths), consistent and inconsistent references.
    fn batch_rows(n: usize, seed: u64) -> Vec<[f64; 14]> {
        let mut state = seed;
        let mut next = move || wide_range_value(&mut state);
        (0..n)
            .map(|i| {
                let mut r = [0.0; 14];
                r.iter_mut().for_each(|v| *v = next());
                match i % 11 {
                    0 => r.copy_within(0..4, 4),
                    1 => (r[2], r[3]) = (r[6] + 1e-170, r[7] - 1e-170),
                    2 => r[0] = 1e120,
                    3 => (r[8], r[9], r[12], r[13]) = (r[6], r[7], r[10], r[11]),
                    _ => {}
                }
                if i % 11 == 1 {
                    (r[0], r[1]) = (r[4], r[5]);
                    // e = (0, 0, ±1e-170): tiny σ, with μ > 0 through the rate.
                    (r[8], r[9]) = (-1.0, 1.0);
                }
                r
            })
            .collect()
    }

    fn scalar_rows(c: &FormationController, rows: &[[f64; 14]], bcast: [bool; 4]) -> Vec<f64> {
        let pick = |i: usize, b: bool| if b { 0 } else { i };
        let v = |r: &[f64; 14], k: usize| Vector4::new(r[k], r[k + 1], r[k + 2], r[k + 3]);
        (0..rows.len())
            .flat_map(|i| {
                let u = c.control(
                    &v(&rows[pick(i, bcast[0])], 0),
                    &v(&rows[pick(i, bcast[1])], 4),
                    &v(&rows[pick(i, bcast[2])], 8),
                    &Vector2::new(rows[pick(i, bcast[3])][12], rows[pick(i, bcast[3])][13]),
                );
                [u.x, u.y]
            })
            .collect()
    }

    fn columns(rows: &[[f64; 14]], k: usize, w: usize) -> Vec<f64> {
        rows.iter().flat_map(|r| r[k..k + w].to_vec()).collect()
    }

    /// Enough rows for a parallel batch (where the feature is on).
    #[cfg(feature = "parallel")]
    const MIN_PARALLEL_TEST_ROWS: usize = PARALLEL_MIN_ROWS;
    #[cfg(not(feature = "parallel"))]
    const MIN_PARALLEL_TEST_ROWS: usize = 70_000;

    #[test]
    fn batch_is_bit_identical_to_scalar_control() {
        let c = FormationController::new(0.2, 0.3).unwrap();
        for (n, bcast) in [
            (0, [false; 4]),
            (3, [false; 4]),
            (1001, [false; 4]),
            (257, [false, true, true, true]),
            (130, [true, false, true, false]),
            (MIN_PARALLEL_TEST_ROWS + 5, [false; 4]),
        ] {
            let rows = batch_rows(n, 0x9e37_79b9 + n as u64);
            let want = scalar_rows(&c, &rows, bcast);
            let first = rows.first().copied().unwrap_or([0.0; 14]);
            let cols: Vec<Vec<f64>> = [(0, 4), (4, 4), (8, 4), (12, 2)]
                .iter()
                .zip(bcast)
                .map(|(&(k, w), b)| if b { first[k..k + w].to_vec() } else { columns(&rows, k, w) })
                .collect();
            let arg4 = |name, j: usize| {
                if bcast[j] { BatchRows::<4>::broadcast(name, &cols[j]) } else { BatchRows::<4>::rows(name, &cols[j]) }
                    .unwrap()
            };
            let ue = if bcast[3] {
                BatchRows::broadcast("feedforward", &cols[3])
            } else {
                BatchRows::rows("feedforward", &cols[3])
            };
            let args =
                BatchArgs { x: arg4("state", 0), p: arg4("target", 1), pd: arg4("target_rate", 2), ue: ue.unwrap() };
            for parallel in [false, true] {
                let mut out = vec![f64::NAN; 2 * n];
                c.control_batch_on(args, &mut out, parallel).unwrap();
                let same = out.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same && out.len() == want.len(), "n = {n}, broadcast {bcast:?}, parallel {parallel}");
            }
        }
    }

    #[test]
    fn all_finite_finds_every_non_finite_value() {
        for n in 0..20 {
            let mut v: Vec<f64> = (0..n).map(|i| [1e308, -0.0, 5e-324, -1e308][i % 4]).collect();
            assert!(all_finite(&v), "{n}");
            for i in 0..n {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let keep = v[i];
                    v[i] = bad;
                    assert!(!all_finite(&v), "{n} {i} {bad}");
                    v[i] = keep;
                }
            }
        }
    }

    #[test]
    fn batch_errors_name_the_argument_row_and_value() {
        let c = FormationController::new(0.2, 0.2).unwrap();
        let x = vec![1.0; 4 * 300];
        let mut p = vec![0.0; 4 * 300];
        let z4 = [0.0; 4];
        let z2 = [0.0; 2];
        let mut out = vec![0.0; 600];
        let run = |x: &[f64], p: &[f64], ue: &[f64], out: &mut [f64]| {
            c.control_batch(
                BatchRows::rows("state", x).unwrap(),
                BatchRows::rows("target", p).unwrap(),
                BatchRows::broadcast("target_rate", &z4).unwrap(),
                BatchRows::broadcast("feedforward", ue).unwrap(),
                out,
            )
            .map_err(|e| e.to_string())
        };
        assert_eq!(run(&x, &p, &z2, &mut out), Ok(()));
        p[4 * 257 + 3] = f64::NAN;
        let mut x2 = x.clone();
        x2[4 * 299 + 1] = f64::INFINITY;
        // The arguments are searched in order: `state` first, wherever the NaN in `target` is.
        assert_eq!(run(&x2, &p, &z2, &mut out), Err("non-finite value in `state[299, 1]`: inf".into()));
        assert_eq!(run(&x, &p, &z2, &mut out), Err("non-finite value in `target[257, 3]`: NaN".into()));
        p[4 * 257 + 3] = 0.0;
        assert_eq!(run(&x, &p, &[0.0, f64::NAN], &mut out), Err("non-finite value in `feedforward[1]`: NaN".into()));
        // Finite input whose control overflows: the row and its inputs are named. (At 1e300
        // the control is finite, evaluated rescaled; at 1.7e308, |u| >= c0·|σ| is not.)
        let mut big = x.clone();
        big[4 * 200..4 * 201].copy_from_slice(&[1e300, 0.0, 1e300, 0.0]);
        assert_eq!(run(&big, &p, &z2, &mut out), Ok(()));
        assert!(out[400].is_finite() && out[400].abs() > 1e300, "{}", out[400]);
        big[4 * 200..4 * 201].copy_from_slice(&[1.7e308, 0.0, 1.7e308, 0.0]);
        let e = run(&big, &p, &z2, &mut out).unwrap_err();
        assert!(e.contains("(row 200)") && e.contains("1.7e308"), "{e}");
        // Lengths.
        let e = run(&x[..8], &p, &z2, &mut out).unwrap_err();
        assert!(e.contains("`state` = 2 rows") && e.contains("300 rows"), "{e}");
        assert!(BatchRows::<4>::rows("state", &x[..7]).unwrap_err().to_string().contains("`state` = 7 values"));
        assert!(BatchRows::<2>::broadcast("feedforward", &z4).is_err());
        assert!(run(&x, &p, &z2, &mut out[..3]).unwrap_err().contains("`out`"));
    }

    #[test]
    fn fast_path_matches_generic_formula() {
        let c = FormationController::new(0.2, 0.3).unwrap();
        let u = UniversalController::new(0.2, 0.3).unwrap();
        let agent = DoubleIntegratorAgent {
            target: Vector4::new(1.0, -2.0, 0.5, 0.1),
            target_rate: Vector4::new(0.5, 0.1, -0.2, 0.3),
            feedforward: Vector2::new(-0.2, 0.3),
        };
        let x = Vector4::new(-3.0, 2.0, 1.0, -1.0);
        let mut out = Vector2::zeros();
        u.control(&agent, 0.0, &x, &mut out);
        let fast = c.control(&x, &agent.target, &agent.target_rate, &agent.feedforward);
        assert!((out - fast).norm() < 1e-12 * fast.norm().max(1.0), "{out} vs {fast}");
    }
}
