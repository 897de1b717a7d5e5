//! Criterion benchmarks of the core evaluations (filled in by the benchmark work).
fn main() {}
