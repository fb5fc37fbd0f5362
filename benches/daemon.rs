//! Benchmarks of `daemon`.
fn main() {}
