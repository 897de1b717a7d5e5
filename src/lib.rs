//! `tvset`: a facade over [`tvset_core`], the library's logic.
//!
//! Depend on `tvset-core` directly in your own crates; this package exists to host the
//! workspace-level integration tests (`tests/`) and criterion benchmarks (`benches/`).
//!
//! ```
//! use tvset::ellipse::Ellipse;
//! use nalgebra::Vector2;
//! let e = Ellipse::new(Vector2::new(0.0, 0.0), 2.0, 1.0, 0.0)?;
//! assert!(e.contains(&Vector2::new(0.5, 0.0)));
//! # Ok::<(), tvset::Error>(())
//! ```
pub use tvset_core::*;
