//! Benchmarks of `dynamixel`.
fn main() {}
