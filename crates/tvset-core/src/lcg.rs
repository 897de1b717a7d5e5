//! The unit tests' random cases: a 64-bit linear congruential generator (Knuth's MMIX
//! constants), the same sequence on every platform (as [`crate::scenario::Scenario::grid`]'s
//! jitter).

/// Uniform numbers in `[0, 1)` from the generator seeded with `seed`.
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Uniform numbers in `[lo, hi)`, `uniform_in(seed)(lo, hi)`, from the same generator.
pub(crate) fn uniform_in(seed: u64) -> impl FnMut(f64, f64) -> f64 {
    let mut u = uniform(seed);
    move |lo, hi| lo + (hi - lo) * u()
}
