//! Benchmarks of `shaper`.
fn main() {}
