//! The instruction set of the simulator's vector loop, chosen at run time.
//!
//! The step of idle followers (the simulator's hot loop: an RK4 step toward the nominal
//! formation target, eq 11's control at each stage) is compiled three times on x86-64: for the
//! build's own target (the portable path: four lanes of `wide::f64x4`, two SSE2 registers on a
//! baseline x86-64), for AVX2 (four lanes per register) and for AVX-512F (eight). [`isa`]
//! picks the widest the processor runs, once per process, so a wheel or a binary built for
//! any x86-64 runs the widest one; `TVSET_SIMD` narrows the choice (for comparisons and
//! tests). Elsewhere (aarch64, …) the portable path runs.
//!
//! Every lane performs the same IEEE-754 operations in the same order as the scalar code it
//! stands for (Rust never contracts `a·b + c` into a fused multiply-add, and `+ − × ÷ √` are
//! correctly rounded), so results are the same bit for bit whichever instruction set runs:
//! only the speed differs.
//!
//! ```
//! use tvset_core::lanes::{isa, Isa};
//!
//! // Never wider than the processor allows.
//! assert!(isa() <= Isa::detected() && isa().available());
//! println!("stepping with {}", isa().as_str());
//! ```

/// An instruction set the vector loop is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    /// The build's own target, the portable path (SSE2 on a baseline x86-64, NEON on
    /// aarch64): four lanes.
    Baseline,
    /// AVX2: four lanes in one register.
    Avx2,
    /// AVX-512F: eight lanes in one register.
    Avx512,
}

impl Isa {
    /// The name `TVSET_SIMD` takes: `baseline`, `avx2` or `avx512`.
    pub fn as_str(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// Whether this processor runs this instruction set (the feature its code is compiled
    /// for, detected at run time).
    pub fn available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest instruction set this processor runs.
    pub fn detected() -> Isa {
        Isa::widest_up_to(Isa::Avx512)
    }

    /// The widest available instruction set no wider than `limit`.
    fn widest_up_to(limit: Isa) -> Isa {
        [Isa::Avx512, Isa::Avx2].into_iter().find(|&i| i <= limit && i.available()).unwrap_or(Isa::Baseline)
    }
}

/// The instruction set of the vector loops, chosen once per process: the widest the processor
/// runs ([`Isa::detected`]), or narrower if the environment variable `TVSET_SIMD` says so
/// (`baseline`, `avx2`, `avx512`; a wider one than the processor has, or an unknown name, is
/// ignored). Results do not depend on it, only speed does.
pub fn isa() -> Isa {
    static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        let asked = match std::env::var("TVSET_SIMD").as_deref() {
            Ok("baseline") => Isa::Baseline,
            Ok("avx2") => Isa::Avx2,
            _ => Isa::Avx512,
        };
        // Each candidate is checked for its own feature: `Avx2` is returned only where AVX2
        // is detected, `Avx512` only where AVX-512F is (the dispatch relies on it).
        Isa::widest_up_to(asked)
    })
}
