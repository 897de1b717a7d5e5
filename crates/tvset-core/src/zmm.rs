//! Eight `f64` lanes in one AVX-512 register, for the simulator's AVX-512 path.
//!
//! [`Zmm`] is a [`LaneVector`] written with AVX-512F intrinsics, its masks in mask registers,
//! so that the simulator's generic vector step (`sim::nominal_step_vectors`) runs on AVX-512
//! with three registers per pass (three independent dependency chains through each RK4
//! stage's square root and division, a pack of 24 followers), where the compiler's own
//! vectorization of the scalar loop (`sim::nominal_step_loop`) reached two and would not
//! vectorize four.
//!
//! **Soundness.** Every method executes AVX-512F instructions, so a [`Zmm`] may only be made
//! and used on a processor that has AVX-512F. The type is private to the crate and used in
//! one place, the call tree of `sim::nominal_step_avx512`, which runs only after the run-time
//! detection of AVX-512F ([`crate::lanes::isa`]). Every method is `#[inline(always)]`: the
//! intrinsics inline only into a function compiled for AVX-512F, so a method left out of line
//! would be as slow as a call per instruction (1 M follower-steps/s, measured).

use core::arch::x86_64::{
    __m512d, __mmask8, _mm512_abs_pd, _mm512_add_pd, _mm512_cmp_pd_mask, _mm512_div_pd, _mm512_loadu_pd,
    _mm512_mask_blend_pd, _mm512_mask_storeu_pd, _mm512_max_pd, _mm512_mul_pd, _mm512_set1_pd, _mm512_sqrt_pd,
    _mm512_storeu_pd, _mm512_sub_pd, _CMP_GE_OQ, _CMP_LE_OQ, _CMP_LT_OQ,
};

use crate::control::LaneVector;

/// Eight `f64` lanes in one AVX-512 register (see the module's soundness note).
#[derive(Clone, Copy)]
pub(crate) struct Zmm(__m512d);

/// The arithmetic operators, lane by lane (`vaddpd`, …: correctly rounded, as the scalars').
macro_rules! zmm_op {
    ($trait:ident, $f:ident, $intr:ident) => {
        impl std::ops::$trait for Zmm {
            type Output = Zmm;
            #[inline(always)]
            #[allow(unsafe_code)]
            fn $f(self, o: Zmm) -> Zmm {
                // SAFETY: a `Zmm` exists only where AVX-512F was detected (module note).
                Zmm(unsafe { $intr(self.0, o.0) })
            }
        }
    };
}
zmm_op!(Add, add, _mm512_add_pd);
zmm_op!(Sub, sub, _mm512_sub_pd);
zmm_op!(Mul, mul, _mm512_mul_pd);
zmm_op!(Div, div, _mm512_div_pd);

// SAFETY (every method): a `Zmm` is made and used only where AVX-512F was detected (module
// note); loads and stores go through slices checked to hold the eight lanes.
#[allow(unsafe_code)]
impl LaneVector for Zmm {
    type Mask = __mmask8;
    const N: usize = 8;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Zmm(unsafe { _mm512_set1_pd(v) })
    }
    #[inline(always)]
    fn load(a: &[f64]) -> Self {
        let a = &a[..8];
        Zmm(unsafe { _mm512_loadu_pd(a.as_ptr()) })
    }
    #[inline(always)]
    fn store(self, a: &mut [f64]) {
        let a = &mut a[..8];
        unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) }
    }
    #[inline(always)]
    fn store_where(self, mask: __mmask8, a: &mut [f64]) {
        let a = &mut a[..8];
        unsafe { _mm512_mask_storeu_pd(a.as_mut_ptr(), mask, self.0) }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Zmm(unsafe { _mm512_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Zmm(unsafe { _mm512_abs_pd(self.0) })
    }
    // The ordered comparisons: false in NaN lanes, as the scalar `>=`, `<`, `<=`.
    #[inline(always)]
    fn ge(self, v: f64) -> __mmask8 {
        unsafe { _mm512_cmp_pd_mask::<_CMP_GE_OQ>(self.0, _mm512_set1_pd(v)) }
    }
    #[inline(always)]
    fn lt(self, v: f64) -> __mmask8 {
        unsafe { _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, _mm512_set1_pd(v)) }
    }
    #[inline(always)]
    fn le(self, v: f64) -> __mmask8 {
        unsafe { _mm512_cmp_pd_mask::<_CMP_LE_OQ>(self.0, _mm512_set1_pd(v)) }
    }
    #[inline(always)]
    fn select(mask: __mmask8, if_true: Self, if_false: Self) -> Self {
        Zmm(unsafe { _mm512_mask_blend_pd(mask, if_false.0, if_true.0) })
    }
    #[inline(always)]
    fn bitmask(mask: __mmask8) -> u32 {
        u32::from(mask)
    }
    #[inline(always)]
    fn fast_max(self, other: Self) -> Self {
        // `vmaxpd`: `self` where `self > other`, else `other`, as `maxpd`.
        Zmm(unsafe { _mm512_max_pd(self.0, other.0) })
    }
}
